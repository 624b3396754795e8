"""Recorder CPU at a fixed message rate: one JSON line (docs/bags.md, "Power cuts").

Starts `friction_fusion record` on the input topics, replays a bag into it with its recorded
timing scaled by --rate, and reads the recorder's CPU time (user + system, /proc) from just
before the replay to just after the last message was recorded. Run inside the private network
namespace (tools/local_graph.sh) like every graph benchmark.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOPICS = ['/vehicle/chassis', '/road/surface', '/ground_truth/road']


def cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--bag', default=str(ROOT / 'bags' / 'calibration'))
    parser.add_argument('--rate', type=float, default=4.0)
    parser.add_argument('--storage', default='mcap')
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix='bench_record_'))
    out = work / 'rec'
    recorder = subprocess.Popen([str(ROOT / 'run'), 'friction_fusion', 'record', '-o', str(out), *TOPICS,
                                 '--discover', '0', '--idle', '2', '--storage', args.storage],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while 'record: ready' not in recorder.stderr.readline():
        if recorder.poll() is not None:
            print(recorder.stderr.read(), file=sys.stderr)
            return 1
    start_cpu, start = cpu_s(recorder.pid), time.monotonic()
    replay = subprocess.run([str(ROOT / 'run'), 'friction_fusion', 'replay', args.bag, '--rate', str(args.rate),
                             '--topics', *TOPICS], capture_output=True, text=True)
    published = sum(json.loads(replay.stdout.strip().splitlines()[-1])['published'].values())
    wall = time.monotonic() - start
    # The recorder drains what it received, then stops --idle 2 s after the last message;
    # the CPU is read at the end of the replay plus 0.5 s (drained, idle time excluded).
    time.sleep(0.5)
    cpu = cpu_s(recorder.pid) - start_cpu
    stdout, _ = recorder.communicate(timeout=60)
    recorded = json.loads(stdout.strip().splitlines()[-1])['messages']
    shutil.rmtree(work, ignore_errors=True)
    print(json.dumps({'storage': args.storage, 'rate': args.rate, 'published': published, 'recorded': recorded,
                      'msg_per_s': round(published / wall, 1), 'recorder_cpu_s': round(cpu, 3),
                      'recorder_cpu_pct': round(100 * cpu / wall, 1),
                      'us_per_msg': round(1e6 * cpu / max(recorded, 1), 1)}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
