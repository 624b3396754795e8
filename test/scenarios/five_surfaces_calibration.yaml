description: "labelled calibration over five surfaces, 20 s each (gravel is not a RoadTruth constant: id 5)"
segments:
  - {surface: dry_tarmac, duration: 20.0}
  - {surface: wet_tarmac, duration: 20.0}
  - {surface: snow, duration: 20.0}
  - {surface: ice, duration: 20.0}
  - {surface: gravel, duration: 20.0}
surfaces:
  dry_tarmac: {mu: 1.0, slip_stiffness: 20.0, region: {mean: [0.62, 0.58, 0.47], std: [0.04, 0.05, 0.04], correlation: 0.5}}
  wet_tarmac: {mu: 0.62, slip_stiffness: 24.0, region: {mean: [0.50, 0.50, 0.40], std: [0.05, 0.04, 0.04], correlation: 0.6}}
  snow: {mu: 0.28, slip_stiffness: 10.0, region: {mean: [0.90, 0.85, 0.83], std: [0.04, 0.04, 0.04], correlation: 0.4}}
  ice: {mu: 0.12, slip_stiffness: 8.0, region: {mean: [0.30, 0.36, 0.20], std: [0.03, 0.03, 0.03], correlation: 0.3}}
  gravel: {mu: 0.55, slip_stiffness: 12.0, cornering_stiffness: 7.0, region: {mean: [0.75, 0.62, 0.66], std: [0.05, 0.05, 0.05], correlation: 0.3}}
road_sensor:
  clutter_rate: 0.04
