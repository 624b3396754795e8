# can_faults_combined.yaml without its CAN faults: the reference for what the faults cost.
description: MF tyres, curves, heavier car, noisier sensor, clutter; no CAN faults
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
