# One hour of winter driving for the memory benchmark (tools/bench.sh): surfaces change every
# 20-120 s; everything else as the simulator's defaults.
description: one-hour drive, random surface changes every 20-120 s (memory benchmark)
segments:
  random: {surfaces: [dry_tarmac, wet_tarmac, snow, ice], duration: [20.0, 120.0], total: 3600.0}
