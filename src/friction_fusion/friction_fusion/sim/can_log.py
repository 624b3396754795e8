"""A simulated drive's chassis signals as CAN frames through a DBC, written as a CAN log.

Each DBC message the mapping reads is sent at its DBC cycle time (GenMsgCycleTime; 10 ms when the
DBC gives none) with its signals at the DBC's resolution, the way the car's ECUs put them on the
bus: the values of chassis sample k, clipped to each signal's range, in the two milliseconds before
its stamp (one slot per message, as ECUs transmit in turn), so that the stamp is the instant the
sample is complete on the bus, where ``import_can`` samples it. The log format follows the
file name (python-can: .blf, .asc, .log candump, .trc, ...).
"""
from __future__ import annotations

import os
from pathlib import Path

from friction_io.cli import UserError, one_line

from .drive import CHASSIS_PERIOD_NS, Drive, chassis_fields

LAST_SLOT_NS = 100_000           # the last message 0.1 ms before the sample's stamp
SLOT_NS = 300_000                # one message every 0.3 ms


def message_schedule(mapping) -> list:
    """(cantools message, every how many chassis samples, delay after the stamp [ns], negative) per
    message, in frame-ID order."""
    plans = sorted(mapping.messages.values(), key=lambda p: p.frame_id)
    first = -LAST_SLOT_NS - SLOT_NS * (len(plans) - 1)
    out = []
    for slot, plan in enumerate(plans):
        cycle_ns = int(plan.message.cycle_time or 10) * 1_000_000
        every = max(1, int(round(cycle_ns / CHASSIS_PERIOD_NS)))
        out.append((plan.message, every, first + SLOT_NS * slot))
    return out


def can_frames(drive: Drive, mapping, extra=None):
    """Yield (timestamp [s], frame id, is_extended, data) of the drive in time order.

    ``extra(k)``: {(message, signal): physical} for signals the inverse mapping needs besides the
    chassis fields (a gear-ratio signal)."""
    schedule = message_schedule(mapping)
    templates = {m.name: {s.name: 0 for s in m.signals} for m, _, _ in schedule}
    counters = {m.name: [s.name for s in m.signals if 'COUNTER' in s.name.upper()] for m, _, _ in schedule}
    sent = dict.fromkeys(templates, 0)
    for k, stamp in enumerate(drive.chassis_stamp_ns.tolist()):
        due = [(m, delay) for m, every, delay in schedule if k % every == 0]
        if not due:
            continue
        raw = mapping.raw_values(chassis_fields(drive, k), extra(k) if extra else None)
        for message, delay in due:
            values = dict(templates[message.name])
            values.update(raw.get(message.name, {}))
            for name in counters[message.name]:     # alive counters, as ECUs send them
                values[name] = sent[message.name] % 16
            sent[message.name] += 1
            data = message.encode(values, scaling=False, padding=False, strict=False)
            yield (stamp + delay) * 1e-9, message.frame_id, message.is_extended_frame, data


def check_can_log_path(path: str | os.PathLike) -> Path:
    """The CAN log's path, checked before a drive is simulated: a format python-can writes, a new
    file in an existing directory; UserError (one line) otherwise."""
    from can.io.logger import MESSAGE_WRITERS
    path = Path(path)
    suffixes = [s.lower() for s in path.suffixes if s.lower() != '.gz']
    if not suffixes or suffixes[-1] not in MESSAGE_WRITERS:
        raise UserError(f'--can-log {path}: python-can writes {", ".join(sorted(MESSAGE_WRITERS))} (optionally .gz)')
    if path.exists():
        raise UserError(f'CAN log {path} exists; remove it or choose another name')
    if not path.parent.is_dir():
        raise UserError(f'directory of the CAN log {path} does not exist')
    return path


def write_can_log(drive: Drive, path: str | os.PathLike, dbc=None, mapping_path=None, extra=None) -> int:
    """Write the drive's CAN frames to ``path``; returns the number of frames. UserError (one line)
    for a format python-can cannot write or a bad DBC/mapping."""
    import can
    from vehicle_dynamics_estimator.can_mapping import default_paths, load_mapping
    default_dbc, default_mapping = default_paths()
    try:
        mapping = load_mapping(mapping_path or default_mapping, dbc or default_dbc)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    path = check_can_log_path(path)
    try:
        writer = can.Logger(str(path))
    except (ValueError, ImportError, OSError) as exc:
        raise UserError(f'cannot write CAN log {path}: {one_line(exc)}') from None
    count = 0
    try:
        for timestamp, frame_id, extended, data in can_frames(drive, mapping, extra):
            writer.on_message_received(can.Message(timestamp=timestamp, arbitration_id=frame_id,
                                                   is_extended_id=extended, data=data, channel=0))
            count += 1
    except BaseException:
        writer.stop()
        path.unlink(missing_ok=True)
        raise
    writer.stop()
    return count
