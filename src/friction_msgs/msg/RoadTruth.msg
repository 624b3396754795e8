# Ground truth in simulated and labelled bags, stamped exactly like the RoadSurfaceMeasurement it belongs to.
uint8 CLUTTER=0
uint8 DRY_TARMAC=1
uint8 WET_TARMAC=2
uint8 SNOW=3
uint8 ICE=4
std_msgs/Header header
uint8 road_type
float64 mu_max
bool clutter
