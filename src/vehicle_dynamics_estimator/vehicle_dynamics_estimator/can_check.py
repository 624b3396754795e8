"""``vehicle_dynamics_estimator can_mapping --dbc FILE --mapping FILE [--compare DBC]``: what a
mapping reads from a DBC, to check it by eye and against another DBC.

Prints one line per ChassisSignals field: message (ID), signal, start bit, length, byte order,
signedness, factor, offset, range and the DBC's unit beside the mapping's unit and conversion,
then each timeout. ``--compare DBC`` checks that every message and signal the mapping reads is
defined the same in the other file (the car's real DBC against the project's test reproduction);
each difference is a line and the exit status is 1. A mapping that does not fit its DBC is one
error line, exit 2.
"""
from __future__ import annotations

import argparse
import sys

from friction_io.cli import UserError, run_cli

from .can_mapping import load_dbc, load_mapping

SIGNAL_FACTS = ('start', 'length', 'byte_order', 'is_signed', 'scale', 'offset', 'minimum', 'maximum')


def describe(mapping) -> list[str]:
    lines = []
    for name, plan in mapping.fields.items():
        for p in (plan if isinstance(plan, list) else [plan]):
            for role, slot in (('value', p.value), ('sign', p.sign_slot), ('ratio', p.ratio_slot)):
                if slot is None:
                    continue
                message = mapping.database.get_message_by_name(slot.message)
                signal = message.get_signal_by_name(slot.signal)
                lines.append(
                    f'{p.name if role == "value" else p.name + "." + role:32s} {slot.message}(0x{message.frame_id:X}) '
                    f'{slot.signal}: start {signal.start} length {signal.length} {signal.byte_order} '
                    f'{"signed" if signal.is_signed else "unsigned"} factor {signal.scale:g} offset {signal.offset:g} '
                    f'range [{signal.minimum}, {signal.maximum}] DBC unit {signal.unit or "-"!r}; '
                    + (f'x {p.factor:.6g} to SI' if role == 'value' else 'read as is')
                    + f'; timeout {slot.timeout_ns * 1e-9:g} s')
    return lines


def differences(mapping, other) -> list[str]:
    """Lines naming each message or signal the mapping reads that ``other`` defines differently."""
    out = []
    for plan in mapping.messages.values():
        mine = plan.message
        try:
            theirs = other.get_message_by_name(mine.name)
        except KeyError:
            out.append(f'{mine.name}: not in the other DBC')
            continue
        for attribute in ('frame_id', 'is_extended_frame', 'length'):
            if getattr(mine, attribute) != getattr(theirs, attribute):
                out.append(f'{mine.name}: {attribute} {getattr(mine, attribute)} here, {getattr(theirs, attribute)} there')
        for slot in plan.slots:
            a = mine.get_signal_by_name(slot.signal)
            try:
                b = theirs.get_signal_by_name(slot.signal)
            except KeyError:
                out.append(f'{mine.name}.{slot.signal}: not in the other DBC')
                continue
            for fact in SIGNAL_FACTS:
                if getattr(a, fact) != getattr(b, fact):
                    out.append(f'{mine.name}.{slot.signal}: {fact} {getattr(a, fact)} here, {getattr(b, fact)} there')
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='vehicle_dynamics_estimator can_mapping', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--dbc', required=True, help='DBC file')
    parser.add_argument('--mapping', required=True, help='mapping file (docs/can.md)')
    parser.add_argument('--compare', metavar='DBC', help='another DBC that must define the mapped messages the same')
    args = parser.parse_args(argv)
    try:
        mapping = load_mapping(args.mapping, args.dbc)
        other = load_dbc(args.compare) if args.compare else None
    except ValueError as exc:
        raise UserError(str(exc)) from None
    for line in describe(mapping):
        print(line)
    if other is None:
        return 0
    found = differences(mapping, other)
    for line in found:
        print(f'differs: {line}')
    count = sum(len(p.slots) for p in mapping.messages.values())
    print(f'{len(mapping.messages)} messages, {count} signals compared with {args.compare}: '
          f'{len(found)} difference(s)')
    return 1 if found else 0


def entry_point() -> None:
    sys.exit(run_cli(main, prog='vehicle_dynamics_estimator can_mapping'))
