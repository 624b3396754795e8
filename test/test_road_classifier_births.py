"""Road types born on line (road_classifier/births.py) and the fusion following them.

Seeded, plain NumPy, no ROS. The drives are synthetic road-sensor sequences around the bundled
model's regions (dry tarmac) and an untrained surface (slush, a region far from every trained
one, as test/scenarios/untrained_surface.yaml), with uniform clutter in the sensor's box.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import truncnorm

from friction_fusion.fusion import FusionParameters, FusionPipeline
from friction_fusion.fusion.fusion import check_particle_set
from road_classifier.messages import classification_fields, particle_set_fields
from road_classifier.params import default_params_path, load_params
from road_classifier.rbmcda import RBMCDAFilter

SLUSH = np.array([0.15, 0.80, 0.95])
BIRTHS = {'birth_probability': 0.002}


def drive(segments, seed, clutter=0.03):
    """(values (k, 3), surface per step: 0 dry, 1 slush, -1 clutter) of [(surface, steps)]."""
    rng = np.random.default_rng(seed)
    dry = np.asarray(load_params(default_params_path())['region_means'][0])
    values, labels = [], []
    for surface, steps in segments:
        centre = dry if surface == 0 else SLUSH
        for _ in range(steps):
            if rng.random() < clutter:
                values.append(rng.uniform(0.0, 1.0, 3))
                labels.append(-1)
            else:
                values.append(centre + 0.03 * rng.standard_normal(3))
                labels.append(surface)
    return np.array(values), np.array(labels)


def run(values, seed, particles=30, **overrides):
    filt = RBMCDAFilter.from_params(load_params(default_params_path()), n_particles=particles,
                                    rng=np.random.default_rng(seed), **overrides)
    return filt, [filt.step(y) for y in values]


@pytest.mark.parametrize('seed', [0, 1])
def test_a_new_surface_is_born_once_and_recognised_on_the_next_visit(seed):
    values, labels = drive([(0, 60), (1, 120), (0, 100), (1, 80)], seed)
    values[59], labels[59] = [0.9, 0.1, 0.1], -1     # clutter: a tentative birth in some particles
    filt, results = run(values, seed, **BIRTHS)
    # ids of the outputs, whichever slot a particle holds the born type in
    assert max(int(r.associations.max()) for r in results) <= len(filt.type_names)
    assert filt.type_names == ['dry_tarmac', 'wet_tarmac', 'snow', 'ice', 'new_1']
    second = np.flatnonzero(labels == 1)
    second = second[second >= 280]
    road_types = np.array([r.road_type for r in results])
    assert np.mean(road_types[second] == 5) >= 0.9
    first = np.flatnonzero(labels == 1)[:3]      # the first slush measurements: not yet named
    assert set(road_types[first]) == {0}
    dry = np.flatnonzero(labels == 0)
    assert np.mean(road_types[dry] == 1) >= 0.97
    last = results[second[-1]]
    # the outputs grow with the born type: probabilities, regions, particle set
    fields = classification_fields(last, filt.type_names)
    assert fields['type_names'][-1] == 'new_1' and len(fields['probabilities']) == 6
    assert list(fields['component_type']) == [1, 2, 3, 4, 5]
    assert np.linalg.norm(fields['region_means'].reshape(5, 3)[4] - SLUSH) < 0.02
    particles = particle_set_fields(last, 'run', filt.type_names)
    assert particles['type_names'][-1] == 'new_1'
    assert particles['associations'].max() == 5


def test_births_on_by_default_and_on_a_road_without_a_new_surface_none_is_confirmed():
    values, labels = drive([(0, 300)], seed=3, clutter=0.04)
    off, off_results = run(values, 3, birth_probability=0.0)
    on, on_results = run(values, 3)
    assert on.births is not None and on.params['birth_probability'] == 0.002
    assert off.births is None and off.type_names == on.type_names
    assert on.births.deaths > 0                          # clutter was tried as a birth, and died
    assert on.births.confirmed_births == 0
    road = labels == 0
    wrong_off = sum(r.road_type != 1 for r, keep in zip(off_results, road) if keep)
    wrong_on = sum(r.road_type != 1 for r, keep in zip(on_results, road) if keep)
    assert wrong_on <= wrong_off + 3


def test_a_birth_not_confirmed_within_its_window_dies():
    """Ten associations needed within 0.3 s (6 steps at 20 Hz): never met, every birth dies and
    the surface stays clutter."""
    values, labels = drive([(0, 40), (1, 60)], seed=4, clutter=0.0)
    filt, results = run(values, 4, birth_confirm_window=0.3, **BIRTHS)
    assert filt.births.confirmed_births == 0 and filt.births.deaths > 0
    assert filt.type_names[-1] == 'ice'
    assert all(r.road_type == 0 for r in results[45:])
    assert np.all(filt.births.birth_step[filt.births.birth_step >= 0] > len(values) - 1 - 6)


def test_the_fusion_follows_a_born_type_from_its_broad_prior():
    params = FusionParameters(innovation_gate=0.0, unknown_road_after=0.0)
    pipeline = FusionPipeline(params)
    names = [*params.type_names, 'new_1']
    n = 4
    ms = 1_000_000

    def step(k, association, type_names):
        return {'stamp_ns': 50 * ms * (k + 1), 'run_id': 'r', 'step': k,
                'ancestors': np.arange(n, dtype=np.uint32),
                'associations': np.full(n, association, dtype=np.uint8),
                'weights': np.full(n, 1.0 / n), 'type_names': np.asarray(type_names)}   # as from a message
    estimates = pipeline.add_particles(step(0, 1, list(params.type_names)))
    estimates += pipeline.poll(force=True)
    assert pipeline.fusion.n_types == 4
    estimates += pipeline.add_particles(step(1, 5, names)) + pipeline.poll(force=True)
    born = estimates[-1]
    assert born['type_names'] == names and born['road_type'] == 5
    sd = params.born_prior_mu_variance ** 0.5               # the broad prior, truncated at 0
    prior = truncnorm(-params.born_prior_mu / sd, np.inf, params.born_prior_mu, sd)
    assert born['type_mu'][4] == pytest.approx(prior.mean(), rel=1e-5)   # + 50 ms of process noise
    # until measured, the estimate on it is the conservative type's (ice's prior here)
    assert born['mu_lower_quantile'] == pytest.approx(min(born['type_mu_lower_quantile'][:4]))
    for j in range(10):                                    # valid mu 0.22 on the born type
        pipeline.add_tyre({'stamp_ns': 50 * ms * 2 + 10 * ms * j, 'mu': 0.22,
                           'mu_variance': 0.001, 'mu_valid': True})
    estimates = pipeline.add_particles(step(2, 5, names)) + pipeline.poll(force=True)
    estimates += pipeline.flush()
    learnt = estimates[-1]
    assert learnt['type_mu'][4] == pytest.approx(0.22, abs=0.01)
    assert learnt['type_mu'][0] == pytest.approx(born['type_mu'][0], rel=1e-4)   # dry untouched
    assert 0.15 < learnt['mu_lower_quantile'] < 0.22
    with pytest.raises(ValueError, match='do not begin with'):
        check_particle_set(step(3, 1, ['a', 'b', 'c', 'd', 'new_1']), params.type_names)


def test_a_saved_model_keeps_the_born_type_for_the_next_drive(tmp_path):
    from road_classifier.model_file import write_model
    values, _ = drive([(0, 40), (1, 80)], 0)
    filt, results = run(values, 0, **BIRTHS)
    write_model(tmp_path / 'saved.yaml', filt.params, results[-1], filt.type_names)
    saved = load_params(tmp_path / 'saved.yaml')
    assert saved['type_names'][-1] == 'new_1' and saved['birth_probability'] == 0.002
    assert np.linalg.norm(saved['region_means'][-1] - SLUSH) < 0.02
    again = RBMCDAFilter.from_params(saved, n_particles=20, rng=np.random.default_rng(1))
    slush, labels = drive([(1, 40)], 5, clutter=0.0)
    road_types = [again.step(y).road_type for y in slush]
    assert np.mean(np.array(road_types) == 5) >= 0.9         # known from the first step on
    assert again.births.names == []                           # no second birth of it
    assert again.births._next_name() == 'new_2'
