# The births benchmark's drive: an untrained surface visited twice. Slush (mu 0.22) whose sensor region lies
# away from every trained one (the four others use the default regions the bundled model,
# trained on bags/calibration, knows). tools/bench/births.py classifies it with births on and off.
description: "slush (id 5, mu 0.22, untrained region) visited twice: dry, slush, wet, slush, dry"
segments:
  - {surface: dry_tarmac, duration: 30.0}
  - {surface: slush, duration: 25.0}
  - {surface: wet_tarmac, duration: 25.0}
  - {surface: slush, duration: 25.0}
  - {surface: dry_tarmac, duration: 10.0}
surfaces:
  slush: {mu: 0.22, slip_stiffness: 9.0, cornering_stiffness: 5.0, region: {mean: [0.15, 0.80, 0.95], std: [0.03, 0.03, 0.03], correlation: 0.2}}
