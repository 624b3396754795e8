"""One simulated drive: the car over a scenario's segments, CAN noise, road sensor, and its bag."""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from .can_faults import inject_faults
from .car import run_car
from .driver import plan_driver
from .road_sensor import clutter_box, measure
from .scenario import Scenario

EPOCH_NS = 1_700_000_000 * 1_000_000_000     # first stamp of every drive
CHASSIS_PERIOD_NS = 10_000_000               # 100 Hz
ROAD_PERIOD_NS = 50_000_000                  # 20 Hz
ROAD_DECIMATION = ROAD_PERIOD_NS // CHASSIS_PERIOD_NS


@dataclass
class Drive:
    """A simulated drive. n chassis samples (100 Hz), m = n / 5 road samples (20 Hz).

    CAN signals, as in ChassisSignals (noisy): ``chassis_stamp_ns`` (n,) int64 [ns];
    ``wheel_speed`` (n, 4) [rad/s] FL FR RL RR; ``driveshaft_torque`` (n,) [N m];
    ``steering_angle`` (n,) [rad] road-wheel angle, left positive; ``yaw_rate`` (n,) [rad/s];
    ``longitudinal_acceleration`` (n,) [m/s^2] (NaN without the sensor);
    ``lateral_acceleration`` (n,) [m/s^2]; ``brake_active`` (n,) bool.

    Road sensor and its truth (RoadSurfaceMeasurement, RoadTruth): ``road_stamp_ns`` (m,);
    ``road_values`` (m, d); ``truth_road_type`` (m,) surface id under the car, clutter included;
    ``truth_mu`` (m,) that surface's mu; ``truth_clutter`` (m,) bool; ``truth_region_mean``
    (m, d) drifting mean of the region mode drawn (NaN for clutter).

    Hidden truth per chassis sample (noise-free): ``true_speed`` [m/s]; ``true_acceleration``;
    ``true_kappa`` = w_F r_F / (w_R r_R) - 1 with true axle-mean wheel speeds and dynamic radii
    (paper eq. 1, = front slip when the rear rolls freely); ``true_front_slip``,
    ``true_rear_slip`` (each axle's brush-model slip); ``true_normalized_force`` F_x/F_z front
    axle (eq. 2); ``true_rear_normalized_force``; ``true_front_axle_load`` [N] (eq. 3);
    ``true_front_radius``, ``true_rear_radius`` [m]; ``true_driveshaft_torque`` [N m];
    ``true_mu``; ``true_slip_stiffness``; ``true_cornering_stiffness`` [1/rad];
    ``true_yaw_rate``; ``true_lateral_acceleration``; ``true_steering_angle``;
    ``true_surface`` (n,) surface id; ``true_wheel_speed`` (n, 4);
    ``traction_control_active``, ``abs_active`` (n,) bool; ``driver_mode`` (n,) (driver.MODE_NAMES).

    CAN faults (``can_faults`` of the scenario, :mod:`.can_faults`): ``chassis_present`` (n,) bool,
    False where a gap left no frame (the bag has no /vehicle/chassis message there);
    ``faults``, the list of :class:`~.can_faults.Fault` injected (empty without).

    ``radius_ratio``: true static front/rear dynamic-radius ratio (the unknown mismatch).
    ``effective_mass`` (property): vehicle mass x ``car.torque_signal_gain`` [kg].
    Surfaces table: ``surface_names``, ``surface_ids``, ``surface_mu``, ``surface_slip_stiffness``
    (index-aligned, by id). ``clutter_low``, ``clutter_high``: the clutter box (d,).
    """
    scenario: Scenario
    seed: int
    chassis_stamp_ns: np.ndarray
    wheel_speed: np.ndarray
    driveshaft_torque: np.ndarray
    steering_angle: np.ndarray
    yaw_rate: np.ndarray
    longitudinal_acceleration: np.ndarray
    lateral_acceleration: np.ndarray
    brake_active: np.ndarray
    road_stamp_ns: np.ndarray
    road_values: np.ndarray
    truth_road_type: np.ndarray
    truth_mu: np.ndarray
    truth_clutter: np.ndarray
    truth_region_mean: np.ndarray
    radius_ratio: float
    surface_names: list
    surface_ids: np.ndarray
    surface_mu: np.ndarray
    surface_slip_stiffness: np.ndarray
    clutter_low: np.ndarray
    clutter_high: np.ndarray
    truth: dict = field(repr=False)   # every true_* array by name, also as attributes
    chassis_present: np.ndarray | None = None
    faults: list = field(default_factory=list)

    def __getattr__(self, name):
        truth = self.__dict__.get('truth', {})
        if name in truth:
            return truth[name]
        raise AttributeError(name)

    @property
    def effective_mass(self) -> float:
        """The mass the CAN torque signal shows, m x torque_signal_gain [kg]: what the estimator's
        on-line effective mass should learn (its F_x/F_z = signal / (r F_z(effective mass)) is exact)."""
        return self.scenario.vehicle.mass * self.scenario.car.torque_signal_gain

    @property
    def duration(self) -> float:
        return self.chassis_stamp_ns.shape[0] * CHASSIS_PERIOD_NS * 1e-9


def _segment_schedule(scenario: Scenario, rng: np.random.Generator) -> list[tuple[str, float]]:
    if scenario.segments is not None:
        return list(scenario.segments)
    spec = scenario.random_segments
    out, total, previous = [], 0.0, None
    while total < spec['total'] - 1e-9:
        choices = [s for s in spec['surfaces'] if s != previous]
        previous = choices[rng.integers(len(choices))]
        length = min(rng.uniform(*spec['duration']), spec['total'] - total)
        out.append((previous, length))
        total += length
    return out


def simulate_drive(scenario: Scenario, seed: int = 0) -> Drive:
    """Simulate ``scenario`` deterministically for ``seed`` (numpy default_rng streams only)."""
    # a stream per purpose; the faults' is the fifth child, so drives without faults are unchanged
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(5)]
    rng_segments, rng_driver, rng_noise, rng_road, rng_faults = streams
    dt = CHASSIS_PERIOD_NS * 1e-9
    segments = _segment_schedule(scenario, rng_segments)
    ends_s = np.cumsum([d for _, d in segments])
    n = int(round(ends_s[-1] / dt / ROAD_DECIMATION)) * ROAD_DECIMATION
    index_of = {s.name: j for j, s in enumerate(scenario.surfaces)}
    boundaries = np.round(ends_s / dt).astype(np.int64)
    seg_of_sample = np.minimum(np.searchsorted(boundaries, np.arange(n), side='right'), len(segments) - 1)
    surface_index = np.array([index_of[name] for name, _ in segments])[seg_of_sample]
    starts_s = np.concatenate([[0.0], ends_s[:-1]])

    schedule = plan_driver(scenario.driver, n, dt, starts_s, ends_s, rng_driver)
    car = run_car(scenario, schedule, surface_index, dt)

    noise = scenario.noise
    normal = rng_noise.standard_normal((n, 10))
    torque = car['driveshaft_torque']
    wheel_speed = car['wheel_speed'] + noise.wheel_speed * normal[:, :4]
    signal = scenario.car.torque_signal_gain * torque          # the torque map's gain error
    measured_torque = (signal + noise.driveshaft_torque_relative * np.abs(signal) * normal[:, 4]
                       + noise.driveshaft_torque_absolute * normal[:, 5])
    ax = car['acceleration'] + noise.longitudinal_acceleration * normal[:, 6]
    if not noise.longitudinal_acceleration_available:
        ax = np.full(n, np.nan)

    steering = car['steering_angle'] + noise.steering_angle * normal[:, 7]
    yaw_rate = car['yaw_rate'] + noise.yaw_rate * normal[:, 8]
    lateral = car['lateral_acceleration'] + noise.lateral_acceleration * normal[:, 9]
    present = np.ones(n, dtype=bool)
    signals = {'wheel_speed': wheel_speed, 'driveshaft_torque': measured_torque, 'steering_angle': steering,
               'yaw_rate': yaw_rate, 'longitudinal_acceleration': ax, 'lateral_acceleration': lateral}
    faults = inject_faults(scenario.can_faults, signals, present, surface_index,
                           [s.name for s in scenario.surfaces], car['front_normalized_force'], car['mu'],
                           dt, rng_faults)

    road_rows = np.arange(0, n, ROAD_DECIMATION)
    road = measure(scenario, surface_index[road_rows], ROAD_PERIOD_NS * 1e-9, rng_road)
    ids = np.array([s.id for s in scenario.surfaces], dtype=np.uint8)
    mus = np.array([s.mu for s in scenario.surfaces])
    low, high = clutter_box(scenario)
    stamps = EPOCH_NS + CHASSIS_PERIOD_NS * np.arange(n, dtype=np.int64)
    rear_radius = car['rear_radius']
    truth = {
        'true_speed': car['speed'], 'true_acceleration': car['acceleration'],
        'true_kappa': (1.0 + car['front_slip']) / (1.0 + car['rear_slip']) - 1.0,
        'true_front_slip': car['front_slip'], 'true_rear_slip': car['rear_slip'],
        'true_normalized_force': car['front_normalized_force'],
        'true_rear_normalized_force': car['rear_normalized_force'],
        'true_front_axle_load': car['front_load'], 'true_rear_axle_load': car['rear_load'],
        'true_front_radius': car['front_radius'], 'true_rear_radius': rear_radius,
        'true_driveshaft_torque': torque, 'true_mu': car['mu'],
        'true_slip_stiffness': car['slip_stiffness'],
        'true_cornering_stiffness': car['cornering_stiffness'],
        'true_yaw_rate': car['yaw_rate'], 'true_lateral_acceleration': car['lateral_acceleration'],
        'true_steering_angle': car['steering_angle'], 'true_surface': ids[surface_index],
        'true_wheel_speed': car['wheel_speed'],
        'traction_control_active': car['traction_control_active'], 'abs_active': car['abs_active'],
        'driver_mode': schedule.mode,
    }
    return Drive(
        scenario=scenario, seed=int(seed), chassis_stamp_ns=stamps, wheel_speed=wheel_speed,
        driveshaft_torque=measured_torque,
        steering_angle=steering, yaw_rate=yaw_rate, longitudinal_acceleration=ax,
        lateral_acceleration=lateral,
        brake_active=car['brake_active'], road_stamp_ns=stamps[road_rows], road_values=road.values,
        truth_road_type=ids[surface_index[road_rows]], truth_mu=mus[surface_index[road_rows]],
        truth_clutter=road.clutter, truth_region_mean=road.region_mean,
        radius_ratio=1.0 + scenario.car.radius_mismatch,
        surface_names=[s.name for s in scenario.surfaces], surface_ids=ids, surface_mu=mus,
        surface_slip_stiffness=np.array([s.slip_stiffness for s in scenario.surfaces]),
        clutter_low=low, clutter_high=high, truth=truth, chassis_present=present, faults=faults)


def chassis_fields(drive: Drive, k: int) -> dict:
    """ChassisSignals fields of chassis sample ``k``."""
    return {'wheel_speed': drive.wheel_speed[k], 'driveshaft_torque': drive.driveshaft_torque[k],
            'steering_angle': drive.steering_angle[k], 'yaw_rate': drive.yaw_rate[k],
            'longitudinal_acceleration': drive.longitudinal_acceleration[k],
            'lateral_acceleration': drive.lateral_acceleration[k],
            'brake_active': bool(drive.brake_active[k])}


def write_bag(drive: Drive, path: str | os.PathLike, storage: str = 'mcap') -> dict:
    """Write /vehicle/chassis, /road/surface, /ground_truth/road; returns message counts.

    Messages are in stamp order, log time = header stamp; at equal stamps chassis comes first.
    A CAN gap (``chassis_present`` False) leaves out its chassis messages.
    """
    present = drive.chassis_present if drive.chassis_present is not None else np.ones(
        drive.chassis_stamp_ns.size, dtype=bool)
    from friction_io.bag import BagWriter
    road_at = {int(s): j for j, s in enumerate(drive.road_stamp_ns)}
    with BagWriter(path, storage=storage) as writer:
        for k, (stamp, here) in enumerate(zip(drive.chassis_stamp_ns.tolist(), present.tolist())):
            if here:
                writer.write('/vehicle/chassis', chassis_fields(drive, k), stamp)
            j = road_at.get(stamp)
            if j is not None:
                writer.write('/road/surface', {'values': drive.road_values[j]}, stamp)
                writer.write('/ground_truth/road', {'road_type': int(drive.truth_road_type[j]),
                                                    'mu_max': float(drive.truth_mu[j]),
                                                    'clutter': bool(drive.truth_clutter[j])}, stamp)
        return dict(writer.counts)
