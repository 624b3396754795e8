# Like the paper's test set (section 3): dry, wet, snow and ice concatenated into one drive of
# 5000 road measurements (250 s at 20 Hz); dry mu 1.25 and wet mu 0.75 as in its Fig. 7.
description: paper-like test set, dry -> wet -> snow -> ice, 5000 road measurements
segments:
  - {surface: dry_tarmac, duration: 62.5}
  - {surface: wet_tarmac, duration: 62.5}
  - {surface: snow, duration: 62.5}
  - {surface: ice, duration: 62.5}
driver:
  strong_episodes_per_segment: 1
