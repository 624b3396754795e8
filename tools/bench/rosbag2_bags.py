"""Every bag tool over the test bags of a rosbag2 checkout: messages read against messages held.

    tools/bench/rosbag2_bags.py ROSBAG2_CHECKOUT      (e.g. a clone of github.com/ros2/rosbag2)

The bags are those of the test folders of ros2bag, rosbag2_py, rosbag2_tests, rosbag2_transport
and rosbag2_cpp (test/rosbag2_cpp/bags). A directory with metadata.yaml, or whose files are all
named DIR_N.ext (a split bag without metadata.yaml), is one bag; any other bag file is a bare bag.
Expected: the count of the bag's own tables (sqlite3: rows of every file's messages table) or of
its MCAP files (the mcap package's reader: summary statistics, else every message record). Per
bag, one line:

- bag_info: ``friction_fusion bag_info --json`` (exit code 2: its one error line);
- read: ``friction_io.bag.read_bag(decode=False)``; decoded: ``read_bag()`` (what decodes with
  the bag's definitions or ours; a refusal is its one line);
- reindex: ``friction_fusion reindex`` on a copy (a bare file in a directory of its own), then
  bag_info and rosbags' AnyReader on the reindexed copy, and the -shm/-wal files left beside it.

The last line: every message of every bag read, as a total, for bag_info, read, and after reindex.
Bags are copied before anything is run on them; the checkout is left as it is.
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import sqlite3
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TEST_FOLDERS = ['ros2bag/test/resources', 'rosbag2_py/test/resources', 'rosbag2_tests/resources',
                'rosbag2_tests/test/resources', 'rosbag2_transport/test/resources',
                'rosbag2_cpp/test/rosbag2_cpp/bags']
BAG_FILE = re.compile(r'\.(db3|mcap)(\.zstd)?$')


def find_bags(checkout: Path) -> list[Path]:
    bags = []
    for folder in TEST_FOLDERS:
        base = checkout / folder
        if not base.is_dir():
            continue
        directories = sorted({p.parent for p in base.rglob('*') if p.is_file() and BAG_FILE.search(p.name)})
        for directory in directories:
            files = sorted(p for p in directory.iterdir() if p.is_file() and BAG_FILE.search(p.name))
            split = all(re.fullmatch(rf'{re.escape(directory.name)}_\d+\.(db3|mcap)', p.name) for p in files)
            if (directory / 'metadata.yaml').exists() or split:
                bags.append(directory)
            else:
                bags.extend(files)
    return bags


def expected_count(bag: Path) -> tuple[str, int]:
    """(storage, messages) from the bag's own files, not from our reader."""
    files = [bag] if bag.is_file() else sorted(p for p in bag.iterdir() if BAG_FILE.search(p.name))
    total, storage = 0, ''
    for file in files:
        if file.name.endswith('.db3'):
            storage = 'sqlite3'
            conn = sqlite3.connect(f'file:{file.resolve()}?immutable=1', uri=True)
            total += conn.execute('SELECT COUNT(*) FROM messages').fetchone()[0]
            conn.close()
        elif file.name.endswith('.mcap'):
            from mcap.reader import make_reader
            storage = 'mcap'
            with open(file, 'rb') as handle:
                reader = make_reader(handle)
                summary = reader.get_summary()
                if summary is not None and summary.statistics is not None:
                    total += summary.statistics.message_count
                else:
                    handle.seek(0)
                    total += sum(1 for _ in make_reader(handle).iter_messages())
    return storage, total


def run_tool(executable: str, bag: Path, root: Path = ROOT) -> tuple[int | None, str]:
    """(messages, '') from a friction_fusion tool's JSON line, or (None, its error line)."""
    args = [str(root / 'run'), 'friction_fusion', executable, str(bag)] + (['--json'] if executable == 'bag_info' else [])
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        return None, f'exit {proc.returncode}: {lines[-1] if lines else ""}'
    return json.loads(proc.stdout.strip().splitlines()[-1])['messages'], ''


def read_count(bag: Path, decode: bool) -> tuple[int | None, str]:
    from friction_io.bag import read_bag
    from friction_io.cli import UserError
    try:
        return sum(1 for _ in read_bag(bag, decode=decode)), ''
    except UserError as exc:
        return None, str(exc)


def rosbags_count(bag: Path) -> int | str:
    from rosbags.highlevel import AnyReader
    from friction_io.bag import typestore
    try:
        with AnyReader([bag], default_typestore=typestore()) as reader:
            return sum(1 for _ in reader.messages())
    except Exception as exc:  # noqa: BLE001 - another reader's refusal is a figure here
        return f'refused ({type(exc).__name__})'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('checkout', type=Path, help='a rosbag2 source tree')
    parser.add_argument('--root', type=Path, default=ROOT, help='the project tree whose ./run runs the '
                        'tools (another checkout, to compare; the readers are those of the Python '
                        'environment this runs in)')
    args = parser.parse_args()
    bags = find_bags(args.checkout)
    if not bags:
        print(f'no test bags under {args.checkout}', file=sys.stderr)
        return 2
    totals = {'expected': 0, 'bag_info': 0, 'read': 0, 'reindexed': 0}
    refused = []
    print(f'{"bag":72s} {"storage":7s} {"expected":>8s} {"bag_info":>8s} {"read":>6s} {"decoded":>7s} '
          f'{"reindex":>7s} {"after":>6s} {"rosbags":>7s} stray')
    with tempfile.TemporaryDirectory(prefix='rosbag2_bags_') as tmp:
        for k, bag in enumerate(bags):
            name = str(bag.relative_to(args.checkout))
            storage, expected = expected_count(bag)
            info, info_error = run_tool('bag_info', bag, args.root)
            read, _ = read_count(bag, decode=False)
            decoded, decode_error = read_count(bag, decode=True)
            copy = Path(tmp) / f'{k}' / (bag.stem if bag.is_file() else bag.name)
            copy.parent.mkdir()
            if bag.is_file():
                copy.mkdir()
                shutil.copy(bag, copy / bag.name)
            else:
                shutil.copytree(bag, copy)
            reindexed, reindex_error = run_tool('reindex', copy, args.root)
            after, _ = run_tool('bag_info', copy, args.root)
            stray = sorted(p.name for p in copy.iterdir() if p.name.endswith(('-shm', '-wal', '.reindex', '.tmp')))
            other = rosbags_count(copy)

            def cell(value, width):
                return f'{"-" if value is None else value:>{width}}'
            print(f'{name:72s} {storage:7s} {expected:8d} {cell(info, 8)} {cell(read, 6)} {cell(decoded, 7)} '
                  f'{cell(reindexed, 7)} {cell(after, 6)} {other!s:>7s} {",".join(stray) or "none"}')
            for label, error in (('bag_info', info_error), ('decoded', decode_error), ('reindex', reindex_error)):
                if error:
                    print(f'    {label}: {error}')
            if info is None:
                refused.append(name)
            totals['expected'] += expected
            totals['bag_info'] += info or 0
            totals['read'] += read or 0
            totals['reindexed'] += after or 0
    print(f'{len(bags)} bags, {totals["expected"]} messages held; read by bag_info {totals["bag_info"]}, '
          f'by read_bag {totals["read"]}, by bag_info after reindex {totals["reindexed"]}; '
          f'refused with a reason: {len(refused)} ({", ".join(refused) or "none"})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
