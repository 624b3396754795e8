# An untrained surface whose sensor region lies between wet tarmac and ice (black ice, mu 0.15):
# its mean 3.1 of wet's standard deviations (Mahalanobis) from wet's region, 5.5 from ice's.
# Visited twice for 30 s, with wet tarmac before and after each visit.
# tools/bench/untrained_surface.py runs it, and the same drive without the two visits.
description: "black ice (id 5, mu 0.15) between wet tarmac and ice, visited twice"
segments:
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: black_ice, duration: 30.0}
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: snow, duration: 15.0}
  - {surface: black_ice, duration: 30.0}
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: ice, duration: 15.0}
surfaces:
  black_ice: {mu: 0.15, slip_stiffness: 8.0, cornering_stiffness: 4.0, region: {mean: [0.42, 0.467, 0.314], std: [0.04, 0.04, 0.04], correlation: 0.6}}
driver:
  strong_episodes_per_segment: 1
