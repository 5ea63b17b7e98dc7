# The sensor readings of one voxel at one step (topic /vsr/voxel_X_Y/sensors).
# header.stamp is the simulation time of the step; header.frame_id the world frame ("world").
std_msgs/Header header
int32 x                 # the voxel's grid column (x to the right, the walking direction)
int32 y                 # the voxel's grid row (y = 0 the bottom row)
uint32 step             # control step k (t = k / 60 s)
string[] labels         # one per value, e.g. "area", "touch", "velocity.x", "vision.0"
float64[] values        # readings in [0, 1]^m, in the voxel's sensor-configuration order
