"""``friction_fusion bag_info BAG``: topics, types, message counts and time span of a rosbag2.

A cut bag (power loss, killed recorder) is listed up to its last complete record, with
``"truncated": true`` and where it is cut; chunks skipped for a failed CRC are listed too.
"""
from __future__ import annotations

import argparse
import sys

from friction_io.bag import BagReport, read_bag
from friction_io.cli import print_json_line, run_cli


def summarise(path) -> dict:
    topics: dict[str, dict] = {}
    first = last = None
    report = BagReport()
    for item in read_bag(path, report=report, decode=False):
        entry = topics.setdefault(item.topic, {'type': item.msgtype, 'count': 0})
        entry['count'] += 1
        first = item.log_time_ns if first is None else min(first, item.log_time_ns)
        last = item.log_time_ns if last is None else max(last, item.log_time_ns)
    duration = 0.0 if first is None else (last - first) * 1e-9
    return {'bag': str(path), 'duration_s': round(duration, 6), 'topics': topics,
            'messages': report.messages, 'truncated': report.truncated,
            'cut': [{'file': f, 'byte': b, 'reason': r} for f, b, r in report.cuts],
            'last_log_time_ns': last,
            'skipped_chunks': [{'file': f, 'byte': b, 'reason': r} for f, b, r in report.bad_chunks]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion bag_info', description=__doc__)
    parser.add_argument('bag', help='rosbag2 directory or file (mcap or sqlite3)')
    parser.add_argument('--json', action='store_true', help='one JSON line instead of a table')
    args = parser.parse_args(argv)
    summary = summarise(args.bag)
    if args.json:
        print_json_line(summary)
        return 0
    print(f"{summary['bag']}: {summary['duration_s']:.2f} s")
    for topic, entry in sorted(summary['topics'].items()):
        print(f"  {topic:34s} {entry['type']:44s} {entry['count']:8d}")
    return 0


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion bag_info'))
