"""One parameter-file rule for every node and tool: /** first, then the node's own section."""
from __future__ import annotations

import pytest

DOC = {
    '/**': {'ros__parameters': {'particles': 50, 'seed': 3, 'vehicle': {'mass': 1400.0}}},
    'classifier_node': {'ros__parameters': {'particles': 200}},
    '/fusion_node': {'ros__parameters': {'quantile_level': 0.1}},
    'estimator_node': {'ros__parameters': {'vehicle': {'mass': 1600.0, 'wheelbase': 2.7}}},
}


def test_wildcard_then_own_section_other_nodes_ignored():
    from friction_io.params import node_parameters
    assert node_parameters(DOC, 'classifier_node') == {'particles': 200, 'seed': 3, 'vehicle.mass': 1400.0}
    assert node_parameters(DOC, 'estimator_node') == {'particles': 50, 'seed': 3, 'vehicle.mass': 1600.0,
                                                      'vehicle.wheelbase': 2.7}
    assert node_parameters(DOC, 'fusion_node', known={'quantile_level', 'seed'}) == {
        'seed': 3, 'quantile_level': 0.1}
    assert node_parameters(DOC, 'other_node') == {'particles': 50, 'seed': 3, 'vehicle.mass': 1400.0}


def test_own_section_keeps_unknown_keys_for_the_node_to_refuse():
    from friction_io.params import node_parameters
    doc = {'fusion_node': {'ros__parameters': {'quantil_level': 0.1}}}
    assert node_parameters(doc, 'fusion_node', known={'quantile_level'}) == {'quantil_level': 0.1}


def test_file_errors_are_clear(tmp_path):
    from friction_io.params import load_node_parameters
    with pytest.raises(ValueError, match='not found'):
        load_node_parameters(tmp_path / 'none.yaml', 'fusion_node')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1, 2\n')
    with pytest.raises(ValueError, match='not valid YAML'):
        load_node_parameters(bad, 'fusion_node')
    other = tmp_path / 'other.yaml'
    other.write_text('estimator_node:\n  ros__parameters: {a: 1}\n')
    with pytest.raises(ValueError, match='no section for fusion_node'):
        load_node_parameters(other, 'fusion_node')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('fusion_node: 3\n')
    with pytest.raises(ValueError, match='ros__parameters mapping'):
        load_node_parameters(broken, 'fusion_node')


def test_trained_classifier_file_configures_offline_without_clashing(tmp_path):
    """A trained classifier file merged with other nodes' sections drives the whole offline run."""
    import yaml
    from conftest import ROOT, run_exe
    trained = tmp_path / 'trained.yaml'
    run_exe('road_classifier', 'train', ROOT / 'bags' / 'calibration', '-o', trained, check=True)
    document = yaml.safe_load(trained.read_text())
    assert list(document) == ['classifier_node', 'fusion_node']      # the same road types
    assert document['fusion_node']['ros__parameters']['type_names'] == ['dry_tarmac', 'wet_tarmac', 'snow', 'ice']
    document['fusion_node']['ros__parameters']['quantile_level'] = 0.1
    whole = tmp_path / 'graph.yaml'
    whole.write_text(yaml.safe_dump(document))
    from friction_fusion.offline.pipeline import build_cores
    _, classifier, pipeline, ignored, _ = build_cores(whole, seed=None, particles=10)
    assert pipeline.params.quantile_level == 0.1
    assert classifier.type_names == ['dry_tarmac', 'wet_tarmac', 'snow', 'ice']
    assert ignored == []


@pytest.mark.parametrize('package, node, key, bad', [
    ('vehicle_dynamics_estimator', 'estimator_node', 'vehicle', {'wheelbase': 0.3}),
    ('road_classifier', 'classifier_node', 'particles', 0),
    ('friction_fusion', 'fusion_node', 'quantile_level', 0.9),
])
def test_each_live_node_reads_its_own_section_of_one_graph_file(tmp_path, package, node, key, bad):
    """A bad value in a node's section of a whole-graph file stops that node (so the section
    reached it) and only that one."""
    import yaml
    from conftest import run_exe
    document = {name: {'ros__parameters': {}} for name in ('estimator_node', 'classifier_node', 'fusion_node')}
    document[node]['ros__parameters'][key] = bad
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump(document))
    proc = run_exe(package, node, '--ros-args', '--params-file', path, timeout=60)
    assert proc.returncode != 0, proc.stderr
    assert key in proc.stderr and 'Traceback' not in proc.stderr


def test_wildcard_section_reaches_every_offline_core(tmp_path):
    """`/**` keys reach each core that declares them, as they reach each live node."""
    import yaml
    from friction_fusion.offline.pipeline import build_cores
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'particles': 50, 'vehicle': {'mass': 1400.0}, 'quantile_level': 0.1}}}))
    estimator, classifier, pipeline, ignored, _ = build_cores(path, seed=None, particles=None)
    assert estimator.vehicle.mass == 1400.0
    assert classifier.n == 50
    assert pipeline.params.quantile_level == 0.1
    assert ignored == []
