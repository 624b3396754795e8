"""road_classifier tune: parameters chosen by the evidence, without labels.

On a simulated drive with a known clutter rate and region drift (test/scenarios/tune_truth.yaml:
8 % clutter where the bundled parameters assume 2 %, drift three times the default), the evidence
search must find the clutter probability within a factor 1.5 of the simulated rate and the
random walk's q within a factor 10 of the drift's increment variance, and classify a second drive
of the same scenario no worse than the trained (bundled) parameters. Seeded, 10 particles, two
seeds, the fixed noise model (the cheapest step; the search is the same for every noise model).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import run_exe
from friction_io.bag import BagWriter
from friction_io.cli import run_cli

from friction_fusion.sim import load_scenario, simulate_drive
from road_classifier import tune
from road_classifier.params import default_params_path, load_params
from road_classifier.rbmcda import RBMCDAFilter

SCENARIO = Path(__file__).resolve().parent / 'scenarios' / 'tune_truth.yaml'


def truth_q(scenario) -> float:
    """Variance of one step's increment of the simulator's OU drift: the random walk's q."""
    sensor = scenario.road_sensor
    return 2.0 * sensor.drift ** 2 * (1.0 - math.exp(-0.05 / sensor.drift_time_constant))


def misclassified(params, drive, particles=30, seed=0) -> int:
    filt = RBMCDAFilter.from_params(params, n_particles=particles, rng=np.random.default_rng(seed),
                                    keep_history=False)
    types = np.array([filt.step(y).road_type for y in drive.road_values])
    road = ~drive.truth_clutter
    return int(np.sum(types[road] != drive.truth_road_type[road]))


@pytest.fixture(scope='module')
def tuned():
    scenario = load_scenario(SCENARIO)
    drive = simulate_drive(scenario, seed=0)
    params = load_params(default_params_path())
    # the model whose p_c and q tune fits: a random walk per region (no mean reversion) and no
    # births (a birth that dies takes a share of the clutter's measurements: p_c 0.051 for 0.08)
    params.update(noise_model='fixed', region_reversion_time=0.0, birth_probability=0.0)
    dims = [tune.DIMENSIONS[k] for k in ('clutter_probability', 'process_noise')]
    evaluator = tune.Evaluator(params, [drive.road_values], particles=10, workers=1)
    found = tune.search(dims, params, [0, 1], evaluator)
    values = {d.key: [d.to_value(v) for v in found['x'][:, j]] for j, d in enumerate(dims)}
    return scenario, params, values, found, evaluator.count


def test_tuned_clutter_probability_and_q_bracket_the_truth(tuned):
    scenario, params, values, found, _ = tuned
    rate, q = scenario.road_sensor.clutter_rate, truth_q(scenario)
    assert params['clutter_probability'] < rate / 3          # the start is far off
    for p_c in values['clutter_probability']:
        assert rate / 1.5 < p_c < rate * 1.5
    assert params['process_noise'] < q / 10
    for value in values['process_noise']:
        assert q / 10 < value < q * 10
    assert np.all(found['evidence'] > found['start_evidence'] + 50)


def test_tuned_parameters_classify_a_new_drive_no_worse_than_the_trained(tuned):
    scenario, params, values, _, _ = tuned
    chosen = dict(params)
    chosen.update({k: float(np.exp(np.median(np.log(v)))) for k, v in values.items()})
    drive = simulate_drive(scenario, seed=1)        # a drive the search has not seen
    errors = {'trained': misclassified(params, drive), 'tuned': misclassified(chosen, drive)}
    assert errors['tuned'] <= errors['trained'], errors


@pytest.mark.parametrize('births', [False, True])
def test_advance_is_step_without_its_summaries(births):
    """tune runs the filter with advance(y): the same draws, weights, regions and evidence as
    step(y) (bundled parameters, fixed+scale; with births on as well)."""
    drive = simulate_drive(load_scenario(SCENARIO), seed=2)
    params = load_params(default_params_path())
    extra = {'birth_probability': 0.01} if births else {}
    stepped, advanced = (RBMCDAFilter.from_params(params, n_particles=10, keep_history=False,
                                                  rng=np.random.default_rng(4), **extra)
                         for _ in range(2))
    resampled = 0
    for y in drive.road_values[:300]:
        result = stepped.step(y)
        assert advanced.advance(y) == result.step_log_likelihood
        resampled += result.resampled
    assert advanced.log_evidence == stepped.log_evidence
    np.testing.assert_array_equal(advanced.weights, stepped.weights)
    np.testing.assert_array_equal(advanced.m, stepped.m)
    np.testing.assert_array_equal(advanced.ring, stepped.ring)
    assert resampled > 0
    assert advanced.fixed_lag()[-1][1].tolist() == stepped.fixed_lag()[-1][1].tolist()


def test_evaluator_runs_each_distinct_task_once():
    drive = simulate_drive(load_scenario(SCENARIO), seed=3).road_values[:100]
    params = load_params(default_params_path())
    evaluator = tune.Evaluator(params, [drive], particles=5, workers=1)
    a, b = {'clutter_probability': 0.05}, {'clutter_probability': 0.01}
    first = evaluator([(a, 0), (a, 1), (a, 0)])
    again = evaluator([(b, 0), (a, 1)])
    assert evaluator.count == 3 and evaluator.repeats == 2
    assert first[0] == first[2] != first[1] and again[1] == first[1]
    assert again[0] == tune.log_evidence({**params, **b}, [drive], 5, 0)


def test_search_moves_every_seed_uphill_and_parabola_vertex():
    # the parabola through (-1, 0), (0, 1), (1, 0) peaks at 0; through (-1, 0), (0, 1), (1, 0.5)
    # at 1/6; a convex triple has no maximum
    assert tune.parabola_vertex({-1.0: 0.0, 0.0: 1.0, 1.0: 0.0}, 0.0, 1.0) == pytest.approx(0.0)
    assert tune.parabola_vertex({-1.0: 0.0, 0.0: 1.0, 1.0: 0.5}, 0.0, 1.0) == pytest.approx(1 / 6)
    assert tune.parabola_vertex({-1.0: 1.0, 0.0: 0.0, 1.0: 1.0}, 0.0, 1.0) is None
    # a known concave objective in log10 space: the search lands near its maximum for each seed
    dims = [tune.DIMENSIONS['clutter_probability'], tune.DIMENSIONS['process_noise']]
    target = {'clutter_probability': -1.3, 'process_noise': -6.2}

    def evaluate(tasks):
        return [-sum((math.log10(v[k]) - target[k]) ** 2 for k in target) + 0.01 * seed
                for v, seed in tasks]

    found = tune.search(dims, {'clutter_probability': 0.002, 'process_noise': 1e-9}, [0, 1],
                        evaluate)
    np.testing.assert_allclose(found['x'], [[-1.3, -6.2]] * 2, atol=0.02)


def write_road_bag(path, values):
    with BagWriter(path) as writer:
        for k, y in enumerate(values):
            writer.write('/road/surface', {'values': y}, 1_000_000_000 + k * 50_000_000)


def test_tune_cli_writes_a_parameter_file_the_tools_accept(tmp_path):
    drive = simulate_drive(load_scenario(SCENARIO), seed=3)
    write_road_bag(tmp_path / 'drive', drive.road_values[:200])
    # the bundled file with the cheapest noise model, and a fusion_node section
    start = yaml.safe_load(default_params_path().read_text())
    start['classifier_node']['ros__parameters']['noise_model'] = 'fixed'
    # without births: their draws make the evidence of 5 particles on 200 measurements noisier
    # than the search's gain (tuned 946.2 against 947.6 at the start, seeds 0-1)
    start['classifier_node']['ros__parameters']['birth_probability'] = 0.0
    start['fusion_node'] = {'ros__parameters': {'type_names': ['dry_tarmac', 'wet_tarmac',
                                                               'snow', 'ice']}}
    (tmp_path / 'start.yaml').write_text(yaml.safe_dump(start))
    out = run_exe('road_classifier', 'tune', tmp_path / 'drive', '-o', tmp_path / 'tuned.yaml',
                  '--params', tmp_path / 'start.yaml', '--particles', '5', '--seeds', '2',
                  '--workers', '2', '--keys', 'clutter_probability,gamma_floor', check=True)
    summary = json.loads(out.stdout)
    assert set(summary['tuned']) == {'clutter_probability', 'gamma_floor'}
    assert summary['measurements'] == 200 and summary['evaluations'] > 10
    assert summary['cpu_s'] > 0 and summary['wall_s'] > 0
    assert summary['log_evidence_tuned']['mean'] > summary['log_evidence_start']['mean']
    params = load_params(tmp_path / 'tuned.yaml')
    for key, value in summary['tuned'].items():
        assert params[key] == pytest.approx(value)
        low, high = summary['spread'][key]
        assert low <= value <= high
    assert params['noise_model'] == 'fixed'
    # the other sections of the starting file (fusion_node) are kept as they were
    written = yaml.safe_load((tmp_path / 'tuned.yaml').read_text())
    assert set(written) == set(start) and written['fusion_node'] == start['fusion_node']


def test_default_keys_follow_the_prior():
    params = load_params(default_params_path())
    assert tune.default_keys(params) == ['clutter_probability', 'process_noise', 'gamma_shape',
                                         'gamma_scale', 'gamma_floor']
    assert tune.default_keys({**params, 'prior': 'markov'}) == [
        'clutter_probability', 'process_noise', 'markov_stay_probability']
    assert tune.default_keys({**params, 'prior': 'markov', 'markov_matrix': [0.5] * 16}) == [
        'clutter_probability', 'process_noise']
    stay = tune.DIMENSIONS['markov_stay_probability']
    assert stay.to_x(0.99) == pytest.approx(-2.0) and stay.to_value(-3.0) == pytest.approx(0.999)


@pytest.mark.parametrize('case', ['missing', 'no_surface', 'bad_params', 'bad_key', 'dimension'])
def test_tune_bad_input_is_one_line(tmp_path, case, capsys):
    drive = tmp_path / 'drive'
    args = [drive, '-o', tmp_path / 'out.yaml', '--particles', '2', '--seeds', '1']
    if case == 'no_surface':
        with BagWriter(drive) as writer:
            writer.write('/ground_truth/road', {'road_type': 1, 'mu_max': 1.0, 'clutter': False},
                         1_000_000_000)
    elif case != 'missing':
        write_road_bag(drive, np.full((5, 2 if case == 'dimension' else 3), 0.5))
    if case == 'bad_params':
        (tmp_path / 'p.yaml').write_text('classifier_node:\n  ros__parameters:\n'
                                         '    clutter_probability: 2.0\n')
        args += ['--params', tmp_path / 'p.yaml']
    if case == 'bad_key':
        args += ['--keys', 'region_means']
    code = run_cli(tune.main, [str(a) for a in args], prog='road_classifier tune')
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'error' in lines[0] and 'Traceback' not in err, err
    assert not (tmp_path / 'out.yaml').exists()
