# The paper-like drive (bundled scenario `paper`) seen by a sensor whose measurement regions are
# 1.6x wider (standard deviation) than on the calibration drive it was trained on (spray, dirt,
# ageing): the classifier's trained R is then too small. Used by test/test_sensor_noise.py and
# tools/bench/sensor_noise.py.
description: paper-like drive, dry -> wet -> snow -> ice, road-sensor noise 1.6x the calibration's
segments:
  - {surface: dry_tarmac, duration: 62.5}
  - {surface: wet_tarmac, duration: 62.5}
  - {surface: snow, duration: 62.5}
  - {surface: ice, duration: 62.5}
driver:
  strong_episodes_per_segment: 1
road_sensor:
  noise_scale: 1.6
