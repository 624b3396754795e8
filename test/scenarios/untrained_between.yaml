# Unseen (s10 d): an untrained surface, packed snow on gravel (id 5, mu 0.18), whose sensor region lies
# between wet tarmac and snow (nearer neither than 5 of their std), visited after dry and after wet.
description: "untrained surface (id 5, mu 0.18) whose region lies between wet tarmac and snow"
segments:
  - {surface: dry_tarmac, duration: 25.0}
  - {surface: packed, duration: 25.0}
  - {surface: wet_tarmac, duration: 25.0}
  - {surface: packed, duration: 25.0}
surfaces:
  dry_tarmac: {mu: 1.10}
  wet_tarmac: {mu: 0.66}
  packed: {mu: 0.18, slip_stiffness: 8.0, cornering_stiffness: 4.5, region: {mean: [0.76, 0.72, 0.62], std: [0.035, 0.035, 0.035], correlation: 0.4}}
driver:
  strong_episodes_per_segment: 1
