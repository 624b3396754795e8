# Defaults of vehicle_dynamics_estimator (estimator_node and the estimate tool).
# ROS 2 parameter-file layout; every key is also a node parameter. Units in the comments;
# ranges and meaning: vehicle_dynamics_estimator/params.py and the package README.
estimator_node:
  ros__parameters:
    vehicle:
      mass: 1500.0   # [kg] vehicle mass m
      wheelbase: 2.6   # [m] wheelbase l
      cg_to_front_axle: 1.0   # [m] distance of the centre of gravity behind the front axle
      cg_height: 0.55   # [m] centre-of-gravity height h
      wheel_radius: 0.31   # [m] nominal wheel radius r_w
      radius_load_sensitivity: 1.5e-06   # [m/N] dynamic rolling radius shrink per N of wheel load above static
      gravity: 9.81   # [m/s^2] gravitational acceleration g
    max_wheel_acceleration: 400.0   # [rad/s^2] a wheel speed changing faster than this from the last accepted sample is a spike
    spike_reset_samples: 5   # [samples] after this many consecutive spike rejections the new level is accepted
    max_sample_gap: 0.5   # [s] a gap longer than this between samples restarts the filters
    wheel_speed_noise: 0.05   # [rad/s] standard deviation of one wheel-speed reading
    jerk_noise: 5.0   # [m/s^3] spectral density (as std over 1 s) of the jerk in the speed/acceleration filter
    acceleration_noise: 0.05   # [m/s^2] standard deviation of the acceleration signal
    radius_ratio_initial: 1.0   # [-] initial front/rear dynamic rolling-radius ratio
    radius_ratio_initial_std: 0.01   # [-] initial standard deviation of the ratio
    radius_ratio_std_max: 0.0005   # [-] the ratio is known at this standard deviation: the low-friction detection trusts the slip from then on
    radius_ratio_drift: 1.0e-05   # [1/sqrt(s)] random-walk drift of the ratio
    standstill_speed: 2.0   # [m/s] below this ground speed nothing is estimated
    free_rolling_torque: 20.0   # [N m] |driveshaft torque| under which the car rolls freely
    free_rolling_max_acceleration: 0.5   # [m/s^2] |a_x| above which a torque-free sample is not used for the ratio
    cornering_steering_angle: 0.01   # [rad] |road-wheel angle| above which the car corners
    cornering_yaw_rate: 0.03   # [rad/s] |yaw rate| above which the car corners
    cornering_lateral_acceleration: 0.7   # [m/s^2] |a_y| above which the car corners
    torque_rate_transient: 3000.0   # [N m/s] torque falling faster than this: gear shift or engine intervention, driveline in a transient
    torque_rate_span: 0.1   # [s] time span over which the torque rate is measured
    transient_hold: 0.15   # [s] time a transient or wheel-spin state is held after it ends
    wheel_spin_slip: 0.15   # [-] front slip above which the wheels spin
    wheel_spin_acceleration: 9.81   # [m/s^2] front wheel circumferential acceleration exceeding a_x by this is wheel spin
    low_slip_force_max: 0.25   # [-] F_norm bound of the low-slip (linear) region
    low_slip_force_min: 0.03   # [-] F_norm below which a sample carries no slope information
    stiffness_initial: 20.0   # [-] initial normalised slip stiffness
    stiffness_initial_std: 20.0   # [-] initial standard deviation of the slip stiffness
    stiffness_drift: 1.0   # [1/sqrt(s)] random-walk drift of the slip stiffness
    force_noise: 0.003   # [-] model error of one F_norm sample about the tyre curve (std), besides the torque noise
    torque_noise_relative: 0.02   # [-] relative noise of the driveshaft torque signal (std)
    torque_noise_absolute: 5.0   # [N m] absolute noise of the driveshaft torque signal (std)
    fit_window_samples: 1500   # [samples] new traction samples per brush-model fit
    fit_min_samples: 60   # [samples] fewest samples an episode-end fit uses
    fit_min_speed: 3.0   # [m/s] slowest ground speed whose samples enter a fit
    episode_gap: 0.5   # [s] time without a traction sample near the peak force that ends an excitation episode
    fit_result_delay: 0.25   # [s] a fit's result is applied this long after its window closed, computed meanwhile when the node is idle; 0: on the sample that closes the window
    episode_end_ratio: 0.7   # [-] a traction sample above this fraction of the window peak force keeps the episode going
    fit_force_span: 0.5   # [-] a window must reach down to this fraction of its peak force: it has to show the curve
    excitation_force_ratio: 0.5   # [-] samples of a fit window above this fraction of its peak force are the excitation that identifies mu (its stamps: excitation_start_ns, excitation_end_ns)
    mu_max_bound: 2.0   # [-] largest mu the fit may return; a fit at the bound only bounds mu
    slip_offset_prior_std: 0.001   # [-] prior standard deviation of the slip offset in the fit
    stiffness_relative_std_max: 0.3   # [-] a fit whose slip stiffness is this uncertain (std / C) does not identify mu
    saturated_fraction_max: 0.1   # [-] a fit placing more of its samples on the saturated plateau (x >= 1) is refused
    fit_residual_scale_max: 1.5   # [-] residual variance (x AR(1) inflation) over the noise model above which the brush model does not describe the window
    combined_slip_lateral_share_max: 0.4   # [-] fit samples (straight or in a curve) need lateral utilisation f_y = |a_y|/g <= this x the window's peak resultant utilisation (<= mu): the friction circle explains them
    noise_monitor_window: 60.0   # [s] window of the online measurement of the CAN noise (second differences of steady samples, robust scale; noise.py): the wheel-speed, torque and acceleration noise parameters are floors it can only raise. 0: off
    mu_relative_std_max: 0.07   # [-] mu is valid only when its fit standard deviation is under this fraction of mu
    mu_model_error_relative: 0.05   # [-] relative std of tyre-model and vehicle-parameter error added to every valid mu's variance, (this * mu)^2 (measured: README, model error)
    mu_model_error_absolute: 0.025   # [-] std of tyre-model error that does not scale with mu (a low-friction tyre the brush model misreads), added to every valid mu's variance as its square (measured: README, model error)
    force_scale_error_relative: 0.05   # [-] relative error of F_norm from torque map, mass and radius: an episode's lower bound is its peak utilisation less this fraction
    bound_force_min: 0.03   # [-] utilisation from which a usable sample starts an excitation episode
    bound_noise_sigmas: 2.0   # [-] noise margin of an episode's lower bound, in std of the filtered utilisation
    lower_bound_window: 2.0   # [s] window of the utilised-friction lower bound
    force_filter_time: 0.1   # [s] low-pass time constant of F_norm for the lower bound
    low_friction_force_max: 0.4   # [-] largest F_norm still counted as moderate force
    low_friction_force_min: 0.04   # [-] smallest F_norm for the low-friction detection
    low_friction_secant_ratio: 0.5   # [-] secant stiffness F/kappa under this fraction of the reference: large slip
    reference_stiffness: 20.0   # [-] slip stiffness of a grippy road, reference of the detection
    effective_mass_prior_std: 0.1   # [-] prior relative standard deviation of the effective mass around vehicle.mass (passengers, load, torque-signal gain); 0: the configured mass is exact and nothing is learnt
    effective_mass_converged_std: 0.02   # [-] the effective mass has converged once its relative standard deviation is this or less; until then mu carries the prior's uncertainty
    effective_mass_drift: 0.001   # [1/sqrt(s)] relative random-walk drift of the effective mass while driving
    effective_mass_forget_time: 5.0   # [s] standstill (or a data gap) this long may be a load change: the effective mass variance returns to the prior's
    effective_mass_block_time: 0.2   # [s] consecutive eligible samples averaged into one effective-mass measurement
    effective_mass_model_force_std: 30.0   # [N] unmodelled force of one block (wheel inertia, pitch, wind), std
    rolling_resistance: 0.012   # [-] prior rolling-resistance coefficient c_rr (F_0 = c_rr m g)
    rolling_resistance_std: 0.006   # [-] prior standard deviation of c_rr
    rolling_resistance_drift: 0.0005   # [1/sqrt(s)] random-walk drift of c_rr (it changes with the road)
    drag_area: 0.65   # [m^2] prior drag area C_d A (drag force 0.5 rho C_d A v^2)
    drag_area_std: 0.2   # [m^2] prior standard deviation of the drag area
    air_density: 1.2   # [kg/m^3] air density rho
    rear_cornering_stiffness_ratio: 1.3   # [-] rear / front normalised cornering stiffness of the car
    nominal_cornering_stiffness: 15.0   # [1/rad] initial normalised front cornering stiffness C_alpha (F_y/F_z per rad)
    lateral_linear_acceleration: 4.0   # [m/s^2] |a_y| under which the tyres are in their linear range (C_alpha updates)
    lateral_saturation_time: 0.3   # [s] time the yaw-rate deficit must last before mu_lat is claimed
    lateral_mu_model_std: 0.05   # [-] model error of mu_lat = |a_y|/g at front-axle saturation (std)
    lateral_min_acceleration: 0.5   # [m/s^2] |a_y| above which the lateral branch estimates
    yaw_rate_error_saturation: 0.3   # [-] relative yaw-rate deficit that marks lateral saturation
