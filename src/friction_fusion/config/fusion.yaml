# Default parameters of friction_fusion fusion_node (also its section in an offline --params file).
fusion_node:
  ros__parameters:
    # Road types, type 1 first, in the classifier's order.
    type_names: [dry_tarmac, wet_tarmac, snow, ice]
    # Priors of mu_max per type, so there is an answer before any excitation. Friction spreads
    # multiplicatively (paper: ice 0.05-0.5, tarmac 0.4-1.5), so each prior's std is a share of its
    # mu, 0.4 * prior_mu: its 5 % quantile mu (1 - 1.645 * 0.4) = 0.34 mu lies below the low end of
    # the paper's range for the road (ice 0.05 needs >= 0.30, tarmac 0.4 from dry 1.0 >= 0.36), and
    # mu >= 0 truncates only beyond 2.5 std, so the reported mean is the prior mu within 0.7 %.
    # (An absolute 0.1 variance, std 0.32, was +-32 % on dry but +-320 % on ice: truncated at 0 its
    # mean was 0.29 for ice's 0.1.) A first valid mu (relative std <= ~0.09) outweighs it ~20:1.
    prior_mu: [1.0, 0.7, 0.3, 0.1]
    prior_mu_variance: [0.16, 0.0784, 0.0144, 0.0016]   # (0.4 * prior_mu)^2
    # Random walk of each type's mu (eq. 15): variance growth per second [1/s]. A road type's
    # friction changes slowly (temperature, water film): ~0.05 (1 sigma) in 10 min -> 0.0025/600.
    process_noise: [4.0e-6, 4.0e-6, 4.0e-6, 4.0e-6]
    road_sensor_delay: 0.0        # [s] a road sample applies to the tyres from stamp + delay
    quantile_level: 0.05          # the conservative lower quantile reported
    # The mass a component's Gaussian puts below its floor (the highest lower bound fused) sits on
    # the floor for the quantile (censored), not spread above it in proportion to the prior
    # (truncated, as the moments): a bound proves mu >= floor, not how far above; the truncated
    # quantile of a prior with a bound near the truth lay above the truth (README, docs/design.md).
    # truncated: spread above the floor as the moments are.
    lower_quantile: censored
    tyre_wait_timeout: 0.2        # [s wall] a road step waits this long for a silent tyre stream
    max_buffered_tyre: 2000       # valid mu waiting for the next road step
    # A valid mu goes to the road type each particle held over the mu's excitation span (the data
    # that identified it), looked up in a per-particle history of this many seconds; a particle
    # whose type changed inside the span updates the type it held longest, weighed by the time
    # shares (friction_fusion README, "Stamp alignment"). 0: the road type at the message stamp.
    attribution_horizon: 20.0     # [s]
    # A particle skips a mu more than this many innovation standard deviations, sqrt(P + R), from
    # its estimate (stops single cross-surface outliers; can lock in a wrong first value, and
    # measured no benefit with the attribution above). 0: off.
    innovation_gate: 0.0
    # Evidence that may be wrong (docs/evidence.md). A lower bound is wrong with this probability
    # (soft censored likelihood): measured as the share of bounds above the truth on seeded CAN-fault
    # drives (tools/bench/evidence_faults.py), rounded up to a 95 % upper confidence limit.
    bound_outlier_probability: 0.02
    bound_variance_default: 0.0      # [-^2] for a bound message without mu_lower_bound_variance (older estimators)
    # A valid mu is explained as this type's mu, as a wrong fit (uniform on [0, mu_outlier_range]) or
    # as a changed surface (the type's mu with surface_change_variance added), weighted by evidence.
    mu_outlier_probability: 0.02
    mu_outlier_range: 2.0
    surface_change_probability: 0.01
    surface_change_variance: 0.09    # [-^2]
    # A particle that has associated every road measurement with clutter for this long holds an
    # unknown road (no trained type explains it): valid mu are not attributed to any type for it,
    # and while it is the best particle the estimate is the type with the lowest lower quantile,
    # road_type 0. One second from the first is 21 measurements in a row at 20 Hz: random clutter (2-5 %) never does it.
    unknown_road_after: 1.0       # [s] (0: never)
    # Each valid mu and lower bound is also evidence of which road the car is on: its likelihood
    # under each particle's own type and mu filter goes to the classifier, which multiplies it into
    # the particle weights (/friction/road_type_evidence; docs/design.md).
    road_type_evidence: true
    queue_depth: 1000             # reliable input queues, deep so a --max-rate replay loses nothing
