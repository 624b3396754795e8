"""friction_fusion plot on a real offline run: the friction figure and the paper's five figures, as PNG files."""
from __future__ import annotations

from conftest import ROOT, run_exe

FIGURES = ['friction.png', 'fig4_force_slip.png', 'fig5_regions.png', 'fig6_classification.png',
           'fig7_particles_mu.png', 'fig8_mu_posterior.png']


def test_plot_writes_the_six_figures(tmp_path):
    bag = ROOT / 'bags' / 'calibration'
    # the figures, not the filter, are under test: few particles do
    run_exe('friction_fusion', 'offline', bag, '-o', tmp_path / 'out', '--particles', '10', check=True, timeout=300)
    proc = run_exe('friction_fusion', 'plot', bag, tmp_path / 'out', '-o', tmp_path / 'plots',
                   '--type', 'wet_tarmac', check=True, timeout=300)
    assert proc.stdout.split() == [str(tmp_path / 'plots' / name) for name in FIGURES]
    for name in FIGURES:
        data = (tmp_path / 'plots' / name).read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 10_000, name
    unknown = run_exe('friction_fusion', 'plot', bag, tmp_path / 'out', '-o', tmp_path / 'p2', '--type', 'gravel')
    assert unknown.returncode == 2 and 'unknown road type' in unknown.stderr and 'Traceback' not in unknown.stderr
    # a drive without ground truth (a car's): the friction figure alone, and a line saying so
    from friction_io.bag import BagWriter, read_bag
    no_truth = tmp_path / 'no_truth'
    with BagWriter(no_truth) as writer:
        for m in read_bag(bag, ['/vehicle/chassis', '/road/surface'], decode=False):
            writer.write_raw(m.topic, m.rawdata, m.log_time_ns, m.msgtype)
    alone = run_exe('friction_fusion', 'plot', no_truth, tmp_path / 'out', '-o', tmp_path / 'p3', check=True)
    assert alone.stdout.split() == [str(tmp_path / 'p3' / 'friction.png')]
    assert alone.stderr.strip().splitlines()[-1] == (f"plot: {no_truth} has no /ground_truth/road; "
                                                     "the paper's figures skipped")
    assert (tmp_path / 'p3' / 'friction.png').stat().st_size > 10_000


def test_plot_leaves_no_partial_figures(tmp_path):
    """A drive without /road/surface is found wanting after Fig. 4 is drawn: nothing is left."""
    from friction_io.bag import BagWriter, read_bag
    bag = ROOT / 'bags' / 'calibration'
    no_road = tmp_path / 'no_road'
    with BagWriter(no_road) as writer:
        for m in read_bag(bag, ['/vehicle/chassis', '/ground_truth/road'], decode=False):
            if m.log_time_ns < 1_700_000_010_000_000_000:
                writer.write_raw(m.topic, m.rawdata, m.log_time_ns, m.msgtype)
    # outputs with tyre measurements, so Fig. 4 is drawn before the road is looked for
    run_exe('vehicle_dynamics_estimator', 'estimate', no_road, '-o', tmp_path / 'tyre', check=True)
    proc = run_exe('friction_fusion', 'plot', no_road, tmp_path / 'tyre', '-o', tmp_path / 'plots')
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f'friction_fusion plot: error: bag {no_road} has no /road/surface messages']
    assert not (tmp_path / 'plots').exists()
