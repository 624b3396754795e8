"""What the per-step benchmarks share (classifier_step.py, fusion_step.py, estimator_step.py): another revision's
package imported beside the installed one, a bit-for-bit comparison of outputs, and the figures
of a series of step times."""
import importlib
import shutil
import sys
from pathlib import Path

import numpy as np


def load_revision(package: str, directory: str | None, alias: str, scratch: Path, modules: tuple) -> tuple:
    """The ``modules`` of ``package`` from ``directory`` (another revision's package folder, copied
    into ``scratch`` and imported as ``alias``, so that two revisions live in one process), or of
    the installed package when ``directory`` is None."""
    if directory is None:
        name = package
    else:
        shutil.copytree(directory, scratch / alias)    # the package imports itself relatively
        if str(scratch) not in sys.path:
            sys.path.insert(0, str(scratch))
        name = alias
    return tuple(importlib.import_module(f'{name}.{module}') for module in modules)


def same_bits(a, b) -> bool:
    """a and b equal bit for bit (arrays: dtype, shape and bytes; lists, tuples and dicts item by
    item; NaN equals NaN)."""
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(map(same_bits, a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same_bits(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return type(a) is type(b) and (a == b or a != a and b != b)

def relative_difference(a, b) -> float:
    """The largest |a - b| / max(|a|, |b|) over two numbers or arrays of equal shape (0 where
    both are 0, inf where one of them is not finite and they differ, or is not a number)."""
    try:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return float('inf')
    if a.shape != b.shape:
        return float('inf')
    scale = np.maximum(np.abs(a), np.abs(b))
    with np.errstate(invalid='ignore', divide='ignore'):
        ratio = np.where(a == b, 0.0, np.abs(a - b) / scale)
    ratio = np.where(np.isnan(ratio), np.inf, ratio)
    return float(ratio.max()) if ratio.size else 0.0


def step_summary(seconds: np.ndarray) -> dict:
    """Median, p90, p99 and mean of step times [s], in µs ({} for none)."""
    us = np.asarray(seconds) * 1e6
    return {'median_us': round(float(np.median(us)), 1),
            'p90_us': round(float(np.percentile(us, 90)), 1),
            'p99_us': round(float(np.percentile(us, 99)), 1),
            'mean_us': round(float(us.mean()), 1)} if len(us) else {}
