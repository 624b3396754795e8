# An untrained surface that looks almost like snow (glazed snow, mu 0.12): its sensor region
# 3.0 of snow's standard deviations (Mahalanobis) from snow's region, towards dry tarmac (7.2
# of dry's). Visited twice for 30 s, with snow before each visit.
# tools/bench/untrained_surface.py --scenario tools/bench/untrained_near_snow.yaml runs it.
description: "glazed snow (id 5, mu 0.12) near snow, visited twice"
segments:
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: snow, duration: 20.0}
  - {surface: black_ice, duration: 30.0}
  - {surface: snow, duration: 20.0}
  - {surface: wet_tarmac, duration: 15.0}
  - {surface: snow, duration: 15.0}
  - {surface: black_ice, duration: 30.0}
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: ice, duration: 15.0}
surfaces:
  black_ice: {mu: 0.12, slip_stiffness: 8.0, cornering_stiffness: 4.0, region: {mean: [0.853, 0.793, 0.722], std: [0.034, 0.034, 0.034], correlation: 0.6}}
driver:
  strong_episodes_per_segment: 1
