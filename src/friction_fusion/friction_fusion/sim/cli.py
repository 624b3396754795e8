"""``friction_fusion simulate --scenario NAME|FILE.yaml [--seed S] [--storage mcap|sqlite3] -o BAG
[--can-log FILE.blf|.log|.asc [--dbc FILE --mapping FILE]]``

Simulates a drive and writes /vehicle/chassis (100 Hz), /road/surface (20 Hz) and
/ground_truth/road (stamped like each road measurement) to a rosbag2. Same seed, same bag, byte
for byte. With ``--can-log`` the chassis signals are also written as CAN frames through a DBC
(default: the simulated car's, vehicle_dynamics_estimator/config/friction_sim.dbc) at its
resolution and cycle times (sim/can_log.py; docs/can.md). Prints one JSON line: counts,
duration, timing.
"""
from __future__ import annotations

import argparse
import sys
import time

from friction_io.cli import UserError, print_json_line, run_cli

from .drive import simulate_drive, write_bag
from .scenario import bundled_scenarios, load_scenario


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion simulate', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', required=True,
                        help=f'bundled scenario ({", ".join(bundled_scenarios())}) or a YAML file')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='rosbag2 storage (default mcap, as ros2 bag record on Jazzy)')
    parser.add_argument('-o', '--output', required=True, help='output bag directory (must not exist)')
    parser.add_argument('--can-log', metavar='FILE',
                        help='also write the chassis signals as CAN frames to this log (.blf, .asc, .log, ...)')
    parser.add_argument('--dbc', help='DBC of --can-log (default: the simulated car\'s)')
    parser.add_argument('--mapping', help='mapping file of --dbc (default: the simulated car\'s)')
    args = parser.parse_args(argv)
    if (args.dbc is None) != (args.mapping is None):
        raise UserError('--dbc and --mapping go together (a mapping names the signals of its DBC)')
    if args.dbc and not args.can_log:
        raise UserError('--dbc and --mapping need --can-log')
    if args.seed < 0:
        raise UserError(f'--seed must be non-negative, got {args.seed}')
    if args.can_log:                 # the user's mistakes before the drive is simulated
        from vehicle_dynamics_estimator.can_mapping import default_paths, load_mapping
        from .can_log import check_can_log_path
        check_can_log_path(args.can_log)
        try:
            load_mapping(args.mapping or default_paths()[1], args.dbc or default_paths()[0])
        except ValueError as exc:
            raise UserError(str(exc)) from None
    scenario = load_scenario(args.scenario)
    start = time.perf_counter()
    drive = simulate_drive(scenario, seed=args.seed)
    simulated = time.perf_counter()
    counts = write_bag(drive, args.output, storage=args.storage)
    written = time.perf_counter()
    extra = {}
    if args.can_log:
        from .can_log import write_can_log
        extra['can_log'] = args.can_log
        extra['can_frames'] = write_can_log(drive, args.can_log, args.dbc, args.mapping)
        extra['can_write_s'] = round(time.perf_counter() - written, 3)
    print_json_line({**extra, 'bag': args.output, 'scenario': scenario.name, 'seed': args.seed,
                     'storage': args.storage, 'duration_s': round(drive.duration, 3),
                     'counts': counts, 'clutter': int(drive.truth_clutter.sum()),
                     'simulate_s': round(simulated - start, 3), 'write_s': round(written - simulated, 3)})
    return 0


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion simulate'))
