"""The friction-fusion core (friction_fusion.fusion): exactness, mixture, alignment, resync."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from friction_fusion.fusion import FusionParameters, FusionPipeline
from friction_fusion.fusion.alignment import StampAligner
from friction_fusion.fusion.mixture import (censored_mixture_quantile, mixture_cdf, mixture_moments, mixture_quantile,
                                           truncated_mixture_moments, truncated_mixture_quantile, truncated_moments)

MS = 1_000_000
# no innovation gate: the random drives below jump mu across 0.1-1.2 to test the filter itself
# evidence that cannot be wrong (no outlier, no changed surface, certain bounds): the plain Kalman
# filter and hard floors the references here compute; the robust update has tests of its own
# (test_evidence.py)
EXACT = dict(mu_outlier_probability=0.0, surface_change_probability=0.0, bound_outlier_probability=0.0)
PARAMS = FusionParameters(**EXACT, process_noise=(1e-3, 2e-3, 3e-3, 4e-3), innovation_gate=0.0)
# the hand-computed Kalman figures below start from one prior variance for every type (the
# defaults scale the prior std with mu, config/fusion.yaml); the filter's arithmetic is the same
FLAT_PRIOR = (0.1,) * 4
# the dense reference of the published lower quantile, per fusion parameter lower_quantile
QUANTILE = {'censored': censored_mixture_quantile, 'truncated': truncated_mixture_quantile}


def particle_set(stamp_ns, step, associations, ancestors=None, weights=None, run_id='run'):
    associations = np.asarray(associations)
    n = associations.size
    return {'stamp_ns': stamp_ns, 'run_id': run_id, 'step': step,
            'ancestors': np.arange(n) if ancestors is None else np.asarray(ancestors),
            'associations': associations,
            'weights': np.full(n, 1.0 / n) if weights is None else np.asarray(weights)}


def tyre(stamp_ns, mu=float('nan'), variance=float('nan'), valid=False, span=None):
    fields = {'stamp_ns': stamp_ns, 'mu': mu, 'mu_variance': variance, 'mu_valid': valid}
    if span is not None:
        fields['excitation_start_ns'], fields['excitation_end_ns'] = span
    return fields


def random_drive(rng, n_steps, n_particles, resample=False, spans=False):
    """Road steps every 50 ms with random associations, tyre messages every 10 ms, some valid
    (with ``spans``: each valid one with an excitation span of up to 2 s before its stamp)."""
    steps, tyres = [], []
    for k in range(n_steps):
        ancestors = (np.sort(rng.integers(0, n_particles, n_particles)) if resample and k and rng.random() < 0.3
                     else np.arange(n_particles))
        weights = rng.random(n_particles) + 0.01
        steps.append(particle_set(50 * MS * k, k, rng.integers(0, 5, n_particles), ancestors,
                                  weights / weights.sum()))
    for j in range(n_steps * 5):
        valid = rng.random() < 0.3
        stamp = 10 * MS * j + 3 * MS * (j % 2)
        span = None
        if spans:
            start = max(1, stamp - int(rng.uniform(0.0, 2.0) * 1e9))
            span = (start, start + int(rng.uniform(0.0, 1.0) * (stamp - start)))
        tyres.append(tyre(stamp, rng.uniform(0.1, 1.2), rng.uniform(0.001, 0.05), valid, span))
    return steps, tyres


def run_in_stamp_order(pipeline, steps, tyres):
    events = [(s['stamp_ns'], 0, s) for s in steps] + [(t['stamp_ns'], 1, t) for t in tyres]
    estimates = []
    for _, kind, fields in sorted(events, key=lambda e: (e[0], e[1])):
        estimates += pipeline.add_particles(fields) if kind == 0 else pipeline.add_tyre(fields)
    return estimates + pipeline.flush()


def reference_particle_filters(params, steps, tyres, delay_ns=0):
    """Plain per-particle loop: lineage, zero-order hold, attribution by excitation span over each
    particle's own list of past road types (a span over several types: the type held longest, by
    the mixture model of kalman.update_mixed_span), innovation gate and a scalar Kalman filter per type."""
    n = len(steps[0]['weights'])
    T = params.n_types
    m = [list(params.prior_mu) for _ in range(n)]
    P = [list(params.prior_mu_variance) for _ in range(n)]
    road = [0] * n
    history = [[] for _ in range(n)]     # road type of particle i at each step so far
    effective = []                       # effective stamps of the steps
    horizon_ns = params.attribution_horizon * 1e9
    gate = params.innovation_gate
    time = steps[0]['stamp_ns']
    valid = sorted((t for t in tyres if t['mu_valid']), key=lambda t: t['stamp_ns'])
    out = []

    def predict(to_ns):
        nonlocal time
        dt = (to_ns - time) / 1e9
        for i in range(n):
            for j in range(T):
                P[i][j] += params.process_noise[j] * dt
        time = to_ns

    index = 0
    for k, s in enumerate(steps):
        start = s['stamp_ns'] + delay_ns
        while k and index < len(valid) and valid[index]['stamp_ns'] < start:
            t = valid[index]
            index += 1
            predict(t['stamp_ns'])
            span_start, span_end = t.get('excitation_start_ns', 0), t.get('excitation_end_ns', 0)
            covering = None
            if span_start > 0 and horizon_ns > 0:
                if span_start < effective[-1] - horizon_ns or span_start < effective[0]:
                    continue
                first = max(h for h, e in enumerate(effective) if e <= span_start)
                last = max(h for h, e in enumerate(effective) if e <= span_end)
                covering = range(first, last + 1)
            if covering is not None:     # each covering step's time inside the span
                ends = [min(effective[h + 1] if h + 1 < len(effective) else span_end, span_end)
                        for h in covering]
                durations = [max(e - max(effective[h], span_start), 0) for h, e in zip(covering, ends)]
                durations = durations if sum(durations) > 0 else [1] * len(durations)
            for i in range(n):
                if covering is None:
                    shares = {road[i]: 1.0}
                else:
                    time_on = {}
                    for h, d in zip(covering, durations):
                        time_on[history[i][h]] = time_on.get(history[i][h], 0) + d
                    shares = {c: d / sum(durations) for c, d in time_on.items()}
                if shares.get(0, 0.0) > 0:
                    continue                 # (partly) no road type: skipped
                # the type held longest, the first on a tie; mixture model y = mu_J + v, J ~ shares
                j = max(sorted(shares), key=lambda c: shares[c]) - 1
                s_j = shares[j + 1]
                mean = sum(f * m[i][c - 1] for c, f in shares.items())
                var_y = t['mu_variance'] + sum(f * (P[i][c - 1] + (m[i][c - 1] - mean) ** 2)
                                               for c, f in shares.items())
                if gate > 0 and abs(t['mu'] - mean) > gate * var_y ** 0.5:
                    continue
                K = s_j * P[i][j] / var_y
                m[i][j] += K * (t['mu'] - mean)
                P[i][j] = (1 - K * s_j) * P[i][j]
        while k == 0 and index < len(valid) and valid[index]['stamp_ns'] < start:
            index += 1  # before the first road step: no association, dropped
        predict(s['stamp_ns'])
        a = s['ancestors']
        m = [list(m[a[i]]) for i in range(n)]
        P = [list(P[a[i]]) for i in range(n)]
        road = [int(s['associations'][i]) or road[a[i]] for i in range(n)]
        history = [history[a[i]] + [road[i]] for i in range(n)]
        effective.append(start)
        out.append((np.array(m), np.array(P), np.array(road)))
    return out


def test_one_particle_known_associations_is_an_exact_kalman_filter_per_type():
    rng = np.random.default_rng(1)
    steps, tyres = random_drive(rng, 200, 1)
    estimates = run_in_stamp_order(FusionPipeline(PARAMS), steps, tyres)
    reference = reference_particle_filters(PARAMS, steps, tyres)
    assert len(estimates) == len(steps)
    for estimate, (m, P, road) in zip(estimates, reference):
        # the outputs are the moments of each Gaussian truncated at 0 (friction is not negative)
        mean, variance = truncated_moments(m[0], P[0], np.zeros_like(m[0]))
        np.testing.assert_allclose(estimate['type_mu'], mean, rtol=0, atol=1e-12)
        np.testing.assert_allclose(estimate['type_mu_variance'], variance, rtol=0, atol=1e-12)
        assert estimate['road_type'] == road[0]
    # the drive really moved every type away from its prior
    assert np.all(np.abs(estimates[-1]['type_mu'] - np.array(PARAMS.prior_mu)) > 0.05)


def test_vectorised_particles_with_resampling_match_a_per_particle_loop():
    rng = np.random.default_rng(2)
    steps, tyres = random_drive(rng, 150, 30, resample=True)
    pipeline = FusionPipeline(PARAMS)
    estimates = run_in_stamp_order(pipeline, steps, tyres)
    reference = reference_particle_filters(PARAMS, steps, tyres)
    for s, estimate, (m, P, road) in zip(steps, estimates, reference):
        mean, variance = truncated_mixture_moments(s['weights'], m, P, np.zeros_like(m))
        np.testing.assert_allclose(estimate['type_mu'], mean, rtol=0, atol=1e-12)
        np.testing.assert_allclose(estimate['type_mu_variance'], variance, rtol=0, atol=1e-12)
        # road type: argmax of the marginal posterior; mu: the mixture of each particle's own type
        posterior = np.bincount(road, weights=s['weights'], minlength=PARAMS.n_types + 1)
        assert estimate['road_type'] == int(np.argmax(posterior))
        if estimate['road_type']:
            conservative = int(np.argmin(estimate['type_mu_lower_quantile']))
            own = np.where(road > 0, road - 1, conservative)
            rows = np.arange(road.size)
            own_mean, own_var = truncated_mixture_moments(s['weights'], m[rows, own][:, None], P[rows, own][:, None],
                                                          np.zeros((road.size, 1)))
            assert estimate['mu'] == pytest.approx(own_mean[0], abs=1e-12)
            assert estimate['mu_variance'] == pytest.approx(own_var[0], abs=1e-12)
            best = int(np.argmax(s['weights']))
            assert estimate['mu_best_particle'] == pytest.approx(
                truncated_moments(m[best, own[best]], P[best, own[best]], 0.0)[0], abs=1e-12)
    np.testing.assert_allclose(pipeline.fusion.m, reference[-1][0], rtol=0, atol=1e-12)


@pytest.mark.parametrize('horizon, gate', [(1.0, 0.0), (5.0, 2.0), (0.0, 0.0)])
def test_attribution_by_span_and_gate_match_a_per_particle_loop(horizon, gate):
    """Random spans over resampled particles: the ring (wrapping at 1 s, growing at 5 s) and the
    gate equal a plain loop over each particle's own list of road types; horizon 0 = stamp rule."""
    rng = np.random.default_rng(12)
    steps, tyres = random_drive(rng, 200, 20, resample=True, spans=True)
    params = FusionParameters(**EXACT, process_noise=(1e-3, 2e-3, 3e-3, 4e-3), attribution_horizon=horizon,
                              innovation_gate=gate)
    pipeline = FusionPipeline(params)
    estimates = run_in_stamp_order(pipeline, steps, tyres)
    reference = reference_particle_filters(params, steps, tyres)
    if horizon == 0.0:
        reference = reference_particle_filters(PARAMS, steps, [{k: v for k, v in t.items()
                                                                if not k.startswith('excitation')}
                                                               for t in tyres])
    for s, estimate, (m, P, _) in zip(steps, estimates, reference):
        mean, variance = truncated_mixture_moments(s['weights'], m, P, np.zeros_like(m))
        np.testing.assert_allclose(estimate['type_mu'], mean, rtol=0, atol=1e-12)
        np.testing.assert_allclose(estimate['type_mu_variance'], variance, rtol=0, atol=1e-12)
    counters = pipeline.counters()
    if horizon == 1.0:
        assert counters['mu_dropped_outside_horizon'] > 0 and pipeline.fusion.history.capacity == 64
    if horizon == 5.0:
        assert counters['particle_gated'] > 0 and pipeline.fusion.history.capacity == 128
    if horizon:
        assert counters['mu_skipped_type_change'] > 0 and counters['particle_skips_type_change'] > 0
    else:
        assert counters['mu_skipped_type_change'] == counters['mu_dropped_outside_horizon'] == 0


def three_particle_drive():
    """Steps every 50 ms. Particle 0: dry, wet from step 10 (clutter at 12), snow from 25.
    Particle 1: dry throughout. Particle 2: ice until step 20, where it is resampled from
    particle 0 (ancestors [0, 1, 0]) and inherits its past."""
    steps = []
    for k in range(40):
        p0 = 1 if k < 10 else 2 if k < 25 else 3
        p0 = 0 if k == 12 else p0
        ancestors = [0, 1, 0] if k == 20 else [0, 1, 2]
        steps.append(particle_set(50 * MS * k, k, [p0, 1, 4 if k < 20 else p0], ancestors))
    return steps


def test_mu_goes_to_the_road_type_of_its_excitation_span():
    params = FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, process_noise=(0.0,) * 4, innovation_gate=0.0)
    pipeline = FusionPipeline(params)
    tyres = [tyre(10 * MS * j) for j in range(200)]
    tyres += [tyre(1200 * MS, 0.9, 0.01, True, (200 * MS, 700 * MS)),    # across dry -> wet (step 10)
              tyre(1400 * MS, 0.55, 0.01, True, (600 * MS, 900 * MS)),   # within wet, stamped on snow
              tyre(1500 * MS, 0.25, 0.01, True)]                         # no span: type at the stamp
    estimates = run_in_stamp_order(pipeline, three_particle_drive(), tyres)
    m, P = pipeline.fusion.m, pipeline.fusion.P
    dry, P_dry = 1.0, 0.1
    for value in (0.9, 0.55, 0.25):                                        # particle 1 is dry for all three
        dry += P_dry / (P_dry + 0.01) * (value - dry)
        P_dry = P_dry * 0.01 / (P_dry + 0.01)
    assert m[1, 0] == pytest.approx(dry, abs=1e-12)
    # straddling the change: particles 0 and 2 (same past) were dry for 300 of its 500 ms, wet for
    # 200: dry is updated under y = mu_J + v, J dry with 0.6, wet with 0.4 (kalman.update_mixed_span)
    mean = 0.6 * 1.0 + 0.4 * 0.7
    var_y = 0.01 + 0.6 * (0.1 + (1.0 - mean) ** 2) + 0.4 * (0.1 + (0.7 - mean) ** 2)
    gain = 0.6 * 0.1 / var_y
    for i in (0, 2):
        assert m[i, 0] == pytest.approx(1.0 + gain * (0.9 - mean), abs=1e-12)
        assert P[i, 0] == pytest.approx(0.1 - gain * 0.6 * 0.1, abs=1e-12)
    # the span is expected to read 0.88, so 0.9 puts dry slightly above its prior (a full-weight
    # update, as if the span were all dry, would have pulled it to 0.909), with a wider variance
    assert 1.0 < m[0, 0] < 1.01 and P[0, 0] > 0.1 * 0.01 / 0.11
    # within wet: particles 0 and 2 update wet, not snow, their type at the message stamp
    wet = 0.7 + 0.1 / 0.11 * (0.55 - 0.7)
    assert m[0, 1] == pytest.approx(wet, abs=1e-12) and m[2, 1] == pytest.approx(wet, abs=1e-12)
    # without a span the stamp rule: snow for particles 0 and 2, dry for particle 1
    snow = 0.3 + 0.1 / 0.11 * (0.25 - 0.3)
    assert m[0, 2] == pytest.approx(snow, abs=1e-12) and m[2, 2] == pytest.approx(snow, abs=1e-12)
    assert m[1, 2] == 0.3 and m[1, 1] == 0.7 and np.all(m[:, 3] == 0.1)
    counters = pipeline.counters()
    assert counters['mu_fused'] == 3 and estimates[-1]['mu_measurements_fused'] == 3
    assert counters['mu_mixed_span'] == 1 and counters['particle_mixed_span'] == 2
    assert counters['mu_skipped_type_change'] == counters['particle_skips_type_change'] == 0
    assert counters['mu_dropped_outside_horizon'] == counters['mu_gated'] == 0


def test_mixed_span_update_has_the_moments_of_its_model_and_is_kalman_for_one_type():
    """kalman.update_mixed_span: its E[y], Var[y] and Cov[mu_c, y] are those of y = mu_J + v,
    J ~ shares (seeded Monte Carlo of the model, 2e6 draws), and with one type it is
    kalman.update to the last bit."""
    from friction_fusion.fusion import kalman
    m0 = np.array([[1.05, 0.62, 0.3, 0.1]])
    P0 = np.array([[0.004, 0.05, 0.0144, 0.0016]])
    shares = np.array([[0.25, 0.7, 0.05, 0.0]])
    y, r = 0.66, 0.003
    m, P = m0.copy(), P0.copy()
    columns, gated, _, _ = kalman.update_mixed_span(m, P, shares, y, r)
    assert columns.tolist() == [1] and gated == 0
    rng = np.random.default_rng(3)
    n = 2_000_000
    mu = m0[0] + np.sqrt(P0[0]) * rng.standard_normal((n, 4))
    surface = rng.choice(4, size=n, p=shares[0])
    draws = mu[np.arange(n), surface] + np.sqrt(r) * rng.standard_normal(n)
    mean, var = draws.mean(), draws.var()
    cov = np.mean((mu[:, 1] - m0[0, 1]) * (draws - mean))
    gain = cov / var
    assert m[0, 1] == pytest.approx(m0[0, 1] + gain * (y - mean), abs=2e-3)
    assert P[0, 1] == pytest.approx(P0[0, 1] - gain * cov, rel=1e-2)
    assert np.array_equal(np.delete(m, 1, axis=1), np.delete(m0, 1, axis=1))   # the others unchanged
    # one type: bit for bit the plain Kalman update (so spans on one type fuse as before)
    rng = np.random.default_rng(4)
    m1, P1 = rng.uniform(0.1, 1.2, (50, 4)), rng.uniform(0.001, 0.1, (50, 4))
    c = rng.integers(0, 4, 50)
    m2, P2 = m1.copy(), P1.copy()
    kalman.update(m1, P1, c, 0.7, 0.004)
    kalman.update_mixed_span(m2, P2, np.eye(4)[c], 0.7, 0.004)
    assert np.array_equal(m1, m2) and np.array_equal(P1, P2)
    # a far-off type under a fifth of the span: the gain drops, the variance stays wider
    m3, P3 = m0.copy(), P0.copy()
    kalman.update_mixed_span(m3, P3, np.array([[0.2, 0.8, 0.0, 0.0]]), y, r)
    m4, P4 = m0.copy(), P0.copy()
    kalman.update(m4, P4, np.array([1]), y, r)
    assert P4[0, 1] < P3[0, 1] < P0[0, 1]


def test_span_shares_are_the_time_on_each_type():
    from friction_fusion.fusion.history import RoadTypeHistory
    history = RoadTypeHistory(2, 10 * 1_000 * MS)
    for k, types in enumerate([(1, 2), (1, 2), (2, 0), (2, 3), (2, 3)]):
        history.append(100 * MS * k, np.array(types))
    # [50, 350] ms: steps at 0 (50 ms of it), 100, 200 (100 ms each), 300 (50 ms)
    shares = history.span_shares(50 * MS, 350 * MS, 3)
    np.testing.assert_allclose(shares, [[0.0, 150 / 300, 150 / 300, 0.0],
                                        [100 / 300, 0.0, 150 / 300, 50 / 300]], rtol=0, atol=1e-15)
    # a zero-length span is its one step; before the history: None
    np.testing.assert_array_equal(history.span_shares(420 * MS, 420 * MS, 3), [[0, 0, 1, 0], [0, 0, 0, 1]])
    assert history.span_shares(-1, 50 * MS, 3) is None


def test_spans_before_the_history_or_the_horizon_are_dropped():
    params = FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, process_noise=(0.0,) * 4, attribution_horizon=1.0)
    pipeline = FusionPipeline(params)
    steps = [particle_set(100 * MS + 50 * MS * k, k, [2]) for k in range(60)]
    tyres = [tyre(10 * MS * j) for j in range(320)]
    tyres += [tyre(500 * MS, 0.6, 0.01, True, (50 * MS, 400 * MS)),      # begins before the first step
              tyre(2900 * MS, 0.6, 0.01, True, (1850 * MS, 2000 * MS)),  # 1.05 s before the latest step
              tyre(2900 * MS, 0.6, 0.01, True, (1950 * MS, 2000 * MS))]  # within the horizon: fused
    run_in_stamp_order(pipeline, steps, tyres)
    counters = pipeline.counters()
    assert counters['mu_dropped_outside_horizon'] == 2 and counters['mu_fused'] == 1
    with pytest.raises(ValueError, match='excitation span'):
        pipeline.add_tyre(tyre(3100 * MS, 0.6, 0.01, True, (3000 * MS, 3200 * MS)))   # ends after its stamp


def test_the_history_grows_to_the_horizon_and_survives_a_resync():
    params = FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, process_noise=(0.0,) * 4)                # 20 s horizon
    pipeline = FusionPipeline(params)
    steps = [particle_set(50 * MS * k, k, [1 if k < 100 else 4]) for k in range(500)]   # ice from 5 s
    tyres = [tyre(10 * MS * j) for j in range(2500)]
    tyres += [tyre(24_000 * MS, 1.1, 0.01, True, (4100 * MS, 4800 * MS))]   # dry, 19.9 s before: fused
    run_in_stamp_order(pipeline, steps, tyres)
    assert pipeline.fusion.history.capacity == 512 and pipeline.fusion.m[0, 0] != 1.0
    assert pipeline.fusion.m[0, 3] == 0.1
    # a new run re-initialises the mirror: its particles have no past before the resync
    pipeline.add_particles(particle_set(25_000 * MS, 0, [4], run_id='other'))
    pipeline.add_tyre(tyre(25_100 * MS, 0.1, 0.01, True, (24_500 * MS, 24_900 * MS)))
    pipeline.add_particles(particle_set(25_200 * MS, 1, [4], run_id='other'))
    pipeline.add_tyre(tyre(25_200 * MS))
    assert pipeline.counters()['mu_dropped_outside_horizon'] == 1


def test_innovation_gate_stops_an_outlier_but_not_the_first_measurement():
    def final_dry(gate, values):
        pipeline = FusionPipeline(FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, process_noise=(0.0,) * 4, innovation_gate=gate))
        steps = [particle_set(50 * MS * k, k, [1]) for k in range(10)]
        tyres = [tyre(10 * MS * j) for j in range(50)]
        tyres += [tyre((100 + 50 * i) * MS, value, 0.001, True) for i, value in enumerate(values)]
        run_in_stamp_order(pipeline, steps, tyres)
        return pipeline.fusion.m[0, 0], pipeline.counters()
    # the first value, 0.88 from the prior 1.0, is inside 5 sqrt(0.1 + 0.001) = 1.59: fused
    first, counters = final_dry(5.0, [0.12])
    assert first == pytest.approx(1.0 + 0.1 / 0.101 * (0.12 - 1.0), abs=1e-12) and counters['mu_gated'] == 0
    # converged on 1.2, a cross-surface 0.12 is 24 sigma off: gated, the estimate keeps 1.2
    gated, counters = final_dry(5.0, [1.2, 0.12])
    assert gated == pytest.approx(1.0 + 0.1 / 0.101 * 0.2, abs=1e-12)
    assert counters['mu_gated'] == counters['particle_gated'] == 1 and counters['mu_fused'] == 1
    # a value within the gate passes, and gate 0 lets the outlier through
    near, counters = final_dry(5.0, [1.2, 1.25])
    assert near > gated and counters['mu_gated'] == 0 and counters['mu_fused'] == 2
    ungated, counters = final_dry(0.0, [1.2, 0.12])
    assert ungated < 0.7 and counters['mu_gated'] == 0


def test_mixture_moments_and_quantile_against_hand_computed_values():
    w = np.array([0.25, 0.75])
    m = np.array([[1.0], [2.0]])
    P = np.array([[0.1], [0.2]])
    mean, variance = mixture_moments(w, m, P)
    assert mean[0] == pytest.approx(1.75, abs=1e-15)
    # 0.25 (0.1 + 0.75^2) + 0.75 (0.2 + 0.25^2)
    assert variance[0] == pytest.approx(0.3625, abs=1e-15)
    q = mixture_quantile(0.05, w, m, P)
    assert mixture_cdf(q, w, m, np.sqrt(P))[0] == pytest.approx(0.05, abs=1e-9)
    # hand check: 0.25 Phi((q-1)/sqrt(.1)) + 0.75 Phi((q-2)/sqrt(.2)) = 0.05
    cdf = 0.25 * norm.cdf((q[0] - 1) / np.sqrt(0.1)) + 0.75 * norm.cdf((q[0] - 2) / np.sqrt(0.2))
    assert cdf == pytest.approx(0.05, abs=1e-9)
    z = 1.6448536269514729
    assert 1.0 - z * np.sqrt(0.1) < q[0] < 2.0 - z * np.sqrt(0.2)  # between the component quantiles
    # one component: the Gaussian quantile; several mixtures at once
    q1 = mixture_quantile(0.05, np.array([1.0]), np.array([[0.8, 0.2]]), np.array([[0.04, 0.01]]))
    np.testing.assert_allclose(q1, [0.8 - 1.6448536269514729 * 0.2, 0.2 - 1.6448536269514729 * 0.1], atol=1e-9)
    # zero-weight components do not count
    q0 = mixture_quantile(0.05, np.array([1.0, 0.0]), np.array([[0.8], [-5.0]]), np.array([[0.04], [1.0]]))
    assert q0[0] == pytest.approx(0.8 - 1.6448536269514729 * 0.2, abs=1e-9)
    with pytest.raises(ValueError):
        mixture_quantile(1.5, w, m, P)


def test_estimate_fields_and_quantiles_are_consistent():
    rng = np.random.default_rng(3)
    steps, tyres = random_drive(rng, 60, 20, resample=True)
    estimates = run_in_stamp_order(FusionPipeline(PARAMS), steps, tyres)
    last = estimates[-1]
    assert last['type_names'] == list(PARAMS.type_names)
    assert last['quantile_level'] == 0.05
    # the road under the car mixes every particle's own type: its mean lies within the type means
    # it mixes, its quantile below its mean and at or above 0
    assert last['road_type'] >= 1
    assert min(last['type_mu']) - 1e-12 <= last['mu'] <= max(last['type_mu']) + 1e-12
    assert 0.0 <= last['mu_lower_quantile'] < last['mu']
    assert np.all(last['type_mu_lower_quantile'] < last['type_mu'])
    assert np.all(last['type_mu_lower_quantile'] >= 0.0)
    assert last['mu_measurements_fused'] == sum(t['mu_valid'] for t in tyres if t['stamp_ns'] < steps[-1]['stamp_ns'])
    assert all(e['synchronized'] for e in estimates)


def test_zero_order_hold_and_clutter_keep_the_last_road_type():
    params = FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, process_noise=(0.0,) * 4)
    pipeline = FusionPipeline(params)
    # before any road step: dropped
    assert pipeline.add_tyre(tyre(0, 0.5, 0.01, True)) == []
    assert pipeline.add_particles(particle_set(10 * MS, 0, [2])) == []   # waits for the tyre stream
    (e0,) = pipeline.add_tyre(tyre(10 * MS, 0.5, 0.01, True))             # stamp == s_0 -> step 0 (wet)
    # nothing fused yet: the wet prior N(0.7, 0.1) truncated at 0
    assert e0['road_type'] == 2 and e0['type_mu'][1] == pytest.approx(truncated_moments(0.7, 0.1, 0.0)[0])
    assert pipeline.fusion.dropped == 1
    (e1,) = pipeline.add_particles(particle_set(60 * MS, 1, [0])) + pipeline.add_tyre(tyre(60 * MS))
    expected = 0.7 + 0.1 / 0.11 * (0.5 - 0.7)
    assert pipeline.fusion.m[0, 1] == pytest.approx(expected, abs=1e-12)
    assert e1['type_mu'][1] == pytest.approx(truncated_moments(expected, 0.1 * 0.01 / 0.11, 0.0)[0], abs=1e-12)
    assert e1['road_type'] == 2                                            # clutter keeps wet
    pipeline.add_tyre(tyre(70 * MS, 0.4, 0.01, True))                      # clutter step -> still wet
    (e2,) = pipeline.add_particles(particle_set(110 * MS, 2, [4])) + pipeline.add_tyre(tyre(110 * MS))
    ice_prior = truncated_moments(0.1, 0.1, 0.0)[0]
    assert e2['type_mu'][1] < expected and e2['type_mu'][3] == pytest.approx(ice_prior)
    assert e2['road_type'] == 4 and e2['mu'] == pytest.approx(ice_prior)


def test_road_sensor_delay_shifts_the_association():
    def final_wet_and_ice(delay):
        pipeline = FusionPipeline(FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, road_sensor_delay=delay, process_noise=(0.0,) * 4))
        steps = [particle_set(0, 0, [2]), particle_set(50 * MS, 1, [4]), particle_set(100 * MS, 2, [4])]
        tyres = [tyre(10 * MS * j) for j in range(20)] + [tyre(60 * MS, 0.3, 0.01, True)]
        run_in_stamp_order(pipeline, steps, tyres)
        return pipeline.fusion.m[0, [1, 3]]
    wet, ice = final_wet_and_ice(0.0)
    assert wet == 0.7 and ice != 0.1          # 60 ms is on step 1 (ice)
    wet, ice = final_wet_and_ice(0.02)
    assert wet != 0.7 and ice == 0.1          # ice applies only from 70 ms: still wet


def test_live_arrival_order_gives_exactly_the_offline_result():
    rng = np.random.default_rng(4)
    steps, tyres = random_drive(rng, 120, 25, resample=True)
    offline = run_in_stamp_order(FusionPipeline(PARAMS), steps, tyres)
    # live: each stream in its own order, but the classifier lags the tyres by a random delay
    live = FusionPipeline(PARAMS)
    arrivals = [(t['stamp_ns'] + rng.integers(0, 5 * MS), 1, t) for t in tyres]
    arrivals += [(s['stamp_ns'] + rng.integers(0, 200 * MS), 0, s) for s in steps]
    arrivals.sort(key=lambda a: a[0])
    # each topic stays in order (one publisher, reliable): re-sort within topics
    by_topic = {0: iter(sorted([a for a in arrivals if a[1] == 0], key=lambda a: a[2]['stamp_ns'])),
                1: iter(sorted([a for a in arrivals if a[1] == 1], key=lambda a: a[2]['stamp_ns']))}
    estimates = []
    for _, kind, _ in arrivals:
        fields = next(by_topic[kind])[2]
        estimates += live.add_particles(fields) if kind == 0 else live.add_tyre(fields)
    estimates += live.flush()
    assert len(estimates) == len(offline)
    for a, b in zip(estimates, offline):
        for key in ('type_mu', 'type_mu_variance', 'type_mu_lower_quantile'):
            np.testing.assert_array_equal(a[key], b[key])
        assert a['road_type'] == b['road_type'] and a['stamp_ns'] == b['stamp_ns']


def test_new_run_or_step_gap_resynchronises_keeping_the_type_mixture():
    pipeline = FusionPipeline(PARAMS)
    rng = np.random.default_rng(5)
    steps, tyres = random_drive(rng, 40, 10)
    before = run_in_stamp_order(pipeline, steps, tyres)[-1]
    # a new classifier run with a different particle count
    restart = particle_set(steps[-1]['stamp_ns'], 0, np.ones(7, dtype=int), run_id='run2')
    (e,) = pipeline.add_particles(restart) + pipeline.flush()
    assert e['synchronized'] is False and pipeline.fusion.resyncs == 1
    # the new particles start from the type mixture's Gaussian moments, truncated at the lowest
    # floor all particles agreed on: the reported mixture is kept up to that moment matching
    np.testing.assert_allclose(e['type_mu'], before['type_mu'], atol=2e-3)
    np.testing.assert_allclose(e['type_mu_variance'], before['type_mu_variance'], atol=2e-3)
    assert pipeline.fusion.m.shape == (7, 4)
    (e,) = pipeline.add_particles(particle_set(restart['stamp_ns'] + 50 * MS, 1, np.ones(7, dtype=int),
                                               run_id='run2')) + pipeline.flush()
    assert e['synchronized'] is True
    (e,) = pipeline.add_particles(particle_set(restart['stamp_ns'] + 150 * MS, 3, np.ones(7, dtype=int),
                                               run_id='run2')) + pipeline.flush()
    assert e['synchronized'] is False and pipeline.fusion.resyncs == 2
    assert pipeline.counters()['forced_steps'] == 2  # the two steps beyond the tyre stream


def test_malformed_inputs_are_refused_without_state_change():
    pipeline = FusionPipeline(PARAMS)
    pipeline.add_particles(particle_set(0, 0, [1, 2]))
    pipeline.add_tyre(tyre(MS))
    state = pipeline.fusion.m.copy()
    bad = [particle_set(50 * MS, 1, [1, 9]), particle_set(50 * MS, 1, [1, 2], weights=[np.nan, 1.0]),
           particle_set(50 * MS, 1, [1, 2], ancestors=[0]), particle_set(50 * MS, 1, [], weights=[]),
           particle_set(50 * MS, 1, [1, 2], weights=[0.0, 0.0]), {'stamp_ns': 1}]
    for fields in bad:
        with pytest.raises(ValueError):
            pipeline.add_particles(fields)
    with pytest.raises(ValueError):
        pipeline.add_tyre(tyre(2 * MS, np.nan, 0.01, True))
    with pytest.raises(ValueError):
        pipeline.add_tyre(tyre(2 * MS, 0.5, -1.0, True))
    np.testing.assert_array_equal(pipeline.fusion.m, state)
    assert pipeline.rejected == {'particles_malformed': 6, 'tyre_bad_values': 2}
    assert pipeline.step_count == 1


def test_aligner_buffer_overflow_and_late_tyres_are_counted():
    aligner = StampAligner(0, max_buffered=3)
    aligner.add_step(0, 'a')
    aligner.add_tyre(0, None)
    assert [k for k, _ in aligner.pop_ready()] == ['step']
    for j in range(5):
        aligner.add_tyre(10 + j, j)
    events = aligner.pop_ready()
    assert events == [('tyre', 0), ('tyre', 1)] and aligner.overflow_tyres == 2
    aligner.add_step(20, 'b')
    aligner.add_tyre(20, None)
    assert [p for _, p in aligner.pop_ready()] == [2, 3, 4, 'b']
    aligner.add_tyre(5, 'late')
    assert aligner.late_tyres == 1


@pytest.mark.parametrize('changes', [
    {'prior_mu': (1.0, 0.5)}, {'prior_mu_variance': (0.1, 0.0, 0.1, 0.1)}, {'quantile_level': 0.7},
    {'process_noise': (-1.0, 0, 0, 0)}, {'road_sensor_delay': -0.1}, {'tyre_wait_timeout': 0.0},
    {'type_names': ()}, {'bogus': 1}, {'max_buffered_tyre': 0}, {'prior_mu': (1.0, float('nan'), 0.3, 0.1)},
    {'attribution_horizon': -1.0}, {'innovation_gate': float('nan')}, {'innovation_gate': 101.0},
])
def test_invalid_parameters_are_refused_with_the_name(changes):
    with pytest.raises(ValueError, match=next(iter(changes)) if 'bogus' not in changes else 'bogus'):
        FusionParameters.from_dict(changes)


def test_mixture_quantile_brackets_the_level_on_random_mixtures():
    """The CDF crosses the level at the returned point, also for narrow, well-separated components."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        n = int(rng.integers(1, 150))
        w = rng.random(n) * (rng.random(n) > 0.3)
        w[0] += 1e-3
        w /= w.sum()
        m = rng.normal(0.7, rng.uniform(0.001, 0.5), (n, 4))
        P = rng.uniform(1e-6, 0.1, (n, 4)) ** rng.uniform(1, 2)
        level = rng.uniform(0.001, 0.49)
        q = mixture_quantile(level, w, m, P)
        sd = np.sqrt(P)
        assert np.all(mixture_cdf(q - 1e-8, w, m, sd) <= level + 1e-9)
        assert np.all(mixture_cdf(q + 1e-8, w, m, sd) >= level - 1e-9)
    # the case that made plain Newton cycle: a narrow heavy component among broad ones
    w = np.array([0.117, 0.122, 0.047, 0.202, 0.009, 0.187, 0.004, 0.121, 0.173, 0.017])
    w /= w.sum()
    m = np.array([0.553, 1.054, 0.866, 0.859, 0.217, 1.040, 0.965, 0.970, 0.887, 0.628])[:, None]
    sd = np.array([0.136, 0.092, 0.035, 0.057, 0.040, 0.069, 0.060, 0.107, 0.0104, 0.136])[:, None]
    q = mixture_quantile(0.455, w, m, sd ** 2)
    assert mixture_cdf(q, w, m, sd)[0] == pytest.approx(0.455, abs=1e-9)


def test_a_bag_replayed_again_starts_a_new_timeline():
    """Stamps jumping back (same drive replayed into running nodes, new classifier run): the old
    timeline is finished, the clocks restart, every measurement is fused on its own step."""
    rng = np.random.default_rng(9)
    steps, tyres = random_drive(rng, 40, 8)
    pipeline = FusionPipeline(PARAMS)
    first = run_in_stamp_order(pipeline, steps, tyres[:-3])   # the old timeline ends mid-step
    again = [dict(s, run_id='run2') for s in steps]
    fused_before = pipeline.fusion.fused
    second = []
    for s in again[:5]:   # the classifier's first steps reach the node before any tyre message
        second += pipeline.add_particles(s)
    assert second == [] and pipeline.counters()['time_jumps'] == 1
    # the old timeline's buffered measurements were applied on its last step, none lost
    assert pipeline.fusion.fused == sum(t['mu_valid'] for t in tyres[:-3])
    second += run_in_stamp_order(pipeline, again[5:], tyres)
    assert len(first) == len(second) == 40
    assert [e['stamp_ns'] for e in second] == [s['stamp_ns'] for s in steps]
    counters = pipeline.counters()
    assert counters['late_tyres'] == 0 and counters['resyncs'] == 1
    assert pipeline.fusion.fused - fused_before == sum(t['mu_valid'] for t in tyres
                                                       if t['stamp_ns'] < steps[-1]['stamp_ns'])
    assert not second[0]['synchronized'] and second[1]['synchronized']
    # no prediction across the jump: at most one step's (50 ms) random walk since the old timeline's end
    growth = second[0]['type_mu_variance'] - first[-1]['type_mu_variance']
    assert np.all(growth <= 0.05 * np.array(PARAMS.process_noise) + 1e-15)


def test_the_default_parameter_file_section_builds_the_core_parameters():
    import yaml

    from friction_fusion.fusion.params import node_section
    from friction_fusion.offline.pipeline import package_config
    document = yaml.safe_load(package_config('friction_fusion', 'fusion.yaml').read_text())
    params = FusionParameters.from_dict(node_section(document, 'fusion_node'))   # queue_depth ignored
    assert params == FusionParameters()


def test_a_road_only_clutter_explains_becomes_unknown_and_teaches_no_type():
    """Two particles: 0 sees wet, then 40 steps (2 s) of nothing but clutter, then wet again;
    particle 1 sees wet throughout. After unknown_road_after (1 s) of clutter particle 0's road is
    unknown: as best particle it reports road_type 0 with the most conservative type's figures,
    and a valid μ excited on that road goes to no type of particle 0 (particle 1 takes it)."""
    params = FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, process_noise=(0.0,) * 4)
    assert params.unknown_road_after == 1.0
    pipeline = FusionPipeline(params)
    steps, tyres = [], []
    for k in range(60):
        clutter = 10 <= k < 50
        steps.append(particle_set(50 * MS * k, k, [0 if clutter else 2, 2], weights=[0.9, 0.1]))
    for j in range(300):
        tyres.append(tyre(10 * MS * j))
    # excited in the first second of the clutter run (0.6-0.9 s), published once the road is
    # known to be unknown: it must not teach particle 0's wet either
    tyres[200] = tyre(2000 * MS, 0.40, 0.01, True, (600 * MS, 900 * MS))
    # excited from 1.8 s to 2.2 s (clutter steps 36-44, particle 0's road unknown since 1.5 s)
    tyres[240] = tyre(2400 * MS, 0.35, 0.01, True, (1800 * MS, 2200 * MS))
    estimates = run_in_stamp_order(pipeline, steps, tyres)
    by_step = {e['stamp_ns'] // (50 * MS): e for e in estimates}
    assert by_step[5]['road_type'] == 2 and by_step[5]['mu'] == pytest.approx(truncated_moments(0.7, 0.1, 0.0)[0])
    # clutter for less than a second from the first of them: still wet
    assert all(by_step[k]['road_type'] == 2 for k in range(10, 30))
    # from 1 s of clutter on (the 21st in a row at 20 Hz): unknown road, the lowest lower
    # quantile (ice) reported, road_type 0
    for k in range(30, 50):
        e = by_step[k]
        # (under flat priors every censored lower quantile is 0: the lowest mean among them)
        column = int(np.lexsort((e['type_mu'], e['type_mu_lower_quantile']))[0])
        assert e['road_type'] == 0 and column == 3
        assert e['type_mu_lower_quantile'][3] == min(e['type_mu_lower_quantile'])
        assert e['mu'] == pytest.approx(e['type_mu'][3]) and e['mu_lower_quantile'] == e['type_mu_lower_quantile'][3]
    assert by_step[50]['road_type'] == 2                          # wet again at once
    assert pipeline.counters()['unknown_road_steps'] == 20        # steps 30-49, for diagnostics
    m = pipeline.fusion.m
    assert np.all(m[0] == [1.0, 0.7, 0.3, 0.1])                    # particle 0 learnt nothing
    wet, P = 0.7, 0.1
    for value in (0.40, 0.35):                                       # particle 1: wet took both
        wet, P = wet + P / (P + 0.01) * (value - wet), P * 0.01 / (P + 0.01)
    assert m[1, 1] == pytest.approx(wet, abs=1e-12)
    off = FusionPipeline(FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, process_noise=(0.0,) * 4, unknown_road_after=0.0))
    assert all(e['road_type'] == 2 for e in run_in_stamp_order(off, steps, tyres))


def test_unknown_road_with_a_sensor_delay_and_without_spans():
    """road_sensor_delay 2 s, no history (attribution at the message stamp): a μ goes to the road
    type of the latest step, the same one the estimate reports, isolated clutter included."""
    params = FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, process_noise=(0.0,) * 4, road_sensor_delay=2.0, attribution_horizon=0.0)
    pipeline = FusionPipeline(params)
    steps = [particle_set(50 * MS * k, k, [0 if k == 20 else 3]) for k in range(60)]
    tyres = [tyre(10 * MS * j) for j in range(300)]
    tyres[215] = tyre(2150 * MS, 0.25, 0.01, True)    # applies to step 3 (0.15 s + 2 s): snow
    estimates = run_in_stamp_order(pipeline, steps, tyres)
    assert all(e['road_type'] == 3 for e in estimates)        # one clutter step: still snow
    assert pipeline.fusion.m[0, 2] == pytest.approx(0.3 + 0.1 / 0.11 * (0.25 - 0.3))
    assert pipeline.counters()['particle_drops_no_road_type'] == 0


def test_truncated_mixture_quantile_and_moments_equal_numerical_integration():
    """Components truncated at their floors (0, or a lower bound): quantile, mean and variance of
    the mixture against quadrature of its density on a fine grid."""
    w = np.array([0.3, 0.7])
    m = np.array([[0.1, 1.0], [0.3, 1.1]])
    P = np.array([[0.1, 0.01], [0.05, 0.02]])
    floors = np.array([[0.0, 0.9], [0.0, 0.0]])
    q = truncated_mixture_quantile(0.05, w, m, P, floors)
    mean, variance = truncated_mixture_moments(w, m, P, floors)
    x = np.linspace(0.0, 4.0, 400001)
    for k in range(2):
        density = sum(w[i] * norm.pdf(x, m[i, k], np.sqrt(P[i, k])) * (x >= floors[i, k])
                      / norm.sf(floors[i, k], m[i, k], np.sqrt(P[i, k])) for i in range(2))
        cdf = np.cumsum(density) * (x[1] - x[0])
        assert q[k] == pytest.approx(np.interp(0.05, cdf / cdf[-1], x), abs=2e-4)
        assert mean[k] == pytest.approx(np.trapezoid(x * density, x), abs=1e-4)
        assert variance[k] == pytest.approx(np.trapezoid((x - mean[k]) ** 2 * density, x), abs=1e-4)
    # the snow prior 0.3 +- 0.32: its plain Gaussian quantile is negative, the truncated one is not
    plain = mixture_quantile(0.05, np.array([1.0]), np.array([[0.3]]), np.array([[0.1]]))
    truncated = truncated_mixture_quantile(0.05, np.array([1.0]), np.array([[0.3]]), np.array([[0.1]]),
                                           np.zeros((1, 1)))
    assert plain[0] < -0.2 and 0.0 < truncated[0] < 0.05


@pytest.mark.parametrize('form', ['censored', 'truncated'])
def test_road_type_is_the_marginal_argmax_not_the_best_particle(form):
    """One heavy particle on ice, many light ones on wet (together 0.7): the road is wet, and its
    mu mixes the wet particles' own wet filters with the ice particle's ice filter."""
    pipeline = FusionPipeline(FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR, lower_quantile=form))
    weights = np.array([0.3] + [0.1] * 7)
    pipeline.add_particles(particle_set(0, 0, [4] + [2] * 7, weights=weights))
    (estimate,) = pipeline.flush()
    assert estimate['road_type'] == 2
    own = (np.array([[0.1]] + [[0.7]] * 7), np.full((8, 1), 0.1), np.zeros((8, 1)))
    assert estimate['mu'] == pytest.approx(truncated_mixture_moments(weights, *own)[0][0], abs=1e-12)
    assert estimate['mu_best_particle'] == pytest.approx(truncated_moments(0.1, 0.1, 0.0)[0])   # its own type
    own_q = QUANTILE[form](0.05, weights, *own)
    assert estimate['mu_lower_quantile'] == pytest.approx(own_q[0], abs=1e-12)


@pytest.mark.parametrize('bound', [-0.5, 0.2, 0.75, 1.3, 2.0])
def test_censored_update_moments_equal_numerical_integration(bound):
    """mu >= bound on N(0.7, 0.04) truncated at 0, a bound that cannot be wrong (eps 0, variance 0):
    the floor rises to the bound (only upwards), and the reported moments equal quadrature of the
    truncated density."""
    from friction_fusion.fusion.evidence import soft_bound_update
    m, P, belief = np.full((1, 2), 0.7), np.full((1, 2), 0.04), np.ones((1, 2))
    floor = np.zeros((1, 2))

    def update_lower_bound(floor, columns, bound):
        return soft_bound_update(m, P, floor, belief, columns, bound, 0.0, 0.0)
    updated = update_lower_bound(floor, np.array([0]), bound)
    assert updated == int(bound > 0.0) and floor[0, 0] == max(bound, 0.0) and floor[0, 1] == 0.0
    mean, variance = truncated_moments(np.array([0.7]), np.array([0.04]), floor[0, :1])
    x = np.linspace(max(bound, 0.0), 4.0, 800001)
    density = norm.pdf(x, 0.7, 0.2)
    mass = np.trapezoid(density, x)
    expected_mean = np.trapezoid(x * density, x) / mass
    expected_variance = np.trapezoid((x - expected_mean) ** 2 * density, x) / mass
    assert mean[0] == pytest.approx(expected_mean, abs=1e-6)
    assert variance[0] == pytest.approx(max(expected_variance, 0.04e-3), rel=1e-4)
    assert mean[0] >= bound
    assert update_lower_bound(floor, np.array([0]), bound - 0.1) == 0   # a lower bound: nothing


def test_a_lower_bound_message_is_fused_for_the_type_under_the_car():
    """An episode's bound (mu_valid false, mu_lower_bound_valid true) truncates, in every particle,
    the type it holds over the span; NaN or missing bounds are no information; the same bound again
    changes nothing (the truncated Gaussian already stands for it)."""
    pipeline = FusionPipeline(FusionParameters(**EXACT, prior_mu_variance=FLAT_PRIOR))
    pipeline.add_particles(particle_set(10 * MS, 0, [1, 1, 2]))
    pipeline.add_tyre(tyre(10 * MS))
    bound = {**tyre(20 * MS, span=(10 * MS, 15 * MS)), 'mu_lower_bound': 1.1, 'mu_lower_bound_valid': True}
    pipeline.add_tyre(bound)
    pipeline.add_tyre({**tyre(21 * MS), 'mu_lower_bound': float('nan'), 'mu_lower_bound_valid': True})
    (estimate,) = pipeline.add_particles(particle_set(60 * MS, 1, [1, 1, 2])) + pipeline.add_tyre(tyre(60 * MS))
    floor = pipeline.fusion.floor
    assert floor[0, 0] == floor[1, 0] == 1.1              # dry particles: truncated at 1.1
    assert floor[2, 0] == 0.0 and floor[2, 1] == 1.1      # the particle on wet: its wet type
    assert floor[0, 1] == 0.0                             # the dry ones' wet: untouched
    np.testing.assert_allclose(pipeline.fusion.m, [[1.0, 0.7, 0.3, 0.1]] * 3)   # means untouched
    assert pipeline.counters()['lower_bounds'] == 1 and pipeline.counters()['lower_bounds_fused'] == 1
    before = pipeline.fusion.floor.copy()
    pipeline.add_tyre({**bound, 'stamp_ns': 70 * MS, 'excitation_start_ns': 60 * MS, 'excitation_end_ns': 65 * MS})
    pipeline.add_particles(particle_set(110 * MS, 2, [1, 1, 2]))
    pipeline.add_tyre(tyre(110 * MS))
    np.testing.assert_array_equal(pipeline.fusion.floor, before)
    prior_q = truncated_mixture_quantile(0.05, np.array([1.0]), np.array([[1.0]]), np.array([[0.1]]),
                                         np.zeros((1, 1)))[0]
    assert estimate["type_mu_lower_quantile"][0] > prior_q + 0.15      # 2/3 of the weight now >= 1.1


def test_truncated_quantile_of_a_floor_far_above_its_mean_is_just_above_the_floor():
    """A lower bound above a valid mu that contradicts it (MF drive, seed 2: a lateral mu 0.16 on
    dry, bound 1.02) leaves a floor ~19 sigma above the mean: the quantile is just above the floor
    (scipy's truncnorm), not the 1.87 a CDF difference near 1 gave."""
    from scipy.stats import truncnorm
    cases = [(0.159, 0.046, 1.019), (1.0, 0.4, 0.82), (0.1, 0.04, 0.0), (0.5, 0.01, 0.6)]
    for m, s, f in cases:
        q = truncated_mixture_quantile(0.05, np.ones(1), np.array([[m]]), np.array([[s * s]]), np.array([[f]]))[0]
        assert q == pytest.approx(truncnorm.ppf(0.05, (f - m) / s, np.inf, loc=m, scale=s), rel=1e-9, abs=1e-12)
    # two components, one of them far-truncated: against the numerically inverted mixture CDF
    w, m, P, f = np.array([0.5, 0.5]), np.array([[0.159], [1.2]]), np.array([[0.046 ** 2], [0.05 ** 2]]), np.array([[1.019], [0.0]])
    q = truncated_mixture_quantile(0.05, w, m, P, f)[0]
    cdf = (0.5 * truncnorm.cdf(q, (1.019 - 0.159) / 0.046, np.inf, loc=0.159, scale=0.046)
           + 0.5 * truncnorm.cdf(q, -1.2 / 0.05, np.inf, loc=1.2, scale=0.05))
    assert cdf == pytest.approx(0.05, abs=1e-9) and 1.019 < q < 1.02


@pytest.mark.parametrize('form', ['censored', 'truncated'])
def test_estimate_from_component_labels_equals_the_dense_mixtures(form):
    """The estimate takes each distinct filter once, found from labels (fusion.components), not by
    comparing the (N, T) arrays: on a seeded drive with heavy resampling (many copies), valid mu
    over spans and lower bounds, every step's figures equal those of the dense mixtures over all
    particles, and equal labels in a column always hold equal filters."""
    rng = np.random.default_rng(21)
    n = 40
    steps, tyres = random_drive(rng, 120, n, resample=True, spans=True)
    tyres = tyres[1:]                             # (stamp 0 cannot close a span)
    for k, s in enumerate(steps[1:], 1):          # resample every step, from few ancestors
        s['ancestors'] = np.sort(rng.integers(0, 6, n)) if k % 3 else np.sort(rng.integers(0, n, n))
    for t in tyres:
        if not t['mu_valid'] and rng.random() < 0.2:
            t.update(mu_lower_bound_valid=True, mu_lower_bound=rng.uniform(0.05, 1.0))
    params = FusionParameters(**EXACT, process_noise=(1e-3, 2e-3, 3e-3, 4e-3), attribution_horizon=5.0,
                              innovation_gate=3.0, lower_quantile=form)
    quantile_of = QUANTILE[form]
    pipeline = FusionPipeline(params)
    fusion = pipeline.fusion
    events = sorted([(s['stamp_ns'], 0, s) for s in steps] + [(t['stamp_ns'], 1, t) for t in tyres],
                    key=lambda e: (e[0], e[1]))
    checked = distinct_fewer = 0
    for _, kind, fields in events:
        estimates = pipeline.add_particles(fields) if kind == 0 else pipeline.add_tyre(fields)
        for estimate in estimates:
            labels, rows = fusion.labels.labels, np.arange(n)
            for j in range(fusion.n_types):
                for label in np.unique(labels[:, j]):
                    same = labels[:, j] == label
                    for a in (fusion.m, fusion.P, fusion.floor):
                        assert np.all(a[same, j] == a[same, j][0])
                distinct_fewer += int(np.unique(labels[:, j]).size < n)
            w, m, P, floor = fusion.weights, fusion.m, fusion.P, fusion.floor
            mean, variance = truncated_mixture_moments(w, m, P, floor)
            np.testing.assert_allclose(estimate['type_mu'], mean, rtol=0, atol=1e-12)
            np.testing.assert_allclose(estimate['type_mu_variance'], variance, rtol=0, atol=1e-12)
            np.testing.assert_allclose(estimate['type_mu_lower_quantile'],
                                       quantile_of(params.quantile_level, w, m, P, floor),
                                       rtol=0, atol=1e-9)
            if estimate['road_type'] and (fusion.known > 0).all():
                own = (fusion.known - 1)[:, None]
                cells = (rows[:, None], own)
                own_mean, own_var = truncated_mixture_moments(w, m[cells], P[cells], floor[cells])
                assert estimate['mu'] == pytest.approx(own_mean[0], abs=1e-12)
                assert estimate['mu_variance'] == pytest.approx(own_var[0], abs=1e-12)
                assert estimate['mu_lower_quantile'] == pytest.approx(
                    quantile_of(params.quantile_level, w, m[cells], P[cells], floor[cells])[0],
                    abs=1e-9)
            checked += 1
    counters = pipeline.counters()
    assert checked == len(steps) and distinct_fewer > 0.9 * checked * fusion.n_types
    assert counters['lower_bounds_fused'] > 5 and counters['mu_fused'] > 20


@pytest.mark.parametrize('form', ['censored', 'truncated'])
def test_estimate_from_a_kept_component_partition_equals_the_dense_mixtures(form):
    """Which cell belongs to which component is worked out from the labels once and kept until
    they change (fusion.components): on a seeded drive where most steps neither resample nor
    update a filter (sparse valid mu and lower bounds, resampling one step in ten, a type born
    midway), every estimate equals the dense mixtures over all particles, own-type mixture
    included, and the partition kept equals one worked out afresh from the labels."""
    rng = np.random.default_rng(33)
    n = 30
    steps, tyres = random_drive(rng, 160, n, spans=True)
    tyres = tyres[1:]                             # (stamp 0 cannot close a span)
    names = FusionParameters().type_names
    for k, s in enumerate(steps):
        if k and rng.random() < 0.1:
            s['ancestors'] = np.sort(rng.integers(0, n, n))
        if k >= 80:                               # a fifth type born on line
            s['type_names'] = list(names) + ['new_1']
            s['associations'] = rng.integers(0, 6, n)
    for t in tyres:
        t['mu_valid'] = bool(rng.random() < 0.04)
        if not t['mu_valid'] and rng.random() < 0.02:
            t.update(mu_lower_bound_valid=True, mu_lower_bound=rng.uniform(0.05, 1.0))
    params = FusionParameters(**EXACT, process_noise=(1e-3, 2e-3, 3e-3, 4e-3), attribution_horizon=5.0,
                              lower_quantile=form)
    quantile_of = QUANTILE[form]
    pipeline = FusionPipeline(params)
    fusion = pipeline.fusion
    events = sorted([(s['stamp_ns'], 0, s) for s in steps] + [(t['stamp_ns'], 1, t) for t in tyres],
                    key=lambda e: (e[0], e[1]))
    checked = kept = 0
    level = params.quantile_level
    for _, kind, fields in events:
        before = fusion.labels._partition if fusion.labels is not None else None
        estimates = pipeline.add_particles(fields) if kind == 0 else pipeline.add_tyre(fields)
        for estimate in estimates:
            partition = fusion.labels._partition
            kept += partition is before
            fresh = fusion.labels._partition_of_labels()
            assert all(a == b if isinstance(a, list) else np.array_equal(a, b) for a, b in zip(partition, fresh))
            w, m, P, floor = fusion.weights, fusion.m, fusion.P, fusion.floor
            mean, variance = truncated_mixture_moments(w, m, P, floor)
            quantile = quantile_of(level, w, m, P, floor)
            np.testing.assert_allclose(estimate['type_mu'], mean, rtol=0, atol=1e-12)
            np.testing.assert_allclose(estimate['type_mu_variance'], variance, rtol=0, atol=1e-12)
            np.testing.assert_allclose(estimate['type_mu_lower_quantile'], quantile, rtol=0, atol=1e-9)
            if estimate['road_type']:
                rows = np.arange(n)
                # the lowest quantile (then mean) among the types some particle has measured
                candidates = np.flatnonzero(fusion.measured.any(axis=0))
                conservative = int(candidates[np.lexsort((mean[candidates], quantile[candidates]))[0]])
                own = np.where(fusion.known > 0, fusion.known - 1, conservative)
                own = np.where(fusion.measured[rows, own], own, conservative)[:, None]
                cells = (rows[:, None], own)
                own_mean, own_var = truncated_mixture_moments(w, m[cells], P[cells], floor[cells])
                assert estimate['mu'] == pytest.approx(own_mean[0], abs=1e-12)
                assert estimate['mu_variance'] == pytest.approx(own_var[0], abs=1e-12)
                assert estimate['mu_lower_quantile'] == pytest.approx(
                    quantile_of(level, w, m[cells], P[cells], floor[cells])[0], abs=1e-9)
            checked += 1
    counters = pipeline.counters()
    assert checked == len(steps) and fusion.n_types == 5
    assert 0.5 * checked < kept < checked          # most steps kept the partition, not all
    assert counters['mu_fused'] > 5 and counters['lower_bounds_fused'] > 2


@pytest.mark.parametrize('form', ['censored', 'truncated'])
def test_estimates_without_type_quantiles_equal_the_full_ones_field_by_field(form):
    """``type_quantiles=False`` (offline writing no /friction/estimate): no estimate carries
    type_mu_lower_quantile and every other field equals the full estimate's bit for bit, on a
    seeded drive that takes every branch: particles without a type at the start, 1.5 s of clutter
    (an unknown road: road type 0, the conservative type's figures), a type born midway that no
    valid mu reaches, resampling, valid mu with spans and lower bounds."""
    rng = np.random.default_rng(41)
    n = 30
    steps, tyres = random_drive(rng, 200, n, resample=True, spans=True)
    tyres = tyres[1:]                             # (stamp 0 cannot close a span)
    names = FusionParameters().type_names
    for k, s in enumerate(steps):
        if 60 <= k < 90:
            s['associations'] = np.zeros(n, dtype=np.int64)
        if k >= 120:
            s['type_names'] = list(names) + ['new_1']
            s['associations'] = rng.integers(0, 6, n)
    for t in tyres:
        if not t['mu_valid'] and rng.random() < 0.03:
            t.update(mu_lower_bound_valid=True, mu_lower_bound=rng.uniform(0.05, 1.0))
    params = FusionParameters(lower_quantile=form, attribution_horizon=5.0)
    full = run_in_stamp_order(FusionPipeline(params), steps, tyres)
    lean = run_in_stamp_order(FusionPipeline(params, type_quantiles=False), steps, tyres)
    assert len(full) == len(lean) == len(steps)
    road_types = [e['road_type'] for e in full]
    assert road_types.count(0) >= 5 and sum(t > 0 for t in road_types) >= 100
    assert len(full[-1]['type_mu']) == 5
    for a, b in zip(full, lean):
        assert set(a) - set(b) == {'type_mu_lower_quantile'} and set(b) <= set(a)
        for key, value in b.items():
            x, y = np.asarray(a[key]), np.asarray(value)
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), key
