"""What a small piece of code costs right after the thread has paused, against back to back: one
JSON line per (probe, pause) (docs/benchmarks.md).

At the recorded rate the graph's loop sleeps between messages (10 ms between chassis messages,
50 ms between road measurements), and every callback then runs after a pause. On a shared VM the
caches and branch predictors may have been taken by other work meanwhile, and the same code then
costs more. Each probe here is timed (wall clock, ``time.perf_counter_ns``) as the first thing
after ``time.sleep(pause)``, ``--trials`` times per pause; pause 0 is back to back (no sleep).
``--wait spin`` spends the pause in a Python loop reading the clock instead of sleeping: the
thread never gives up its CPU, so what is lost meanwhile is not lost to the thread's sleep.
The probes, none of them touching DDS:

- ``empty_call``: a Python function that returns its argument;
- ``numpy_add``: ``np.add`` of two (100,) float arrays into a third;
- ``chassis_decode``: ``friction_io.cdr`` decoding a /vehicle/chassis message of the bag;
- ``chassis_encode``: encoding those fields back into CDR.

    python tools/bench/after_pause.py [--bag BAG] [--trials K] [--pauses 0,0.001,0.005,0.05]
        [--wait sleep|spin]

Prints the median and p90 in µs per probe and pause, and the ratio of the median to the
probe's median back to back. A missing or unreadable bag, or one without /vehicle/chassis, is one
``error:`` line, exit 2.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def probes(bag: str) -> dict:
    """name -> a callable of no arguments (each made and called once beforehand)."""
    from friction_io import cdr
    from friction_io.bag import read_bag
    from friction_msgs.msg import ChassisSignals
    first = next(iter(read_bag(bag, ['/vehicle/chassis'], required=['/vehicle/chassis'])))
    raw = first.rawdata
    decode, encode = cdr.decoder(ChassisSignals), cdr.encoder(ChassisSignals)
    fields = decode(raw)
    stamp = fields.pop('stamp_ns', None)
    fields.pop('frame_id', None)
    a, b, out = np.ones(100), np.ones(100), np.empty(100)

    def empty(x=None):
        return x

    made = {'empty_call': empty,
            'numpy_add': lambda: np.add(a, b, out=out),
            'chassis_decode': lambda: decode(raw),
            'chassis_encode': lambda: encode(fields, stamp)}
    for probe in made.values():
        probe()
    return made


def spin(seconds: float) -> None:
    """Wait ``seconds`` without giving up the CPU."""
    clock = time.perf_counter
    end = clock() + seconds
    while clock() < end:
        pass


def time_after(probe, pause: float, trials: int, wait=time.sleep) -> np.ndarray:
    """Wall ns of ``probe()`` as the first thing after ``wait(pause)``, per trial."""
    clock = time.perf_counter_ns
    out = np.empty(trials)
    for i in range(trials):
        if pause > 0:
            wait(pause)
        else:
            probe()                  # back to back: the previous call was this probe
        start = clock()
        probe()
        out[i] = clock() - start
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--bag', default=str(ROOT / 'bags' / 'calibration'))
    parser.add_argument('--trials', type=int, default=200)
    parser.add_argument('--pauses', default='0,0.001,0.005,0.05',
                        help='comma-separated pauses in seconds (0: back to back)')
    parser.add_argument('--wait', choices=('sleep', 'spin'), default='sleep',
                        help='how the pause is spent (default sleep; spin: a busy loop)')
    args = parser.parse_args(argv)
    try:
        pauses = [float(p) for p in args.pauses.split(',')]
    except ValueError:
        print(f'error: --pauses takes comma-separated seconds, got {args.pauses!r}', file=sys.stderr)
        return 2
    if args.trials < 1 or any(p < 0 for p in pauses):
        print('error: --trials must be positive and every pause at least 0', file=sys.stderr)
        return 2
    if not Path(args.bag).exists():
        print(f'error: no bag {args.bag}', file=sys.stderr)
        return 2
    from friction_io.cli import UserError
    try:
        made = probes(args.bag)
    except UserError as exc:            # not a bag, or no /vehicle/chassis in it
        print(f'error: {exc}', file=sys.stderr)
        return 2
    for name, probe in made.items():
        warm = None
        for pause in pauses:
            us = time_after(probe, pause, args.trials, time.sleep if args.wait == 'sleep' else spin) * 1e-3
            median = float(np.median(us))
            if pause == 0:
                warm = median
            print(json.dumps({'probe': name, 'pause_s': pause, 'wait': args.wait, 'trials': args.trials,
                              'median_us': round(median, 2),
                              'p90_us': round(float(np.percentile(us, 90)), 2),
                              'ratio_to_back_to_back': None if warm is None else round(median / warm, 1)}),
                  flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
