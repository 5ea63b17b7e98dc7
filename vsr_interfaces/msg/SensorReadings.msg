# Every voxel's readings at one step, in the centralized controller's input order
# (topic /vsr/readings): voxels in voxel order, within a voxel its sensors in order.
std_msgs/Header header
uint32 step             # control step k (t = k / 60 s)
string[] labels         # one per value, "voxel_X_Y/<sensor>"
float64[] values
