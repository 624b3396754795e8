# Calibration drive for noisy.yaml: the same car, sensor and surfaces, each surface once for
# 20 s (labelled, for `road_classifier train`). Keep the surfaces identical to noisy.yaml.
description: calibration drive matching noisy.yaml, 400 labelled road measurements per surface
segments:
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: snow, duration: 20.0}
  - {surface: ice, duration: 20.0}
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
