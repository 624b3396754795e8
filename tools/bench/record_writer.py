"""The recorder's writing cost alone, per message: today's flushing writer against rosbags' writer
(the recorder's before 2026-12-16), on the same CDR messages. One JSON line per writer/storage.

The live figure (tools/bench/record_cpu.py) is dominated by rclpy's per-message executor cost
and moves with the machine's load; this isolates what changed. Flushes are as the recorder makes
them at --flush-every 1 with the drive replayed at --rate (every rate x 140 messages here).
"""
import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--bag', default=str(ROOT / 'bags' / 'paper'))
    parser.add_argument('--rate', type=float, default=4.0)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    from friction_io.bag import TOPICS, BagWriter, read_bag
    from friction_io.bag_stream import FlushingBagWriter
    messages = [(m.topic, m.rawdata, m.log_time_ns) for m in read_bag(args.bag, decode=False)]
    span_s = (messages[-1][2] - messages[0][2]) * 1e-9
    flush_every = max(1, int(len(messages) / span_s * args.rate))
    work = Path(tempfile.mkdtemp(prefix='bench_writer_'))
    for storage in ('mcap', 'sqlite3'):
        for name in ('rosbags', 'flushing'):
            best = None
            for i in range(args.repeat):
                out = work / f'{name}_{storage}_{i}'
                start = time.process_time()
                if name == 'rosbags':
                    with BagWriter(out, storage=storage) as writer:
                        for topic, raw, log_time in messages:
                            writer.write_raw(topic, raw, log_time, TOPICS[topic])
                else:
                    with FlushingBagWriter(out, storage=storage) as writer:
                        for n, (topic, raw, log_time) in enumerate(messages, 1):
                            writer.write_raw(topic, raw, log_time, TOPICS[topic])
                            if n % flush_every == 0:
                                writer.flush()
                cpu = time.process_time() - start
                best = cpu if best is None else min(best, cpu)
                shutil.rmtree(out)
            print(json.dumps({'writer': name, 'storage': storage, 'messages': len(messages),
                              'flush_every_messages': flush_every if name == 'flushing' else None,
                              'cpu_s': round(best, 3), 'us_per_msg': round(1e6 * best / len(messages), 2)}),
                  flush=True)
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
