# Unseen (s10 b): winter tyres on a light load: very rounded Magic Formula curves (shape 1.15, curvature
# -3: the force creeps to its peak), soft slip stiffness, mu 1.35/0.85/0.38/0.16 above every prior,
# frequent hard curves (up to 5 m/s^2) with combined slip.
description: rounded Magic Formula (shape 1.15, curvature -3), mu above the priors, hard curves
segments:
  - {surface: dry_tarmac, duration: 30.0}
  - {surface: snow, duration: 25.0}
  - {surface: wet_tarmac, duration: 30.0}
  - {surface: ice, duration: 25.0}
car: {combined_slip: true}
surfaces:
  dry_tarmac: {mu: 1.35, slip_stiffness: 16.0, cornering_stiffness: 8.0, tyre: {model: magic_formula, shape: 1.15, curvature: -3.0}}
  wet_tarmac: {mu: 0.85, slip_stiffness: 19.0, cornering_stiffness: 8.5, tyre: {model: magic_formula, shape: 1.15, curvature: -3.0}}
  snow: {mu: 0.38, slip_stiffness: 10.0, cornering_stiffness: 5.5, tyre: {model: magic_formula, shape: 1.2, curvature: -2.0}}
  ice: {mu: 0.16, slip_stiffness: 7.0, cornering_stiffness: 4.0, tyre: {model: magic_formula, shape: 1.2, curvature: -2.0}}
driver:
  strong_episodes_per_segment: 1
  curve_rate: 0.12
  curve_lateral_acceleration: [1.0, 5.0]
