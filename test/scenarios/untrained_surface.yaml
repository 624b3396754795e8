# A surface the bundled classifier was never trained on (slush, mu 0.2), its sensor region far from
# every trained one (the four others use the default regions the bundled model knows). The
# classifier can only call it clutter; the fusion must then not report the last known road.
description: "an untrained surface: slush (id 5, mu 0.2) whose sensor region lies far from every trained one"
segments:
  - {surface: dry_tarmac, duration: 40.0}
  - {surface: slush, duration: 30.0}
  - {surface: wet_tarmac, duration: 30.0}
  - {surface: slush, duration: 20.0}
surfaces:
  slush: {mu: 0.2, slip_stiffness: 9.0, cornering_stiffness: 5.0, region: {mean: [0.15, 0.80, 0.95], std: [0.03, 0.03, 0.03], correlation: 0.2}}
