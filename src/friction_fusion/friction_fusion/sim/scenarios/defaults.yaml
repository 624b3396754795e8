# Defaults of every scenario: a scenario file names only what it changes (mappings merge key by
# key, lists and scalars replace). Units: SI (m, s, N, N m, W, rad).
description: ''

vehicle: {}                       # overrides of vehicle_dynamics_estimator.vehicle.VehicleParameters: the
                                  # simulated car (e.g. mass: 1725.0, a loaded car), not the estimator's configuration

car:
  radius_mismatch: 0.003          # front/rear static dynamic-radius ratio - 1, unknown to the estimator
  track_width: 1.55               # [m]
  engine_power: 90000.0           # engine power limit at the driveshaft [W]
  max_driveshaft_torque: 2500.0   # [N m], first gear at full load
  driveline_time_constant: 0.08   # first-order lag of driveshaft torque behind the driver's demand [s]
  traction_control_limit: 0.95    # traction control caps the front force at this fraction of mu*F_z
  abs_limit: 0.95                 # ABS caps each axle's braking force at this fraction of mu*F_z
  brake_front_share: 0.7          # share of the braking force on the front axle
  rolling_resistance: 0.012       # rolling resistance coefficient [-]
  drag_area: 0.65                 # C_d * A [m^2]
  air_density: 1.2                # [kg/m^3]
  rear_cornering_factor: 1.3      # rear/front normalised cornering stiffness (understeer)
  yaw_time_constant: 0.1          # first-order yaw-rate lag behind its steady state [s]
  lateral_limit: 0.9              # lateral acceleration saturates at this fraction of mu*g
  initial_speed: 20.0             # [m/s]
  torque_signal_gain: 1.0         # CAN driveshaft torque = this x the delivered torque (a torque map a few % off)
  combined_slip: false            # true: friction ellipse, a curve's lateral force takes its share of mu

# Road surfaces. id: 1 dry_tarmac, 2 wet_tarmac, 3 snow, 4 ice (RoadTruth constants); further
# surfaces get the next free ids unless they give one. region: the road sensor's measurement
# region, a Gaussian (mean, std per dimension, one correlation coefficient or a full covariance),
# or `modes`: a list of such Gaussians with a `weight` each. tyre (optional): the longitudinal
# curve, {model: brush} (default, the estimator's own model) or {model: magic_formula, shape: S,
# curvature: E} (peak mu, same slip stiffness; sim/tyre.py).
surfaces:
  dry_tarmac:
    mu: 1.25                      # friction potential (paper Fig. 7)
    slip_stiffness: 25.0          # normalised longitudinal slip stiffness C [-]
    cornering_stiffness: 10.0     # normalised front-axle cornering stiffness [1/rad]
    region: {mean: [0.60, 0.55, 0.50], std: [0.040, 0.040, 0.040], correlation: 0.6}
  wet_tarmac:
    mu: 0.75                      # paper Fig. 7
    slip_stiffness: 30.0          # stiffer than dry: cooler, stiffer tread rubber (paper 2.1, [4])
    cornering_stiffness: 11.0
    region: {mean: [0.53, 0.52, 0.42], std: [0.045, 0.045, 0.040], correlation: 0.7}
  snow:
    mu: 0.30
    slip_stiffness: 12.0
    cornering_stiffness: 6.0
    region: {mean: [0.95, 0.88, 0.80], std: [0.035, 0.035, 0.035], correlation: 0.5}
  ice:
    mu: 0.10
    slip_stiffness: 8.0
    cornering_stiffness: 4.0
    region: {mean: [0.28, 0.40, 0.18], std: [0.030, 0.030, 0.030], correlation: 0.4}

# Either a list of {surface, duration [s]} or {random: {surfaces: [...], duration: [min, max],
# total: s}}: segments of uniformly random length, each on a surface other than the previous one.
segments: []

driver:
  cruise_speed: [15.0, 25.0]      # target speed of each cruising spell [m/s]
  cruise_duration: [8.0, 25.0]    # [s] between excitation episodes
  speed_gain: 0.3                 # cruise controller: demanded acceleration per m/s of error [1/s]
  cruise_max_acceleration: 0.8    # [m/s^2] cruising demand limit (brakes below -that)
  probabilities: {accelerate: 0.35, launch: 0.15, brake: 0.20, coast: 0.30}
  accelerate_acceleration: [1.0, 3.0]   # demanded [m/s^2]
  accelerate_duration: [3.0, 6.0]
  launch_speed: [7.0, 12.0]       # launch: brake down to this speed, then full throttle
  launch_deceleration: 3.0        # [m/s^2]
  launch_duration: [4.0, 7.0]     # full-throttle part [s]
  brake_deceleration: [1.5, 6.0]  # [m/s^2]
  brake_duration: [1.5, 3.5]
  coast_duration: [3.0, 8.0]      # no torque, no brake: free rolling
  strong_episodes_per_segment: 0  # launches forced into every segment (identifiability of each mu)
  curve_rate: 0.05                # curves per second (Poisson)
  curve_duration: [4.0, 10.0]
  curve_lateral_acceleration: [0.5, 3.0]  # peak lateral acceleration the road's curve asks for
  max_speed: 33.0
  min_speed: 3.0
  caution_mu: 0.8                 # on surfaces of lower mu the driver scales every demand by mu / caution_mu

noise:                            # standard deviations of white CAN-signal noise
  wheel_speed: 0.03               # [rad/s] each wheel
  driveshaft_torque_relative: 0.02
  driveshaft_torque_absolute: 5.0 # [N m]
  steering_angle: 0.001           # [rad]
  yaw_rate: 0.005                 # [rad/s]
  longitudinal_acceleration: 0.05 # [m/s^2]
  lateral_acceleration: 0.05      # [m/s^2]
  longitudinal_acceleration_available: true   # false: the signal is NaN (no sensor)

road_sensor:
  clutter_rate: 0.02              # probability that a measurement is clutter
  clutter_margin: 0.05            # clutter box: all regions' mean +- 4 std, plus this margin
  drift_std: 0.01                 # stationary std of each region mean's drift (Ornstein-Uhlenbeck)
  drift_time_constant: 100.0      # [s]
  noise_scale: 1.0                # factor on every region's standard deviation (covariance x its square):
                                  # a sensor noisier (spray, dirt, ageing) or cleaner than on its calibration drive
  drift_scale: 1.0                # factor on drift_std: region means wandering more (or less) than on calibration
