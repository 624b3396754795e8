"""Combined slip in the brush fit and priors whose width scales with mu.

Traction in a curve: the friction circle leaves sqrt(1 - (f_y/mu)^2) of the longitudinal curve;
the fit uses that model (exact Jacobian), gates only samples whose lateral share it cannot
explain, and on a short simulated drive that corners through its launches gives a valid mu from
cornering samples. All seeded; a few seconds in all.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from vehicle_dynamics_estimator.brush_fit import BrushCost, brush_force, fit_brush
from vehicle_dynamics_estimator.combined_slip import (curve_geometry_slip, lateral_gate, lateral_utilisation,
                                                      longitudinal_share)


def curve_window(seed, mu=1.1, stiffness=24.0, n=300):
    """A window of traction samples, each carrying a lateral share up to 0.3 (a_y up to ~3 m/s^2)."""
    rng = np.random.default_rng(seed)
    slip_true = np.linspace(0.0, 0.08, n)          # up to ~90 % of the longitudinal peak
    lateral = rng.uniform(0.0, 0.3, n)
    share, _ = longitudinal_share(lateral, mu)
    force = share * brush_force(slip_true, mu, stiffness) + rng.normal(0.0, 0.005, n)
    slip = slip_true + rng.normal(0.0, 5e-4, n)
    return slip, force, lateral


def test_friction_circle_share_and_gate_by_hand():
    share, d_share = longitudinal_share(np.array([0.0, 0.6, 0.995]), 1.0)
    np.testing.assert_allclose(share, [1.0, 0.8, math.sqrt(1 - 0.99 ** 2)])
    # d/dmu sqrt(1 - f^2/mu^2) = (f^2/mu^3) / s; held (0) where f/mu is clipped
    np.testing.assert_allclose(d_share, [0.0, 0.36 / 0.8, 0.0])
    assert lateral_utilisation(-2.943, 9.81) == pytest.approx(0.3)
    assert math.isnan(lateral_utilisation(float('nan'), 9.81))
    # 2.6 m wheelbase, 0.2 rad/s at 10 m/s: (0.052)^2 / 2
    assert curve_geometry_slip(0.2, 10.0, 2.6) == pytest.approx(0.5 * 0.052 ** 2)
    # peak resultant hypot(0.8, 0.6) = 1.0: lateral shares up to 0.4 kept
    kept = lateral_gate([0.8, 0.1, 0.0], [0.6, 0.39, 0.41], 0.4)
    assert kept.tolist() == [False, True, False]


def test_combined_slip_jacobian_is_exact():
    slip, force, lateral = curve_window(0)
    cost = BrushCost(slip, force, np.full(slip.size, 5e-4 ** 2), np.full(slip.size, 0.005 ** 2), 0.0, 0.001,
                     lateral)
    theta = np.array([1.0, 20.0, 0.0005])
    numeric = np.column_stack([(cost.residuals(theta + h) - cost.residuals(theta - h)) / (2 * h[j])
                               for j, h in enumerate(np.diag([1e-7, 1e-5, 1e-9]))])
    np.testing.assert_allclose(cost.jacobian(theta), numeric, rtol=1e-4, atol=1e-5)
    # no lateral share: exactly the pure-slip cost
    pure = BrushCost(slip, force, np.full(slip.size, 5e-4 ** 2), np.full(slip.size, 0.005 ** 2), 0.0, 0.001)
    zero = BrushCost(slip, force, np.full(slip.size, 5e-4 ** 2), np.full(slip.size, 0.005 ** 2), 0.0, 0.001,
                     np.zeros(slip.size))
    assert np.array_equal(pure.residuals(theta), zero.residuals(theta))
    assert np.array_equal(pure.jacobian(theta), zero.jacobian(theta))


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_fit_with_the_lateral_share_recovers_mu_the_pure_slip_fit_misses(seed):
    slip, force, lateral = curve_window(seed)
    args = (slip, force, np.full(slip.size, 5e-4), np.full(slip.size, 0.005), 0.0, 0.001, 2.0, 0.07)
    combined = fit_brush(*args, lateral=lateral)
    assert combined.identifiable and abs(combined.mu - 1.1) <= 0.015
    # mu is at least the resultant utilisation, not only the longitudinal one
    assert combined.mu >= float(np.max(np.hypot(force, lateral)))
    pure = fit_brush(*args)
    # the same data read as pure slip: the scatter the shares cause is far beyond the noise
    assert not pure.identifiable and pure.reason == 'misfit' and pure.residual_scale > 2.0


def test_a_window_the_two_lateral_models_read_apart_is_no_valid_mu(monkeypatch):
    """Traction control holding the slip at 95 % of a snow tyre's peak (mu 0.3, C 12) in a curve
    whose lateral share swells from 0.06 to 0.09, on a tyre that gives the longitudinal force no
    matter the lateral one (the simulator's car without combined slip): the friction circle
    explains the constant force by a higher mu, 0.325 +- 0.007, the independent model by 0.3,
    and these data cannot tell them apart. The spread goes into mu's variance and takes it over
    the identifiability limit. On a friction-circle tyre (curve_window) the independent model is
    a misfit: no spread."""
    import vehicle_dynamics_estimator.brush_fit as brush_fit
    n, ramp = 553, 8
    slip_true = np.concatenate([np.linspace(0.005, 0.035, ramp), np.full(n - ramp, 0.0474)])
    lateral = np.concatenate([np.full(ramp, 0.06), 0.06 + 0.03 * np.sin(np.linspace(0.0, np.pi, n - ramp))])
    rng = np.random.default_rng(0)
    force = brush_force(slip_true, 0.3, 12.0) + rng.normal(0.0, 0.0067, n)
    slip = slip_true + rng.normal(0.0, 0.00125, n)
    args = (slip, force, np.full(n, 0.00125), np.full(n, 0.0067), 0.0, 0.001, 2.0, 0.07)
    fit = fit_brush(*args, lateral=lateral)
    independent = fit_brush(*args)
    assert abs(independent.mu - 0.3) < 0.01 and independent.residual_scale <= 1.5
    assert fit.mu > 0.3 + 3.0 * math.sqrt(fit.mu_variance - fit.lateral_model_variance)
    assert fit.lateral_model_variance == pytest.approx((fit.mu - independent.mu) ** 2)
    assert fit.lateral_model_variance > (0.07 * fit.mu) ** 2
    assert not fit.identifiable and fit.reason == 'lateral_model'
    monkeypatch.setattr(brush_fit, 'LATERAL_MODEL_SHARE', 10.0)       # the circle alone: valid
    alone = fit_brush(*args, lateral=lateral)
    assert alone.identifiable and alone.mu == pytest.approx(fit.mu)
    slip, force, lateral = curve_window(0)
    args = (slip, force, np.full(slip.size, 5e-4), np.full(slip.size, 0.005), 0.0, 0.001, 2.0, 0.07)
    circle = fit_brush(*args, lateral=lateral)
    assert circle.identifiable and circle.lateral_model_variance == 0.0


@pytest.mark.parametrize('seed', [1, 3])
def test_traction_in_curves_gives_a_valid_mu(tmp_path, seed):
    """30 s seeded drives on dry tarmac (brush tyre, friction circle) whose launches run through
    curves (a_y up to 3 m/s^2): a valid mu identified by samples most of which are cornering,
    every valid mu within 0.05 of the truth (the suite's bound at >= 50 % utilisation, under one
    published std); before, cornering samples fed only the lower bounds. (Seed 2, used until the fit
    stopped waiting for the radius ratio, had its curve launch identified only because its window
    waited 14 s and so held the cruise before it: a launch out of braking has no low-slip samples
    of its own. Over seeds 0-7 the fit now identifies a cornering launch on 5 drives, before on 3.)"""
    from friction_fusion.sim import load_scenario, simulate_drive
    from friction_fusion.sim.drive import chassis_fields
    from vehicle_dynamics_estimator import condition as cond
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    scenario = {'description': 'dry tarmac, curves through the launches',
                'segments': [{'surface': 'dry_tarmac', 'duration': 30.0}],
                'car': {'combined_slip': True},
                'surfaces': {'dry_tarmac': {'mu': 1.15}},
                'driver': {'strong_episodes_per_segment': 2, 'curve_rate': 0.5, 'curve_duration': [6.0, 10.0],
                           'curve_lateral_acceleration': [1.0, 3.0]}}
    path = tmp_path / 'curves.yaml'
    path.write_text(yaml.safe_dump(scenario))
    drive = simulate_drive(load_scenario(path), seed=seed)
    est = VehicleDynamicsEstimator.from_params(None)
    outputs = []
    for k in range(len(drive.chassis_stamp_ns)):
        outputs.append(est.process({**chassis_fields(drive, k), 'stamp_ns': int(drive.chassis_stamp_ns[k])})[0])
    conditions = np.array([o['driving_condition'] for o in outputs])
    cornering_fits = []
    for o in outputs:
        if o['mu_valid']:
            a, b = np.searchsorted(drive.chassis_stamp_ns, [o['excitation_start_ns'], o['excitation_end_ns']])
            assert abs(o['mu'] - drive.true_mu[b]) <= 0.05
            if np.mean(conditions[a:b + 1] == cond.CORNERING) > 0.5:
                cornering_fits.append(o['mu'])
    assert len(cornering_fits) >= 1
    assert est.counters['fit_samples_curve'] > 100          # measured 164 (seed 1), 211 (seed 3)


def test_default_priors_scale_with_mu_and_keep_their_mean():
    """config/fusion.yaml: each prior's std is 0.4 of its mu, so mu >= 0 truncates far in the tail
    (the reported mean stays the prior mu within 1 %) and the 5 % lower quantile is 0.34 mu, below
    the low end of the paper's range (ice 0.05, tarmac 0.4)."""
    from conftest import ROOT
    from friction_fusion.fusion.mixture import truncated_mixture_quantile, truncated_moments
    from friction_fusion.fusion.params import FusionParameters
    from friction_io.params import load_node_parameters
    params = FusionParameters.from_dict(load_node_parameters(
        ROOT / 'src' / 'friction_fusion' / 'config' / 'fusion.yaml', 'fusion_node'))
    assert params == FusionParameters()
    mu0 = np.array(params.prior_mu)
    np.testing.assert_allclose(np.sqrt(params.prior_mu_variance), 0.4 * mu0, rtol=1e-12)
    mean, _ = truncated_moments(mu0, np.array(params.prior_mu_variance), np.zeros(4))
    assert np.all(np.abs(mean / mu0 - 1.0) <= 0.01)
    q = truncated_mixture_quantile(0.05, np.ones(1), mu0[None, :], np.array(params.prior_mu_variance)[None, :],
                                   np.zeros((1, 4)))
    assert q[3] < 0.05 and q[0] < 0.4 and q[1] < 0.4
    assert np.all(q > 0.0)
