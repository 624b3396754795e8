# The paper-like drive (dry -> wet -> snow -> ice) with CAN faults where they hurt: during
# excitation on ice and snow. 8 gaps of 0.5-2 s, the front-left wheel-speed stuck at 0 twice for
# 8 s, 40 torque spikes of +-2000 N m and a torque offset of +120 N m for 6 s. Bundled classifier
# parameters (trained on bags/calibration) apply. tools/bench/evidence_faults.py, test/test_evidence_faults.py.
description: paper-like drive with CAN faults during excitation on ice and snow
segments:
  - {surface: dry_tarmac, duration: 62.5}
  - {surface: wet_tarmac, duration: 62.5}
  - {surface: snow, duration: 62.5}
  - {surface: ice, duration: 62.5}
driver:
  strong_episodes_per_segment: 1
can_faults:
  torque_spikes: {count: 40, magnitude: 2000.0, surfaces: [ice, snow]}
  stuck_wheel: {count: 2, wheel: 0, value: 0.0, duration: 8.0, surfaces: [ice, snow]}
  gaps: {count: 8, duration: [0.5, 2.0], surfaces: [ice, snow]}
  bias: {count: 1, signal: driveshaft_torque, value: 120.0, duration: 6.0, surfaces: [ice]}
