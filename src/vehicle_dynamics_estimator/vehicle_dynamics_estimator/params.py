"""Parameters of the estimator: one table for defaults, units, ranges and descriptions.

The same table feeds ``VehicleDynamicsEstimator.from_params``, the node's parameter declarations
and docs/parameters.md, so a parameter file means the same thing offline and on the car.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .vehicle import VehicleParameters


@dataclass(frozen=True)
class Parameter:
    default: float | int
    unit: str
    minimum: float
    maximum: float
    description: str


_V = VehicleParameters()

PARAMETERS: dict[str, Parameter] = {
    # vehicle (VehicleParameters fields, prefixed 'vehicle.')
    'vehicle.mass': Parameter(_V.mass, 'kg', 100.0, 50000.0, 'vehicle mass m'),
    'vehicle.wheelbase': Parameter(_V.wheelbase, 'm', 0.5, 10.0, 'wheelbase l'),
    'vehicle.cg_to_front_axle': Parameter(_V.cg_to_front_axle, 'm', 0.05, 9.95,
                                          'distance of the centre of gravity behind the front axle'),
    'vehicle.cg_height': Parameter(_V.cg_height, 'm', 0.05, 5.0, 'centre-of-gravity height h'),
    'vehicle.wheel_radius': Parameter(_V.wheel_radius, 'm', 0.1, 1.5, 'nominal wheel radius r_w'),
    'vehicle.radius_load_sensitivity': Parameter(_V.radius_load_sensitivity, 'm/N', 0.0, 1e-4,
                                                 'dynamic rolling radius shrink per N of wheel load above static'),
    'vehicle.gravity': Parameter(_V.gravity, 'm/s^2', 9.0, 10.5, 'gravitational acceleration g'),
    # input validation
    'max_wheel_acceleration': Parameter(400.0, 'rad/s^2', 10.0, 1e4,
                                        'a wheel speed changing faster than this from the last accepted sample is a spike'),
    'spike_reset_samples': Parameter(5, 'samples', 1, 1000,
                                     'after this many consecutive spike rejections the new level is accepted'),
    'max_sample_gap': Parameter(0.5, 's', 0.02, 60.0,
                                'a gap longer than this between samples restarts the filters'),
    # speed / acceleration filter
    'wheel_speed_noise': Parameter(0.05, 'rad/s', 1e-4, 10.0, 'standard deviation of one wheel-speed reading'),
    'jerk_noise': Parameter(5.0, 'm/s^3', 0.01, 1000.0,
                            'spectral density (as std over 1 s) of the jerk in the speed/acceleration filter'),
    'acceleration_noise': Parameter(0.05, 'm/s^2', 1e-4, 10.0, 'standard deviation of the acceleration signal'),
    # rolling-radius ratio
    'radius_ratio_initial': Parameter(1.0, '-', 0.8, 1.2, 'initial front/rear dynamic rolling-radius ratio'),
    'radius_ratio_initial_std': Parameter(0.01, '-', 1e-6, 0.2, 'initial standard deviation of the ratio'),
    'radius_ratio_std_max': Parameter(0.0005, '-', 1e-6, 0.1,
                                      'the ratio is known at this standard deviation: the low-friction detection trusts the slip from then on'),
    'radius_ratio_drift': Parameter(1e-5, '1/sqrt(s)', 0.0, 0.01, 'random-walk drift of the ratio'),
    # driving-condition classification
    'standstill_speed': Parameter(2.0, 'm/s', 0.1, 30.0, 'below this ground speed nothing is estimated'),
    'free_rolling_torque': Parameter(20.0, 'N m', 0.0, 2000.0, '|driveshaft torque| under which the car rolls freely'),
    'free_rolling_max_acceleration': Parameter(0.5, 'm/s^2', 0.0, 10.0,
                                               '|a_x| above which a torque-free sample is not used for the ratio'),
    'cornering_steering_angle': Parameter(0.01, 'rad', 0.0, 1.0, '|road-wheel angle| above which the car corners'),
    'cornering_yaw_rate': Parameter(0.03, 'rad/s', 0.0, 5.0, '|yaw rate| above which the car corners'),
    'cornering_lateral_acceleration': Parameter(0.7, 'm/s^2', 0.0, 20.0, '|a_y| above which the car corners'),
    'torque_rate_transient': Parameter(3000.0, 'N m/s', 10.0, 1e6, 'torque falling faster than this: gear shift or engine intervention, driveline in a transient'),
    'torque_rate_span': Parameter(0.1, 's', 0.01, 2.0, 'time span over which the torque rate is measured'),
    'transient_hold': Parameter(0.15, 's', 0.0, 5.0, 'time a transient or wheel-spin state is held after it ends'),
    'wheel_spin_slip': Parameter(0.15, '-', 0.01, 2.0, 'front slip above which the wheels spin'),
    'wheel_spin_acceleration': Parameter(9.81, 'm/s^2', 0.1, 100.0,
                                         'front wheel circumferential acceleration exceeding a_x by this is wheel spin'),
    # slip stiffness (Kalman filter, Gustafsson 1997)
    'low_slip_force_max': Parameter(0.25, '-', 0.01, 2.0, 'F_norm bound of the low-slip (linear) region'),
    'low_slip_force_min': Parameter(0.03, '-', 0.0, 1.0, 'F_norm below which a sample carries no slope information'),
    'stiffness_initial': Parameter(20.0, '-', 0.1, 500.0, 'initial normalised slip stiffness'),
    'stiffness_initial_std': Parameter(20.0, '-', 0.01, 500.0, 'initial standard deviation of the slip stiffness'),
    'stiffness_drift': Parameter(1.0, '1/sqrt(s)', 0.0, 100.0, 'random-walk drift of the slip stiffness'),
    'force_noise': Parameter(0.003, '-', 1e-5, 1.0,
                             'model error of one F_norm sample about the tyre curve (std), besides the torque noise'),
    'torque_noise_relative': Parameter(0.02, '-', 0.0, 1.0, 'relative noise of the driveshaft torque signal (std)'),
    'torque_noise_absolute': Parameter(5.0, 'N m', 0.0, 1000.0, 'absolute noise of the driveshaft torque signal (std)'),
    # friction potential (brush-model fit)
    'fit_window_samples': Parameter(1500, 'samples', 20, 10000, 'new traction samples per brush-model fit'),
    'fit_min_samples': Parameter(60, 'samples', 10, 10000, 'fewest samples an episode-end fit uses'),
    'fit_min_speed': Parameter(3.0, 'm/s', 0.5, 50.0, 'slowest ground speed whose samples enter a fit'),
    'episode_gap': Parameter(0.5, 's', 0.0, 10.0,
                             'time without a traction sample near the peak force that ends an excitation episode'),
    'fit_result_delay': Parameter(0.25, 's', 0.0, 2.0,
                                  'a fit\'s result is applied this long after its window closed, computed meanwhile '
                                  'when the node is idle; 0: on the sample that closes the window'),
    'episode_end_ratio': Parameter(0.7, '-', 0.05, 1.0,
                                   'a traction sample above this fraction of the window peak force keeps the episode going'),
    'fit_force_span': Parameter(0.5, '-', 0.0, 1.0,
                                'a window must reach down to this fraction of its peak force: it has to show the curve'),
    'excitation_force_ratio': Parameter(0.5, '-', 0.0, 1.0,
                                        'samples of a fit window above this fraction of its peak force are the excitation '
                                        'that identifies mu (its stamps: excitation_start_ns, excitation_end_ns)'),
    'mu_max_bound': Parameter(2.0, '-', 0.3, 5.0, 'largest mu the fit may return; a fit at the bound only bounds mu'),
    'slip_offset_prior_std': Parameter(0.001, '-', 1e-5, 0.1, 'prior standard deviation of the slip offset in the fit'),
    'stiffness_relative_std_max': Parameter(0.3, '-', 0.01, 10.0,
                                            'a fit whose slip stiffness is this uncertain (std / C) does not identify mu'),
    'saturated_fraction_max': Parameter(0.1, '-', 0.0, 1.0,
                                        'a fit placing more of its samples on the saturated plateau (x >= 1) is refused'),
    'fit_residual_scale_max': Parameter(1.5, '-', 1.0, 100.0,
                                        'residual variance (x AR(1) inflation) over the noise model above which the '
                                        'brush model does not describe the window'),
    'combined_slip_lateral_share_max': Parameter(
        0.4, '-', 0.0, 0.99, 'a fit uses a sample (traction in a curve, or straight) only while its lateral utilisation '
        'f_y = |a_y|/g is at most this fraction of the window\'s peak resultant utilisation (<= mu): the friction '
        'circle then explains its force to ~2 % for a tyre whose lateral and longitudinal limits differ by 10 %'),
    'noise_monitor_window': Parameter(60.0, 's', 0.0, 3600.0,
                                      'window of the online measurement of the CAN noise (second differences of '
                                      'steady samples, robust scale; noise.py): the wheel-speed, torque and '
                                      'acceleration noise parameters are floors it can only raise. 0: off'),
    'mu_relative_std_max': Parameter(0.07, '-', 1e-3, 1.0,
                                     'mu is valid only when its fit standard deviation is under this fraction of mu'),
    'mu_model_error_relative': Parameter(0.05, '-', 0.0, 1.0,
                                         'relative std of tyre-model and vehicle-parameter error added to every valid '
                                         'mu\'s variance, (this * mu)^2 (measured: tools/bench/model_error.py)'),
    'mu_model_error_absolute': Parameter(0.025, '-', 0.0, 1.0,
                                         'std of tyre-model error that does not scale with mu (a low-friction tyre '
                                         'whose curve the brush model misreads), added to every valid mu\'s variance '
                                         'as its square (measured: tools/bench/model_error.py)'),
    'force_scale_error_relative': Parameter(0.05, '-', 0.0, 0.5,
                                            'relative error of F_norm from torque map, mass and radius: an episode\'s '
                                            'lower bound is its peak utilisation less this fraction'),
    'bound_force_min': Parameter(0.03, '-', 0.0, 2.0, 'utilisation from which a usable sample starts an excitation episode'),
    'bound_noise_sigmas': Parameter(2.0, '-', 0.0, 10.0,
                                    'noise margin of an episode\'s lower bound, in std of the filtered utilisation'),
    'bound_hold_time': Parameter(0.3, 's', 0.0, 10.0,
                                 'an episode\'s lower bound is the highest filtered utilisation held this long by '
                                 'consecutive checked samples (a sliding minimum), not one sample\'s peak'),
    'can_gap_time': Parameter(0.05, 's', 0.0, 60.0,
                              'a sample arriving this long after the previous one follows a CAN gap: no sustained '
                              'utilisation spans it'),
    'consistency_track_width': Parameter(1.55, 'm', 0.5, 5.0,
                                         'track width: the left/right wheel-speed difference a yaw rate explains'),
    'consistency_wheel_relative': Parameter(0.08, '-', 0.0, 1.0,
                                            'left/right wheel speeds of an axle may differ by this fraction of their '
                                            'mean beyond what the yaw rate and the noise explain'),
    'consistency_force_tolerance': Parameter(0.08, '-', 0.0, 2.0,
                                             'largest residual (T/r - M a_x - F_0 - D v^2) / F_z of a traction sample '
                                             'beyond its noise: more is a torque or acceleration signal in error'),
    'consistency_bias_tolerance': Parameter(0.02, '-', 0.0, 2.0,
                                            'largest mean residual (T/r - M a_x - F_0 - D v^2) / F_z of a fit window '
                                            'beyond its noise: more is a torque or acceleration offset, the fit refused'),
    'consistency_sigmas': Parameter(4.0, '-', 0.0, 100.0,
                                    'noise allowance of the consistency checks, in standard deviations'),
    'lower_bound_window': Parameter(2.0, 's', 0.05, 60.0, 'window of the utilised-friction lower bound'),
    'force_filter_time': Parameter(0.1, 's', 0.0, 5.0, 'low-pass time constant of F_norm for the lower bound'),
    'low_friction_force_max': Parameter(0.4, '-', 0.01, 2.0, 'largest F_norm still counted as moderate force'),
    'low_friction_force_min': Parameter(0.04, '-', 0.0, 1.0, 'smallest F_norm for the low-friction detection'),
    'low_friction_secant_ratio': Parameter(0.5, '-', 0.01, 1.0,
                                           'secant stiffness F/kappa under this fraction of the reference: large slip'),
    'reference_stiffness': Parameter(20.0, '-', 1.0, 500.0, 'slip stiffness of a grippy road, reference of the detection'),
    # on-line effective mass M = m / g_T (effective_mass.py)
    'effective_mass_prior_std': Parameter(0.1, '-', 0.0, 1.0,
                                          'prior relative standard deviation of the effective mass around vehicle.mass '
                                          '(passengers, load, torque-signal gain); 0: the configured mass is exact and '
                                          'nothing is learnt'),
    'effective_mass_converged_std': Parameter(0.02, '-', 0.0, 1.0,
                                              'the effective mass has converged once its relative standard deviation '
                                              'is this or less; until then mu carries the prior\'s uncertainty'),
    'effective_mass_drift': Parameter(0.001, '1/sqrt(s)', 0.0, 0.1,
                                      'relative random-walk drift of the effective mass while driving'),
    'effective_mass_forget_time': Parameter(5.0, 's', 0.1, 3600.0,
                                            'standstill (or a data gap) this long may be a load change: the effective '
                                            'mass variance returns to the prior\'s'),
    'effective_mass_block_time': Parameter(0.2, 's', 0.01, 10.0,
                                           'consecutive eligible samples averaged into one effective-mass measurement'),
    'effective_mass_model_force_std': Parameter(30.0, 'N', 0.0, 10000.0,
                                                'unmodelled force of one block (wheel inertia, pitch, wind), std'),
    'rolling_resistance': Parameter(0.012, '-', 0.0, 0.2, 'prior rolling-resistance coefficient c_rr (F_0 = c_rr m g)'),
    'rolling_resistance_std': Parameter(0.006, '-', 0.0, 0.2, 'prior standard deviation of c_rr'),
    'rolling_resistance_drift': Parameter(0.0005, '1/sqrt(s)', 0.0, 0.1,
                                          'random-walk drift of c_rr (it changes with the road)'),
    'drag_area': Parameter(0.65, 'm^2', 0.0, 20.0, 'prior drag area C_d A (drag force 0.5 rho C_d A v^2)'),
    'drag_area_std': Parameter(0.2, 'm^2', 0.0, 20.0, 'prior standard deviation of the drag area'),
    'air_density': Parameter(1.2, 'kg/m^3', 0.5, 2.0, 'air density rho'),
    # lateral branch
    'rear_cornering_stiffness_ratio': Parameter(1.3, '-', 1.01, 10.0,
                                                'rear / front normalised cornering stiffness of the car'),
    'nominal_cornering_stiffness': Parameter(15.0, '1/rad', 1.0, 100.0,
                                             'initial normalised front cornering stiffness C_alpha (F_y/F_z per rad)'),
    'lateral_linear_acceleration': Parameter(4.0, 'm/s^2', 0.5, 20.0,
                                             '|a_y| under which the tyres are in their linear range (C_alpha updates)'),
    'lateral_saturation_time': Parameter(0.3, 's', 0.01, 10.0,
                                         'time the yaw-rate deficit must last before mu_lat is claimed'),
    'lateral_mu_model_std': Parameter(0.05, '-', 0.0, 1.0,
                                      'model error of mu_lat = |a_y|/g at front-axle saturation (std)'),
    'lateral_min_acceleration': Parameter(0.5, 'm/s^2', 0.1, 20.0, '|a_y| above which the lateral branch estimates'),
    'yaw_rate_error_saturation': Parameter(0.3, '-', 0.01, 1.0,
                                           'relative yaw-rate deficit that marks lateral saturation'),
}


def defaults() -> dict:
    return {name: p.default for name, p in PARAMETERS.items()}


def resolve(params: dict | None) -> dict:
    """Defaults overlaid with ``params``; ValueError naming an unknown, mistyped or out-of-range one."""
    values = defaults()
    for name, value in (params or {}).items():
        if name not in PARAMETERS:
            raise ValueError(f'unknown parameter {name!r}')
        spec = PARAMETERS[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'parameter {name} must be a number, got {value!r}')
        if isinstance(spec.default, int) and not float(value).is_integer():
            raise ValueError(f'parameter {name} must be an integer, got {value!r}')
        if not spec.minimum <= value <= spec.maximum:
            raise ValueError(f'parameter {name} = {value} outside [{spec.minimum}, {spec.maximum}] {spec.unit}')
        values[name] = type(spec.default)(value)
    vehicle_parameters(values).validate()
    if values['low_slip_force_min'] >= values['low_slip_force_max']:
        raise ValueError('parameter low_slip_force_min must be below low_slip_force_max')
    if values['fit_min_samples'] > values['fit_window_samples']:
        raise ValueError('parameter fit_min_samples must not exceed fit_window_samples')
    return values


def vehicle_parameters(values: dict) -> VehicleParameters:
    return VehicleParameters(**{name.split('.', 1)[1]: float(v) for name, v in values.items()
                                if name.startswith('vehicle.')})


def load_params_file(path: str | Path) -> dict:
    """Parameters of ``estimator_node`` from a ROS 2 parameter file, flattened to dotted names.

    The ``/**`` section then the ``estimator_node`` one (see :mod:`friction_io.params`).
    Raises ValueError with a clear message for a missing or malformed file.
    """
    from friction_io.params import load_node_parameters
    return load_node_parameters(path, 'estimator_node')