"""The friction figure: what the car was told over a drive, against the truth and the road type under it.

Upper panel: the fused μ of the road under the car (``/friction/estimate`` ``mu``), its lower
quantile (the figure a braking function should use), the true μ where the input bag has
``/ground_truth/road``, the vehicle-dynamics valid μ (``/friction/tyre`` ``mu_valid``) and the
lower bounds (``mu_lower_bound_valid``) as markers. Lower strip: the road type under the car, as the
fusion saw it and, where known, the truth, as coloured bands.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

# Colours by road-type name, chosen so that the bands read as the surfaces they stand for.
SURFACE_COLOURS = {'dry_tarmac': '#4d4d4d', 'wet_tarmac': '#2b7bba', 'snow': '#b9d9ee', 'ice': '#9e6ad4',
                   'gravel': '#c49a6c', 'slush': '#7fbfbf'}
SPARE_COLOURS = ['#e3a33b', '#59a14f', '#e15759', '#b07aa1', '#76b7b2', '#ff9da7']
UNKNOWN_COLOUR = '#ffffff'   # type 0: clutter in the truth, no type known in the estimate


def type_colour(type_id: int, names: list[str]) -> str:
    if type_id <= 0:
        return UNKNOWN_COLOUR
    name = names[type_id - 1] if type_id <= len(names) else ''
    return SURFACE_COLOURS.get(name, SPARE_COLOURS[(type_id - 1) % len(SPARE_COLOURS)])


def _segments(types: np.ndarray):
    """(start index, end index exclusive, type) of each run of equal values."""
    if types.size == 0:
        return []
    edges = np.flatnonzero(np.diff(types)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [types.size]])
    return [(int(a), int(b), int(types[a])) for a, b in zip(starts, ends)]


def _band(ax, t: np.ndarray, types: np.ndarray, row: float, names: list[str], label_runs: bool) -> None:
    """One row of coloured spans; each span lasts until the next sample."""
    if t.size == 0:
        return
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.05
    for a, b, type_id in _segments(types):
        start, end = t[a], (t[b] if b < t.size else t[-1] + step)
        ax.axvspan(start, end, ymin=row, ymax=row + 0.5, color=type_colour(type_id, names), linewidth=0)
        if label_runs and type_id > 0 and end - start > 0.06 * (t[-1] - t[0] + step):
            name = _type_label(type_id, names)
            dark = type_colour(type_id, names) in ('#4d4d4d', '#2b7bba', '#9e6ad4')
            ax.text((start + end) / 2, row + 0.25, name, ha='center', va='center',
                    fontsize=9, color='white' if dark else 'black', transform=ax.get_xaxis_transform())


def draw_friction_figure(truth, out, path: Path) -> None:
    """Draw the figure described in the module docstring; ``truth`` may be None (no ground truth)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    stamp = np.asarray(out.estimate_stamp, dtype=np.int64)
    order = np.argsort(stamp, kind='stable')
    stamp = stamp[order]
    mu = np.asarray(out.estimate_mu, dtype=float)[order]
    lower = np.asarray(out.estimate_q, dtype=float)[order]
    road = np.asarray(out.estimate_road_type, dtype=int)[order]
    names = list(out.type_names)
    starts = ([int(stamp[0])] if stamp.size else []) + ([int(truth.stamp_ns[0])] if truth is not None else [])
    t0 = min(starts) if starts else 0
    seconds = (stamp - t0) * 1e-9

    fig, (ax, strip) = plt.subplots(2, 1, figsize=(11, 5.2), sharex=True,
                                    gridspec_kw={'height_ratios': [4.2, 1.0], 'hspace': 0.08})
    ax.fill_between(seconds, lower, mu, color='#9ecae1', alpha=0.6, linewidth=0, step='post',
                    label='between the lower quantile and μ')
    ax.step(seconds, mu, where='post', color='#08519c', linewidth=1.6, label='μ of the road under the car')
    ax.step(seconds, lower, where='post', color='#e6550d', linewidth=1.2,
            label=f'lower quantile ({_quantile_level(out)})')
    if truth is not None:
        ax.step((truth.stamp_ns - t0) * 1e-9, truth.mu, where='post', color='black', linewidth=1.2,
                linestyle=(0, (4, 2)), label='true μ')
    tyre_t = (np.asarray(out.tyre_stamp, dtype=np.int64) - t0) * 1e-9
    valid = np.asarray(out.tyre_valid, dtype=bool)
    bound = np.asarray(out.tyre_bound_valid, dtype=bool)
    if valid.any():
        ax.scatter(tyre_t[valid], np.asarray(out.tyre_mu, dtype=float)[valid], s=70, marker='o',
                   facecolor='#d62728', edgecolor='black', linewidth=0.8, zorder=5,
                   label=f'valid μ from vehicle dynamics ({int(valid.sum())})')
    if bound.any():
        ax.scatter(tyre_t[bound], np.asarray(out.tyre_lower_bound, dtype=float)[bound], s=60, marker='^',
                   facecolor='#2ca02c', edgecolor='black', linewidth=0.6, zorder=4,
                   label=f'lower bound: μ at least this (vehicle dynamics, {int(bound.sum())})')
    top = max(1.0, float(np.nanmax(np.concatenate([mu, truth.mu if truth is not None else mu]))) * 1.3)
    ax.set_ylim(0.0, top)
    ax.set_ylabel('friction potential μ')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper right', fontsize=8.5, framealpha=0.9, ncol=2)
    ax.set_title('Friction of the road under the car over the drive')

    _band(strip, seconds, road, 0.5, names, label_runs=False)
    rows = ['estimate']
    if truth is not None:
        _band(strip, (truth.stamp_ns - t0) * 1e-9, truth.road_type, 0.0, names, label_runs=True)
        rows.append('truth')
        strip.axhline(0.5, color='white', linewidth=3)   # keeps the two rows apart where they agree
    strip.set_yticks([0.75, 0.25][:len(rows)], rows)
    strip.set_ylim(0.0 if truth is not None else 0.5, 1.0)
    strip.set_xlabel('time [s]')
    strip.tick_params(axis='y', length=0)
    shown = sorted(set(road.tolist()) | (set(truth.road_type.tolist()) if truth is not None else set()))
    strip.legend(handles=[Patch(facecolor=type_colour(k, names), edgecolor='0.6',
                                label=_type_label(k, names))
                          for k in shown],
                 loc='upper center', bbox_to_anchor=(0.5, -0.55), ncol=min(len(shown), 6), fontsize=8.5,
                 frameon=False, title='road type under the car', title_fontsize=8.5)
    if seconds.size:
        strip.set_xlim(0.0, float(seconds[-1]))
    fig.savefig(path, dpi=100, bbox_inches='tight')
    plt.close(fig)


def _type_label(type_id: int, names: list[str]) -> str:
    if type_id == 0:
        return 'none known / clutter'
    return names[type_id - 1].replace('_', ' ') if type_id <= len(names) else f'type {type_id}'


def _quantile_level(out) -> str:
    level = getattr(out, 'quantile_level', None)
    return f'{100 * level:g} %' if level else 'lower'
