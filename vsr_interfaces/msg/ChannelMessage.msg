# The communication channels a voxel of a distributed controller sends its neighbours at one
# step (topic /vsr/voxel_X_Y/channels): n_c values towards each side.
std_msgs/Header header
int32 x
int32 y
uint32 step
float64[] north
float64[] east
float64[] south
float64[] west
