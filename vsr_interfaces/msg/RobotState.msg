# The robot's body at one step (topic /vsr/state): what fitness and behaviour analysis need.
# header.stamp is the simulation time of the step (t = step / 60 s, rounded to the nanosecond;
# the exact float is the world's accumulated control time of `step`).
std_msgs/Header header
uint32 step             # control steps since the episode started (0: the placement)
float64 centre_x        # m, mean of the voxel centres
float64 centre_y
float64[] corners       # voxel order, 4 corners each (BL, BR, TR, TL), x then y: 8 per voxel
float64[] area_ratios   # current area / rest area, one per voxel
bool[] touch            # whether each voxel touches the ground
float64[] actuation     # the actuation that acted during the step that ended here, per voxel
