# 50 s, wet then snow, a launch on each: two valid mu (seed 3). The CAN round trip of
# test_can_round_trip.py (simulate -> CAN log -> import_can -> offline, against offline).
description: CAN round trip, 25 s wet tarmac then 25 s snow
segments:
  - {surface: wet_tarmac, duration: 25.0}
  - {surface: snow, duration: 25.0}
driver:
  strong_episodes_per_segment: 1
