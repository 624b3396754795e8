# 12 s on wet tarmac with one forced launch: one valid mu (seed 1: at 8.5 s). The CAN tests'
# drive (test_can_core.py, test_can_round_trip.py).
description: CAN tests, 12 s wet tarmac with a launch
segments:
  - {surface: wet_tarmac, duration: 12.0}
driver:
  strong_episodes_per_segment: 1
