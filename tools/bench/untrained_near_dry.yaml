# An untrained surface that looks almost like dry tarmac (a contaminated tarmac, mu 0.5): its
# sensor region 3.0 of dry's standard deviations (Mahalanobis) from dry's region, on the side
# away from wet tarmac (5.2 of wet's). Visited twice for 30 s, with dry tarmac before each visit.
# tools/bench/untrained_surface.py --scenario tools/bench/untrained_near_dry.yaml runs it.
description: "contaminated tarmac (id 5, mu 0.5) near dry tarmac, visited twice"
segments:
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: black_ice, duration: 30.0}
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: snow, duration: 15.0}
  - {surface: dry_tarmac, duration: 15.0}
  - {surface: black_ice, duration: 30.0}
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: ice, duration: 15.0}
surfaces:
  black_ice: {mu: 0.5, slip_stiffness: 14.0, cornering_stiffness: 7.0, region: {mean: [0.728, 0.621, 0.56], std: [0.04, 0.04, 0.04], correlation: 0.6}}
driver:
  strong_episodes_per_segment: 1
