# A winter drive with frequent changes between surfaces: segments of 5 to 30 s.
description: winter drive, random surface changes every 5-30 s
segments:
  random: {surfaces: [dry_tarmac, wet_tarmac, snow, ice], duration: [5.0, 30.0], total: 180.0}
