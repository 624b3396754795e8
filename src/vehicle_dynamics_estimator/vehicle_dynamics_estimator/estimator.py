"""The vehicle-dynamics half of Fig. 3, composed per ChassisSignals sample.

``VehicleDynamicsEstimator.process(sample)`` is the one entry point of the node and the bag tool:
validation -> ground speed and acceleration -> axle load (eq. 3), force (eq. 2), slip (eq. 1) ->
driving condition -> rolling-radius ratio (free rolling) -> slip stiffness (low-slip traction) ->
brush-model fit of mu over windows of new traction samples -> lower bound and low-friction flag;
plus the lateral branch while cornering.

Rule for ``mu_valid`` (the downstream Kalman filter treats each valid mu as an independent
measurement): traction samples are collected into a window that is fitted once, when it holds
``fit_window_samples`` samples or when the excitation episode ends (traction paused for
``episode_gap``) with at least ``fit_min_samples``; the window is then emptied. So every sample
enters at most one fit and each valid mu uses data no other valid mu used. ``mu_valid`` is true
on the one output that carries an identifiable fit's result: the first sample ``fit_result_delay``
after the one that closed the window (pending_fit.py: the fit is computed meanwhile, in the node's
idle time); afterwards ``mu`` keeps the last valid value for display with ``mu_valid`` false.

Every valid mu names the data that identified it: ``excitation_start_ns`` .. ``excitation_end_ns``,
the stamps of the first and last window sample above ``excitation_force_ratio`` of the window's
peak force (the bent part of the curve; the low-force samples only anchor the slope), or the
saturated stretch of a lateral mu. The fusion attributes mu to the road under the car over that
span, not to the road at the stamp of the output (``episode_gap`` + ``fit_result_delay`` later). Both are 0 otherwise.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from . import condition as cond
from .brush_fit import FIT_REJECTIONS, BrushFit, fit_brush_steps
from .combined_slip import curve_geometry_slip, lateral_gate, lateral_utilisation
from .condition import ConditionClassifier
from .consistency import CONSISTENCY_REASONS, SampleConsistency
from .effective_mass import effective_mass_filter, mu_variance_with_mass
from .identification import LoadTransfer, RadiusRatioFilter, SpeedAccelerationFilter, front_slip, normalized_force
from .lateral import LateralEstimator
from .lower_bound import ExcitationBound
from .noise import NoiseMonitor
from .params import resolve, vehicle_parameters
from .pending_fit import PendingFit
from .signals import REJECTION_REASONS, SignalValidator
from .slip_stiffness import SlipStiffnessFilter

SOURCE_LONGITUDINAL = 0
SOURCE_LATERAL = 1
NAN = math.nan
_CONDITION_COUNTERS = {c: f'condition_{name}' for c, name in cond.CONDITION_NAMES.items()}
_REJECTION_COUNTERS = {r: f'rejected_{r}' for r in REJECTION_REASONS + CONSISTENCY_REASONS}
# the conditions as module constants: the per-sample path compares them several times a sample
STANDSTILL, FREE_ROLLING, TRACTION = cond.STANDSTILL, cond.FREE_ROLLING, cond.TRACTION
CORNERING, WHEEL_SPIN = cond.CORNERING, cond.WHEEL_SPIN


class VehicleDynamicsEstimator:
    def __init__(self, params: dict):
        p = self.p = params
        self.vehicle = vehicle_parameters(p)
        self.loads = LoadTransfer(self.vehicle)
        self.validator = SignalValidator(p['max_wheel_acceleration'], p['spike_reset_samples'])
        self.consistency = SampleConsistency(p, self.vehicle.wheel_radius)
        self.speed_filter = SpeedAccelerationFilter(
            p['vehicle.wheel_radius'] * p['wheel_speed_noise'] / math.sqrt(2.0), p['jerk_noise'])
        self.ratio = RadiusRatioFilter(p['radius_ratio_initial'], p['radius_ratio_initial_std'],
                                       p['radius_ratio_drift'], p['wheel_speed_noise'])
        self.stiffness = SlipStiffnessFilter(p['stiffness_initial'], p['stiffness_initial_std'],
                                             p['stiffness_drift'], p['force_noise'],
                                             p['slip_offset_prior_std'])
        self.classifier = ConditionClassifier(p)
        self.noise = NoiseMonitor(p['noise_monitor_window'])
        self.lateral = LateralEstimator(self.vehicle, p)
        self.bound = ExcitationBound(p)
        self.bound_f = NAN                    # filtered utilisation max(|f_x|, |f_y|) of usable samples
        self.lateral_noise = p['acceleration_noise'] / self.vehicle.gravity   # of f_y = a_y / g, configured
        self.force_noise_variance = p['force_noise'] ** 2      # the floor of F_norm's noise
        self.last_valid_fit_t = -math.inf
        self.counters = {'samples': 0, 'accepted': 0, 'rejected': 0,
                         **{f'rejected_{r}': 0 for r in REJECTION_REASONS + CONSISTENCY_REASONS},
                         'acceleration_from_wheels': 0, 'filter_restarts': 0,
                         **{f'condition_{n}': 0 for n in cond.CONDITION_NAMES.values()},
                         'fits': 0, 'fits_valid': 0, 'fits_rejected_signals_disagree': 0,
                         **{f'fits_rejected_{r}': 0 for r in FIT_REJECTIONS},
                         'lateral_outputs': 0, 'lateral_mu_valid': 0, 'low_friction_samples': 0,
                         'lower_bounds': 0, 'lower_bounds_superseded': 0, 'bounds_not_sustained': 0,
                         'bound_runs_cut_by_gap': 0,
                         'fit_samples_curve': 0, 'fit_samples_lateral_gated': 0}
        self.effective_mass = effective_mass_filter(self.vehicle, p, self.counters)   # M = m / g_T on line
        self.last_t: float | None = None
        self.rear_braked = False
        self.front_speed_prev = NAN
        self.front_acc = 0.0
        self.force_f = NAN
        self.slip_f = NAN
        self.window: deque = deque()          # (speed ratio, F_norm, noises, stamp, M, f_y, in a curve) of the episode
        self.window_peak = 0.0
        self.last_excited_t = -math.inf
        self.peaks: deque = deque()          # (t, filtered F): monotonic deque for the sliding max
        self.mu = NAN
        self.mu_variance = NAN
        self.last_fit: BrushFit | None = None
        self.pending: PendingFit | None = None     # a fit whose result is not due yet (pending_fit.py)
        self.ready_bounds: deque = deque()          # episode bounds to publish, one per output
        self.fits_computed_when_due = 0            # delayed fits the idle time had not finished
        self.fitted_this_step = False
        self.excitation_ns = (0, 0)           # span of the data behind the last valid mu
        self.sample_residual = (NAN, NAN, NAN)    # this sample's torque residual, its noise and systematic std
        self._apply_noise_scales()

    def _apply_noise_scales(self) -> None:
        """The noise figures that follow the monitor's measured/configured ratios (noise.py), taken
        again whenever the monitor recomputes them: the wheel-speed noise (rolling-radius ratio,
        speed filter, slip), the torque noise's two terms and the accelerometer's noise."""
        p, noise = self.p, self.noise
        self.wheel_noise = p['wheel_speed_noise'] * noise.wheel_scale
        self.wheel_sum_variance = 2.0 * self.wheel_noise ** 2       # of a sum of two wheel speeds
        self.ratio.wheel_speed_noise = self.wheel_noise
        self.speed_filter.R = (p['vehicle.wheel_radius'] * self.wheel_noise / math.sqrt(2.0)) ** 2
        self.torque_relative = noise.torque_scale * p['torque_noise_relative']
        self.torque_absolute = noise.torque_scale * p['torque_noise_absolute']
        self.acceleration_variance = (p['acceleration_noise'] * noise.acceleration_scale) ** 2

    @classmethod
    def from_params(cls, params: dict | None = None) -> 'VehicleDynamicsEstimator':
        """Defaults overlaid with ``params`` (flat names of config/default.yaml); ValueError names a bad one."""
        return cls(resolve(params))

    # -- per sample ---------------------------------------------------------------------------
    def process(self, sample: dict) -> list[dict]:
        counters = self.counters
        counters['samples'] += 1
        self.fitted_this_step = False
        reason, signals = self.validator.check(sample)
        if reason is None and not self.consistency.wheels(signals[1], signals[4], self.wheel_noise):
            reason = 'wheel_disagreement'
        if reason is not None:
            return [self._reject(reason, _stamp(sample))]
        counters['accepted'] += 1
        return self._estimate(signals, sample)

    def _reject(self, reason: str, stamp_ns: int) -> dict:
        """A sample refused (``reason``, a REJECTION_REASONS or CONSISTENCY_REASONS entry): counted,
        published as invalid input; no sustained utilisation runs through it."""
        counters = self.counters
        counters['rejected'] += 1
        counters[_REJECTION_COUNTERS[reason]] += 1
        counters['condition_invalid_input'] += 1
        self.bound.cut()
        return self._invalid(stamp_ns)

    def _estimate(self, signals: tuple, sample: dict) -> list[dict]:
        """One accepted sample; ``signals`` as SignalValidator.check converted them."""
        p, counters = self.p, self.counters
        stamp_ns, wheels, torque, steer, yaw_rate, acc_sensor, lateral_acc = signals
        t = stamp_ns * 1e-9
        last_t = self.last_t
        dt = NAN if last_t is None else t - last_t
        if not dt <= p['max_sample_gap']:
            if last_t is not None:
                counters['filter_restarts'] += 1
            self._restart()
            dt = 0.0
        elif dt > p['can_gap_time'] and self.bound.run:
            self.bound.cut()            # a CAN gap: no sustained utilisation spans it
            counters['bound_runs_cut_by_gap'] += 1
        self.last_t = t
        front_sum = wheels[0] + wheels[1]
        rear_sum = wheels[2] + wheels[3]

        # the rear wheels roll with the car's inertia: their filtered speed is the slip reference,
        # with a fraction of the raw wheel-speed noise. With an acceleration signal the rear radius
        # is load-compensated first and the signal fused; without one the acceleration is
        # differentiated from the wheels at their nominal radius (feeding the compensated radius
        # back from the acceleration it produces would close an unstable loop).
        brake = bool(sample['brake_active'])
        braking = brake or torque < -p['free_rolling_torque']
        speed_filter, loads = self.speed_filter, self.loads
        if self.rear_braked and not braking:
            # braked rear wheels slip: their speed was no ground speed, start the filter afresh
            speed_filter.reset()
        self.rear_braked = braking
        has_acc_sensor = math.isfinite(acc_sensor)
        if has_acc_sensor:
            acc = acc_sensor
            r_rear = r_input = loads.rear_radius(acc)
            speed_filter.update(0.5 * rear_sum * r_input, dt)
            speed_filter.update_acceleration(acc_sensor, self.acceleration_variance)
        else:
            r_input = loads.wheel_radius
            acc = speed_filter.update(0.5 * rear_sum * r_input, dt)[1]
            counters['acceleration_from_wheels'] += 1
            r_rear = loads.rear_radius(acc)
        speed_filtered = speed_filter.v
        rear_reference = 2.0 * speed_filtered / r_input        # filtered omega_RL + omega_RR
        load_front = loads.front_load(acc)                               # eq. 3
        r_front_unit = loads.front_radius(load_front)
        ratio = self.ratio
        r_front = ratio.rho * r_front_unit
        effective_mass = self.effective_mass
        load_front = effective_mass.axle_load(load_front)          # eq. 3 with the on-line effective mass
        ground_speed = 0.5 * rear_sum * r_rear
        force = normalized_force(torque, r_front, load_front)           # eq. 2
        standstill_speed = p['standstill_speed']
        moving = ground_speed >= standstill_speed and speed_filtered >= 0.5 * standstill_speed
        slip = front_slip(front_sum, rear_reference, r_front, r_rear) if moving else NAN   # eq. 1

        front_speed = 0.5 * front_sum * r_front
        front_speed_prev = self.front_speed_prev
        if dt > 0 and front_speed_prev == front_speed_prev:
            alpha = dt / (0.05 + dt)
            self.front_acc += alpha * ((front_speed - front_speed_prev) / dt - self.front_acc)
        self.front_speed_prev = front_speed

        condition = self.classifier.classify(t, dt, ground_speed, torque, brake, steer,
                                             yaw_rate, lateral_acc if math.isfinite(lateral_acc) else 0.0,
                                             slip, self.front_acc, acc)
        traction = condition == TRACTION
        checked = traction or (condition == CORNERING and torque > p['free_rolling_torque'])
        if checked:
            if not self._torque_agrees(torque, r_front, load_front, acc, has_acc_sensor, ground_speed):
                return [self._reject('torque_acceleration', stamp_ns)]
            consistency = self.consistency
            self.sample_residual = (consistency.last_residual, consistency.last_noise, consistency.last_systematic)
        else:
            self.sample_residual = (NAN, NAN, NAN)
        counters[_CONDITION_COUNTERS[condition]] += 1
        torque_model_std = math.hypot(p['torque_noise_relative'] * torque, p['torque_noise_absolute'])   # configured
        self._monitor_noise(dt, (condition == FREE_ROLLING or traction) and not braking, wheels, torque,
                            torque_model_std, acc_sensor)

        # rolling-radius ratio: free rolling, steady speed
        ratio.predict(dt)
        if condition == FREE_ROLLING and abs(acc) <= p['free_rolling_max_acceleration']:
            ratio.update(front_sum, rear_sum, r_front_unit, r_rear)

        if traction or condition == FREE_ROLLING or condition == CORNERING:
            slip_noise = (1.0 + slip) * self._relative_slip_noise(front_sum, speed_filtered) if moving else NAN
            force_noise = math.sqrt(self.force_noise_variance + (self.torque_relative * force) ** 2
                                    + (self.torque_absolute / (r_front * load_front)) ** 2)
        else:       # braking, standstill, wheel spin, a torque transient: no block below reads them
            slip_noise = force_noise = NAN

        # slip stiffness on the low-slip line
        stiffness = self.stiffness
        stiffness.predict(dt)
        # (free rolling carries no slope, and its slip noise alone would pull C towards zero)
        if traction and p['low_slip_force_min'] <= force <= p['low_slip_force_max']:
            stiffness.update(slip, force, force_noise ** 2, slip_noise ** 2)

        # filtered force and slip for the lower bound and the low-friction detection
        if (traction or condition == WHEEL_SPIN) and slip == slip:
            if self.force_f != self.force_f:
                self.force_f, self.slip_f = force, slip
            else:
                beta = dt / (p['force_filter_time'] + dt) if p['force_filter_time'] > 0 else 1.0
                self.force_f += beta * (force - self.force_f)
                self.slip_f += beta * (slip - self.slip_f)
        else:
            self.force_f = self.slip_f = NAN
        lower_bound = self._lower_bound(t, traction)
        low_friction = self._low_friction() if self.force_f == self.force_f else False

        lateral_share = self._fit_lateral_share(t, condition, torque, lateral_acc, yaw_rate, ground_speed, slip_noise)
        mu_valid = self._collect_and_fit(stamp_ns, t, condition, slip, force, ground_speed, slip_noise,
                                         force_noise, lateral_share)
        # the effective-mass filter after F_norm used M so far
        self._learn_mass(t, condition, (traction or condition == FREE_ROLLING) and has_acc_sensor, torque,
                         torque_model_std, r_front, acc_sensor, ground_speed)
        excitation_start_ns, excitation_end_ns = self.excitation_ns if mu_valid else (0, 0)
        episode = self._episode_bound(t, dt, stamp_ns, checked, force, lateral_acc, load_front, force_noise,
                                      self.consistency.last_residual if checked else 0.0)
        if episode is not None:
            self._route_bound(episode)
        ready_bounds = self.ready_bounds
        bound_valid = bool(ready_bounds) and not mu_valid
        bound_variance = NAN
        if bound_valid:
            episode = ready_bounds.popleft()
            counters['lower_bounds'] += 1
            lower_bound, bound_variance = episode.bound, episode.variance
            excitation_start_ns, excitation_end_ns = episode.start_ns, episode.end_ns

        nominal = self.lateral.nominal_yaw_rate(ground_speed, steer) if moving else NAN
        mu = self.mu
        out = {
            'stamp_ns': stamp_ns, 'source': SOURCE_LONGITUDINAL, 'slip': slip, 'normalized_force': force,
            'slip_stiffness': stiffness.stiffness, 'slip_stiffness_variance': stiffness.p00,
            'mu_valid': mu_valid, 'mu': mu, 'mu_variance': self.mu_variance,
            'excitation_start_ns': excitation_start_ns, 'excitation_end_ns': excitation_end_ns,
            'driving_condition': condition,
            'utilization': abs(force) / mu if mu == mu else NAN,
            'mu_lower_bound': lower_bound, 'mu_lower_bound_valid': bound_valid,
            'mu_lower_bound_variance': bound_variance,
            'low_friction_detected': low_friction,
            'ground_speed': ground_speed, 'longitudinal_acceleration_used': acc,
            'front_axle_load': load_front, 'longitudinal_force': torque / r_front,
            'rolling_radius_ratio': ratio.rho, 'rolling_radius_ratio_variance': ratio.P,
            'slip_offset': stiffness.slip_offset,
            'yaw_rate_nominal': nominal, 'yaw_rate_error': yaw_rate - nominal,
            'effective_mass': effective_mass.mass, 'effective_mass_std': effective_mass.std,
        }
        outputs = [out]
        if condition == CORNERING and moving:
            lateral = self.lateral.step(stamp_ns, dt, ground_speed, steer, yaw_rate, lateral_acc)
            if lateral is not None:
                self.counters['lateral_outputs'] += 1
                self.counters['lateral_mu_valid'] += int(lateral['mu_valid'])
                outputs.append({**out, **lateral, 'source': SOURCE_LATERAL,
                                'utilization': abs(lateral['normalized_force']) / lateral['mu']
                                if lateral['mu'] == lateral['mu'] else NAN,
                                'low_friction_detected': False, 'mu_lower_bound_valid': False})
        return outputs

    # -- blocks ---------------------------------------------------------------------------------
    def _monitor_noise(self, dt: float, steady: bool, wheels, torque: float, torque_model_std: float,
                       acc_sensor: float) -> None:
        """Feed the online noise measurement with ``steady`` samples (free rolling or traction, not
        braking); when it recomputes its ratios, take the noise figures that follow them
        (:meth:`_apply_noise_scales`)."""
        p = self.p
        if self.noise.add(dt, steady, wheels, p['wheel_speed_noise'], torque, torque_model_std, acc_sensor,
                          p['acceleration_noise']):
            self._apply_noise_scales()

    def _learn_mass(self, t: float, condition: int, eligible: bool, torque: float, torque_model_std: float,
                    r_front: float, acc_sensor: float, speed: float) -> None:
        """Feed the effective-mass filter (effective_mass.py): T/r = M a_x + F_0 + D v^2 holds on a
        straight road in traction and free rolling (``eligible``, with an accelerometer: a_x must be
        its reading, grade included). ``torque_model_std``: the configured torque noise at
        ``torque`` (before the measured ratio)."""
        torque_std = self.noise.torque_scale * torque_model_std
        self.effective_mass.step(t, condition == STANDSTILL, eligible, torque / r_front, acc_sensor, speed,
                                 (torque_std / r_front) ** 2, self.acceleration_variance)

    def _relative_slip_noise(self, front_sum: float, speed_filtered: float) -> float:
        """Relative noise of the front/rear speed ratio of eq. 1: raw front wheels over the
        filtered rear reference (its Kalman variance)."""
        return math.sqrt(self.wheel_sum_variance / front_sum ** 2
                         + self.speed_filter.p00 / max(speed_filtered, 0.1) ** 2)

    def _fit_lateral_share(self, t: float, condition: int, torque: float, lateral_acc: float,
                           yaw_rate: float, speed: float, slip_noise: float) -> float:
        """The lateral utilisation f_y of a sample the fit may use (combined_slip.py), NaN
        for one it may not: traction and free rolling, and traction in a curve unless the lateral
        branch sees the front axle saturate, the wheels spin or the torque is in a transient, or the
        curve's slip geometry exceeds the slip noise."""
        p = self.p
        if condition == TRACTION or condition == FREE_ROLLING:
            share = lateral_utilisation(lateral_acc, self.vehicle.gravity)
            return share if share == share else 0.0
        if condition != CORNERING or torque <= p['free_rolling_torque'] or self.lateral.saturating \
                or t <= self.classifier.spin_until or t <= self.classifier.transient_until \
                or not curve_geometry_slip(yaw_rate, speed, self.vehicle.wheelbase) <= slip_noise:
            return NAN
        return lateral_utilisation(lateral_acc, self.vehicle.gravity)

    def _collect_and_fit(self, stamp_ns: int, t: float, condition: int, slip: float, force: float, speed: float,
                         slip_noise: float, force_noise: float, lateral_share: float) -> bool:
        """Collect traction and free-rolling samples, and traction in moderate curves with their
        lateral share (``lateral_share``, NaN: not usable); fit the window once per excitation episode.

        Free-rolling and calm-cruise samples anchor the low-slip line, the excitation shows the
        curve bending. The episode is over when, for ``episode_gap`` seconds, no sample came within
        ``episode_end_ratio`` of the window's peak force; a full window is fitted while its
        episode goes on and otherwise loses its older half unused. After a fit the window is
        emptied: no sample enters two fits. A fit's result is applied ``fit_result_delay`` after
        its window closed (pending_fit.py); True when a valid mu is applied on this sample.
        """
        p = self.p
        window = self.window
        mu_valid = self.pending is not None and self.pending.due(stamp_ns) and self._apply_fit()
        if lateral_share == lateral_share and slip == slip and speed >= p['fit_min_speed']:
            window.append(((slip + 1.0) / self.ratio.rho, force, slip_noise, force_noise, stamp_ns,
                           self.effective_mass.mass, lateral_share, condition == CORNERING,
                           *self.sample_residual))
            if abs(force) > self.window_peak:
                self.window_peak = abs(force)
            if abs(force) >= p['episode_end_ratio'] * self.window_peak:
                self.last_excited_t = t
        if not window:
            return mu_valid
        episode_over = t - self.last_excited_t > p['episode_gap']
        full = len(window) >= p['fit_window_samples']
        if not (episode_over or full):
            return mu_valid
        if self._excited() and len(window) >= p['fit_min_samples']:
            if self.pending is not None:      # a window closed before the last fit was due: that one first
                mu_valid = self._apply_fit() or mu_valid
            self._start_fit(stamp_ns)
            if self.pending is not None and self.pending.due(stamp_ns):     # fit_result_delay 0
                mu_valid = self._apply_fit() or mu_valid
        elif episode_over:
            self._clear_window()
        else:                         # full without an excitation: forget the older half unused
            for _ in range(len(window) // 2):
                window.popleft()
            self.window_peak = max(abs(s[1]) for s in window)
        return mu_valid

    def _ratio_known(self) -> bool:
        """The ratio is identified: the slip itself, not only its shape, can be trusted."""
        return self.ratio.P <= self.p['radius_ratio_std_max'] ** 2

    def _excited(self) -> bool:
        """The window reaches its peak force only in part: there is a curve to see."""
        return self.window_peak >= self.p['low_slip_force_min'] and min(
            abs(s[1]) for s in self.window) <= self.p['fit_force_span'] * self.window_peak

    def _start_fit(self, stamp_ns: int) -> None:
        """Close the window: its samples become a fit (pending_fit.py) whose result is due
        ``fit_result_delay`` later; the window is emptied."""
        p = self.p
        # an error e of the radius ratio makes every slip (1 + e) kappa + e: a scale, which the free
        # slip stiffness absorbs, and an offset, which delta absorbs under a prior that holds the
        # ratio's variance. So the fit need not wait for the ratio (a waiting window blocked every
        # later episode and was fitted after the fusion's attribution horizon); it is only wider.
        offset_std = math.hypot(p['slip_offset_prior_std'], math.sqrt(self.ratio.P) / self.ratio.rho)
        speed_ratio, force, slip_noise, force_noise, stamps, mass, lateral, curve, residual, noise, systematic = (
            np.array(c) for c in zip(*self.window))
        if not self.consistency.window_agrees(residual, noise, systematic):
            self.counters['fits_rejected_signals_disagree'] += 1     # an offset on the torque or the acceleration
            self._clear_window()
            return
        slip = self.ratio.rho * speed_ratio - 1.0
        # combined slip: only samples whose lateral share the friction circle explains (combined_slip.py)
        kept = lateral_gate(force, lateral, p['combined_slip_lateral_share_max'])
        self.counters['fit_samples_curve'] += int(np.count_nonzero(kept & curve))
        self.counters['fit_samples_lateral_gated'] += int(np.count_nonzero(~kept))
        if not kept.all():
            slip, force, slip_noise, force_noise, stamps, mass, lateral = (
                a[kept] for a in (slip, force, slip_noise, force_noise, stamps, mass, lateral))
        if force.size == 0:           # every sample beyond what the friction circle explains
            self._clear_window()
            return
        peak = float(np.max(np.abs(force)))
        excited = stamps[np.abs(force) >= p['excitation_force_ratio'] * peak]
        mass_scale = mass / self.effective_mass.mass      # every F_norm with today's effective mass
        force, force_noise = force * mass_scale, force_noise * mass_scale
        steps = fit_brush_steps(slip, force, slip_noise, force_noise, 0.0, offset_std,
                                p['mu_max_bound'], p['mu_relative_std_max'],
                                stiffness_guess=min(max(self.stiffness.stiffness, 2.0), 150.0),
                                stiffness_relative_std_max=p['stiffness_relative_std_max'],
                                saturated_fraction_max=p['saturated_fraction_max'],
                                force_span=p['fit_force_span'], residual_scale_max=p['fit_residual_scale_max'],
                                lateral=lateral)
        self._clear_window()
        self.pending = PendingFit(steps, stamp_ns, stamp_ns + round(p['fit_result_delay'] * 1e9),
                                  (int(excited[0]), int(excited[-1])), self.effective_mass.relative_variance)

    def advance_pending_fit(self, units: int) -> bool:
        """Compute up to ``units`` slices of the pending fit ahead of its due time (the node's
        idle work); True while more remains. The outputs do not depend on it (pending_fit.py)."""
        return self.pending is not None and self.pending.advance(units)

    def _apply_fit(self) -> bool:
        """The pending fit's result, on this sample: True for a valid mu. Bounds held for it are
        superseded by a valid mu, else published."""
        p, pending = self.p, self.pending
        self.pending = None
        try:
            fit = pending.finish()
        except Exception:
            self.ready_bounds.extend(pending.held_bounds)    # no mu will supersede them
            raise
        self.fitted_this_step = True
        # not a counter (those depend on the data only): whether the loop's idle time finished it
        self.fits_computed_when_due += int(pending.left_when_due and p['fit_result_delay'] > 0.0)
        self.last_fit = fit
        self.counters['fits'] += 1
        if fit.identifiable:
            self.counters['fits_valid'] += 1
            # the fit's variance covers the noise; a tyre that is not a brush tyre moves mu by a
            # share of itself (mu_model_error_relative) and, on low friction, by an amount that
            # does not shrink with mu (mu_model_error_absolute); so does the effective mass's own
            # uncertainty (its relative variance, the prior's until it has converged)
            self.mu = fit.mu
            model_variance = (p['mu_model_error_relative'] * fit.mu) ** 2 + p['mu_model_error_absolute'] ** 2
            self.mu_variance = mu_variance_with_mass(fit.mu, fit.mu_variance + model_variance,
                                                     pending.mass_relative_variance)
            self.excitation_ns = pending.excitation_ns
            self.last_valid_fit_t = pending.start_t
            self.counters['lower_bounds_superseded'] += len(pending.held_bounds)
            return True
        self.counters[f'fits_rejected_{fit.reason}'] += 1
        self.ready_bounds.extend(pending.held_bounds)
        return False

    def _clear_window(self) -> None:
        self.window.clear()
        self.window_peak = 0.0

    def _torque_agrees(self, torque: float, r_front: float, load_front: float, acc: float, has_acc_sensor: bool,
                       speed: float) -> bool:
        """The driveshaft force against the motion it should cause (consistency.py), with the
        effective-mass filter's M, F_0 and D; the accelerometer's noise, or the wheel-derived
        acceleration's (its Kalman variance), in the allowance."""
        em = self.effective_mass
        mass, rolling, drag = em.mass, em.rolling_force, em.drag
        acc_variance = self.acceleration_variance if has_acc_sensor else self.speed_filter.p11
        torque_std = math.hypot(self.torque_relative * torque, self.torque_absolute) / r_front
        force_std = math.sqrt(torque_std * torque_std + mass * mass * acc_variance)
        return self.consistency.torque(torque / r_front, mass * acc + rolling + drag * speed * speed,
                                       load_front, force_std, em.std * abs(acc))

    def _episode_bound(self, t: float, dt: float, stamp_ns: int, usable: bool, force: float,
                       lateral_acc: float, load_front: float, force_noise: float, residual: float):
        """Feed the episode tracker (lower_bound.py) with the filtered utilisation of ``usable``
        samples (traction, and cornering under engine torque: not wheel spin or a torque transient,
        whose driveshaft torque also accelerates the wheels); return the episode that ended, if one did."""
        p, loads = self.p, self.loads
        if usable and force == force:
            lateral = 0.0
            if math.isfinite(lateral_acc) and load_front > 0:
                lateral = abs(loads.mass * lateral_acc * loads.cg_to_rear_axle / (loads.wheelbase * load_front))
            utilisation = max(abs(force), lateral)
            tau = p['force_filter_time']
            beta = dt / (tau + dt) if tau > 0 and dt > 0 else 1.0
            if self.bound_f != self.bound_f:
                self.bound_f = utilisation
            else:
                self.bound_f += beta * (utilisation - self.bound_f)
            std = math.hypot(force_noise, self.lateral_noise) * math.sqrt(beta / (2.0 - beta))
            self.bound.add(t, stamp_ns, self.bound_f, std, residual)
        else:
            self.bound_f = NAN
        # F_norm scales with 1 / M: until the effective mass has converged its uncertainty is a scale error too
        if not self.bound.due(t):        # most samples: the mass error below is not needed
            return None
        episode = self.bound.poll(t, 2.0 * math.sqrt(self.effective_mass.relative_variance))
        self.counters['bounds_not_sustained'] = self.bound.not_sustained
        return episode

    def _route_bound(self, episode) -> None:
        """An ended episode's bound is superseded by a valid mu fitted from a window that closed
        since the episode began (that mu says more), held while such a fit is pending, and
        otherwise published (on the next output without a valid mu)."""
        if episode is None:
            return
        if self.last_valid_fit_t >= episode.episode_start_t:
            self.counters['lower_bounds_superseded'] += 1
        elif self.pending is not None and self.pending.start_t >= episode.episode_start_t:
            self.pending.held_bounds.append(episode)
        else:
            self.ready_bounds.append(episode)

    def _lower_bound(self, t: float, traction: bool) -> float:
        """mu_max >= the utilised friction: sliding max of the filtered |F_norm| in traction."""
        peaks = self.peaks
        if traction and self.force_f == self.force_f:
            value = abs(self.force_f)
            while peaks and peaks[-1][1] <= value:
                peaks.pop()
            peaks.append((t, value))
        while peaks and t - peaks[0][0] > self.p['lower_bound_window']:
            peaks.popleft()
        return peaks[0][1] if peaks else 0.0

    def _low_friction(self) -> bool:
        """'Very slippery conditions can be detected with rather low utilisation': a moderate force
        that already needs a slip far beyond a grippy road's linear slip (secant stiffness low)."""
        p = self.p
        force, slip = self.force_f, self.slip_f
        if force != force or not p['low_friction_force_min'] <= force <= p['low_friction_force_max']:
            return False
        # the slip is only trusted once the radius ratio is known: before, its offset (and the
        # stiffness filter's offset, which absorbs it) would pass for slip
        if not self._ratio_known():
            return False
        detected = slip > 0 and force / slip < p['low_friction_secant_ratio'] * p['reference_stiffness']
        self.counters['low_friction_samples'] += int(detected)
        return detected

    def _restart(self) -> None:
        """After a long gap the dynamic filters start again; identified parameters are kept."""
        self.speed_filter.reset()
        self.classifier.reset()
        self.noise.reset()
        self.front_speed_prev = NAN
        self.front_acc = 0.0
        self.force_f = self.slip_f = NAN
        self.bound_f = NAN
        self.bound.reset()
        self._clear_window()

    def _invalid(self, stamp_ns: int) -> dict:
        return {
            'stamp_ns': stamp_ns, 'source': SOURCE_LONGITUDINAL, 'slip': NAN, 'normalized_force': NAN,
            'slip_stiffness': self.stiffness.stiffness, 'slip_stiffness_variance': self.stiffness.stiffness_variance,
            'mu_valid': False, 'mu': self.mu, 'mu_variance': self.mu_variance,
            'excitation_start_ns': 0, 'excitation_end_ns': 0,
            'driving_condition': cond.INVALID_INPUT, 'utilization': NAN, 'mu_lower_bound': NAN,
            'mu_lower_bound_valid': False, 'mu_lower_bound_variance': NAN,
            'low_friction_detected': False, 'ground_speed': NAN, 'longitudinal_acceleration_used': NAN,
            'front_axle_load': NAN, 'longitudinal_force': NAN,
            'rolling_radius_ratio': self.ratio.rho, 'rolling_radius_ratio_variance': self.ratio.P,
            'slip_offset': self.stiffness.slip_offset, 'yaw_rate_nominal': NAN, 'yaw_rate_error': NAN,
            'effective_mass': self.effective_mass.mass, 'effective_mass_std': self.effective_mass.std,
        }


def _stamp(sample: dict) -> int:
    try:
        return int(sample['stamp_ns'])
    except (KeyError, TypeError, ValueError):
        return 0
