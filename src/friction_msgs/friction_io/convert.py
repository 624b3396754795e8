"""One dict of message fields -> a rosbags or an rclpy message.

The cores return plain dicts named after the message fields. An offline tool turns them into
rosbags messages for a bag, a node into rclpy messages for a topic, through the two functions
below, so both carry identical content. Array fields may be numpy arrays or sequences.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time (rosbags or rclpy) -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def split_ns(stamp_ns: int) -> tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec)."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return sec, nanosec


def _rosbags_value(field_type, value):
    """Coerce a Python value to what rosbags expects for a field (numpy arrays for numeric arrays)."""
    kind, detail = field_type
    if kind in ('array', 'sequence'):
        elem = detail[0]
        if elem[0] == 1 and elem[1] != 'string':  # primitive numeric element
            return np.asarray(value, dtype=_NUMPY_DTYPE[elem[1]])
        return list(value)
    if kind == 1:  # base type
        if detail == 'string':
            return str(value)
        if detail == 'bool':
            return bool(value)
        if detail in ('float32', 'float64'):
            return float(value)
        return int(value)
    return value


_NUMPY_DTYPE = {
    'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8, 'uint8': np.uint8,
    'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
    'int64': np.int64, 'uint64': np.uint64, 'float32': np.float32, 'float64': np.float64,
}


def to_rosbags(typestore, typename: str, fields: Mapping[str, Any], stamp_ns: int | None = None,
               frame_id: str = ''):
    """Build a rosbags message of ``typename`` from ``fields``; a missing header comes from ``stamp_ns``."""
    cls, field_list = _field_plan(typestore, typename)
    kwargs = {}
    for name, ftype in field_list:
        if name == 'header' and 'header' not in fields:
            sec, nanosec = split_ns(stamp_ns or 0)
            time_cls = typestore.types['builtin_interfaces/msg/Time']
            header_cls = typestore.types['std_msgs/msg/Header']
            kwargs['header'] = header_cls(stamp=time_cls(sec=sec, nanosec=nanosec), frame_id=frame_id)
            continue
        if name not in fields:
            raise KeyError(f'{typename}: field {name!r} missing from core output')
        kwargs[name] = _rosbags_value(ftype, fields[name])
    return cls(**kwargs)


_PLANS: dict = {}


def _field_plan(typestore, typename: str):
    """(message class, [(field name, normalised field type)]) of a type, computed once."""
    key = (id(typestore), typename)
    plan = _PLANS.get(key)
    if plan is None:
        # rosbags field type: (nodetype, detail); nodetype 1 base, 2 name, 3 array, 4 sequence
        fields = [(name, _normalise_ftype(ftype)) for name, ftype in typestore.fielddefs[typename][1]]
        plan = _PLANS[key] = (typestore.types[typename], fields)
    return plan


def _normalise_ftype(ftype):
    """rosbags field type tuple -> ('array'|'sequence'|1|2, detail) with element (1, basetype)."""
    nodetype, detail = ftype
    value = getattr(nodetype, 'value', nodetype)
    if value in (3, 4):  # ARRAY, SEQUENCE: detail = (element, length)
        elem, _ = detail
        enode, edetail = elem
        evalue = getattr(enode, 'value', enode)
        if evalue == 1:
            base = edetail[0] if isinstance(edetail, tuple) else edetail
            return ('array' if value == 3 else 'sequence', ((1, base),))
        return ('array' if value == 3 else 'sequence', ((evalue, edetail),))
    if value == 1:
        base = detail[0] if isinstance(detail, tuple) else detail
        return (1, base)
    return (value, detail)


def to_rclpy(msg_cls, fields: Mapping[str, Any], stamp_ns: int | None = None, frame_id: str = ''):
    """Build an rclpy message of class ``msg_cls`` from ``fields`` (same dict as :func:`to_rosbags`)."""
    msg = msg_cls()
    for name, slot_type in msg_cls.get_fields_and_field_types().items():
        if name == 'header' and 'header' not in fields:
            sec, nanosec = split_ns(stamp_ns or 0)
            msg.header.stamp.sec = sec
            msg.header.stamp.nanosec = nanosec
            msg.header.frame_id = frame_id
            continue
        if name not in fields:
            raise KeyError(f'{msg_cls.__name__}: field {name!r} missing from core output')
        value = fields[name]
        if slot_type.startswith('sequence<') or '[' in slot_type:
            if 'string' in slot_type:
                value = [str(v) for v in value]
            elif 'double' in slot_type or 'float' in slot_type:
                value = np.asarray(value, dtype=np.float64 if 'double' in slot_type else np.float32)
            elif 'boolean' in slot_type:
                value = [bool(v) for v in value]
            else:
                value = np.asarray(value).astype(_RCLPY_INT[slot_type.split('<')[-1].split('[')[0].rstrip('>')])
        elif slot_type in ('double', 'float'):
            value = float(value)
        elif slot_type == 'boolean':
            value = bool(value)
        elif slot_type == 'string':
            value = str(value)
        else:
            value = int(value)
        setattr(msg, name, value)
    return msg


_RCLPY_INT = {
    'octet': np.uint8, 'uint8': np.uint8, 'int8': np.int8, 'uint16': np.uint16, 'int16': np.int16,
    'uint32': np.uint32, 'int32': np.int32, 'uint64': np.uint64, 'int64': np.int64,
}


def message_to_fields(msg) -> dict:
    """A rosbags or rclpy message -> dict of its top-level fields (arrays as numpy), header as stamp_ns."""
    if hasattr(msg, 'get_fields_and_field_types'):
        names = list(msg.get_fields_and_field_types())
    else:
        names = list(msg.__dataclass_fields__)
    out = {}
    for name in names:
        value = getattr(msg, name)
        if name == 'header':
            out['stamp_ns'] = stamp_to_ns(value.stamp)
            out['frame_id'] = value.frame_id
        elif isinstance(value, (list, tuple, np.ndarray)) or type(value).__name__ == 'array':
            out[name] = list(value) if (len(value) and isinstance(value[0], str)) else np.asarray(value)
        else:
            out[name] = value
    return out


def message_class(typename: str):
    """'pkg/msg/Name' -> the generated rclpy message class (imports the package lazily)."""
    import importlib
    try:
        package, kind, name = typename.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        from .cli import UserError
        raise UserError(f'message type {typename} is not available in this environment') from None
