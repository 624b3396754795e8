"""Field-by-field check that this tree's ``offline`` writes the same bags as another tree's.

    tools/bench/same_outputs.py --reference-root /path/to/other/worktree [--particles 100] [DRIVE...]

Runs ``offline`` of both trees (each through its own ``./run``) on every DRIVE (default: the
bundled bags/paper and bags/calibration) with the same seed and particle count, reads both output
bags and compares every message of every topic field by field: same topics, same counts, same
stamps, and every field bit-equal (NaN equals NaN; arrays element by element). Prints one JSON
line per drive and exits 1 at the first difference, naming the topic, message and field.
Message definitions are the same in both trees (friction_msgs); a field one tree's messages lack
is a difference.
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def run_offline(root: Path, drive: Path, out: Path, particles: int, seed: int) -> None:
    proc = subprocess.run([str(root / 'run'), 'friction_fusion', 'offline', str(drive), '-o', str(out),
                           '--particles', str(particles), '--seed', str(seed)],
                          capture_output=True, text=True, stdin=subprocess.DEVNULL)
    if proc.returncode:
        raise SystemExit(f'offline of {root} failed on {drive}: {proc.stderr.strip()[-500:]}')


def read_all(bag: Path) -> dict:
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    topics: dict = {}
    for message in read_bag(bag):
        topics.setdefault(message.topic, []).append((message.log_time_ns, message_to_fields(message.msg)))
    return topics


def same_value(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
            return False
        if a.dtype.kind == 'f':
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def first_difference(new: dict, reference: dict) -> str | None:
    if sorted(new) != sorted(reference):
        return f'topics differ: {sorted(new)} vs {sorted(reference)}'
    for topic in sorted(new):
        ours, theirs = new[topic], reference[topic]
        if len(ours) != len(theirs):
            return f'{topic}: {len(ours)} messages vs {len(theirs)}'
        for index, ((t_ours, a), (t_theirs, b)) in enumerate(zip(ours, theirs)):
            if t_ours != t_theirs:
                return f'{topic} message {index}: log time {t_ours} vs {t_theirs}'
            if sorted(a) != sorted(b):
                return f'{topic} message {index}: fields {sorted(a)} vs {sorted(b)}'
            for name in a:
                if not same_value(a[name], b[name]):
                    return f'{topic} message {index} (stamp {a.get("stamp_ns")}): {name} {a[name]!r} vs {b[name]!r}'
    return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('drives', nargs='*', type=Path,
                        default=[ROOT / 'bags' / 'paper', ROOT / 'bags' / 'calibration'])
    parser.add_argument('--reference-root', type=Path, required=True,
                        help='the other worktree (built: its ./run works)')
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    failed = False
    with tempfile.TemporaryDirectory(prefix='same_outputs_') as tmp:
        for drive in args.drives:
            ours, theirs = Path(tmp) / f'{drive.name}_new', Path(tmp) / f'{drive.name}_reference'
            run_offline(ROOT, drive, ours, args.particles, args.seed)
            run_offline(args.reference_root, drive, theirs, args.particles, args.seed)
            new, reference = read_all(ours), read_all(theirs)
            difference = first_difference(new, reference)
            print(json.dumps({'drive': str(drive), 'same': difference is None, 'difference': difference,
                              'messages': sum(len(v) for v in new.values()),
                              'topics': len(new)}), flush=True)
            failed |= difference is not None
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
