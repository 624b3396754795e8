# An untrained surface the road sensor cannot tell from wet tarmac (black ice, mu 0.15): its
# sensor region 1.0 of wet's standard deviations (Mahalanobis) from wet's region, towards ice
# (7.6 of ice's). Visited twice for 30 s, with wet tarmac before and after each visit.
# tools/bench/untrained_surface.py --scenario tools/bench/untrained_inside_wet.yaml runs it:
# only the vehicle dynamics can tell this surface apart (docs/limits.md).
description: "black ice (id 5, mu 0.15) inside wet tarmac's region, visited twice"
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
  black_ice: {mu: 0.15, slip_stiffness: 8.0, cornering_stiffness: 4.0, region: {mean: [0.478, 0.484, 0.383], std: [0.043, 0.045, 0.039], correlation: 0.7}}
driver:
  strong_episodes_per_segment: 1
