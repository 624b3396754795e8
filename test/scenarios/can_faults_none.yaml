# can_faults.yaml without its faults: the reference for what the faults cost (same seed, same drive).
description: paper-like drive, the fault drive without its faults
segments:
  - {surface: dry_tarmac, duration: 62.5}
  - {surface: wet_tarmac, duration: 62.5}
  - {surface: snow, duration: 62.5}
  - {surface: ice, duration: 62.5}
driver:
  strong_episodes_per_segment: 1
