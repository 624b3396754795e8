# A labelled drive over each surface once (road_classifier train): 400 road measurements each.
description: calibration drive, each surface once for 20 s (400 labelled road measurements each)
segments:
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: snow, duration: 20.0}
  - {surface: ice, duration: 20.0}
