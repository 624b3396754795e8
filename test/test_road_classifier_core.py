"""RBMCDA core: exactness against Kalman filters, exact enumeration and the loop reference,
VB covariance recovery, resampling invariants, bad input. Seeded, plain NumPy, no ROS."""
from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import multivariate_normal

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rbmcda_reference import ReferenceRBMCDA  # noqa: E402

from road_classifier import resampling  # noqa: E402
from road_classifier.params import validate_params  # noqa: E402
from road_classifier.rbmcda import RBMCDAFilter  # noqa: E402
from road_classifier.summaries import ancestral_line  # noqa: E402


# The RBMCDA step of paper eq. 4-14 as the references here compute it: a fixed set of types, a
# random walk per region, no sensor-wide gain. Births, the regions' mean reversion and the
# common mode are checked in test_road_classifier_births.py and test_road_regions.py.
BASE_MODEL = {'birth_probability': 0.0, 'region_reversion_time': 0.0, 'common_mode': False}


def region_params(means, covs, **extra):
    means, covs = np.asarray(means, float), np.asarray(covs, float)
    n_types = extra.pop('n_types', len(means))
    out = {'type_names': [f't{j + 1}' for j in range(n_types)], 'dimension': means.shape[1],
           'region_means': means.ravel().tolist(), 'region_covariances': covs.ravel().tolist(),
           'measurement_volume': 1.0, **BASE_MODEL}
    out.update(extra)
    return out


def kalman_step(m, P, R, q, y):
    P = P + q * np.eye(len(m))
    S = P + R
    K = P @ np.linalg.inv(S)
    return m + K @ (y - m), P - K @ S @ K.T, multivariate_normal.logpdf(y, m, S)


def test_one_type_without_clutter_is_an_exact_kalman_filter():
    rng = np.random.default_rng(1)
    R = np.array([[0.02, 0.005, 0.0], [0.005, 0.03, 0.004], [0.0, 0.004, 0.01]])
    params = region_params([[0.3, 0.5, 0.7]], [R], clutter_probability=0.0,
                           process_noise=1e-3, initial_mean_variance=0.5, noise_model='fixed')
    filt = RBMCDAFilter.from_params(params, n_particles=7, rng=np.random.default_rng(0))
    m, P = np.array([0.3, 0.5, 0.7]), 0.5 * np.eye(3)
    for _ in range(200):
        y = rng.multivariate_normal([0.6, 0.2, 0.4], R)
        res = filt.step(y)
        m, P, _ = kalman_step(m, P, R, 1e-3, y)
        np.testing.assert_allclose(res.means[0], m, rtol=0, atol=1e-12)
        np.testing.assert_allclose(filt.P[:, 0], np.broadcast_to(P, (7, 3, 3)), rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.weights, np.full(7, 1 / 7), rtol=0, atol=1e-12)
        assert res.road_type == 1 and res.ess == pytest.approx(7.0)
        np.testing.assert_allclose(res.probabilities, [0.0, 1.0], atol=1e-12)
    assert abs(m[0] - 0.6) < 0.05   # the filter did learn the moved region


def test_known_associations_equal_independent_kalman_filters():
    """Regions 100 standard deviations apart: every association is certain."""
    rng = np.random.default_rng(2)
    means = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    R = np.array([np.diag([0.01, 0.02]), np.diag([0.03, 0.01]), [[0.02, 0.01], [0.01, 0.02]]])
    params = region_params(means, R, clutter_probability=0.0, process_noise=1e-4,
                           initial_mean_variance=1.0, prior='uniform', noise_model='fixed')
    filt = RBMCDAFilter.from_params(params, n_particles=5, rng=np.random.default_rng(0))
    kf = [(means[j].copy(), np.eye(2)) for j in range(3)]
    for k in range(150):
        j = (k // 10) % 3
        y = rng.multivariate_normal(means[j] + 0.3, R[j])
        res = filt.step(y)
        # prediction for every type, update for the associated one
        kf = [(m, P + 1e-4 * np.eye(2)) for m, P in kf]
        m, P, _ = kalman_step(kf[j][0], kf[j][1] - 1e-4 * np.eye(2), R[j], 1e-4, y)
        kf[j] = (m, P)
        assert res.road_type == j + 1 and np.all(res.associations == j + 1)
        for i in range(3):
            np.testing.assert_allclose(res.means[i], kf[i][0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(filt.P[:, i], np.broadcast_to(kf[i][1], (5, 2, 2)),
                                       rtol=0, atol=1e-12)


def exact_posteriors(params, ys, evidence=False):
    """p(c_k | y_1:k) by enumerating every association sequence (T = 2 plus clutter); with
    ``evidence`` also log p(y_1:k) for each k."""
    p = validate_params(params)
    q, p0, pc, V = (p['process_noise'], p['initial_mean_variance'], p['clutter_probability'],
                    p['measurement_volume'])
    a, b, eps = p['gamma_shape'], p['gamma_scale'], p['gamma_floor']
    T = len(p['type_names'])
    R, mu0 = p['region_covariances'], p['region_means']
    out, log_evidence = [], []
    for k in range(1, len(ys) + 1):
        post = np.zeros(T + 1)
        for seq in itertools.product(range(T + 1), repeat=k):
            logp = 0.0
            ms, Ps = [mu0[j].copy() for j in range(T)], [p0 * np.eye(len(ys[0])) for _ in range(T)]
            last = [-1] * T
            for t, c in enumerate(seq):
                Ps = [P + q * np.eye(len(P)) for P in Ps]
                if c == 0:
                    logp += math.log(pc) - math.log(V)
                    continue
                deltas = [(t - last[j]) * 1.0 for j in range(T)]   # steps
                dens = [d ** (a - 1) * math.exp(-d / b) for d in deltas]
                logp += math.log1p(-pc) + math.log((1 - eps) * dens[c - 1] / sum(dens) + eps / T)
                S = Ps[c - 1] + R[c - 1]
                logp += multivariate_normal.logpdf(ys[t], ms[c - 1], S)
                K = Ps[c - 1] @ np.linalg.inv(S)
                ms[c - 1] = ms[c - 1] + K @ (ys[t] - ms[c - 1])
                Ps[c - 1] = Ps[c - 1] - K @ S @ K.T
                last[c - 1] = t
            post[seq[-1]] += math.exp(logp)
        out.append(post / post.sum())
        log_evidence.append(math.log(post.sum()))
    return (np.array(out), np.array(log_evidence)) if evidence else np.array(out)


ENUMERATED = dict(clutter_probability=0.1, measurement_volume=20.0,
                  process_noise=0.01, initial_mean_variance=0.2,
                  prior='gamma', gamma_time_unit='steps', gamma_shape=1.5,
                  gamma_scale=2.0, gamma_floor=0.05)


def test_association_posteriors_match_exact_enumeration():
    params = region_params([[0.0, 0.0], [1.0, 0.5]], [np.eye(2) * 0.3, np.eye(2) * 0.4],
                           clutter_probability=0.1, measurement_volume=20.0,
                           process_noise=0.01, initial_mean_variance=0.2,
                           prior='gamma', gamma_time_unit='steps', gamma_shape=1.5,
                           gamma_scale=2.0, gamma_floor=0.05, noise_model='fixed')
    ys = np.array([[0.1, -0.2], [0.9, 0.6], [0.5, 0.2], [3.0, -2.5], [1.1, 0.4], [0.2, 0.1]])
    exact = exact_posteriors(params, ys)
    filt = RBMCDAFilter.from_params(params, n_particles=4000, rng=np.random.default_rng(3))
    estimated = np.array([filt.step(y).probabilities for y in ys])
    assert np.max(np.abs(estimated - exact)) < 0.02
    # the test is sharp: the posteriors are far from uniform and from each other
    assert np.max(exact) > 0.6 and np.max(np.abs(exact - exact[0])) > 0.3


@pytest.mark.parametrize('noise', ['vb-diag', 'vb-full'])
def test_vb_recovers_the_measurement_covariance(noise):
    rng = np.random.default_rng(4)
    true_R = (np.diag([0.04, 0.01, 0.0025]) if noise == 'vb-diag' else
              np.array([[0.04, 0.012, -0.004], [0.012, 0.01, 0.001], [-0.004, 0.001, 0.0025]]))
    params = region_params([[0.5, 0.5, 0.5]], [np.eye(3) * 0.001], clutter_probability=0.0,
                           process_noise=0.0, initial_mean_variance=0.01, noise_model=noise,
                           vb_forgetting=0.9995, vb_iterations=3)
    filt = RBMCDAFilter.from_params(params, n_particles=2, rng=np.random.default_rng(0))
    for y in rng.multivariate_normal([0.4, 0.6, 0.5], true_R, size=6000):
        res = filt.step(y)
    estimate = res.covariances[0]
    assert np.linalg.norm(estimate - true_R) / np.linalg.norm(true_R) < 0.1
    np.testing.assert_allclose(np.diag(estimate), np.diag(true_R), rtol=0.12)
    if noise == 'vb-diag':
        assert np.count_nonzero(estimate - np.diag(np.diag(estimate))) == 0
    else:
        assert estimate[0, 1] == pytest.approx(0.012, rel=0.2)


@pytest.mark.parametrize('scheme', ['systematic', 'stratified'])
def test_resampling_equal_weights_and_one_heavy_particle(scheme):
    resample = resampling.RESAMPLERS[scheme]
    rng = np.random.default_rng(5)
    for n in (1, 7, 100):
        np.testing.assert_array_equal(resample(np.full(n, 1 / n), rng), np.arange(n))
        heavy = np.zeros(n)
        heavy[n // 2] = 1.0
        np.testing.assert_array_equal(resample(heavy, rng), np.full(n, n // 2))
    w = rng.dirichlet(np.ones(50))
    counts = np.mean([np.bincount(resample(w, rng), minlength=50) for _ in range(2000)], axis=0)
    np.testing.assert_allclose(counts, 50 * w, atol=0.15)     # unbiased offspring counts


def test_ess_and_resampling_thresholds():
    assert resampling.effective_sample_size(np.full(10, 0.1)) == pytest.approx(10.0)
    assert resampling.effective_sample_size(np.eye(10)[3]) == pytest.approx(1.0)
    params = region_params([[0.0], [1.0]], [[[0.2]], [[0.2]]], prior='uniform')
    ys = np.random.default_rng(6).normal(0.5, 0.5, size=(40, 1))
    for threshold, expect_any in ((0.0, False), (1.0, True)):
        filt = RBMCDAFilter.from_params(params, n_particles=20, rng=np.random.default_rng(0),
                                        resampling_threshold=threshold)
        results = [filt.step(y) for y in ys]
        flags = [r.resampled for r in results]
        assert any(flags) == expect_any
        for r in results:
            assert r.weights.sum() == pytest.approx(1.0, abs=1e-12)
            if not r.resampled:
                np.testing.assert_array_equal(r.ancestors, np.arange(20))
            else:
                assert np.all(np.diff(r.ancestors) >= 0)
    # threshold 1: a step resamples exactly when the previous ESS fell below N (beyond
    # rounding), so never after equal weights
    for previous, current in zip(results, results[1:]):
        assert current.resampled == (previous.ess < 20 - 1e-9)
        if np.ptp(previous.weights) == 0:
            assert not current.resampled
    assert sum(flags) > 20


CASES = [
    dict(noise_model='fixed', prior='gamma', gamma_time_unit='seconds', gamma_scale=0.2),
    dict(noise_model='fixed', prior='markov', resampling='stratified'),
    dict(noise_model='vb-diag', prior='uniform'),
    dict(noise_model='vb-full', prior='gamma'),
    dict(noise_model='fixed+scale', prior='gamma'),
    dict(noise_model='vb-full+scale', prior='markov', vb_scale_prior_strength=3.0),
]


@pytest.mark.parametrize('case', CASES, ids=[f"{c['noise_model']}-{c['prior']}" for c in CASES])
def test_vectorised_step_equals_the_loop_reference(case):
    rng = np.random.default_rng(7)
    # three types in 3-D, type 2 with two components (multimodal region)
    means = np.array([[0.3, 0.3, 0.3], [0.5, 0.4, 0.3], [0.5, 0.7, 0.3], [0.8, 0.8, 0.8]])
    covs = np.array([np.eye(3) * 0.01, np.eye(3) * 0.012, np.eye(3) * 0.008,
                     [[0.02, 0.005, 0], [0.005, 0.01, 0], [0, 0, 0.01]]])
    params = region_params(means, covs, n_types=3, component_type=[1, 2, 2, 3],
                           component_weight=[1.0, 0.3, 0.7, 1.0], clutter_probability=0.05,
                           process_noise=1e-4, initial_mean_variance=1e-3,
                           resampling_threshold=0.8, **case)
    truth = rng.integers(0, 4, size=60)
    ys = means[truth] + rng.normal(0, 0.1, size=(60, 3))
    ys[::13] = rng.uniform(0, 1, size=(len(ys[::13]), 3))
    filt = RBMCDAFilter.from_params(params, n_particles=30, rng=np.random.default_rng(11))
    ref = ReferenceRBMCDA(params, 30, np.random.default_rng(11))
    resampled = diverse = 0
    for y in ys:
        got, want = filt.step(y), ref.step(y)
        resampled += got.resampled
        diverse += len(set(got.associations.tolist())) > 1
        np.testing.assert_array_equal(got.ancestors, want['ancestors'])
        np.testing.assert_array_equal(got.associations, want['associations'])
        for key in ('weights', 'probabilities', 'means'):
            np.testing.assert_allclose(getattr(got, key), want[key], rtol=0, atol=1e-12)
    assert resampled > 3 and diverse > 5     # the comparison exercised resampling and choice


def test_bad_measurements_leave_the_state_untouched():
    params = region_params([[0.2, 0.2, 0.2], [0.8, 0.8, 0.8]], [np.eye(3) * 0.01] * 2)
    filt = RBMCDAFilter.from_params(params, n_particles=10, rng=np.random.default_rng(0))
    filt.step([0.2, 0.25, 0.2])
    before = (filt.m.copy(), filt.P.copy(), filt.logw.copy(), filt.k,
              filt.rng.bit_generator.state)
    for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0.1, 0.2], [[0.1, 0.2, 0.3]], 'abc'):
        with pytest.raises(ValueError):
            filt.step(bad)
    assert filt.k == before[3] and filt.rng.bit_generator.state == before[4]
    np.testing.assert_array_equal(filt.m, before[0])
    np.testing.assert_array_equal(filt.P, before[1])
    np.testing.assert_array_equal(filt.logw, before[2])
    far = filt.step([1e6, -1e6, 1e9])               # far outside every region: clutter
    assert far.road_type == 0 and far.probabilities[0] == pytest.approx(1.0)
    np.testing.assert_array_equal(filt.m, before[0])


def test_fixed_lag_marginal_sums_the_weights_over_every_ancestral_line():
    rng = np.random.default_rng(8)
    means = np.array([[0.0, 0.0], [0.6, 0.0]])
    params = region_params(means, [np.eye(2) * 0.09] * 2, fixed_lag=5,
                           resampling_threshold=0.9)
    filt = RBMCDAFilter.from_params(params, n_particles=25, rng=np.random.default_rng(1))
    mixed = 0
    for k in range(120):
        res = filt.step(means[(k // 20) % 2] + rng.normal(0, 0.3, 2))
        if k < 5:
            assert res.smoothed is None
            continue
        step, marginal, best_line = res.smoothed
        # every particle's line traced back through the ancestors, independently of the ring
        lines = np.array([ancestral_line(filt._ancestry, i)[k - 5] for i in range(25)])
        expected = np.bincount(lines, weights=res.weights, minlength=3)
        assert step == k - 5
        np.testing.assert_allclose(marginal, expected, rtol=0, atol=1e-12)
        assert best_line == int(filt.best_history()[k - 5])
        mixed += np.sort(marginal)[-2] > 0.05          # the lines disagree: not a one-hot case
    assert mixed > 10
    tail = filt.fixed_lag()
    assert [s for s, _, _ in tail] == list(range(115, 120))
    assert [b for _, _, b in tail] == filt.best_history()[115:].tolist()
    lines = np.array([ancestral_line(filt._ancestry, i) for i in range(25)])
    for step, marginal, _ in tail:
        np.testing.assert_allclose(marginal, np.bincount(lines[:, step], weights=filt.weights,
                                                         minlength=3), rtol=0, atol=1e-12)
    bounded = RBMCDAFilter.from_params(params, n_particles=25, rng=np.random.default_rng(1),
                                       keep_history=False)
    with pytest.raises(RuntimeError):
        bounded.best_history()


def test_params_errors_name_the_key():
    base = region_params([[0.0, 0.0]], [np.eye(2)])
    for key, value in (('particles', 0), ('prior', 'weird'), ('vb_forgetting', 2.0),
                       ('region_means', [1.0]), ('region_covariances', [1, 0, 0, -1]),
                       ('clutter_probability', 'x')):
        with pytest.raises(ValueError, match=key):
            validate_params({**base, key: value})
    with pytest.raises(ValueError, match='unknown'):
        validate_params({**base, 'no_such_key': 1})


def test_cholesky_refuses_matrices_that_are_not_positive_definite():
    from road_classifier.linalg import cholesky_entries
    bad = [np.diag([-1.0, -1.0, 1.0]), np.diag([1.0, 1.0, 0.0]), np.diag([0.0, 1.0, 1.0]),
           np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])]
    with np.errstate(all='ignore'):
        for S in bad:
            with pytest.raises(np.linalg.LinAlgError):
                cholesky_entries(S[:, :, None])
    L, log_det = cholesky_entries(np.array([[4.0, 2.0], [2.0, 3.0]])[:, :, None])
    np.testing.assert_allclose([L[0][0][0], L[1][0][0], L[1][1][0]], [2.0, 1.0, math.sqrt(2.0)])
    assert log_det[0] == pytest.approx(math.log(8.0))


def test_clutter_watch_threshold_and_alarm():
    from road_classifier.intake import ClutterWatch
    rng = np.random.default_rng(12)
    watch = ClutterWatch(0.04)
    assert watch.threshold == pytest.approx(max(0.15, 0.04 + 6 * np.sqrt(0.04 * 0.96 / 200)))
    for _ in range(5000):                              # the model's own clutter rate: never an alarm
        watch.add(0 if rng.random() < 0.04 else 1)
    assert watch.alarm_steps == 0 and 0.0 < watch.fraction < 0.1
    for _ in range(199):                               # half the road unexplained
        watch.add(0 if rng.random() < 0.5 else 2)
    assert watch.alarm and watch.fraction > 0.35
    assert not ClutterWatch(0.02).alarm                # an empty window raises nothing


@pytest.mark.parametrize('order', ['previous', 'adapted'])
def test_evidence_of_one_type_without_clutter_is_the_kalman_filter_evidence(order):
    rng = np.random.default_rng(12)
    R = np.array([[0.02, 0.004], [0.004, 0.01]])
    params = region_params([[0.3, 0.5]], [R], clutter_probability=0.0, process_noise=1e-3,
                           initial_mean_variance=0.5, resampling_order=order,
                           resampling_threshold=1.0, noise_model='fixed')
    filt = RBMCDAFilter.from_params(params, n_particles=5, rng=np.random.default_rng(0))
    m, P, total = np.array([0.3, 0.5]), 0.5 * np.eye(2), 0.0
    for _ in range(100):
        y = rng.multivariate_normal([0.5, 0.3], R)
        res = filt.step(y)
        m, P, log_lik = kalman_step(m, P, R, 1e-3, y)
        total += log_lik
        assert res.step_log_likelihood == pytest.approx(log_lik, abs=1e-10)
        assert res.log_evidence == pytest.approx(total, abs=1e-9)
    assert filt.log_evidence == res.log_evidence and total > 50   # sharp: far from 0


@pytest.mark.parametrize('order', ['previous', 'adapted'])
def test_evidence_and_posteriors_match_exact_enumeration(order):
    """log p(y_1:k) and p(c_k | y_1:k) by enumerating all 3^6 association sequences, for both
    resampling orders (resampling on at every step: threshold 1)."""
    params = region_params([[0.0, 0.0], [1.0, 0.5]], [np.eye(2) * 0.3, np.eye(2) * 0.4],
                           resampling_order=order, resampling_threshold=1.0, noise_model='fixed',
                           **ENUMERATED)
    ys = np.array([[0.1, -0.2], [0.9, 0.6], [0.5, 0.2], [3.0, -2.5], [1.1, 0.4], [0.2, 0.1]])
    exact, log_evidence = exact_posteriors(params, ys, evidence=True)
    filt = RBMCDAFilter.from_params(params, n_particles=4000, rng=np.random.default_rng(3))
    results = [filt.step(y) for y in ys]
    np.testing.assert_allclose([r.log_evidence for r in results], log_evidence, rtol=0, atol=0.02)
    np.testing.assert_allclose(np.diff([0.0] + [r.log_evidence for r in results]),
                               [r.step_log_likelihood for r in results], rtol=0, atol=1e-12)
    assert np.max(np.abs(np.array([r.probabilities for r in results]) - exact)) < 0.02
    assert sum(r.resampled for r in results) >= 3
    assert abs(log_evidence[-1]) > 5            # sharp: the evidence is far from 0


def test_road_type_is_the_marginal_argmax_and_the_draw_is_kept():
    params = region_params([[0.0, 0.0], [0.5, 0.0]], [np.eye(2) * 0.09] * 2, prior='uniform')
    filt = RBMCDAFilter.from_params(params, n_particles=30, rng=np.random.default_rng(4))
    ys = np.random.default_rng(5).normal(0.25, 0.3, size=(80, 2))
    differ = 0
    for y in ys:
        res = filt.step(y)
        assert res.road_type == int(np.argmax(res.probabilities))
        assert res.best_particle_type == res.associations[int(np.argmax(res.weights))]
        differ += res.road_type != res.best_particle_type
    assert differ > 5              # overlapping regions: the draw often differs from the argmax


def _snapshot(filt):
    return (filt.m.copy(), filt.P.copy(), filt.logw.copy(), filt.weights.copy(), filt.k,
            filt.log_evidence, filt.ring.copy(), filt.rng.bit_generator.state,
            {k: v.copy() for k, v in filt.prior_state.items()},
            {k: v.copy() for k, v in filt.noise_state.items()}, len(filt._ancestry))


def _assert_same(a, b):
    for x, y in zip(a, b):
        if isinstance(x, dict) and x and isinstance(next(iter(x.values())), np.ndarray):
            assert x.keys() == y.keys()
            for key in x:
                np.testing.assert_array_equal(x[key], y[key])
        elif isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y


def test_a_numerical_failure_leaves_the_filter_exactly_as_before():
    """No clutter and a measurement so far away that every likelihood underflows: nothing can
    explain it. The step fails as a whole, is counted as filter_error, and the run goes on as
    if the measurement had never come."""
    from road_classifier.intake import Intake
    from road_classifier.rbmcda import FilterError
    params = region_params([[0.4, 0.4], [0.6, 0.6]], [np.eye(2) * 0.05] * 2,
                           clutter_probability=0.0, resampling_threshold=1.0)
    ys = np.random.default_rng(6).normal(0.5, 0.3, size=(30, 2))
    filt = RBMCDAFilter.from_params(params, n_particles=20, rng=np.random.default_rng(2))
    clean = RBMCDAFilter.from_params(params, n_particles=20, rng=np.random.default_rng(2))
    intake = Intake(filt)
    for k, y in enumerate(ys[:15]):
        intake.step(k, y)
        clean.step(y)
    before = _snapshot(filt)
    with pytest.raises(FilterError):
        filt.step([1e200, -1e200])
    _assert_same(_snapshot(filt), before)
    assert intake.step(100, [1e200, -1e200])[1] == 'filter_error'
    assert intake.rejected == {'stamp_backwards': 0, 'invalid_values': 0, 'filter_error': 1}
    _assert_same(_snapshot(filt), before)
    resampled = 0
    for k, y in enumerate(ys[15:]):
        a, b = intake.step(200 + k, y)[0], clean.step(y)
        np.testing.assert_array_equal(a.weights, b.weights)
        np.testing.assert_array_equal(a.ancestors, b.ancestors)
        assert a.log_evidence == b.log_evidence
        resampled += a.resampled
    assert resampled > 0


def test_a_failing_vb_update_after_the_draws_restores_everything(monkeypatch):
    from road_classifier.intake import Intake
    params = region_params([[0.2, 0.2], [0.8, 0.8]], [np.eye(2) * 0.01] * 2,
                           noise_model='vb-full', resampling_threshold=0.9)
    filt = RBMCDAFilter.from_params(params, n_particles=20, rng=np.random.default_rng(2))
    intake = Intake(filt)
    for k, y in enumerate(np.random.default_rng(6).normal(0.5, 0.3, size=(10, 2))):
        intake.step(k, y)
    before = _snapshot(filt)

    def cholesky_fails(*args, **kwargs):
        raise np.linalg.LinAlgError('covariance not positive definite')
    monkeypatch.setattr(filt.noise, 'update', cholesky_fails)
    assert intake.step(50, [0.3, 0.3])[1] == 'filter_error'
    _assert_same(_snapshot(filt), before)


def test_more_than_255_road_types_is_refused_at_start():
    means = np.linspace(0, 1, 300)[:, None]
    params = region_params(means, np.full((300, 1, 1), 1e-4))
    with pytest.raises(ValueError, match='300 road types, at most 255'):
        validate_params(params)
    validate_params(region_params(means[:255], np.full((255, 1, 1), 1e-4)))
