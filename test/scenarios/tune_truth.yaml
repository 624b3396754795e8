# Known clutter rate and region drift for `road_classifier tune` (test/test_road_classifier_tune.py):
# 8 % clutter (the bundled parameters assume 2 %), region means drifting 3x the default (OU, std
# 0.03, time constant 50 s: over a step of 0.05 s an increment of variance 2 std^2 (1 - e^(-dt/tau))
# = 1.8e-6, the random walk's q; the bundled q is 4e-8), every surface met twice in 48 s.
# The regions are the defaults, so the bundled classifier parameters apply.
description: tune truth drive, 8 % clutter, drift 0.03 / 50 s, dry wet snow ice dry wet
segments:
  - {surface: dry_tarmac, duration: 8.0}
  - {surface: wet_tarmac, duration: 8.0}
  - {surface: snow, duration: 8.0}
  - {surface: ice, duration: 8.0}
  - {surface: dry_tarmac, duration: 8.0}
  - {surface: wet_tarmac, duration: 8.0}
road_sensor:
  clutter_rate: 0.08
  drift_std: 0.03
  drift_time_constant: 50.0
