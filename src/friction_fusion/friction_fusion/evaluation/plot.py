"""``friction_fusion plot IN_BAG OUT_BAG -o DIR``: the friction figure and PNG figures like the paper's.

- ``friction.png``: μ of the road under the car over the drive, its lower quantile, the true μ,
  the valid μ and lower bounds of the vehicle dynamics, the road type under the car as a band
  (friction_figure.py); the only figure drawn for a drive without ``/ground_truth/road``;
- ``fig4_force_slip.png``: normalised tyre force against slip, coloured by true surface (Fig. 4);
- ``fig5_regions.png``: road measurements by true type and each type's estimated region (Fig. 5);
- ``fig6_classification.png``: classified road type against truth over time, filtered and smoothed (Fig. 6);
- ``fig7_particles_mu.png``: every particle's μ estimate of one road type over time (Fig. 7);
- ``fig8_mu_posterior.png``: the μ posterior mixture of that type at chosen steps (Fig. 8).

Figures 7 and 8 need the per-particle state, which the outputs do not carry: they are rebuilt by
running the fusion core again over the recorded ``/road/particles`` and ``/friction/tyre``
(deterministic, so it is the state the run had).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from friction_io.bag import read_bag
from friction_io.cli import UserError, run_cli

from .metrics import read_outputs, read_truth, road_under_car
from .friction_figure import draw_friction_figure

TYPE_COLOURS = ['0.5', 'black', 'red', 'blue', 'magenta', 'green', 'orange', 'cyan']  # clutter, then types (paper's colours)


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def fig4_force_slip(truth, out, path: Path) -> None:
    plt = _plt()
    source = np.asarray(out.tyre_source)
    slip = np.asarray(out.tyre_slip, dtype=float)
    force = np.asarray(out.tyre_force, dtype=float)
    condition = np.asarray(out.tyre_condition)
    keep = (source == 0) & np.isfinite(slip) & np.isfinite(force) & (condition == 3)  # traction samples
    surface = truth.road_type[road_under_car(truth, np.asarray(out.tyre_stamp, dtype=np.int64))]
    fig, ax = plt.subplots(figsize=(7, 5))
    for type_id in np.unique(surface[keep]):
        sel = keep & (surface == type_id)
        ax.scatter(slip[sel], force[sel], s=2, color=TYPE_COLOURS[type_id % len(TYPE_COLOURS)],
                   label=_name(out, type_id), alpha=0.5)
    ax.set_xlabel('κ [-]')
    ax.set_ylabel('F$_{x,norm}$ [-]')
    ax.set_title('Tyre force against slip in traction (cf. paper Fig. 4)')
    ax.legend(markerscale=5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _name(out, type_id) -> str:
    if type_id == 0:
        return 'clutter'
    if out.type_names and type_id <= len(out.type_names):
        return out.type_names[type_id - 1]
    return f'type {type_id}'


def fig5_regions(in_bag, truth, out_bag, out, path: Path) -> None:
    plt = _plt()
    values = np.array([np.asarray(m.msg.values, dtype=float) for m in read_bag(in_bag, ['/road/surface'])])
    last = None
    for m in read_bag(out_bag, ['/road/classification']):
        last = m.msg
    if values.size == 0:
        raise UserError(f'bag {in_bag} has no /road/surface messages')
    dim = values.shape[1]
    n = min(len(values), len(truth.road_type))
    pairs = [(0, 1), (0, 2), (1, 2)] if dim >= 3 else [(0, 1)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5 * len(pairs), 4.5), squeeze=False)
    for ax, (a, b) in zip(axes[0], pairs):
        for type_id in np.unique(truth.road_type[:n]):
            sel = (truth.road_type[:n] == type_id) & ~truth.clutter[:n]
            ax.scatter(values[:n][sel, a], values[:n][sel, b], s=1, alpha=0.3,
                       color=TYPE_COLOURS[type_id % len(TYPE_COLOURS)], label=_name(out, type_id))
        sel = truth.clutter[:n]
        ax.scatter(values[:n][sel, a], values[:n][sel, b], s=4, marker='x', color='0.5', label='clutter')
        if last is not None and last.dimension == dim and len(last.region_means):
            means = np.asarray(last.region_means).reshape(-1, dim)
            covs = np.asarray(last.region_covariances).reshape(-1, dim, dim)
            for mean, cov, type_id in zip(means, covs, last.component_type):
                _ellipse(ax, mean[[a, b]], cov[np.ix_([a, b], [a, b])],
                         TYPE_COLOURS[int(type_id) % len(TYPE_COLOURS)])
        ax.set_xlabel(f'wavelength {a + 1}')
        ax.set_ylabel(f'wavelength {b + 1}')
    axes[0][0].legend(markerscale=6, fontsize=8)
    fig.suptitle('Road measurements by true type, estimated regions (2σ) at the end (cf. paper Fig. 5)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ellipse(ax, mean, cov, colour) -> None:
    values, vectors = np.linalg.eigh(cov)
    angle = np.linspace(0, 2 * np.pi, 100)
    circle = np.stack([np.cos(angle), np.sin(angle)])
    points = mean[:, None] + vectors @ (2.0 * np.sqrt(np.maximum(values, 0))[:, None] * circle)
    ax.plot(points[0], points[1], color=colour, linewidth=2)


def fig6_classification(truth, out, path: Path) -> None:
    plt = _plt()
    steps = np.arange(len(truth.stamp_ns))
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(steps, truth.road_type, color='black', linewidth=2, label='truth')
    for data, colour, label, offset in ((out.classification, 'tab:blue', 'filtered (marginal)', 0.12),
                                        (out.smoothed, 'tab:green', 'fixed-lag marginal', 0.0),
                                        (out.retrospective, 'tab:red', 'final best particle', -0.12)):
        if data:
            got = np.array([data.get(int(s), np.nan) for s in truth.stamp_ns], dtype=float)
            ax.plot(steps, got + offset, color=colour, linewidth=0.8, label=label)
    ax.set_xlabel('road measurement k')
    ax.set_ylabel('road type (0 = clutter)')
    ax.set_title('Classification against truth (cf. paper Fig. 6)')
    ax.legend(loc='upper left')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion plot', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('in_bag', help='input drive with /road/surface and /ground_truth/road')
    parser.add_argument('out_bag', help='bag with the system outputs')
    parser.add_argument('-o', '--output', required=True, help='directory for the PNG files (created)')
    parser.add_argument('--type', default='wet_tarmac', help='road type of Figs. 7 and 8 (default wet_tarmac)')
    parser.add_argument('--steps', type=int, nargs='+', default=None,
                        help='road steps of Fig. 8 (default: 3 steps spread over the drive)')
    parser.add_argument('--params', default=None, help='parameter file the run used (fusion section)')
    args = parser.parse_args(argv)
    truth = read_truth(args.in_bag, required=False)
    out = read_outputs(args.out_bag)
    if truth is None and not out.estimate_stamp:
        raise UserError(f'bag {args.in_bag} has no /ground_truth/road and {args.out_bag} no /friction/estimate: '
                        'nothing to draw')
    directory = Path(args.output)
    # The figures are drawn in a scratch directory and moved into place only when all are drawn:
    # a bag found wanting half-way (no /road/surface, no particles) leaves no partial set.
    import shutil
    import tempfile
    with tempfile.TemporaryDirectory(prefix='friction_plot_') as scratch:
        scratch = Path(scratch)
        written = []
        if out.estimate_stamp:
            draw_friction_figure(truth, out, scratch / 'friction.png')
            written.append('friction.png')
        if truth is None:
            print(f'plot: {args.in_bag} has no /ground_truth/road; the paper\'s figures skipped', file=sys.stderr)
        else:
            written += paper_figures(args, truth, out, scratch)
        directory.mkdir(parents=True, exist_ok=True)
        for name in written:
            shutil.move(str(scratch / name), str(directory / name))
    for name in written:
        print(directory / name)
    return 0


def paper_figures(args, truth, out, scratch: Path) -> list[str]:
    """Figs. 4-8 of the paper, drawn into ``scratch``; their file names."""
    written = []
    if out.tyre_stamp:
        fig4_force_slip(truth, out, scratch / 'fig4_force_slip.png')
        written.append('fig4_force_slip.png')
    fig5_regions(args.in_bag, truth, args.out_bag, out, scratch / 'fig5_regions.png')
    written.append('fig5_regions.png')
    fig6_classification(truth, out, scratch / 'fig6_classification.png')
    written.append('fig6_classification.png')
    return written + particle_figures(args, truth, out, scratch)


def particle_history(out_bag, params_path, type_name):
    """Re-run the fusion core over the recorded particle sets and tyre measurements.

    Returns (type index, steps (K,), per-step particle means (K, N), variances (K, N), weights (K, N)).
    """
    from friction_io.convert import message_to_fields
    from friction_io.params import read_parameter_document
    from ..fusion import FusionPipeline
    from ..fusion.params import node_section
    from ..offline.pipeline import fusion_parameters
    try:
        params = fusion_parameters(node_section(read_parameter_document(params_path), 'fusion_node')
                                   if params_path else {})
    except ValueError as exc:
        raise UserError(str(exc).splitlines()[0]) from None
    pipeline = FusionPipeline(params)
    names = list(pipeline.fusion.type_names)
    if type_name not in names:
        raise UserError(f'unknown road type {type_name!r}; the fusion knows {", ".join(names)}')
    column = names.index(type_name)
    means, variances, weights = [], [], []
    apply_step = pipeline.fusion.apply_step

    def capture(*step):
        estimate = apply_step(*step)
        fusion = pipeline.fusion
        means.append(fusion.m[:, column].copy())
        variances.append(fusion.P[:, column].copy())
        weights.append(fusion.weights.copy())
        return estimate

    pipeline.fusion.apply_step = capture
    records = [(m.stamp_ns, 0 if m.topic == '/friction/tyre' else 1, message_to_fields(m.msg))
               for m in read_bag(out_bag, ['/friction/tyre', '/road/particles'])]
    if not any(kind == 1 for _, kind, _ in records):
        return column, None
    records.sort(key=lambda r: (r[0], r[1]))
    for _, kind, fields in records:
        try:
            pipeline.add_tyre(fields) if kind == 0 else pipeline.add_particles(fields)
        except ValueError:
            pass  # counted by the pipeline; the live run rejected it too
    pipeline.flush()
    lengths = {len(w) for w in weights}
    if len(lengths) != 1:  # the particle count changed during the run: keep the last stretch
        n = len(weights[-1])
        start = max(i for i, w in enumerate(weights) if len(w) != n) + 1
        means, variances, weights = means[start:], variances[start:], weights[start:]
    return column, (np.array(means), np.array(variances), np.array(weights))


def particle_figures(args, truth, out, directory: Path) -> list[str]:
    """Figs. 7 and 8 from the per-particle fusion state (see module docstring)."""
    from scipy.stats import norm
    column, history = particle_history(args.out_bag, args.params, args.type)
    if history is None:
        print('plot: no /road/particles in the output bag; Figs. 7 and 8 skipped', file=sys.stderr)
        return []
    means, variances, weights = history
    plt = _plt()
    true_mu = truth.type_mu().get(column + 1)
    steps = np.arange(len(means))
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(steps, means, color='tab:blue', linewidth=0.4, alpha=0.4)
    if true_mu is not None:
        ax.axhline(true_mu, color='black', linestyle=':', linewidth=2, label='truth')
        ax.legend(loc='upper right')
    ax.set_xlabel('road measurement k')
    ax.set_ylabel(f'μ of {args.type}')
    ax.set_title(f'Each particle\'s μ estimate for {args.type} (cf. paper Fig. 7)')
    fig.tight_layout()
    fig.savefig(directory / 'fig7_particles_mu.png', dpi=110)
    plt.close(fig)

    chosen = args.steps or [int(len(means) * f) for f in (0.45, 0.6, 0.95)]
    chosen = [k for k in chosen if 0 <= k < len(means)]
    grid = np.linspace(0.0, 1.6, 400)
    fig, axes = plt.subplots(1, len(chosen), figsize=(4.5 * len(chosen), 3.8), squeeze=False)
    for ax, k in zip(axes[0], chosen):
        std = np.sqrt(variances[k])
        components = weights[k][:, None] * norm.pdf(grid[None, :], means[k][:, None], std[:, None])
        ax.plot(grid, components.T, color='black', linewidth=0.5, alpha=0.5)
        ax.plot(grid, components.sum(axis=0), color='tab:green', linewidth=1.5, label='mixture')
        if true_mu is not None:
            ax.plot([true_mu], [0], 'r+', markersize=14, markeredgewidth=2, label='truth')
        ax.set_title(f'k = {k}')
        ax.set_xlabel(f'μ of {args.type}')
    axes[0][0].legend()
    fig.suptitle('μ posterior: each particle\'s weighted Gaussian and their mixture (cf. paper Fig. 8)')
    fig.tight_layout()
    fig.savefig(directory / 'fig8_mu_posterior.png', dpi=110)
    plt.close(fig)
    return ['fig7_particles_mu.png', 'fig8_mu_posterior.png']


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion plot'))
