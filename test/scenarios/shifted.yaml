# Unseen drive (a): every surface's mu differs from the fusion's priors (1.0/0.7/0.3/0.1) and from
# the bundled scenarios (1.25/0.75/0.30/0.10); slip and cornering stiffnesses follow mu (wet
# tarmac still stiffer than dry, stiffness falls with mu); 5 % clutter where the classifier
# assumes 2 %. Road-sensor regions are the defaults, so the bundled classifier parameters
# (road_classifier/config/default.yaml, trained on bags/calibration) apply unchanged.
description: unseen mu values (1.05/0.55/0.22/0.14), 5 % clutter, dry -> wet -> snow -> ice -> dry -> snow
segments:
  - {surface: dry_tarmac, duration: 50.0}
  - {surface: wet_tarmac, duration: 50.0}
  - {surface: snow, duration: 40.0}
  - {surface: ice, duration: 40.0}
  - {surface: dry_tarmac, duration: 30.0}
  - {surface: snow, duration: 30.0}
surfaces:
  dry_tarmac: {mu: 1.05, slip_stiffness: 22.0, cornering_stiffness: 9.5}
  wet_tarmac: {mu: 0.55, slip_stiffness: 26.0, cornering_stiffness: 10.0}
  snow: {mu: 0.22, slip_stiffness: 10.0, cornering_stiffness: 5.5}
  ice: {mu: 0.14, slip_stiffness: 9.0, cornering_stiffness: 4.5}
driver:
  strong_episodes_per_segment: 1
road_sensor:
  clutter_rate: 0.05
