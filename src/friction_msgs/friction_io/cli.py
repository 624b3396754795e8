"""Command-line plumbing shared by every executable: clean errors, progress bars, JSON output."""
from __future__ import annotations

import json
import math
import sys
from typing import Callable, Iterable, Sequence


class UserError(Exception):
    """A mistake of the user's (missing file, bad option, wrong bag): one line, non-zero exit."""


def one_line(exc, limit: int = 300) -> str:
    """An exception's text on one line (rosbags' parse errors span several), shortened."""
    text = ' '.join(str(exc).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None,
            prog: str = '') -> int:
    """Run ``main(argv)``; turn :class:`UserError` and Ctrl-C into one stderr line and an exit code."""
    try:
        code = main(argv)
        return 0 if code is None else int(code)
    except UserError as exc:
        print(f'{prog + ": " if prog else ""}error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{prog + ": " if prog else ""}interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


def progress(iterable: Iterable, total: int | None = None, desc: str = '', enabled: bool | None = None):
    """A tqdm progress bar on stderr when it is a terminal, the bare iterable otherwise."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return iterable
    from tqdm import tqdm  # optional at import time: only needed on a terminal
    return tqdm(iterable, total=total, desc=desc, unit='msg', file=sys.stderr, dynamic_ncols=True)


def _json_clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    if hasattr(value, 'item') and callable(value.item):  # numpy scalar
        return _json_clean(value.item())
    return value


def print_json_line(summary: dict) -> None:
    """Print a one-line JSON summary on stdout (NaN and inf become null, numpy scalars plain)."""
    print(json.dumps(_json_clean(summary), sort_keys=True), flush=True)
