# ChassisSignals from the CAN bus of the simulated car (config/friction_sim.dbc); docs/can.md.
# A signal not received within its timeout (3 cycle times of its message, from the DBC's
# GenMsgCycleTime, unless `timeout` says) makes the sample invalid.
description: simulated front-wheel-drive car of friction_fusion simulate
wheel_radius: 0.31            # [m] radius the ESC turns wheel rotation into km/h with
timeout: 0.1                  # [s] for messages without a cycle time in the DBC
fields:
  wheel_speed:
    front_left:  {message: WHEEL_SPEEDS, signal: WHEEL_SPEED_FL, unit: km/h}
    front_right: {message: WHEEL_SPEEDS, signal: WHEEL_SPEED_FR, unit: km/h}
    rear_left:   {message: WHEEL_SPEEDS, signal: WHEEL_SPEED_RL, unit: km/h}
    rear_right:  {message: WHEEL_SPEEDS, signal: WHEEL_SPEED_RR, unit: km/h}
  driveshaft_torque: {message: DRIVETRAIN, signal: DRIVESHAFT_TORQUE, unit: N m}
  steering_angle: {message: STEERING, signal: STEERING_WHEEL_ANGLE, unit: deg, steering_ratio: 15.0}
  yaw_rate: {message: INERTIAL, signal: YAW_RATE, unit: deg/s, sign: -1}
  longitudinal_acceleration: {message: INERTIAL, signal: LONG_ACCEL, unit: m/s^2, not_available: [-32768]}
  lateral_acceleration: {message: INERTIAL, signal: LAT_ACCEL, unit: m/s^2}
  brake_active: {message: BRAKE, signal: BRAKE_PRESSED}
