# CAN signals of a front-wheel-drive car, typically 100 Hz. Fixed to the field: recorded bags depend on it.
uint8 FRONT_LEFT=0
uint8 FRONT_RIGHT=1
uint8 REAR_LEFT=2
uint8 REAR_RIGHT=3
std_msgs/Header header
float64[4] wheel_speed          # wheel angular speeds [rad/s], index by the constants above
float64 driveshaft_torque       # total driveshaft torque on the driven front axle [N m]
float64 steering_angle          # road-wheel angle [rad], positive left
float64 yaw_rate                # [rad/s], REP-103
float64 longitudinal_acceleration  # [m/s^2]; NaN when the car has no such signal
float64 lateral_acceleration       # [m/s^2]; NaN when absent
bool brake_active
