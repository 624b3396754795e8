# Unseen (s10 c): the bundled-calibration road sensor aged: regions 1.7x wider, means drifting 3x more,
# 10 % clutter (the classifier assumes 2 %); mu 0.90/0.62/0.26/0.12; bundled classifier parameters.
description: road sensor 1.7x noisier, drift x3, 10 % clutter, dry wet dry snow ice
segments:
  - {surface: dry_tarmac, duration: 25.0}
  - {surface: wet_tarmac, duration: 25.0}
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: snow, duration: 25.0}
  - {surface: ice, duration: 25.0}
surfaces:
  dry_tarmac: {mu: 0.90, slip_stiffness: 20.0, cornering_stiffness: 9.0}
  wet_tarmac: {mu: 0.62, slip_stiffness: 26.0, cornering_stiffness: 10.0}
  snow: {mu: 0.26, slip_stiffness: 11.0, cornering_stiffness: 5.5}
  ice: {mu: 0.12, slip_stiffness: 8.0, cornering_stiffness: 4.0}
driver:
  strong_episodes_per_segment: 1
  curve_rate: 0.06
road_sensor:
  clutter_rate: 0.10
  noise_scale: 1.7
  drift_scale: 3.0
