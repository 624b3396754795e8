"""Drive simulator (friction_fusion.sim, `friction_fusion simulate`): physics, sensor, bags."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, run_exe
from scipy.stats import multivariate_normal

from friction_fusion.sim import ScenarioError, load_scenario, simulate_drive, write_bag
from friction_fusion.sim.driver import COAST
from friction_fusion.sim.tyre import normalized_force, slip_from_force


@pytest.fixture(scope='module')
def paper():
    return simulate_drive(load_scenario('paper'), seed=3)


@pytest.fixture(scope='module')
def winter():
    return simulate_drive(load_scenario('winter'), seed=4)


@pytest.fixture(scope='module', params=['paper', 'winter'])
def drive(request, paper, winter):
    return {'paper': paper, 'winter': winter}[request.param]


def _write_yaml(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'scenario.yaml'
    path.write_text(text)
    return path


# ---- tyre ----

def test_brush_model_inverse_slope_and_saturation():
    mu, stiffness = 0.8, 30.0
    force = np.linspace(-0.79, 0.79, 1001)
    kappa = slip_from_force(force, mu, stiffness)
    np.testing.assert_allclose(normalized_force(kappa, mu, stiffness), force, atol=1e-12)
    h = 1e-9
    assert (normalized_force(h, mu, stiffness) - normalized_force(-h, mu, stiffness)) / (2 * h) == \
        pytest.approx(stiffness, rel=1e-6)
    full_slide = 3 * mu / stiffness
    assert normalized_force(full_slide, mu, stiffness) == pytest.approx(mu, abs=1e-15)
    assert normalized_force(5 * full_slide, mu, stiffness) == pytest.approx(mu, abs=1e-15)
    with pytest.raises(ValueError):
        slip_from_force(mu, mu, stiffness)


# ---- car physics ----

def test_normalised_force_never_exceeds_mu(drive):
    limit = drive.scenario.car.traction_control_limit
    front = np.abs(drive.true_normalized_force) / drive.true_mu
    rear = np.abs(drive.true_rear_normalized_force) / drive.true_mu
    assert front.max() < 1.0 and rear.max() < 1.0
    assert front.max() <= limit + 1e-3          # traction control / ABS hold it just under mu
    if drive.traction_control_active.any():     # ...the limit it is held at
        assert np.abs(front[drive.traction_control_active] - limit).max() < 1e-3


def test_rear_wheels_roll_freely_unless_braking(drive):
    free = ~drive.brake_active
    assert free.mean() > 0.5
    assert np.all(drive.true_rear_slip[free] == 0.0)
    assert np.all(drive.true_rear_normalized_force[free] == 0.0)
    rear_mean = drive.true_wheel_speed[:, 2:].mean(axis=1)
    np.testing.assert_allclose(rear_mean[free] * drive.true_rear_radius[free],
                               drive.true_speed[free], rtol=1e-12)
    braking = drive.brake_active & (drive.true_speed > 5)
    assert np.all(drive.true_rear_slip[braking] < 0)  # braking on both axles


def test_kappa_from_wheel_speeds_is_the_brush_inverse(drive):
    w = drive.true_wheel_speed
    kappa = (w[:, :2].mean(axis=1) * drive.true_front_radius) / (
        w[:, 2:].mean(axis=1) * drive.true_rear_radius) - 1.0            # paper eq. (1)
    np.testing.assert_allclose(kappa, drive.true_kappa, atol=1e-12)
    free = ~drive.brake_active
    inverse = slip_from_force(drive.true_normalized_force, drive.true_mu, drive.true_slip_stiffness)
    assert np.max(np.abs(drive.true_kappa[free] - inverse[free])) < 1e-9
    np.testing.assert_allclose(drive.true_front_slip, inverse, atol=1e-12)


def test_load_transfer_radius_and_power_limit(drive):
    veh, car = drive.scenario.vehicle, drive.scenario.car
    expected = (veh.mass * veh.gravity * veh.cg_to_rear_axle / veh.wheelbase
                - veh.mass * drive.true_acceleration * veh.cg_height / veh.wheelbase)   # eq. (3)
    np.testing.assert_allclose(drive.true_front_axle_load, expected, rtol=1e-9)
    static = veh.static_front_axle_load
    radius = (veh.wheel_radius * (1 + car.radius_mismatch)
              - veh.radius_load_sensitivity * 0.5 * (drive.true_front_axle_load - static))
    np.testing.assert_allclose(drive.true_front_radius, radius, rtol=1e-6)
    assert drive.radius_ratio == pytest.approx(1 + car.radius_mismatch)
    torque = drive.true_driveshaft_torque
    power = torque / drive.true_front_radius * drive.true_speed
    assert power.max() <= car.engine_power * (1 + 1e-4)   # limit set with the previous step's radius
    assert power.max() > 0.8 * car.engine_power
    assert torque.max() <= car.max_driveshaft_torque * (1 + 1e-9)
    # Fx = M_ds / r (eq. 2) where the brakes are off
    free = ~drive.brake_active
    np.testing.assert_allclose(drive.true_normalized_force[free] * drive.true_front_axle_load[free],
                               torque[free] / drive.true_front_radius[free], rtol=1e-9, atol=1e-9)


def test_load_transfer_makes_naive_slip_underestimate(paper):
    """Fig. 4's shift: with static radii, kappa reads low when the front unloads in traction."""
    w = paper.true_wheel_speed
    naive = w[:, :2].mean(axis=1) / w[:, 2:].mean(axis=1) * paper.radius_ratio - 1.0
    strong = ~paper.brake_active & (paper.true_normalized_force > 0.25)
    assert strong.sum() > 100
    assert np.all(naive[strong] < paper.true_kappa[strong])


def test_driver_low_utilisation_with_strong_episodes_on_every_paper_surface(paper):
    utilisation = np.abs(paper.true_normalized_force) / paper.true_mu
    for surface_id, mu in zip(paper.surface_ids, paper.surface_mu):
        on = paper.true_surface == surface_id
        assert on.sum() > 5000
        assert 0.01 < np.mean(utilisation[on] >= 0.5) < 0.3, f'surface {surface_id}'
        if mu > 0.5:   # on tarmac the car cruises at low utilisation most of the time
            assert np.median(utilisation[on]) < 0.15
            assert np.mean(utilisation[on] < 0.3) > 0.7
    assert paper.traction_control_active.any()
    free_rolling = (paper.true_driveshaft_torque < 1.0) & ~paper.brake_active
    assert free_rolling.mean() > 0.05      # the estimator identifies the radius ratio there
    coasting = paper.driver_mode == COAST
    settled = coasting & (np.convolve(coasting, np.ones(50), 'full')[:coasting.size] == 50)  # 0.5 s in
    assert coasting.mean() > 0.02
    assert np.all(paper.true_driveshaft_torque[settled] < 1.0) and not paper.brake_active[coasting].any()


def test_abs_holds_both_axles_under_mu_when_an_incautious_driver_brakes_on_ice(tmp_path):
    scenario = load_scenario(_write_yaml(tmp_path, """
segments: [{surface: ice, duration: 60}]
driver:
  caution_mu: 0.01
  cruise_duration: [2.0, 4.0]
  probabilities: {accelerate: 0, launch: 0, brake: 1, coast: 0}
"""))
    drive = simulate_drive(scenario, seed=6)
    limit = scenario.car.abs_limit
    assert drive.abs_active.mean() > 0.1
    hard = drive.abs_active
    for force in (drive.true_normalized_force, drive.true_rear_normalized_force):
        assert np.abs(force).max() <= limit * 0.1 * (1 + 1e-3)
        assert np.mean(np.isclose(force[hard], -limit * 0.1, rtol=2e-3)) > 0.98
    assert np.all(drive.true_rear_slip[hard] < 0) and np.all(drive.true_front_slip[hard] < 0)


def test_vehicle_mass_and_torque_signal_gain_per_scenario(tmp_path, paper):
    """A loaded car with a torque map 5 % high: heavier axle loads, the same accelerations asked,
    the CAN torque 1.05 x the delivered one; the effective mass m x gain is what F_norm needs."""
    scenario = load_scenario(_write_yaml(tmp_path, """
        vehicle: {mass: 1725.0}
        car: {torque_signal_gain: 1.05}
        segments: [{surface: dry_tarmac, duration: 60}]
        driver: {strong_episodes_per_segment: 1}
        """))
    drive = simulate_drive(scenario, seed=3)
    veh = scenario.vehicle
    assert drive.effective_mass == pytest.approx(1725.0 * 1.05)
    calm = np.abs(drive.true_acceleration) < 0.01
    static = 1725.0 * veh.gravity * veh.cg_to_rear_axle / veh.wheelbase
    assert np.allclose(drive.true_front_axle_load[calm], static, rtol=2e-3)
    strong = drive.true_driveshaft_torque > 300.0
    ratio = drive.driveshaft_torque[strong] / drive.true_driveshaft_torque[strong]
    assert np.median(ratio) == pytest.approx(1.05, abs=0.003)
    assert paper.effective_mass == 1500.0
    assert np.median(paper.driveshaft_torque[paper.true_driveshaft_torque > 300.0]
                     / paper.true_driveshaft_torque[paper.true_driveshaft_torque > 300.0]) == pytest.approx(1.0, abs=0.003)
    # the car's dynamics: F_x = T / r with the delivered torque, m a_x = F_x - F_res
    car = scenario.car
    traction = strong & ~drive.brake_active
    resistance = car.rolling_resistance * 1725.0 * veh.gravity + 0.5 * car.air_density * car.drag_area * drive.true_speed ** 2
    force = drive.true_driveshaft_torque / drive.true_front_radius
    assert np.allclose(1725.0 * drive.true_acceleration[traction], (force - resistance)[traction], rtol=1e-6, atol=1e-6)
    with pytest.raises(ScenarioError, match='torque_signal_gain'):
        load_scenario(_write_yaml(tmp_path, 'car: {torque_signal_gain: 0}\nsegments: [{surface: ice, duration: 5}]\n'))


def test_cornering_yaw_and_lateral_limits(drive):
    g = drive.scenario.vehicle.gravity
    limit = drive.scenario.car.lateral_limit
    assert np.max(np.abs(drive.true_lateral_acceleration) / (drive.true_mu * g)) <= limit + 0.05
    np.testing.assert_allclose(drive.true_lateral_acceleration, drive.true_yaw_rate * drive.true_speed)
    assert np.max(np.abs(drive.true_yaw_rate)) > 0.05


def test_can_noise_levels(paper):
    noise = paper.scenario.noise
    n = paper.wheel_speed.size
    residual = paper.wheel_speed - paper.true_wheel_speed
    bound = 4 * np.sqrt(2.0 / n)
    assert abs(residual.std() / noise.wheel_speed - 1) < bound
    residual = paper.yaw_rate - paper.true_yaw_rate
    assert abs(residual.std() / noise.yaw_rate - 1) < 4 * np.sqrt(2.0 / residual.size)
    residual = paper.longitudinal_acceleration - paper.true_acceleration
    assert abs(residual.std() / noise.longitudinal_acceleration - 1) < 4 * np.sqrt(2.0 / residual.size)


# ---- road sensor ----

def test_stamps_and_road_truth(paper):
    assert paper.road_values.shape == (5000, 3)
    assert paper.chassis_stamp_ns.shape == (25000,)
    assert np.all(np.diff(paper.chassis_stamp_ns) == 10_000_000)
    assert np.all(np.diff(paper.road_stamp_ns) == 50_000_000)
    assert paper.road_stamp_ns[0] == paper.chassis_stamp_ns[0] == 1_700_000_000 * 10**9
    rows = np.searchsorted(paper.chassis_stamp_ns, paper.road_stamp_ns)
    np.testing.assert_array_equal(paper.truth_road_type, paper.true_surface[rows])
    np.testing.assert_array_equal(paper.truth_mu, paper.true_mu[rows])
    changes = np.flatnonzero(np.diff(paper.truth_road_type)) + 1
    np.testing.assert_array_equal(paper.truth_road_type[np.r_[0, changes]], [1, 2, 3, 4])
    np.testing.assert_allclose(changes, [1250, 2500, 3750])
    assert dict(zip(paper.surface_names, paper.surface_mu))['dry_tarmac'] == 1.25
    assert dict(zip(paper.surface_names, paper.surface_mu))['wet_tarmac'] == 0.75


def test_clutter_rate_within_binomial_bound(drive):
    rate = drive.scenario.road_sensor.clutter_rate
    n = drive.truth_clutter.size
    count = drive.truth_clutter.sum()
    assert abs(count - n * rate) <= 4 * np.sqrt(n * rate * (1 - rate))
    values = drive.road_values[drive.truth_clutter]
    assert np.all(values >= drive.clutter_low) and np.all(values <= drive.clutter_high)
    centre = 0.5 * (drive.clutter_low + drive.clutter_high)
    sd = (drive.clutter_high - drive.clutter_low) / np.sqrt(12)
    assert np.all(np.abs(values.mean(axis=0) - centre) < 4 * sd / np.sqrt(len(values)))


def test_region_statistics_within_confidence_bounds(drive):
    """Residuals about the (drifting) region mean are N(0, R) per surface: mean and covariance."""
    for surface in drive.scenario.surfaces:
        rows = (drive.truth_road_type == surface.id) & ~drive.truth_clutter
        residual = drive.road_values[rows] - drive.truth_region_mean[rows]
        cov = surface.region.covariances[0]
        n = len(residual)
        assert n > 300
        se_mean = np.sqrt(np.diag(cov) / n)
        assert np.all(np.abs(residual.mean(axis=0)) < 4 * se_mean)
        sample = residual.T @ residual / n
        se_cov = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov ** 2) / n)
        assert np.all(np.abs(sample - cov) < 4 * se_cov), surface.name
        drift = drive.truth_region_mean[rows] - surface.region.means[0]
        assert 0 < np.abs(drift).max() < 6 * drive.scenario.road_sensor.drift_std


def test_region_design_dry_wet_overlap_snow_ice_apart():
    scenario = load_scenario('paper')
    regions = {s.name: (s.region.means[0], s.region.covariances[0]) for s in scenario.surfaces}
    rng = np.random.default_rng(11)
    dry, wet = regions['dry_tarmac'], regions['wet_tarmac']
    for (m1, c1), (m2, c2) in ((dry, wet), (wet, dry)):
        x = rng.multivariate_normal(m1, c1, 40000)
        error = np.mean(multivariate_normal(m2, c2).logpdf(x) > multivariate_normal(m1, c1).logpdf(x))
        assert 0.08 < error < 0.16
    for name in ('snow', 'ice'):
        for other, (m2, c2) in regions.items():
            if other != name:
                m1, c1 = regions[name]
                for c in (c1, c2):
                    assert np.sqrt((m1 - m2) @ np.linalg.solve(c, m1 - m2)) > 6, (name, other)


def test_scenario_file_modes_no_drift_and_missing_accelerometer(tmp_path):
    path = _write_yaml(tmp_path, """
segments:
  - {surface: dry_tarmac, duration: 60}
  - {surface: gravel, duration: 40}
surfaces:
  gravel:
    mu: 0.6
    slip_stiffness: 15
    cornering_stiffness: 7
    region:
      modes:
        - {weight: 3, mean: [0.40, 0.70, 0.60], std: [0.03, 0.03, 0.03], correlation: 0.3}
        - {weight: 1, mean: [0.45, 0.80, 0.70], covariance: [[0.0009, 0, 0], [0, 0.0009, 0], [0, 0, 0.0009]]}
road_sensor: {drift_std: 0.0, clutter_rate: 0.0}
noise: {longitudinal_acceleration_available: false}
""")
    scenario = load_scenario(path)
    assert scenario.surface('gravel').id == 5
    drive = simulate_drive(scenario, seed=5)
    assert np.all(np.isnan(drive.longitudinal_acceleration))
    assert not drive.truth_clutter.any()
    gravel = drive.truth_road_type == 5
    assert gravel.sum() == 800
    values = drive.road_values[gravel]
    first = np.linalg.norm(values - [0.40, 0.70, 0.60], axis=1) < np.linalg.norm(values - [0.45, 0.80, 0.70], axis=1)
    assert abs(first.mean() - 0.75) < 4 * np.sqrt(0.75 * 0.25 / 800)
    dry = scenario.surface('dry_tarmac').region
    rows = drive.truth_road_type == 1
    se = np.sqrt(np.diag(dry.covariances[0]) / rows.sum())
    assert np.all(np.abs(drive.road_values[rows].mean(axis=0) - dry.means[0]) < 4 * se)


def test_winter_changes_surface_often(winter):
    changes = np.flatnonzero(np.diff(winter.truth_road_type)) + 1
    lengths = np.diff(np.r_[0, changes, winter.truth_road_type.size]) * 0.05
    assert len(changes) >= 6
    assert np.all(lengths[:-1] >= 5 - 1e-9) and np.all(lengths <= 30 + 1e-9)
    assert set(np.unique(winter.truth_road_type)) <= {1, 2, 3, 4}


def test_calibration_covers_each_surface():
    drive = simulate_drive(load_scenario('calibration'), seed=2)
    counts = np.bincount(drive.truth_road_type, minlength=5)[1:]
    np.testing.assert_array_equal(counts, [400, 400, 400, 400])


# ---- determinism, bags, CLI ----

def test_same_seed_same_drive_different_seed_different():
    scenario = load_scenario('calibration')
    a, b, c = (simulate_drive(scenario, seed=s) for s in (7, 7, 8))
    for name in ('wheel_speed', 'road_values', 'driveshaft_torque', 'truth_clutter'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))


def _bag_bytes(path: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def test_cli_same_seed_same_bag_bytes(tmp_path):
    outs = {}
    for run, seed in (('a', 9), ('b', 9), ('c', 10)):
        (tmp_path / run).mkdir()
        proc = run_exe('friction_fusion', 'simulate', '--scenario', 'calibration', '--seed', seed,
                       '-o', tmp_path / run / 'bag', check=True)
        assert '"/vehicle/chassis": 8000' in proc.stdout
        outs[run] = _bag_bytes(tmp_path / run / 'bag')
    assert sorted(outs['a']) == ['bag.mcap', 'metadata.yaml']
    assert outs['a'] == outs['b']
    assert outs['a']['bag.mcap'] != outs['c']['bag.mcap']


def test_bag_content_matches_drive_sqlite3(tmp_path):
    from friction_io.bag import read_bag
    drive = simulate_drive(load_scenario('calibration'), seed=12)
    counts = write_bag(drive, tmp_path / 'bag', storage='sqlite3')
    assert counts == {'/vehicle/chassis': 8000, '/road/surface': 1600, '/ground_truth/road': 1600}
    chassis, road, truth = [], [], []
    for item in read_bag(tmp_path / 'bag'):
        {'/vehicle/chassis': chassis, '/road/surface': road, '/ground_truth/road': truth}[item.topic].append(item)
    np.testing.assert_array_equal([c.stamp_ns for c in chassis], drive.chassis_stamp_ns)
    np.testing.assert_array_equal(np.array([c.msg.wheel_speed for c in chassis]), drive.wheel_speed)
    np.testing.assert_array_equal([c.msg.brake_active for c in chassis], drive.brake_active)
    np.testing.assert_array_equal(np.array([r.msg.values for r in road]), drive.road_values)
    np.testing.assert_array_equal([t.stamp_ns for t in truth], [r.stamp_ns for r in road])
    np.testing.assert_array_equal([t.msg.road_type for t in truth], drive.truth_road_type)
    np.testing.assert_array_equal([t.msg.clutter for t in truth], drive.truth_clutter)
    np.testing.assert_array_equal([t.msg.mu_max for t in truth], drive.truth_mu)


# numpy picks its exp/log/pow code by CPU (AVX-512 or not), so a drive remade on another x86-64
# CPU may differ from the bundled one in the last bits of a float (measured: 2.8e-14 rad/s at
# most, on wheel speeds of ~30 rad/s). Stamps, counts and every integer are exact.
FLOAT_RTOL = 1e-12
FLOAT_ATOL = 1e-12    # the floor for values near zero (a yaw rate or torque of ~0)


def _decoded_bag(path: Path) -> dict:
    """topic -> (log times, header stamps, {field: values}) of every message of a bag."""
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    out: dict = {}
    for m in read_bag(path):
        log_times, stamps, fields = out.setdefault(m.topic, ([], [], {}))
        log_times.append(m.log_time_ns)
        stamps.append(m.stamp_ns)
        for key, value in message_to_fields(m.msg).items():
            if key != 'stamp_ns':
                fields.setdefault(key, []).append(value)
    return out


def _assert_same_drive(remade: Path, bundled: Path) -> None:
    """The two bags hold the same messages: topics, counts, stamps and non-float fields exactly,
    floats within FLOAT_RTOL (FLOAT_ATOL near zero)."""
    got, want = _decoded_bag(remade), _decoded_bag(bundled)
    assert sorted(got) == sorted(want)
    for topic, (log_times, stamps, fields) in want.items():
        got_log_times, got_stamps, got_fields = got[topic]
        assert got_log_times == log_times, topic
        assert got_stamps == stamps, topic
        assert sorted(got_fields) == sorted(fields), topic
        for key, values in fields.items():
            a, b = np.asarray(got_fields[key]), np.asarray(values)
            assert a.shape == b.shape and a.dtype == b.dtype, (topic, key)
            if a.dtype.kind == 'f':
                np.testing.assert_allclose(a, b, rtol=FLOAT_RTOL, atol=FLOAT_ATOL, err_msg=f'{topic} {key}')
            else:
                np.testing.assert_array_equal(a, b, err_msg=f'{topic} {key}')


@pytest.mark.parametrize('name, seed', [('paper', 1), ('calibration', 2)])
def test_bundled_bags_are_reproducible(tmp_path, name, seed):
    """bags/README.md's commands remake the bundled bags: the same messages, floats to 1e-12."""
    bundled = ROOT / 'bags' / name
    write_bag(simulate_drive(load_scenario(name), seed=seed), tmp_path / name)
    assert sorted(p.name for p in (tmp_path / name).iterdir()) == sorted(p.name for p in bundled.iterdir())
    _assert_same_drive(tmp_path / name, bundled)


def test_the_reproducibility_check_sees_a_difference_above_its_tolerance(tmp_path):
    """A wheel speed off by 1e-10 relative (above FLOAT_RTOL) or a stamp off by 1 ns fails it."""
    from friction_io.bag import BagWriter, read_bag
    from friction_io.convert import message_to_fields
    source = ROOT / 'bags' / 'calibration'
    messages = [m for _, m in zip(range(300), read_bag(source))]
    for case, (scale, shift) in {'same': (1 + 1e-14, 0), 'float': (1 + 1e-10, 0), 'stamp': (1.0, 1)}.items():
        for path, (s, d) in ((tmp_path / f'{case}_a', (1.0, 0)), (tmp_path / f'{case}_b', (scale, shift))):
            with BagWriter(path) as writer:
                for m in messages:
                    fields = message_to_fields(m.msg)
                    if m.topic == '/vehicle/chassis':
                        fields['wheel_speed'] = fields['wheel_speed'] * s
                    writer.write(m.topic, fields, fields.pop('stamp_ns') + d, msgtype=m.msgtype)
        if case == 'same':
            _assert_same_drive(tmp_path / 'same_a', tmp_path / 'same_b')
        else:
            with pytest.raises(AssertionError):
                _assert_same_drive(tmp_path / f'{case}_a', tmp_path / f'{case}_b')


def test_scenario_errors(tmp_path):
    with pytest.raises(ScenarioError, match='unknown scenario'):
        load_scenario('no_such_scenario')
    with pytest.raises(ScenarioError, match='not valid YAML'):
        load_scenario(_write_yaml(tmp_path, 'segments: [unclosed\n'))
    with pytest.raises(ScenarioError, match=r'surfaces.ice.mu'):
        load_scenario(_write_yaml(tmp_path, 'surfaces: {ice: {mu: -1}}\nsegments: [{surface: ice, duration: 5}]\n'))
    with pytest.raises(ScenarioError, match='unknown key'):
        load_scenario(_write_yaml(tmp_path, 'car: {enigne_power: 1}\nsegments: [{surface: ice, duration: 5}]\n'))
    with pytest.raises(ScenarioError, match='positive definite'):
        load_scenario(_write_yaml(tmp_path, 'surfaces: {ice: {region: {mean: [0, 0], covariance: [[1, 2], [2, 1]]}}}\n'
                                  'segments: [{surface: ice, duration: 5}]\n'))
    with pytest.raises(ScenarioError, match='segments'):
        load_scenario(_write_yaml(tmp_path, 'segments: [{surface: tarmac, duration: 5}]\n'))


@pytest.mark.parametrize('args, message', [
    (['--scenario', 'no_such_scenario'], 'unknown scenario'),
    (['--scenario', '{bad}'], 'not valid YAML'),
    (['--scenario', 'calibration', '--storage', 'mcap', '-o', '{exists}'], 'exists'),
])
def test_cli_errors_one_line_exit_2(tmp_path, args, message):
    bad = _write_yaml(tmp_path, 'segments: [{surface: dry_tarmac, duration: 5}\n')
    exists = tmp_path / 'out'
    exists.mkdir()
    args = [a.format(bad=bad, exists=exists) for a in args]
    if '-o' not in args:
        args += ['-o', tmp_path / 'never']
    proc = run_exe('friction_fusion', 'simulate', *args)
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith('friction_fusion simulate: error:')
    assert not (tmp_path / 'never').exists()


def test_magic_formula_tyre_peak_slope_and_inverse():
    """Peak mu, initial slope C (the brush tyre's), the force falls after its peak (S > 1), and
    slip_from_force inverts it on the adhesion branch; brush samples in the same call stay brush."""
    from friction_fusion.sim.tyre import magic_formula_force
    mu, c, shape, curvature = 0.7, 28.0, 1.5, -0.5
    kappa = np.linspace(0.0, 0.5, 200001)
    force = magic_formula_force(kappa, mu, c, shape, curvature)
    assert force.max() == pytest.approx(mu, abs=1e-6)
    assert force[-1] < 0.97 * mu                                          # a fall after the peak
    assert (force[1] - force[0]) / (kappa[1] - kappa[0]) == pytest.approx(c, rel=1e-3)
    target = np.array([0.1, 0.4, 0.6, -0.5, 0.3])
    magic = np.array([True, True, True, True, False])
    slip = slip_from_force(target, mu, c, shape, curvature, magic)
    np.testing.assert_allclose(magic_formula_force(slip[:4], mu, c, shape, curvature), target[:4], atol=1e-9)
    assert slip[4] == pytest.approx(slip_from_force(0.3, mu, c))
    peak_slip = kappa[np.argmax(force)]
    assert np.all(np.abs(slip[:4]) < peak_slip)


def test_combined_slip_scenario_shrinks_traction_in_curves(tmp_path):
    """test/scenarios/magic_formula_curves.yaml: with the friction ellipse the front utilisation
    (longitudinal and lateral together) never exceeds mu; bad tyre keys are refused by name."""
    scenario = load_scenario(ROOT / 'test' / 'scenarios' / 'magic_formula_curves.yaml')
    assert scenario.car.combined_slip
    assert all(s.tyre.model == 'magic_formula' for s in scenario.surfaces)
    drive = simulate_drive(scenario, seed=3)
    lateral = np.abs(drive.true_lateral_acceleration) / 9.81
    resultant = np.hypot(np.maximum(drive.true_normalized_force, 0.0), lateral)
    assert np.all(resultant <= drive.true_mu * 1.001)
    curving = lateral > 0.3 * drive.true_mu
    assert curving.sum() > 200                       # the drive really corners hard
    bad = tmp_path / 'bad.yaml'
    bad.write_text('surfaces:\n  snow: {tyre: {model: magic_formula, shape: 2.5}}\n')
    with pytest.raises(ScenarioError, match='surfaces.snow.tyre.shape'):
        load_scenario(bad)
    bad.write_text('surfaces:\n  snow: {tyre: {model: pacejka}}\n')
    with pytest.raises(ScenarioError, match='surfaces.snow.tyre.model'):
        load_scenario(bad)
