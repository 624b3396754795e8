"""friction_fusion plot on a real offline run: the five figures of the paper, as PNG files."""
from __future__ import annotations

from conftest import ROOT, run_exe

FIGURES = ['fig4_force_slip.png', 'fig5_regions.png', 'fig6_classification.png',
           'fig7_particles_mu.png', 'fig8_mu_posterior.png']


def test_plot_writes_the_five_figures(tmp_path):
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
