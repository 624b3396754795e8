"""Field dicts straight from a serialized (CDR) message, what a node's input callback reads, and
serialized bytes straight from a field dict, what a node publishes (the encoder at the end).

An rclpy subscription deserializes every message into a Python message object (its generated
constructor makes a Header, a Time and a default of every field first), which the node then
reads back into a dict of fields (:func:`friction_io.convert.message_to_fields`). For the flat
messages of this system's inputs (a header, numbers, fixed arrays and sequences of numbers,
strings) a plan of ``struct`` reads made once per class gives that dict from the bytes directly,
equal to ``message_to_fields(deserialize_message(data, cls))`` field for field
(``test_messages.py``). A class this module has no plan for (a nested message other than the
top-level header, wide strings, sequences of messages) is deserialized by rclpy as before.

The wire format is XCDR1 (plain CDR), which every ROS 2 Jazzy middleware writes for these
types: a 4-byte encapsulation header (byte 1: 1 little-endian, 0 big-endian), then each field
aligned to its own size counted from the end of that header; a string is a uint32 length
(with its terminating NUL) and the bytes; a sequence a uint32 count and the elements.
A message cut short or otherwise malformed raises :class:`MalformedMessage` (a ValueError).
"""
from __future__ import annotations

import struct

import numpy as np

_BASIC = {   # ROS 2 type name -> (struct code, numpy dtype)
    'boolean': ('?', np.bool_), 'octet': ('B', np.uint8), 'char': ('B', np.uint8),
    'uint8': ('B', np.uint8), 'int8': ('b', np.int8), 'uint16': ('H', np.uint16),
    'int16': ('h', np.int16), 'uint32': ('I', np.uint32), 'int32': ('i', np.int32),
    'uint64': ('Q', np.uint64), 'int64': ('q', np.int64), 'float': ('f', np.float32),
    'double': ('d', np.float64),
}
_ORIGIN = 4          # alignment counts from the end of the encapsulation header
_NS_PER_S = 1_000_000_000


class MalformedMessage(ValueError):
    """The bytes are no serialized message of the expected type."""


class Unsupported(Exception):
    """The class has a field this module does not decode (rclpy deserializes it instead)."""


def _align(pos: int, size: int) -> int:
    return pos + (-(pos - _ORIGIN) % size)


def _basic_step(code: str, endian: str):
    reader = struct.Struct(endian + code)
    size = reader.size
    unpack = reader.unpack_from

    def step(buf, pos):
        pos = _align(pos, size)
        return unpack(buf, pos)[0], pos + size
    return step


def _string_step(endian: str):
    length = struct.Struct(endian + 'I').unpack_from

    def step(buf, pos):
        pos = _align(pos, 4)
        n = length(buf, pos)[0]
        start = pos + 4
        end = start + n
        if n == 0 or end > len(buf) or buf[end - 1] != 0:
            raise MalformedMessage('string without its terminating NUL')
        return bytes(buf[start:end - 1]).decode('utf-8'), end
    return step


def _array_step(code: str, dtype, count: int | None, endian: str):
    """A fixed array (``count``) or a sequence (None: a uint32 count first) of numbers, as the
    numpy array message_to_fields gives (a copy: the buffer is not kept)."""
    item = struct.calcsize(code)
    dt = np.dtype(dtype).newbyteorder('<' if endian == '<' else '>')
    length = struct.Struct(endian + 'I').unpack_from

    def step(buf, pos):
        n = count
        if n is None:
            pos = _align(pos, 4)
            n = length(buf, pos)[0]
            pos += 4
        if n:
            pos = _align(pos, item)
        end = pos + n * item
        if end > len(buf):
            raise MalformedMessage('array runs past the end of the message')
        values = np.frombuffer(buf, dtype=dt, count=n, offset=pos).astype(dtype)
        return values, end
    return step


def _string_sequence_step(endian: str):
    string = _string_step(endian)
    length = struct.Struct(endian + 'I').unpack_from

    def step(buf, pos):
        pos = _align(pos, 4)
        n = length(buf, pos)[0]
        pos += 4
        if n > len(buf):
            raise MalformedMessage('sequence longer than the message')
        values = []
        for _ in range(n):
            value, pos = string(buf, pos)
            values.append(value)
        # as message_to_fields: a list of strings, or an empty (float) array when there are none
        return (values if values else np.asarray(values)), pos
    return step


def _field_kind(type_name: str) -> tuple:
    """A ROS 2 type string ('double', 'double[4]', 'sequence<uint8>', 'string',
    'sequence<string, 5>', ...) as ('basic', type), ('array', type, count), ('sequence', type),
    ('string',) or ('strings',); raises Unsupported for anything else."""
    if type_name.startswith('sequence<') and type_name.endswith('>'):
        inner = type_name[len('sequence<'):-1].split(',')[0].strip()
        if inner == 'string' or inner.startswith('string<'):
            return ('strings',)
        if inner in _BASIC:
            return ('sequence', inner)
    elif type_name.endswith(']') and '[' in type_name:
        inner, count = type_name[:-1].split('[')
        if inner in _BASIC and count.isdigit():
            return ('array', inner, int(count))
    elif type_name == 'string' or type_name.startswith('string<'):
        return ('string',)
    elif type_name in _BASIC:
        return ('basic', type_name)
    raise Unsupported(type_name)


def _field_step(type_name: str, endian: str):
    """The reader of one field of a ROS 2 type string (:func:`_field_kind`)."""
    kind, *args = _field_kind(type_name)
    if kind == 'strings':
        return _string_sequence_step(endian)
    if kind == 'string':
        return _string_step(endian)
    code, dtype = _BASIC[args[0]]
    if kind == 'basic':
        return _basic_step(code, endian)
    return _array_step(code, dtype, args[1] if kind == 'array' else None, endian)


def _header_step(endian: str):
    """std_msgs/Header -> (stamp_ns, frame_id)."""
    time = struct.Struct(endian + 'iI').unpack_from
    string = _string_step(endian)

    def step(buf, pos):
        sec, nanosec = time(buf, pos)      # at the origin: aligned
        frame_id, pos = string(buf, pos + 8)
        return (sec * _NS_PER_S + nanosec, frame_id), pos
    return step


def _run_struct(endian: str, items, residue: int) -> struct.Struct:
    """One ``struct`` for a run of consecutive fixed-size fields ``items`` [(struct code, count or
    None for a scalar)] that starts ``residue`` (0..7) bytes past an 8-byte boundary of the
    aligned stream: each item aligned to its own size, the padding as ``x`` bytes."""
    code, pos = endian, residue
    for item_code, count in items:
        size = struct.calcsize(item_code)
        pad = -pos % size
        code += 'x' * pad + (f'{count}{item_code}' if count else item_code)
        pos += pad + size * (count or 1)
    return struct.Struct(code)


def _run_step(items: list, endian: str):
    """The reader of a run of consecutive fixed-size fields, ``items`` [(code, dtype, count or
    None for a scalar)], in one ``struct`` read: (the values, scalars as Python numbers and fixed
    arrays as numpy arrays as :func:`_array_step` gives them, the position after). The padding
    between them depends only on where the run starts modulo 8, so one layout per start."""
    layouts: dict = {}
    arrays, first = [], 0          # (first value, past its last, dtype) of each fixed array
    for _code, dtype, count in items:
        if count:
            arrays.append((first, first + count, dtype))
        first += count or 1
    arrays.reverse()               # the last first, so that the earlier ones' places hold

    def layout(residue: int):
        reader = _run_struct(endian, [(code, count) for code, _, count in items], residue)
        found = layouts[residue] = (reader.unpack_from, reader.size)
        return found

    def step(buf, pos):
        residue = (pos - _ORIGIN) % 8
        unpack, size = layouts.get(residue) or layout(residue)
        values = unpack(buf, pos)
        if arrays:
            values = list(values)
            for a, b, dtype in arrays:
                values[a:b] = (np.array(values[a:b], dtype=dtype),)
        return values, pos + size
    return step


def _fixed_size(kind: tuple) -> tuple | None:
    """(struct code, dtype or None, count or None) of a field :func:`_run_step` can read, else None:
    a scalar, or a fixed array of a type other than float32 (a struct read widens a float32 to a
    double and back, which quiets a signalling NaN: the array's bytes would not be kept bit for
    bit)."""
    if kind[0] == 'basic':
        return _BASIC[kind[1]][0], None, None
    if kind[0] == 'array' and kind[2] > 0 and kind[1] != 'float':
        code, dtype = _BASIC[kind[1]]
        return code, dtype, kind[2]
    return None


def _compile(msg_cls, endian: str):
    """The decoder bytes -> fields of ``msg_cls`` (raises Unsupported). Consecutive fixed-size
    fields are read together (:func:`_run_step`)."""
    fields = msg_cls.get_fields_and_field_types()
    steps = []          # (None: the header | a field's name | a tuple of names: a run, reader)
    run_names, run_items = [], []

    def close_run():
        if len(run_names) == 1:
            (name,), ((code, dtype, count),) = run_names, run_items
            steps.append((name, _basic_step(code, endian) if count is None
                          else _array_step(code, dtype, count, endian)))
        elif run_names:
            steps.append((tuple(run_names), _run_step(list(run_items), endian)))
        run_names.clear()
        run_items.clear()

    for index, (name, type_name) in enumerate(fields.items()):
        if name == 'header' and type_name == 'std_msgs/Header':
            if index != 0:
                raise Unsupported('header not first')
            steps.append((None, _header_step(endian)))
            continue
        fixed = _fixed_size(_field_kind(type_name))
        if fixed is not None:
            run_names.append(name)
            run_items.append(fixed)
        else:
            close_run()
            steps.append((name, _field_step(type_name, endian)))
    close_run()

    def decode(buf) -> dict:
        out = {}
        pos = _ORIGIN
        try:
            for name, step in steps:
                value, pos = step(buf, pos)
                if name is None:
                    out['stamp_ns'], out['frame_id'] = value
                elif type(name) is tuple:
                    out.update(zip(name, value))
                else:
                    out[name] = value
        except (struct.error, UnicodeDecodeError) as exc:
            raise MalformedMessage(f'{msg_cls.__name__}: {exc}') from None
        return out
    return decode


_DECODERS: dict = {}


def decoder(msg_cls):
    """``decode(data: bytes) -> fields`` for ``msg_cls``: the plan of this module, or rclpy's
    deserialization followed by message_to_fields where there is none."""
    found = _DECODERS.get(msg_cls)
    if found is None:
        found = _DECODERS[msg_cls] = _make_decoder(msg_cls)
    return found


def _make_decoder(msg_cls):
    try:
        plans = {1: _compile(msg_cls, '<'), 0: _compile(msg_cls, '>')}
    except Unsupported:
        from rclpy.serialization import deserialize_message

        from .convert import message_to_fields

        def fallback(data):
            return message_to_fields(deserialize_message(data, msg_cls))
        return fallback

    def decode(data):
        if len(data) < _ORIGIN or data[0] != 0 or data[1] not in plans:
            raise MalformedMessage(f'{msg_cls.__name__}: not a plain CDR encapsulation')
        return plans[data[1]](data)
    return decode


# -- encoding: field dicts -> serialized bytes (what a FieldsPublisher hands to DDS) --------------
#
# The mirror of the plans above for the publishing side: rclpy's publish of a message object
# converts every field into the C struct and serializes that; for the same flat messages a plan
# of ``struct`` packs gives the bytes straight from the core's field dict (always little-endian
# XCDR1, with the encapsulation header 00 01 00 00 and zero padding). ``test_messages.py``
# checks that rclpy deserializes them into the message ``friction_io.convert.to_rclpy`` builds
# from the same fields.

_ENCAPSULATION = b'\x00\x01\x00\x00'


def _pad(out: bytearray, size: int) -> None:
    out += b'\x00' * (-(len(out) - _ORIGIN) % size)


def _basic_put(code: str, convert):
    packer = struct.Struct('<' + code)
    size, pack = packer.size, packer.pack

    def put(out, value):
        _pad(out, size)
        out += pack(convert(value))
    return put


_COUNT = struct.Struct('<I').pack


def _string_bytes(value) -> bytes:
    data = str(value).encode('utf-8')
    return _COUNT(len(data) + 1) + data + b'\x00'


def _string_put(out, value) -> None:
    _pad(out, 4)
    out += _string_bytes(value)


def _array_put(dtype, count: int | None):
    dt = np.dtype(dtype).newbyteorder('<')
    item = dt.itemsize

    def put(out, value):
        values = np.asarray(value).astype(dt, copy=False).reshape(-1)
        if count is None:
            _pad(out, 4)
            out += _COUNT(values.size)
        elif values.size != count:
            raise ValueError(f'a fixed array of {count} given {values.size} values')
        if values.size:
            _pad(out, item)
            out += values.tobytes()
    return put


def _string_sequence_put(out, values) -> None:
    values = list(values)
    _pad(out, 4)
    out += _COUNT(len(values))
    for value in values:
        _pad(out, 4)
        out += _string_bytes(value)


def _field_put(type_name: str):
    """The writer of one field of a ROS 2 type string (as :func:`_field_step` reads it)."""
    kind, *args = _field_kind(type_name)
    if kind == 'strings':
        return _string_sequence_put
    if kind == 'string':
        return _string_put
    code, dtype = _BASIC[args[0]]
    if kind == 'basic':
        return _basic_put(code, float if code in 'fd' else bool if code == '?' else int)
    return _array_put(dtype, args[1] if kind == 'array' else None)


_TIME = struct.Struct('<iI').pack


def _run_put(codes: list):
    """The writer of a run of consecutive scalar fields of struct ``codes``, in one ``struct``
    pack (the mirror of :func:`_run_step`): ``put(out, values)``, the padding before each from
    where the run starts modulo 8, as :func:`_pad` would put it."""
    converts = [float if code in 'fd' else bool if code == '?' else int for code in codes]
    layouts: dict = {}

    def layout(residue: int):
        found = layouts[residue] = _run_struct('<', [(code, None) for code in codes], residue).pack
        return found

    def put(out, values):
        residue = (len(out) - _ORIGIN) % 8
        pack = layouts.get(residue) or layout(residue)
        out += pack(*[convert(value) for convert, value in zip(converts, values)])
    return put


def _compile_encoder(msg_cls):
    """``encode(fields, stamp_ns, frame_id) -> bytes`` of ``msg_cls`` (raises Unsupported).
    Consecutive scalar fields are packed together (:func:`_run_put`)."""
    fields = msg_cls.get_fields_and_field_types()
    header = False
    puts = []           # (a field's name, its writer) | (a tuple of names, a run's writer)
    run_names, run_codes = [], []

    def close_run():
        if len(run_names) == 1:
            puts.append((run_names[0], _field_put(fields[run_names[0]])))
        elif run_names:
            puts.append((tuple(run_names), _run_put(list(run_codes))))
        run_names.clear()
        run_codes.clear()

    for index, (name, type_name) in enumerate(fields.items()):
        if name == 'header' and type_name == 'std_msgs/Header':
            if index != 0:
                raise Unsupported('header not first')
            header = True
            continue
        kind = _field_kind(type_name)
        if kind[0] == 'basic':
            run_names.append(name)
            run_codes.append(_BASIC[kind[1]][0])
        else:
            close_run()
            puts.append((name, _field_put(type_name)))
    close_run()
    name_of = msg_cls.__name__

    def encode(values, stamp_ns=None, frame_id: str = '') -> bytes:
        out = bytearray(_ENCAPSULATION)
        try:
            if header:
                given = values.get('header')
                if given is not None:
                    out += _TIME(given.stamp.sec, given.stamp.nanosec)
                    frame_id = given.frame_id
                else:
                    sec, nanosec = divmod(int(stamp_ns or 0), _NS_PER_S)
                    out += _TIME(sec, nanosec)
                out += _string_bytes(frame_id)
            for name, put in puts:
                if type(name) is tuple:
                    put(out, [values[n] for n in name])
                else:
                    put(out, values[name])
        except KeyError as exc:
            raise KeyError(f'{name_of}: field {exc.args[0]!r} missing from core output') from None
        except struct.error as exc:
            raise ValueError(f'{name_of}: {exc}') from None
        return bytes(out)
    return encode


_ENCODERS: dict = {}


def encoder(msg_cls):
    """``encode(fields, stamp_ns, frame_id) -> bytes`` for ``msg_cls``, or None where this module
    has no plan (the caller then publishes an rclpy message)."""
    if msg_cls not in _ENCODERS:
        try:
            _ENCODERS[msg_cls] = _compile_encoder(msg_cls)
        except Unsupported:
            _ENCODERS[msg_cls] = None
    return _ENCODERS[msg_cls]
