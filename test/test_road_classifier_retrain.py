"""`road_classifier train --model SAVED.yaml`: a model kept with a born type, retrained (retrain.py).

The saved model comes from a seeded run with births on (the drives of
test_road_classifier_births.py: dry tarmac, then slush, a surface nobody trained, born as
new_1) written by model_file.write_model with a fusion estimate; the calibration bag labels the
four trained types around the bundled model's regions and has no slush. train runs in process
(its CLI function, through run_cli as its entry point does); offline as the installed executable.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from conftest import ROOT, run_exe
from friction_io.bag import BagWriter
from friction_io.cli import run_cli
from test_road_classifier_births import BIRTHS, SLUSH, drive, run

from road_classifier.model_file import write_model
from road_classifier.params import default_params_path, load_params
from road_classifier.train import main as train_main

FUSION_MU = [0.95, 0.62, 0.31, 0.12, 0.23]            # "learnt" by the fusion, per saved type
FUSION_VAR = [0.01, 0.02, 0.005, 0.0004, 0.0009]
FUSION_Q = [4e-6, 4e-6, 4e-6, 4e-6, 5e-6]
SHORT_SLUSH = """\
description: "dry, slush, dry, slush (24 s)"
segments:
  - {surface: dry_tarmac, duration: 8.0}
  - {surface: slush, duration: 6.0}
  - {surface: dry_tarmac, duration: 4.0}
  - {surface: slush, duration: 6.0}
surfaces:
  slush: {mu: 0.22, slip_stiffness: 9.0, cornering_stiffness: 5.0,
          region: {mean: [0.15, 0.80, 0.95], std: [0.03, 0.03, 0.03], correlation: 0.2}}
"""


def write_calibration(path, labels, seed=0, clutter_every=25):
    """A labelled road bag: each label's measurements around the bundled region of that type."""
    means = load_params(default_params_path())['region_means']
    rng = np.random.default_rng(seed)
    with BagWriter(path) as writer:
        for k, t in enumerate(labels):
            stamp = 1_000_000_000 + k * 50_000_000
            clutter = k % clutter_every == 7
            y = rng.uniform(0, 1, 3) if clutter else means[(t - 1) % 4] + rng.normal(0, 0.03, 3)
            writer.write('/road/surface', {'values': y}, stamp)
            writer.write('/ground_truth/road', {'road_type': int(t), 'mu_max': 1.0, 'clutter': clutter},
                         stamp)


def train(capsys, *args) -> tuple[int, dict | str]:
    """(exit code, JSON summary or the stderr text) of `road_classifier train ARGS`."""
    code = run_cli(train_main, [str(a) for a in args], prog='road_classifier train')
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else err)


def sections(path) -> tuple[dict, dict]:
    document = yaml.safe_load(path.read_text())
    return (document['classifier_node']['ros__parameters'],
            document['fusion_node']['ros__parameters'])


@pytest.fixture(scope='module')
def kept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('retrain')
    values, _ = drive([(0, 40), (1, 80)], 0)
    filt, results = run(values, 0, **BIRTHS)
    assert filt.type_names[-1] == 'new_1'
    write_model(tmp / 'saved.yaml', filt.params, results[-1], filt.type_names,
                {'type_mu': FUSION_MU, 'type_mu_variance': FUSION_VAR}, fusion_process_noise=FUSION_Q)
    write_calibration(tmp / 'calib', np.repeat([1, 2, 3, 4], 100))
    return tmp


def test_a_born_type_the_bag_does_not_label_keeps_its_region_and_the_others_are_refitted(
        kept, tmp_path, capsys):
    code, plain = train(capsys, kept / 'calib', '-o', tmp_path / 'plain.yaml')
    assert code == 0
    code, summary = train(capsys, kept / 'calib', '-o', tmp_path / 'again.yaml',
                          '--model', kept / 'saved.yaml')
    assert code == 0, summary
    assert summary['fitted_types'] == ['dry_tarmac', 'wet_tarmac', 'snow', 'ice']
    assert summary['kept_types'] == ['new_1']
    saved, fresh, again = (load_params(p) for p in (kept / 'saved.yaml', tmp_path / 'plain.yaml',
                                                     tmp_path / 'again.yaml'))
    assert again['type_names'] == saved['type_names']
    assert again['component_type'].tolist() == [1, 2, 3, 4, 5]
    # the born type's region exactly as saved, the labelled ones exactly as a plain train fits them
    assert np.array_equal(again['region_means'][4], saved['region_means'][4])
    assert np.array_equal(again['region_covariances'][4], saved['region_covariances'][4])
    assert np.array_equal(again['region_means'][:4], fresh['region_means'])
    assert np.array_equal(again['region_covariances'][:4], fresh['region_covariances'])
    assert np.linalg.norm(again['region_means'][0] - saved['region_means'][0]) > 1e-3   # refitted
    for key in ('clutter_probability', 'initial_mean_variance', 'process_noise'):
        assert again[key] == fresh[key], key                 # from the bag's data
    # the volume box holds slush too: x from 0.15 - 4 sigma instead of ice's 0.29 - 4 sigma
    assert 1.2 < again['measurement_volume'] / fresh['measurement_volume'] < 2.0
    assert again['birth_probability'] == 0.002 and again['particles'] == saved['particles']
    _, fusion = sections(tmp_path / 'again.yaml')
    assert fusion == {'type_names': saved['type_names'], 'prior_mu': FUSION_MU,
                      'prior_mu_variance': FUSION_VAR, 'process_noise': FUSION_Q}


def test_renames_reach_both_sections_with_or_without_a_bag(kept, tmp_path, capsys):
    code, summary = train(capsys, '--model', kept / 'saved.yaml', '--rename', 'new_1=slush,snow=powder',
                          '-o', tmp_path / 'renamed.yaml')
    assert code == 0, summary
    names = ['dry_tarmac', 'wet_tarmac', 'powder', 'ice', 'slush']
    assert summary['type_names'] == names and summary['fitted_types'] == [] and summary['measurements'] == 0
    classifier, fusion = sections(tmp_path / 'renamed.yaml')
    saved, _ = sections(kept / 'saved.yaml')
    assert classifier == {**saved, 'type_names': names}       # re-exported as it was, renamed
    assert fusion['type_names'] == names and fusion['prior_mu'] == FUSION_MU
    # retrained from the renamed file: the saved rows are found under the new names
    code, _ = train(capsys, kept / 'calib', '--model', tmp_path / 'renamed.yaml', '--rename',
                    'powder=snow', '-o', tmp_path / 'back.yaml')
    classifier, fusion = sections(tmp_path / 'back.yaml')
    assert code == 0 and classifier['type_names'] == fusion['type_names'] == \
        ['dry_tarmac', 'wet_tarmac', 'snow', 'ice', 'slush']
    assert fusion['prior_mu'] == FUSION_MU
    # a label beyond the saved types is a new type once --type-names names it
    write_calibration(tmp_path / 'gravel', np.repeat([1, 6], 60))
    code, summary = train(capsys, tmp_path / 'gravel', '--model', tmp_path / 'back.yaml', '-o',
                          tmp_path / 'six.yaml', '--type-names',
                          'dry_tarmac,wet_tarmac,snow,ice,slush,gravel')
    assert code == 0, summary
    assert summary['fitted_types'] == ['dry_tarmac', 'gravel']
    assert summary['kept_types'] == ['wet_tarmac', 'snow', 'ice', 'slush']
    _, fusion = sections(tmp_path / 'six.yaml')
    assert fusion['prior_mu'] == [*FUSION_MU, 0.65]          # gravel: train's broad prior


def test_offline_on_the_retrained_file_recognises_the_kept_surface(kept, tmp_path, capsys):
    assert train(capsys, kept / 'calib', '--model', kept / 'saved.yaml', '--rename', 'new_1=slush',
                 '-o', tmp_path / 'params.yaml')[0] == 0
    (tmp_path / 'slush.yaml').write_text(SHORT_SLUSH)
    run_exe('friction_fusion', 'simulate', '--scenario', tmp_path / 'slush.yaml', '--seed', 0,
            '-o', tmp_path / 'drive', check=True)
    out = run_exe('friction_fusion', 'offline', tmp_path / 'drive', '-o', tmp_path / 'out',
                  '--params', tmp_path / 'params.yaml', '--particles', 20, check=True)
    summary = json.loads(out.stdout)
    truth = summary['truth']
    assert summary['born_types'] == []                        # slush is known: no birth of it
    # slush is road type 5 of the scenario and of the file; both visits recognised
    assert truth['per_type']['slush']['truth_mu'] == pytest.approx(0.22)
    assert truth['misclassified_filtered'] <= 0.02 * truth['non_clutter_measurements']


def test_bad_input_is_one_line_and_exit_2(kept, tmp_path, capsys):
    saved = kept / 'saved.yaml'
    (tmp_path / 'settings.yaml').write_text('classifier_node:\n  ros__parameters:\n    prior: gamma\n')
    write_calibration(tmp_path / 'seven', np.repeat([1, 7], 40))
    cases = [(['--model', ROOT / 'src' / 'friction_fusion' / 'config' / 'fusion.yaml'],
              'no section for classifier_node'),
             (['--model', tmp_path / 'settings.yaml'], 'road model is missing'),
             (['--model', saved, '--rename', 'new_2=slush'], "no road type 'new_2'"),
             (['--model', saved, '--rename', 'new_1=ice'], "two road types would be named 'ice'"),
             (['--model', saved, '--rename', 'new_1'], 'OLD=NEW'),
             ([tmp_path / 'seven', '--model', saved], 'road type 7 but only 5 names'),
             (['--model', saved, '--type-names', 'a,b,c,d,e'], "type 1 of saved.yaml is 'dry_tarmac'"),
             ([], 'a calibration bag is needed')]
    for args, needle in cases:
        code, err = train(capsys, *args, '-o', tmp_path / 'x.yaml')
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and needle in lines[0], (args, err)
    assert not (tmp_path / 'x.yaml').exists()
