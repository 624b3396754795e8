"""``vehicle_dynamics_estimator import_can LOG... -o BAG [--dbc FILE --mapping FILE] [--with BAG]
[--rate HZ] [--storage mcap|sqlite3]``: CAN logs to a rosbag2 with /vehicle/chassis.

Every log format python-can reads (candump .log, Vector .asc and .blf, PEAK .trc, .csv, .db, and
those gzip-compressed) is decoded through the DBC and the mapping as ``can_bridge`` decodes the
bus (can_decoder), and sampled at ``--rate`` from the latest values on the log's own clock
(can_sampling): the header stamps are the log's timestamps, so the chassis lines up with the
road-sensor topics of the same drive recorded elsewhere. Several logs of one drive are read as one,
in time order. ``--with BAG`` copies that bag's other topics into the output (its own
/vehicle/chassis is replaced). Without ``--dbc`` and ``--mapping`` the simulated car's DBC and
mapping (config/friction_sim.dbc, friction_sim_can.yaml) are used. Prints one JSON line: frames,
samples, every rejection counted.
"""
from __future__ import annotations

import argparse
import heapq
import sys
import time
from pathlib import Path

from friction_io.cli import UserError, one_line, print_json_line, run_cli

from .can_decoder import ChassisDecoder
from .can_mapping import default_paths, load_mapping
from .can_sampling import sample_frames

CHASSIS = '/vehicle/chassis'


def load(dbc, mapping):
    """The mapping checked against its DBC (defaults: the simulated car's); UserError on a mistake."""
    if (dbc is None) != (mapping is None):
        raise UserError('--dbc and --mapping go together (a mapping names the signals of its DBC)')
    if dbc is None:
        dbc, mapping = default_paths()
    try:
        return load_mapping(mapping, dbc)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def log_frames(path: Path):
    """(t_ns, id, data, extended, error, remote) of one log in its order; UserError when python-can
    cannot read it."""
    import can
    if not path.is_file():
        raise UserError(f'CAN log not found: {path}')
    suffixes = [s.lower() for s in path.suffixes]
    kwargs = {'relative_timestamp': False} if '.asc' in suffixes else {}   # .asc: the header's date
    try:
        reader = can.LogReader(str(path), **kwargs)
    except Exception as exc:  # noqa: BLE001 - unknown suffix, unreadable header: the user's file
        raise UserError(f'cannot read CAN log {path}: {one_line(exc)}') from None
    count = 0
    try:
        with reader:
            for msg in reader:
                count += 1
                yield (int(round(msg.timestamp * 1e9)), msg.arbitration_id, msg.data, msg.is_extended_id,
                       msg.is_error_frame, msg.is_remote_frame)
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - python-can raises many kinds for a corrupt log
        raise UserError(f'cannot read CAN log {path} (after {count} frames): {one_line(exc)}') from None
    if count == 0:
        raise UserError(f'CAN log {path} holds no CAN frame python-can can read')


def merged_frames(paths) -> object:
    """The frames of several logs of one drive in time order (each log is in its own order)."""
    return heapq.merge(*(log_frames(Path(p)) for p in paths), key=lambda f: f[0])


def import_can(logs, output, dbc=None, mapping=None, with_bag=None, rate_hz: float = 100.0,
               storage: str = 'mcap') -> dict:
    from friction_io.bag import BagWriter, read_bag
    started = time.perf_counter()
    plan = load(dbc, mapping)
    if not rate_hz > 0 or rate_hz > 10000:
        raise UserError(f'--rate must be in (0, 10000] Hz, got {rate_hz}')
    for path in logs:
        if not Path(path).is_file():
            raise UserError(f'CAN log not found: {path}')
    decoder = ChassisDecoder(plan)
    written = {CHASSIS: 0}
    copied = dropped = 0
    first = last = None
    samples = ((f['stamp_ns'], 0, f) for f in sample_frames(merged_frames(logs), decoder, rate_hz))
    streams = [samples]
    if with_bag is not None:
        others = ((m.log_time_ns, 1, m) for m in read_bag(with_bag, decode=False))
        streams.append(others)
    with BagWriter(output, storage=storage) as writer:
        for t_ns, source, item in heapq.merge(*streams, key=lambda e: (e[0], e[1])):
            if source == 0:
                stamp = item.pop('stamp_ns')
                writer.write(CHASSIS, item, stamp)
                written[CHASSIS] += 1
                first = stamp if first is None else first
                last = stamp
            elif item.topic == CHASSIS:
                dropped += 1
            else:
                try:
                    writer.write_raw(item.topic, item.rawdata, item.log_time_ns, item.msgtype)
                except Exception as exc:  # noqa: BLE001 - a type our typestore lacks
                    raise UserError(f'--with {with_bag}: cannot copy topic {item.topic} ({item.msgtype}): '
                                    f'{one_line(exc)}') from None
                copied += 1
        counts = dict(writer.counts)
    if written[CHASSIS] == 0:
        import shutil
        shutil.rmtree(output, ignore_errors=True)
        raise UserError(f'no chassis sample: the logs carry none of the mapped messages '
                        f'({", ".join(p.name for p in plan.messages.values())}) of {plan.dbc_path}')
    summary = {
        'output': str(output), 'logs': [str(p) for p in logs], 'dbc': plan.dbc_path, 'mapping': plan.path,
        'rate_hz': rate_hz, 'written': counts, 'decoder': decoder.summary(),
        'first_stamp_ns': first, 'last_stamp_ns': last,
        'seconds': round(time.perf_counter() - started, 3),
    }
    if with_bag is not None:
        summary['copied_from_with'] = copied
        summary['chassis_replaced_from_with'] = dropped
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='vehicle_dynamics_estimator import_can', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('logs', nargs='+', metavar='LOG', help='CAN log(s) of one drive')
    parser.add_argument('-o', '--output', required=True, help='output rosbag2 (must not exist)')
    parser.add_argument('--dbc', help='DBC file of the car (with --mapping)')
    parser.add_argument('--mapping', help='mapping of ChassisSignals fields to DBC signals (with --dbc)')
    parser.add_argument('--with', dest='with_bag', metavar='BAG',
                        help='copy this bag\'s other topics (road sensor, truth) into the output')
    parser.add_argument('--rate', type=float, default=100.0, help='chassis sample rate [Hz] (default 100)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap', help='output storage')
    args = parser.parse_args(argv)
    print_json_line(import_can(args.logs, args.output, args.dbc, args.mapping, args.with_bag, args.rate,
                               args.storage))
    return 0


def entry_point() -> None:
    sys.exit(run_cli(main, prog='vehicle_dynamics_estimator import_can'))
