"""2D voxel-based soft robot simulator (batched, numba) and its ROS 2 simulator node."""
