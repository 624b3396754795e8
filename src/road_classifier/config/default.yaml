# Bundled default: road_classifier parameters trained by `road_classifier train` from calibration
# (1569 labelled measurements, 31 labelled clutter, 1 component(s) per type). Every filter setting is listed.
classifier_node:
  ros__parameters:
    particles: 100
    seed: 0
    process_noise: 4.03658313681939e-08
    initial_mean_variance: 3.294162365585662e-06
    clutter_probability: 0.019975031210986267
    noise_model: fixed+scale
    vb_forgetting: 0.999
    vb_iterations: 3
    vb_prior_strength: 10.0
    vb_scale_prior_strength: 10.0
    prior: gamma
    gamma_shape: 1.0
    gamma_scale: 2.0
    gamma_time_unit: steps
    gamma_floor: 0.01
    nominal_rate_hz: 20.0
    markov_stay_probability: 0.99
    markov_matrix: []
    resampling: systematic
    resampling_threshold: 0.5
    fixed_lag: 20
    region_reversion_time: 100.0
    region_motion_std: 0.01
    common_mode: true
    common_gain_std: 0.02
    common_gain_drift: 0.001
    birth_probability: 0.002
    birth_max_types: 4
    birth_confirm_count: 10
    birth_confirm_window: 2.0
    birth_share: 0.5
    type_evidence: true
    type_evidence_delay: 1.5
    type_names: [dry_tarmac, wet_tarmac, snow, ice]
    dimension: 3
    component_type: [1, 2, 3, 4]
    component_weight: [1.0, 1.0, 1.0, 1.0]
    region_means: [0.6085407965017746, 0.5529752796920274, 0.48076086540990615, 0.5090787825094416, 0.496858695422124,
      0.41492437460388365, 0.9354470514658085, 0.8745802459436336, 0.8035418765839479, 0.2847391005524232,
      0.4038283574885068, 0.18269831500499195]
    region_covariances: [0.001606434195343259, 0.0009106122365718032, 0.0009532549051103038, 0.0009106122365718032,
      0.0014169973681693836, 0.0009150286171938353, 0.0009532549051103038, 0.0009150286171938353, 0.0015688385523557342,
      0.001839974465296071, 0.001231541552885514, 0.0011087623320799008, 0.001231541552885514, 0.0020266519044698887,
      0.00122655543874174, 0.0011087623320799008, 0.00122655543874174, 0.0015297244043034214, 0.0010980440679922675,
      0.0005770506980353937, 0.0004998701053077594, 0.0005770506980353937, 0.0011722142511809471, 0.0005579858088211887,
      0.0004998701053077594, 0.0005579858088211887, 0.0011585232967006166, 0.000922619461226643, 0.00037188607557073444,
      0.0003896563939553104, 0.00037188607557073444, 0.0009523262106973815, 0.00047299969904715804, 0.0003896563939553104,
      0.00047299969904715804, 0.0010896886166561798]
    measurement_volume: 1.0162338338120307
