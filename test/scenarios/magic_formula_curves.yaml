# Unseen drive (d): tyres the estimator does not assume. Every surface's longitudinal curve is a
# Magic Formula (peak mu, the surface's slip stiffness, its own shape and curvature: rounded on
# the low-friction surfaces, sharp on dry) and curves are twice as frequent and up to 4 m/s^2,
# with combined slip (friction ellipse: a curve's lateral force takes its share of mu, traction
# control and the longitudinal curve shrink with it). mu 1.15/0.70/0.28/0.12 differs from the
# fusion's priors; road-sensor regions are the defaults (bundled classifier parameters apply).
description: Magic Formula tyres, combined slip in frequent curves, mu 1.15/0.70/0.28/0.12
segments:
  - {surface: dry_tarmac, duration: 50.0}
  - {surface: wet_tarmac, duration: 50.0}
  - {surface: snow, duration: 40.0}
  - {surface: ice, duration: 40.0}
  - {surface: dry_tarmac, duration: 30.0}
  - {surface: wet_tarmac, duration: 30.0}
car:
  combined_slip: true
surfaces:
  dry_tarmac: {mu: 1.15, slip_stiffness: 24.0, cornering_stiffness: 10.0,
               tyre: {model: magic_formula, shape: 1.65, curvature: 0.3}}
  wet_tarmac: {mu: 0.70, slip_stiffness: 28.0, cornering_stiffness: 11.0,
               tyre: {model: magic_formula, shape: 1.5, curvature: -0.5}}
  snow: {mu: 0.28, slip_stiffness: 11.0, cornering_stiffness: 6.0,
         tyre: {model: magic_formula, shape: 1.4, curvature: -1.0}}
  ice: {mu: 0.12, slip_stiffness: 8.0, cornering_stiffness: 4.0,
        tyre: {model: magic_formula, shape: 1.3, curvature: -1.5}}
driver:
  strong_episodes_per_segment: 1
  curve_rate: 0.1
  curve_lateral_acceleration: [0.5, 4.0]
