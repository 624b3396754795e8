# Unseen (s10 a): a car 22 % heavier than configured (1830 kg vs 1500) whose torque map reads 4 % low
# (effective mass 1757 kg unknown to the estimator), on Magic Formula tyres with a sharp peak and a
# strong fall after it (shape 1.9, curvature 0.6), mu 0.95/0.48/0.20/0.07, combined slip in curves.
description: heavy car, torque map 4 % low, sharp Magic Formula peaks, mu 0.95/0.48/0.20/0.07
segments:
  - {surface: dry_tarmac, duration: 30.0}
  - {surface: wet_tarmac, duration: 30.0}
  - {surface: snow, duration: 25.0}
  - {surface: ice, duration: 25.0}
vehicle: {mass: 1830.0}
car: {torque_signal_gain: 0.96, combined_slip: true}
surfaces:
  dry_tarmac: {mu: 0.95, slip_stiffness: 21.0, cornering_stiffness: 9.0, tyre: {model: magic_formula, shape: 1.9, curvature: 0.6}}
  wet_tarmac: {mu: 0.48, slip_stiffness: 24.0, cornering_stiffness: 9.5, tyre: {model: magic_formula, shape: 1.85, curvature: 0.5}}
  snow: {mu: 0.20, slip_stiffness: 9.0, cornering_stiffness: 5.0, tyre: {model: magic_formula, shape: 1.8, curvature: 0.3}}
  ice: {mu: 0.07, slip_stiffness: 6.0, cornering_stiffness: 3.0, tyre: {model: magic_formula, shape: 1.7, curvature: 0.0}}
driver:
  strong_episodes_per_segment: 1
  curve_rate: 0.08
