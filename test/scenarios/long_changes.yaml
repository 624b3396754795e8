# Unseen drive (c): a 400 s drive with frequent random surface changes (6-20 s segments) and more
# excitation than the defaults (shorter cruising spells, more launches and accelerations, one
# forced launch per segment), mu off the priors (1.10/0.65/0.35/0.12). Default road-sensor
# regions: the bundled classifier parameters apply.
description: long drive, random changes every 6-20 s, frequent excitation, unseen mu
segments:
  random: {surfaces: [dry_tarmac, wet_tarmac, snow, ice], duration: [6.0, 20.0], total: 400.0}
surfaces:
  dry_tarmac: {mu: 1.10, slip_stiffness: 23.0, cornering_stiffness: 9.5}
  wet_tarmac: {mu: 0.65, slip_stiffness: 28.0, cornering_stiffness: 10.5}
  snow: {mu: 0.35, slip_stiffness: 13.0, cornering_stiffness: 6.5}
  ice: {mu: 0.12, slip_stiffness: 8.5, cornering_stiffness: 4.0}
driver:
  cruise_duration: [4.0, 10.0]
  probabilities: {accelerate: 0.35, launch: 0.30, brake: 0.15, coast: 0.20}
  strong_episodes_per_segment: 1
  curve_rate: 0.08
road_sensor:
  clutter_rate: 0.03
