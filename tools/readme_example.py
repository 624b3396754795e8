#!/usr/bin/env python3
"""README's example block: ``offline`` and ``evaluate`` on bags/paper, written into README.md or compared with it.

    python tools/readme_example.py            # run offline + evaluate, rewrite README's block
    python tools/readme_example.py --check    # run them, exit 1 if README's block differs
    python tools/readme_example.py --compare EVALUATION.txt   # say how a run's table differs (make demo)

The block lies between the markers ``<!-- example:begin -->`` and ``<!-- example:end -->``;
test/test_fusion_offline.py compares it with the same offline run. Run in the built environment.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / 'README.md'
DRIVE = ROOT / 'bags' / 'paper'
SEED, PARTICLES = 0, 100
BEGIN, END = '<!-- example:begin -->', '<!-- example:end -->'
COMMAND = f'./run friction_fusion offline bags/paper -o OUT --seed {SEED} --particles {PARTICLES}\n' \
          './run friction_fusion evaluate bags/paper OUT'


def readme_table(text: str) -> str:
    """The evaluate table inside README's example block (the fenced lines after the command)."""
    try:
        block = text.split(BEGIN, 1)[1].split(END, 1)[0]
    except IndexError:
        raise ValueError(f'README.md has no {BEGIN} ... {END} block') from None
    fenced = block.split('```')[1].strip('\n').splitlines()
    return '\n'.join(line for line in fenced if not line.startswith('$ ') and not line.startswith('  $ '))


def block(table: str) -> str:
    commands = '\n'.join('$ ' + line for line in COMMAND.splitlines())
    return f'{BEGIN}\n```\n{commands}\n{table}\n```\n{END}'


def run_table(out_dir: Path) -> str:
    """offline + evaluate on bags/paper, the table evaluate prints."""
    from friction_fusion.evaluation.evaluate import format_table
    from friction_fusion.evaluation.metrics import evaluate
    from friction_fusion.offline.pipeline import run_offline
    run_offline(DRIVE, out_dir, seed=SEED, particles=PARTICLES, show_progress=False)
    return format_table(evaluate(DRIVE, out_dir))


OFFLINE_ONLY = ('misclassified (retro.)',)   # the final best particle's history: no node publishes it


def _by_label(table: str) -> dict:
    """Lines keyed by their label (the text before the figures); the order is kept."""
    return {line[:25].strip(): line for line in table.splitlines()}


def compare(expected: str, got: str) -> list[str]:
    """The lines of ``got`` that differ from ``expected`` (matched by label), each beside README's.

    A line only the offline tools can give (OFFLINE_ONLY) may be absent from ``got``.
    """
    want, have = _by_label(expected), _by_label(got)
    lines = []
    for label, line in want.items():
        if label not in have:
            if label not in OFFLINE_ONLY:
                lines.append(f'  README: {line}\n  run:    (no such line)')
        elif have[label] != line:
            lines.append(f'  README: {line}\n  run:    {have[label]}')
    lines += [f'  README: (no such line)\n  run:    {line}' for label, line in have.items() if label not in want]
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--check', action='store_true', help='exit 1 if README.md differs from the run')
    mode.add_argument('--compare', metavar='EVALUATION_TXT', help='compare a saved evaluate table with README')
    args = parser.parse_args(argv)
    text = README.read_text()
    if args.compare:
        differing = compare(readme_table(text), Path(args.compare).read_text().strip('\n'))
        if differing:
            print('this run differs from README\'s example (offline on bags/paper):\n' + '\n'.join(differing))
        else:
            print('this run gives README\'s example table line for line')
        return 0
    with tempfile.TemporaryDirectory(prefix='readme_example_') as scratch:
        table = run_table(Path(scratch) / 'out')
    if args.check:
        differing = compare(readme_table(text), table)
        if differing:
            print('README.md example block differs from the code (run tools/readme_example.py):\n'
                  + '\n'.join(differing), file=sys.stderr)
            return 1
        return 0
    start, end = text.index(BEGIN), text.index(END) + len(END)
    README.write_text(text[:start] + block(table) + text[end:])
    print(table)
    return 0


if __name__ == '__main__':
    sys.exit(main())
