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
    build = _RCLPY_BUILDERS.get(msg_cls)
    if build is None:
        build = _RCLPY_BUILDERS[msg_cls] = _rclpy_builder(msg_cls)
    return build(fields, stamp_ns, frame_id)


_RCLPY_INT = {
    'octet': np.uint8, 'uint8': np.uint8, 'int8': np.int8, 'uint16': np.uint16, 'int16': np.int16,
    'uint32': np.uint32, 'int32': np.int32, 'uint64': np.uint64, 'int64': np.int64,
}
_RCLPY_BUILDERS: dict = {}


def _same(value):
    return value


def _rclpy_plan(msg_cls):
    """[(field name, converter of a core value to what the field holds)] of an rclpy message
    class; the header's converter is None.

    A numeric sequence is built as an ``array.array`` from the numpy array's bytes: the message
    keeps it as it is (copying an array.array is a memcpy), where handing it a numpy array costs
    a Python-level loop over its elements (100 µs for a 100-particle weight vector). A fixed-size
    array is a fresh numpy array, as the message's own setter makes it.
    """
    import array
    default = msg_cls()
    plan = []
    for name, slot_type in msg_cls.get_fields_and_field_types().items():
        if name == 'header':
            plan.append((name, None))
            continue
        if slot_type.startswith('sequence<') or '[' in slot_type:
            if 'string' in slot_type:
                convert = _strings
            elif 'boolean' in slot_type:
                convert = _booleans
            else:
                if 'double' in slot_type or 'float' in slot_type:
                    dtype = np.float64 if 'double' in slot_type else np.float32
                else:
                    dtype = _RCLPY_INT[slot_type.split('<')[-1].split('[')[0].rstrip('>')]
                held = getattr(default, name)
                if isinstance(held, array.array):       # a sequence: array.array of the C type
                    convert = _array_converter(array.array, held.typecode, dtype)
                else:                                    # a fixed-size array: numpy
                    convert = _numpy_converter(dtype)
        elif slot_type in ('double', 'float'):
            convert = float
        elif slot_type == 'boolean':
            convert = bool
        elif slot_type == 'string':
            convert = str
        else:
            convert = int
        plan.append((name, convert))
    return plan


def _fills_slots(msg_cls) -> bool:
    """True when an instance of the generated class may be filled slot by slot: its slots are
    exactly ``_<field>`` plus ``_check_fields``, and field checks are off (ROS_PYTHON_CHECK_FIELDS
    unset), so its setters would store the values as given."""
    fields = msg_cls.get_fields_and_field_types()
    slots = set(getattr(msg_cls, '__slots__', ()))
    return slots == {f'_{name}' for name in fields} | {'_check_fields'} and msg_cls()._check_fields is False


def _rclpy_builder(msg_cls):
    """A function (fields, stamp_ns, frame_id) -> message for one rclpy message class.

    The generated constructor runs every field's setter, makes a default of every field first
    (a Header and a Time for the header, copies of every sequence) and imports Header on every
    call; with checks off the setters only store. So where :func:`_fills_slots` holds, the
    message is made without its constructor and each slot gets the converted value the setter
    would have stored (test_messages checks both ways give equal messages and equal bytes).
    """
    plan = _rclpy_plan(msg_cls)
    if not _plan_fills_slots(msg_cls, plan):
        return _constructor_builder(msg_cls, plan)
    slots = [(name, f'_{name}', convert) for name, convert in plan]
    new = msg_cls.__new__
    header_cls = type(msg_cls().header) if any(c is None for _, c in plan) else None
    make_header = _header_maker(header_cls) if header_cls is not None else None

    def build(fields, stamp_ns, frame_id):
        msg = new(msg_cls)
        msg._check_fields = False
        for name, slot, convert in slots:
            if convert is None:                  # the header: from stamp_ns and frame_id unless given
                value = fields['header'] if 'header' in fields else make_header(stamp_ns or 0, frame_id)
            else:
                try:
                    value = convert(fields[name])
                except KeyError:
                    raise KeyError(f'{msg_cls.__name__}: field {name!r} missing from core output') from None
            setattr(msg, slot, value)
        return msg
    return build


def carried_fields(msg_cls, fields: Mapping[str, Any], stamp_ns: int | None = None, frame_id: str = '') -> dict:
    """``message_to_fields(to_rclpy(msg_cls, fields, stamp_ns, frame_id))`` without the message:
    the dict a consumer would read from the message, each value converted as the message's slot
    would hold it (what friction_io.handover gives a consumer in the same process)."""
    carry = _CARRIERS.get(msg_cls)
    if carry is None:
        carry = _CARRIERS[msg_cls] = _carrier(msg_cls)
    return carry(fields, stamp_ns, frame_id)


_CARRIERS: dict = {}


def _carrier(msg_cls):
    plan = _rclpy_plan(msg_cls)
    if not _plan_fills_slots(msg_cls, plan) or any(convert is None for _, convert in plan[1:]):
        def through_message(fields, stamp_ns, frame_id):
            return message_to_fields(to_rclpy(msg_cls, fields, stamp_ns, frame_id))
        return through_message
    default = msg_cls()
    header_first = bool(plan) and plan[0][1] is None
    body = plan[1:] if header_first else plan
    sequences = {name for name, _ in body if isinstance(getattr(default, name), (list, np.ndarray))
                 or type(getattr(default, name)).__name__ == 'array'}
    return _compiled_carrier(msg_cls.__name__, header_first,
                             [(name, convert, name in sequences) for name, convert in body])


def _compiled_carrier(class_name: str, header_first: bool, steps: list):
    """``carry(fields, stamp_ns, frame_id)`` for ``steps`` [(name, convert, is a sequence)]: one
    dict display with every field's conversion written out (compiled once per class, as
    ``dataclasses`` writes its ``__init__``), a third of the time of a loop over the steps."""
    namespace = {'_sequence_value': _sequence_value, 'stamp_to_ns': stamp_to_ns, '_missing': _missing,
                 'class_name': class_name, 'names': tuple(name for name, _, _ in steps)}
    entries = []
    for index, (name, convert, sequence) in enumerate(steps):
        if not name.isidentifier():
            raise ValueError(f'{class_name}: field name {name!r}')
        namespace[f'convert_{index}'] = convert
        value = f'convert_{index}(fields[{name!r}])'
        entries.append(f'{name!r}: ' + (f'_sequence_value({value})' if sequence else value))
    if header_first:
        head = ("    if 'header' in fields:\n"
                "        header = fields['header']\n"
                "        stamp_ns, frame_id = stamp_to_ns(header.stamp), header.frame_id\n"
                "    else:\n"
                "        stamp_ns, frame_id = int(stamp_ns or 0), str(frame_id)\n")
        entries = ["'stamp_ns': stamp_ns", "'frame_id': frame_id"] + entries
    else:
        head = ''
    source = ('def carry(fields, stamp_ns, frame_id):\n' + head
              + '    try:\n        return {' + ', '.join(entries) + '}\n'
              + '    except KeyError:\n        _missing(class_name, names, fields)\n        raise\n')
    exec(compile(source, f'<carrier of {class_name}>', 'exec'), namespace)
    return namespace['carry']


def _missing(class_name: str, names: tuple, fields) -> None:
    """Raise the KeyError naming the first of ``names`` missing from ``fields``; return when none
    is (a KeyError of a converter's own, which the caller re-raises)."""
    missing = next((name for name in names if name not in fields), None)
    if missing is not None:
        raise KeyError(f'{class_name}: field {missing!r} missing from core output') from None


def _plan_fills_slots(msg_cls, plan) -> bool:
    """The message and its header (if the plan has one) may be filled slot by slot."""
    return _fills_slots(msg_cls) and all(convert is not None or _header_fills_slots(msg_cls) for _, convert in plan)


def _header_fills_slots(msg_cls) -> bool:
    header = msg_cls().header
    return _fills_slots(type(header)) and _fills_slots(type(header.stamp))


def _header_maker(header_cls):
    """(stamp_ns, frame_id) -> std_msgs/Header, slot by slot (see :func:`_rclpy_builder`)."""
    time_cls = type(header_cls().stamp)
    new_header, new_time = header_cls.__new__, time_cls.__new__

    def make(stamp_ns, frame_id):
        stamp = new_time(time_cls)
        stamp._check_fields = False
        stamp._sec, stamp._nanosec = split_ns(stamp_ns)
        header = new_header(header_cls)
        header._check_fields = False
        header._stamp = stamp
        header._frame_id = str(frame_id)
        return header
    return make


def _constructor_builder(msg_cls, plan):
    """The message's own constructor (field checks on, or a class laid out otherwise)."""
    def build(fields, stamp_ns, frame_id):
        kwargs = {}
        stamped = False
        for name, convert in plan:
            if convert is None:          # the header
                if 'header' not in fields:
                    stamped = True       # from stamp_ns and frame_id, into the message's own header
                    continue
                convert = _same
            try:
                value = fields[name]
            except KeyError:
                raise KeyError(f'{msg_cls.__name__}: field {name!r} missing from core output') from None
            kwargs[name] = convert(value)
        msg = msg_cls(**kwargs)
        if stamped:
            header = msg.header
            header.stamp.sec, header.stamp.nanosec = split_ns(stamp_ns or 0)
            header.frame_id = frame_id
        return msg
    return build


def _strings(value):
    return [str(v) for v in value]


def _booleans(value):
    return [bool(v) for v in value]


def _array_converter(array_cls, typecode, dtype):
    if np.dtype(typecode).itemsize != np.dtype(dtype).itemsize:     # never on these platforms
        raise TypeError(f'array typecode {typecode!r} does not hold {np.dtype(dtype)}')

    def convert(value):
        return array_cls(typecode, np.asarray(value).astype(dtype, copy=False).tobytes())
    return convert


def _numpy_converter(dtype):
    def convert(value):
        return np.array(value, dtype=dtype)
    return convert


_FIELD_READERS: dict = {}
_HEADER, _SEQUENCE, _SCALAR = 0, 1, 2


def message_to_fields(msg) -> dict:
    """A rosbags or rclpy message -> dict of its top-level fields (arrays as numpy), header as stamp_ns."""
    read = _FIELD_READERS.get(type(msg))
    if read is None:
        read = _FIELD_READERS[type(msg)] = _field_reader(msg)
    return read(msg)


def _field_reader(msg):
    """The function message -> fields of one message class: every attribute read in one
    ``attrgetter`` call, then the header turned into ``stamp_ns`` and ``frame_id`` (first, as
    the header is) and the sequences into numpy arrays (lists for strings)."""
    import operator
    kinds = _field_kinds(msg)
    getter = operator.attrgetter(*(attribute for _, attribute, _ in kinds))
    get = getter if len(kinds) > 1 else (lambda m: (getter(m),))
    names = [name for name, _, _ in kinds]
    sequences = [(i, name) for i, (name, _, kind) in enumerate(kinds) if kind == _SEQUENCE]
    headers = [i for i, (_, _, kind) in enumerate(kinds) if kind == _HEADER]
    header_first = headers == [0]
    if not header_first and headers:           # a header elsewhere: build the dict in field order
        def read(m):
            out = {}
            for (name, _, kind), value in zip(kinds, get(m)):
                if kind == _HEADER:
                    out['stamp_ns'] = stamp_to_ns(value.stamp)
                    out['frame_id'] = value.frame_id
                else:
                    out[name] = value
            return _sequences(out, sequences, get(m))
        return read
    rest = names[1:] if header_first else names

    def read(m):
        values = get(m)
        if header_first:
            header = values[0]
            out = {'stamp_ns': stamp_to_ns(header.stamp), 'frame_id': header.frame_id}
            out.update(zip(rest, values[1:]))
        else:
            out = dict(zip(rest, values))
        return _sequences(out, sequences, values)
    return read


def _sequences(out: dict, sequences, values) -> dict:
    for i, name in sequences:
        value = values[i]
        out[name] = _sequence_value(value)
    return out


def _sequence_value(value):
    """A sequence slot as message_to_fields gives it: a list of strings, else a numpy array."""
    return list(value) if (len(value) and isinstance(value[0], str)) else np.asarray(value)


def _field_kinds(msg) -> list:
    """[(field name, attribute read, header/sequence/scalar)] of a message's class: rclpy from its
    slot types (read from its slots, not through its properties, where :func:`_fills_slots`
    says the slots hold the fields), rosbags (dataclasses) from its field types."""
    if hasattr(msg, 'get_fields_and_field_types'):
        def sequence(name, slot_type):
            return slot_type.startswith('sequence<') or '[' in slot_type
        items = msg.get_fields_and_field_types().items()
        prefix = '_' if _fills_slots(type(msg)) else ''
    else:
        def sequence(name, _field):
            value = getattr(msg, name)
            return isinstance(value, (list, tuple, np.ndarray)) or type(value).__name__ == 'array'
        items = msg.__dataclass_fields__.items()
        prefix = ''
    return [(name, prefix + name, _HEADER if name == 'header' else _SEQUENCE if sequence(name, detail) else _SCALAR)
            for name, detail in items]


def message_class(typename: str):
    """'pkg/msg/Name' -> the generated rclpy message class (imports the package lazily)."""
    import importlib
    try:
        package, kind, name = typename.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        from .cli import UserError
        raise UserError(f'message type {typename} is not available in this environment') from None
