# The robot's body at one step (topic /vsr/state): what fitness and behaviour analysis need.
std_msgs/Header header
uint32 step
float64 centre_x        # m, mean of the voxel centres
float64 centre_y
float64[] corners       # voxel order, 4 corners each (BL, BR, TR, TL), x then y: 8 per voxel
float64[] area_ratios   # current area / rest area, one per voxel
bool[] touch            # whether each voxel touches the ground
