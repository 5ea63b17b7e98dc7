# Actuation for one step: one value per voxel in [-1, 1] (+1 contracts, -1 expands), in the
# morphology's voxel order (topic /vsr/actuation), or a single voxel's value
# (topic /vsr/voxel_X_Y/actuation, one element). header.stamp is the time of the readings the
# command answers; it acts during the next step.
std_msgs/Header header
uint32 step             # the step k whose readings this answers
float64[] values
