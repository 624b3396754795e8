# A short fault drive for the tests: dry, then snow and ice with every kind of CAN fault during
# excitation (test/test_evidence_faults.py; the benchmark's drives are can_faults*.yaml).
description: dry, snow and ice with CAN faults during excitation on snow and ice
segments:
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: snow, duration: 30.0}
  - {surface: ice, duration: 40.0}
driver:
  strong_episodes_per_segment: 1
can_faults:
  torque_spikes: {count: 20, magnitude: 2000.0, surfaces: [ice, snow]}
  stuck_wheel: {count: 1, wheel: 0, value: 0.0, duration: 6.0, surfaces: [ice]}
  gaps: {count: 4, duration: [0.5, 1.5], surfaces: [ice, snow]}
  bias: {count: 1, signal: driveshaft_torque, value: 120.0, duration: 6.0, surfaces: [ice]}
