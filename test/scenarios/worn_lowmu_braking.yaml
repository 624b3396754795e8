# Unseen (s10 e): worn tyres: every mu low for its type (0.72/0.38/0.15/0.05) with stiff worn tread
# (slip stiffness high for the mu), more braking and launches, a larger radius mismatch (1 %),
# CAN noise x1.5, 3 % clutter.
description: worn tyres, low mu per type, radius mismatch 1 %, heavy braking
segments:
  - {surface: wet_tarmac, duration: 25.0}
  - {surface: dry_tarmac, duration: 25.0}
  - {surface: ice, duration: 25.0}
  - {surface: snow, duration: 25.0}
car: {radius_mismatch: 0.01}
surfaces:
  dry_tarmac: {mu: 0.72, slip_stiffness: 28.0, cornering_stiffness: 10.0}
  wet_tarmac: {mu: 0.38, slip_stiffness: 30.0, cornering_stiffness: 10.0}
  snow: {mu: 0.15, slip_stiffness: 12.0, cornering_stiffness: 5.0}
  ice: {mu: 0.05, slip_stiffness: 8.0, cornering_stiffness: 3.5}
driver:
  cruise_duration: [5.0, 12.0]
  probabilities: {accelerate: 0.25, launch: 0.25, brake: 0.35, coast: 0.15}
  strong_episodes_per_segment: 1
noise:
  wheel_speed: 0.045
  driveshaft_torque_relative: 0.03
  longitudinal_acceleration: 0.075
  lateral_acceleration: 0.075
road_sensor:
  clutter_rate: 0.03
