# Everything at once over 12 minutes: Magic Formula tyres with combined slip in frequent curves, a
# car 10 % heavier than configured, a road sensor 1.3x noisier than at calibration, 4 % clutter,
# mu 1.15/0.70/0.32/0.12, and the CAN faults of can_faults.yaml during excitation on ice and snow
# (twice as many, over a drive three times as long). Bundled classifier parameters apply.
description: MF tyres, curves, heavier car, noisier sensor, clutter and CAN faults on ice and snow
segments:
  - {surface: dry_tarmac, duration: 60.0}
  - {surface: wet_tarmac, duration: 60.0}
  - {surface: snow, duration: 60.0}
  - {surface: ice, duration: 60.0}
  - {surface: dry_tarmac, duration: 60.0}
  - {surface: ice, duration: 60.0}
  - {surface: wet_tarmac, duration: 60.0}
  - {surface: snow, duration: 60.0}
  - {surface: dry_tarmac, duration: 60.0}
  - {surface: ice, duration: 60.0}
  - {surface: wet_tarmac, duration: 60.0}
  - {surface: snow, duration: 60.0}
vehicle: {mass: 1650.0}
car: {combined_slip: true}
surfaces:
  dry_tarmac: {mu: 1.15, slip_stiffness: 24.0, cornering_stiffness: 10.0,
               tyre: {model: magic_formula, shape: 1.65, curvature: 0.3}}
  wet_tarmac: {mu: 0.70, slip_stiffness: 28.0, cornering_stiffness: 11.0,
               tyre: {model: magic_formula, shape: 1.5, curvature: -0.5}}
  snow: {mu: 0.32, slip_stiffness: 11.0, cornering_stiffness: 6.0,
         tyre: {model: magic_formula, shape: 1.4, curvature: -1.0}}
  ice: {mu: 0.12, slip_stiffness: 8.0, cornering_stiffness: 4.0,
        tyre: {model: magic_formula, shape: 1.3, curvature: -1.5}}
driver:
  strong_episodes_per_segment: 1
  curve_rate: 0.1
  curve_lateral_acceleration: [0.5, 4.0]
road_sensor:
  noise_scale: 1.3
  clutter_rate: 0.04
can_faults:
  torque_spikes: {count: 80, magnitude: 2000.0, surfaces: [ice, snow]}
  stuck_wheel: {count: 4, wheel: 0, value: 0.0, duration: 8.0, surfaces: [ice, snow]}
  gaps: {count: 16, duration: [0.5, 2.0], surfaces: [ice, snow]}
  bias: {count: 2, signal: driveshaft_torque, value: 120.0, duration: 6.0, surfaces: [ice]}
