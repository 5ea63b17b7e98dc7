"""Reading what robots did: rosbag2 (MCAP) bags and ``.npz`` recordings, behaviour features, PCA.

The bottom of the package: it needs only the simulator's message and recording formats, so a
bag recorded by any front end (``vsr simulate --record``, ``vsr bag record``, a real
``ros2 bag record``) is analysed the same way, without a ROS graph.
"""
