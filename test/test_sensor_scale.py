"""The sensor-wide noise scale (road_classifier/sensor_scale.py): learnt from every
type's measurements, so that a type met after the sensor has changed arrives with a widened
region; with the scale held at 1 it is the model it extends."""
from __future__ import annotations

import numpy as np
import pytest

from road_classifier.params import validate_params
from road_classifier.rbmcda import RBMCDAFilter

TRAINED = np.array([[[1.6, 0.9, 0.9], [0.9, 1.4, 0.9], [0.9, 0.9, 1.6]],
                    [[1.8, 1.2, 1.1], [1.2, 2.0, 1.2], [1.1, 1.2, 1.5]]]) * 1e-3
MEANS = np.array([[0.60, 0.55, 0.50], [0.30, 0.40, 0.20]])


def _params(**extra):
    return {'type_names': ['a', 'b'], 'dimension': 3, 'region_means': MEANS.ravel().tolist(),
            'region_covariances': TRAINED.ravel().tolist(), 'measurement_volume': 1.0,
            'clutter_probability': 0.02, 'process_noise': 1e-8,
            'initial_mean_variance': 4e-6, **extra}


def _stream(factor: float, steps: int, seed: int):
    """Type a for the first half, then type b, noise ``factor`` x the trained (std)."""
    rng = np.random.default_rng(seed)
    types = np.repeat([0, 1], steps // 2)
    noise = np.einsum('nij,nj->ni', np.linalg.cholesky(TRAINED)[types],
                      rng.standard_normal((steps, 3)))
    return types, MEANS[types] + factor * noise


@pytest.mark.parametrize('model', ['fixed+scale', 'vb-full+scale'])
def test_the_scale_is_learnt_from_one_type_and_widens_the_others(model):
    """1.6x noise (2.56x the variance). After 200 measurements of type a only, type b, never
    seen, has its trained region times the learnt scale; after the whole stream the scale is
    2.56 within 10 % (fixed+scale: all of the widening is the scale's) or, with vb-full's
    per-type shapes sharing it, the product s Σ_c is 2.56 times the trained in each type.
    Measured (seed 4): fixed+scale b at 2.51 after 200, s 2.65 at the end; vb-full+scale b at
    1.96 (vb-full: 1.0), 2.87 and 2.85 at the end."""
    types, ys = _stream(1.6, 400, seed=4)
    filt = RBMCDAFilter.from_params(_params(noise_model=model), n_particles=10,
                                    rng=np.random.default_rng(1))
    for k, y in enumerate(ys):
        res = filt.step(y)
        if k == 199:
            widened = res.covariances[1] / TRAINED[1]     # type b: not one measurement yet
    scale = res.weights @ filt.noise.scale(filt.noise_state)
    var_ratio = lambda c: np.trace(res.covariances[c]) / np.trace(TRAINED[c])
    if model == 'fixed+scale':
        assert scale == pytest.approx(2.56, rel=0.10)
        np.testing.assert_allclose(widened, widened[0, 0], rtol=1e-12)  # the shape is kept
        assert widened[0, 0] == pytest.approx(2.56, rel=0.15)
    else:
        assert 1.6 < widened[0, 0] < 2.6
        assert var_ratio(0) == pytest.approx(2.56, rel=0.15)
        assert var_ratio(1) == pytest.approx(2.56, rel=0.15)
    # the classification is right apart from the measurements near the change
    assert np.sum(filt.best_history() != types + 1) <= 5


def test_a_matching_sensor_keeps_the_scale_near_one():
    _, ys = _stream(1.0, 400, seed=5)
    filt = RBMCDAFilter.from_params(_params(noise_model='fixed+scale'), n_particles=10,
                                    rng=np.random.default_rng(2))
    for y in ys:
        res = filt.step(y)
    assert res.weights @ filt.noise.scale(filt.noise_state) == pytest.approx(1.0, abs=0.12)


@pytest.mark.parametrize('model, base', [('vb-full+scale', 'vb-full'), ('fixed+scale', 'fixed')])
def test_with_the_scale_held_at_one_it_is_the_model_it_extends(model, base):
    """vb-full+scale = vb-full and fixed+scale = fixed bit for bit (fixed+scale's regions are
    filtered in R's eigenbasis as fixed's), with resampling and clutter."""
    _, ys = _stream(1.3, 200, seed=6)
    ys[::37] = [0.9, 0.1, 0.9]                                  # clutter-like outliers
    params = _params(noise_model=model, resampling_threshold=0.98)
    held = RBMCDAFilter.from_params(params, n_particles=15, rng=np.random.default_rng(3))
    held.noise.learn_scale = False
    plain = RBMCDAFilter.from_params({**params, 'noise_model': base}, n_particles=15,
                                     rng=np.random.default_rng(3))
    resampled = 0
    for y in ys:
        a, b = held.step(y), plain.step(y)
        resampled += a.resampled
        np.testing.assert_array_equal(a.associations, b.associations)
        np.testing.assert_array_equal(a.ancestors, b.ancestors)
        np.testing.assert_array_equal(a.weights, b.weights)
        np.testing.assert_array_equal(a.probabilities, b.probabilities)
        assert a.log_evidence == b.log_evidence
    assert resampled > 0
    np.testing.assert_array_equal(held.m, plain.m)
    np.testing.assert_array_equal(held.P, plain.P)
    if base == 'vb-full':
        np.testing.assert_array_equal(held.noise_state['V'], plain.noise_state['V'])
    np.testing.assert_array_equal(held.noise.scale(held.noise_state), 1.0)


def test_scaled_models_are_parameter_choices():
    for model in ('fixed+scale', 'vb-full+scale'):
        assert validate_params(_params(noise_model=model))['noise_model'] == model
    with pytest.raises(ValueError, match='noise_model'):
        validate_params(_params(noise_model='scale'))


def test_eigenbasis_update_equals_the_full_form():
    """fixed+scale filters its regions in R_c's eigenbasis (regions.ScaledEigenRegions): its
    update (ScaledNoise.update_eigen) rotated back is the full-form update (ScaledNoise.update,
    Cholesky per iteration) to rounding, for particles with different scales and components."""
    from road_classifier.sensor_scale import SCALED_NOISE_MODELS
    noise = SCALED_NOISE_MODELS['fixed+scale'](TRAINED, forgetting=0.99, iterations=3,
                                               prior_strength=10.0, scale_prior_strength=4.0)
    rng = np.random.default_rng(9)
    n = 6
    state = noise.initial_state(n)
    state['scale_rate'] *= rng.uniform(0.5, 3.0, n)                  # scales 0.5 .. 3
    rows, comps = np.arange(n), np.array([0, 1, 1, 0, 1, 0])
    r, U = np.linalg.eigh(noise.shape.R)                             # (C, d), (C, d, d)
    p_rot = rng.uniform(1e-6, 2e-3, (3, n))                          # diagonal in the eigenbasis
    m = MEANS[comps].T + rng.normal(0, 0.01, (3, n))
    y = np.array([0.5, 0.5, 0.4])
    Uc = U[comps]                                                    # (n, d, d)
    P = np.einsum('nij,jn,nkj->ikn', Uc, p_rot, Uc)                 # (d, d, n) full
    m_full, P_full, full = noise.update(state, rows, comps, m, P, y)
    m_rot = np.einsum('nji,jn->in', Uc, m)
    y_rot = np.einsum('nji,j->in', Uc, y)
    m_eig, p_eig, eig = noise.update_eigen(state, rows, m_rot, p_rot, r[comps].T, y_rot - m_rot)
    np.testing.assert_allclose(np.einsum('nij,jn->in', Uc, m_eig), m_full, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.einsum('nij,jn,nkj->ikn', Uc, p_eig, Uc), P_full, rtol=0,
                               atol=1e-17)
    np.testing.assert_allclose(eig['scale_rate'], full['scale_rate'], rtol=1e-12)
    np.testing.assert_array_equal(eig['scale_shape'], full['scale_shape'])
    assert np.ptp(full['scale_rate'] / full['scale_shape']) > 0.5   # the scales differ
