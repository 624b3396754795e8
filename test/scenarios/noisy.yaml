# Unseen drive (b): a noisier car and a less discriminating road sensor. CAN noise doubled or more
# (wheel speeds 0.06 rad/s where the estimator assumes 0.05), no accelerometer (a_x NaN: the
# estimator differentiates the rear wheel speeds), dry and wet regions wider and closer together
# (more overlap than the defaults). Surface mu also off the priors (1.15/0.60/0.25/0.08).
# The regions differ from the bundled calibration, so the classifier is re-trained on a matching
# calibration drive (noisy_calibration.yaml, the user calibrating their own sensor):
#   road_classifier train CAL -o P.yaml; friction_fusion offline BAG --params P.yaml
description: noisy CAN, no accelerometer, overlapping dry/wet regions, dry -> wet -> snow -> ice -> wet
segments:
  - {surface: dry_tarmac, duration: 50.0}
  - {surface: wet_tarmac, duration: 50.0}
  - {surface: snow, duration: 40.0}
  - {surface: ice, duration: 40.0}
  - {surface: wet_tarmac, duration: 30.0}
surfaces:
  dry_tarmac:
    mu: 1.15
    slip_stiffness: 24.0
    cornering_stiffness: 10.0
    region: {mean: [0.59, 0.55, 0.49], std: [0.055, 0.055, 0.050], correlation: 0.6}
  wet_tarmac:
    mu: 0.60
    slip_stiffness: 27.0
    cornering_stiffness: 10.5
    region: {mean: [0.54, 0.52, 0.43], std: [0.060, 0.060, 0.050], correlation: 0.7}
  snow: {mu: 0.25, slip_stiffness: 11.0, cornering_stiffness: 5.5}
  ice: {mu: 0.08, slip_stiffness: 7.0, cornering_stiffness: 3.5}
driver:
  strong_episodes_per_segment: 1
noise:
  wheel_speed: 0.06
  driveshaft_torque_relative: 0.04
  driveshaft_torque_absolute: 10.0
  steering_angle: 0.002
  yaw_rate: 0.01
  longitudinal_acceleration: 0.1
  lateral_acceleration: 0.1
  longitudinal_acceleration_available: false
road_sensor:
  clutter_rate: 0.03
