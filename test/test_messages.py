"""friction_msgs builds, imports, round-trips through a rosbags bag and between two processes."""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conftest import ROOT, run_exe, spin_until

FIXED_FIELDS = {
    'ChassisSignals': ['header', 'wheel_speed', 'driveshaft_torque', 'steering_angle', 'yaw_rate',
                       'longitudinal_acceleration', 'lateral_acceleration', 'brake_active'],
    'RoadSurfaceMeasurement': ['header', 'values'],
    'RoadTruth': ['header', 'road_type', 'mu_max', 'clutter'],
}
LEADING_FIELDS = {
    'TyreFrictionMeasurement': ['header', 'source', 'slip', 'normalized_force', 'slip_stiffness',
                                'slip_stiffness_variance', 'mu_valid', 'mu', 'mu_variance'],
    'RoadClassification': ['header', 'road_type', 'probabilities', 'type_names', 'effective_sample_size'],
    'FrictionEstimate': ['header', 'road_type', 'mu', 'mu_variance', 'type_mu', 'type_mu_variance'],
}


def test_generated_messages_import_with_fixed_fields():
    import friction_msgs.msg as m
    for name, expected in FIXED_FIELDS.items():
        assert list(getattr(m, name).get_fields_and_field_types()) == expected, name
    for name, expected in LEADING_FIELDS.items():
        fields = list(getattr(m, name).get_fields_and_field_types())
        assert fields[:len(expected)] == expected, name
    assert m.ChassisSignals.REAR_RIGHT == 3
    assert m.RoadTruth.ICE == 4 and m.RoadTruth.CLUTTER == 0
    assert m.TyreFrictionMeasurement.SOURCE_LATERAL == 1
    assert m.ChassisSignals.get_fields_and_field_types()['wheel_speed'] == 'double[4]'


def _sample_fields():
    return {
        '/vehicle/chassis': {
            'wheel_speed': [80.1, 80.2, 79.9, 80.0], 'driveshaft_torque': 812.5, 'steering_angle': -0.01,
            'yaw_rate': 0.002, 'longitudinal_acceleration': math.nan, 'lateral_acceleration': 0.3,
            'brake_active': True},
        '/road/surface': {'values': [0.51, 0.32, 0.27]},
        '/ground_truth/road': {'road_type': 2, 'mu_max': 0.75, 'clutter': False},
        '/road/classification': {
            'road_type': 3, 'probabilities': [0.1, 0.2, 0.3, 0.4], 'type_names': ['clutter', 'a', 'b', 'c'],
            'effective_sample_size': 42.0, 'dimension': 2, 'component_type': [1, 2, 3],
            'region_means': np.arange(6.0), 'region_covariances': np.arange(12.0), 'smoothed': False,
            'best_particle_type': 2, 'step_log_likelihood': -3.5, 'log_evidence': -120.25},
        '/road/particles': {'run_id': 'abc', 'step': 7, 'ancestors': [0, 0, 2], 'associations': [1, 0, 4],
                            'weights': [0.5, 0.25, 0.25], 'type_names': ['a', 'b', 'c', 'new_1']},
    }


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_round_trip_through_rosbags(tmp_path, storage):
    from friction_io.bag import BagWriter, read_bag
    from friction_io.convert import message_to_fields
    samples = _sample_fields()
    out = tmp_path / 'bag'
    with BagWriter(out, storage=storage) as writer:
        for i, (topic, fields) in enumerate(samples.items()):
            writer.write(topic, fields, stamp_ns=1_000_000_123 + i)
    got = {item.topic: (item.stamp_ns, message_to_fields(item.msg)) for item in read_bag(out)}
    assert set(got) == set(samples)
    for i, (topic, fields) in enumerate(samples.items()):
        stamp, decoded = got[topic]
        assert stamp == 1_000_000_123 + i
        for name, value in fields.items():
            if isinstance(value, str) or (isinstance(value, list) and value and isinstance(value[0], str)):
                assert list(decoded[name]) == list(value) if isinstance(value, list) else decoded[name] == value
            else:
                np.testing.assert_array_equal(np.asarray(decoded[name], dtype=float),
                                              np.asarray(value, dtype=float))


def test_bags_with_the_same_definitions_share_one_typestore(tmp_path):
    """A long-lived reader (a batch worker) builds the decoding classes of a set of definitions
    once: reading more bags of the same recorder makes no new message classes."""
    from friction_io import bag as bag_module
    from friction_io.bag import BagWriter, read_bag
    samples = _sample_fields()
    for name in ('a', 'b', 'c'):
        with BagWriter(tmp_path / name) as writer:
            for i, (topic, fields) in enumerate(samples.items()):
                writer.write(topic, fields, stamp_ns=1_000_000_123 + i)
    first = {m.topic: type(m.msg) for m in read_bag(tmp_path / 'a')}
    stores = len(bag_module._BAG_STORES)
    for name in ('b', 'c'):
        assert {m.topic: type(m.msg) for m in read_bag(tmp_path / name)} == first
    assert len(bag_module._BAG_STORES) == stores >= 1


def test_bag_errors_are_one_clear_line(tmp_path):
    from friction_io.bag import BagWriter, read_bag
    from friction_io.cli import UserError
    with pytest.raises(UserError, match='bag not found'):
        list(read_bag(tmp_path / 'nope'))
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'metadata.yaml').write_text('garbage: [')
    with pytest.raises(UserError, match='cannot open bag'):
        list(read_bag(tmp_path / 'junk'))
    out = tmp_path / 'one'
    with BagWriter(out) as writer:
        writer.write('/road/surface', {'values': [1.0, 2.0, 3.0]}, stamp_ns=5)
    with pytest.raises(UserError, match='lacks topic'):
        list(read_bag(out, required=['/vehicle/chassis']))
    with pytest.raises(UserError, match='exists'):
        BagWriter(out)


PUBLISHER = textwrap.dedent('''
    import sys, time
    import rclpy
    from friction_msgs.msg import ChassisSignals
    rclpy.init()
    node = rclpy.create_node('test_publisher')
    pub = node.create_publisher(ChassisSignals, '/test/chassis', 10)
    deadline = time.monotonic() + 20
    i = 0
    while time.monotonic() < deadline and rclpy.ok():
        msg = ChassisSignals()
        msg.header.stamp.sec = 100 + i
        msg.wheel_speed = [1.0, 2.0, 3.0, float(i)]
        msg.driveshaft_torque = 250.0
        msg.longitudinal_acceleration = float('nan')
        msg.brake_active = True
        pub.publish(msg)
        i += 1
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
''')


def test_publish_subscribe_between_two_processes(ros_context):
    from friction_msgs.msg import ChassisSignals
    context, executor = ros_context
    import rclpy
    node = rclpy.create_node('test_subscriber', context=context)
    executor.add_node(node)
    received = []
    node.create_subscription(ChassisSignals, '/test/chassis', received.append, 10)
    proc = subprocess.Popen([sys.executable, '-c', PUBLISHER])
    try:
        assert spin_until(executor, lambda: len(received) >= 3, timeout=20)
    finally:
        proc.kill()
        proc.wait()
    msg = received[-1]
    assert list(msg.wheel_speed[:3]) == [1.0, 2.0, 3.0]
    assert msg.wheel_speed[3] == msg.header.stamp.sec - 100
    assert msg.driveshaft_torque == 250.0 and msg.brake_active
    assert math.isnan(msg.longitudinal_acceleration)


def test_rosbags_bytes_reach_rclpy_and_decode():
    from rclpy.serialization import deserialize_message
    from friction_msgs.msg import RoadClassification
    from friction_io.bag import typestore
    from friction_io.convert import to_rosbags, to_rclpy
    fields = _sample_fields()['/road/classification']
    store = typestore()
    raw = store.serialize_cdr(to_rosbags(store, 'friction_msgs/msg/RoadClassification', fields, 77), 
                              'friction_msgs/msg/RoadClassification')
    msg = deserialize_message(bytes(raw), RoadClassification)
    direct = to_rclpy(RoadClassification, fields, 77)
    assert msg.header.stamp.nanosec == 77 == direct.header.stamp.nanosec
    assert list(msg.type_names) == list(direct.type_names) == ['clutter', 'a', 'b', 'c']
    np.testing.assert_array_equal(msg.probabilities, direct.probabilities)
    np.testing.assert_array_equal(msg.region_covariances, np.arange(12.0))
    assert msg.road_type == direct.road_type == 3


def test_run_script_lists_what_exists():
    bad_pkg = subprocess.run([str(ROOT / 'run'), 'no_such_pkg', 'x'], capture_output=True, text=True)
    assert bad_pkg.returncode == 2
    assert 'friction_fusion' in bad_pkg.stderr and 'Traceback' not in bad_pkg.stderr
    bad_exe = run_exe('friction_fusion', 'no_such_exe')
    assert bad_exe.returncode == 2 and 'bag_info' in bad_exe.stderr


def test_bag_info_on_missing_bag_is_one_line(tmp_path):
    proc = run_exe('friction_fusion', 'bag_info', tmp_path / 'missing')
    assert proc.returncode == 2
    assert proc.stderr.strip().count('\n') == 0 and 'bag not found' in proc.stderr


def test_bag_info_counts(tmp_path):
    from friction_io.bag import BagWriter
    out = tmp_path / 'b'
    with BagWriter(out) as writer:
        for i in range(5):
            writer.write('/road/surface', {'values': [1.0, 2.0, 3.0]}, stamp_ns=i * 50_000_000)
    proc = run_exe('friction_fusion', 'bag_info', out, '--json', check=True)
    import json
    info = json.loads(proc.stdout)
    assert info['topics']['/road/surface']['count'] == 5
    assert info['duration_s'] == pytest.approx(0.2)


def _field_values(cls):
    """A value of the right kind for every field of an rclpy message class (no NaN: messages
    compare with ==)."""
    out = {}
    for i, (name, slot_type) in enumerate(cls.get_fields_and_field_types().items()):
        if name == 'header':
            continue
        sequence = slot_type.startswith('sequence<') or '[' in slot_type
        base = slot_type.split('<')[-1].split('[')[0].rstrip('>')
        size = slot_type.split('[')[1].rstrip(']') if '[' in slot_type else ''
        n = int(size) if size else 3
        if base in ('double', 'float'):
            value = np.arange(n) + 0.25 + i if sequence else 1.5 + i
        elif base == 'boolean':
            value = [True, False, True][:n] if sequence else True
        elif base == 'string':
            value = ['a', 'bb', 'c'][:n] if sequence else f'text{i}'
        else:
            value = np.arange(n) + i if sequence else i
        out[name] = value
    return out


def test_rclpy_messages_filled_slot_by_slot_equal_the_constructors():
    """to_rclpy fills a generated message's slots itself (its constructor costs 2-3x more); the
    message equals the one the constructor builds from the same fields, survives serialisation,
    owns its arrays, and reads back the same through message_to_fields."""
    import friction_msgs.msg as m
    from rclpy.serialization import deserialize_message, serialize_message
    from friction_io.bag import MSG_NAMES
    from friction_io.convert import _constructor_builder, _fills_slots, _rclpy_plan, message_to_fields, to_rclpy
    for name in MSG_NAMES:
        cls = getattr(m, name)
        assert _fills_slots(cls), name
        fields = _field_values(cls)
        fast = to_rclpy(cls, fields, 1_234_567_890_123, 'base_link')
        built = _constructor_builder(cls, _rclpy_plan(cls))(fields, 1_234_567_890_123, 'base_link')
        assert fast == built, name
        assert deserialize_message(serialize_message(fast), cls) == built, name
        assert fast.header.stamp.sec == 1234 and fast.header.stamp.nanosec == 567_890_123
        for key, value in fields.items():
            if isinstance(value, np.ndarray):
                value += 1                     # the message holds its own copy
        assert fast == built, name
        a, b = message_to_fields(fast), message_to_fields(built)
        assert list(a) == list(b) and list(a)[:2] == ['stamp_ns', 'frame_id'], name
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f'{name}.{key}')
    with pytest.raises(KeyError, match='FrictionEstimate: field .mu. missing'):
        to_rclpy(m.FrictionEstimate, {k: v for k, v in _field_values(m.FrictionEstimate).items() if k != 'mu'})


def _same_fields(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray), key
            assert x.dtype == y.dtype and x.shape == y.shape, key
            assert np.array_equal(x, y, equal_nan=True), key
        else:
            assert type(x) is type(y), key
            assert x == y or (x != x and y != y), key


def _random_messages(seed: int):
    """One message of each of the project's types with random content (NaN, extremes, empty
    and unicode strings, empty sequences included)."""
    import friction_msgs.msg as m
    rng = np.random.default_rng(seed)
    values = [float('nan'), float('inf'), -0.0, 1e308, 5e-324]

    def number():
        return float(rng.choice(values)) if rng.random() < 0.2 else float(rng.normal())

    out = []
    for cls in (m.ChassisSignals, m.RoadSurfaceMeasurement, m.TyreFrictionMeasurement, m.ParticleSet,
                m.RoadClassification, m.FrictionEstimate, m.RoadTruth):
        msg = cls()
        msg.header.stamp.sec = int(rng.integers(-2 ** 31, 2 ** 31))
        msg.header.stamp.nanosec = int(rng.integers(0, 10 ** 9))
        msg.header.frame_id = str(rng.choice(['', 'base_link', 'räder/vorne', 'x' * 300]))
        for name, kind in cls.get_fields_and_field_types().items():
            n = int(rng.integers(0, 6))
            if kind == 'double':
                setattr(msg, name, number())
            elif kind in ('double[4]',):
                setattr(msg, name, [number() for _ in range(4)])
            elif kind == 'sequence<double>':
                setattr(msg, name, [number() for _ in range(n)])
            elif kind == 'boolean':
                setattr(msg, name, bool(rng.random() < 0.5))
            elif kind in ('uint8', 'uint32', 'uint64', 'int64'):
                low, high = {'uint8': (0, 256), 'uint32': (0, 2 ** 32), 'uint64': (0, 2 ** 63),
                             'int64': (-2 ** 63, 2 ** 63)}[kind]
                setattr(msg, name, int(rng.integers(low, high)))
            elif kind in ('sequence<uint8>', 'sequence<uint32>'):
                setattr(msg, name, [int(v) for v in rng.integers(0, 255, n)])
            elif kind == 'string':
                setattr(msg, name, str(rng.choice(['', 'run-1', 'μ'])))
            elif kind == 'sequence<string>':
                setattr(msg, name, [str(rng.choice(['', 'dry', 'schnee'])) for _ in range(n)])
        out.append((cls, msg))
    return out


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_cdr_decoder_equals_rclpy_deserialization(seed):
    """friction_io.cdr reads the serialized bytes into exactly the fields message_to_fields reads
    from rclpy's deserialized message: names, order, values (NaN too), dtypes."""
    from rclpy.serialization import deserialize_message, serialize_message

    from friction_io.cdr import decoder
    from friction_io.convert import message_to_fields
    for cls, msg in _random_messages(seed):
        data = serialize_message(msg)
        _same_fields(decoder(cls)(data), message_to_fields(deserialize_message(data, cls)))


def test_cdr_decoder_refuses_malformed_bytes():
    from rclpy.serialization import serialize_message

    from friction_io.cdr import MalformedMessage, decoder
    from friction_msgs.msg import ChassisSignals, RoadSurfaceMeasurement
    msg = RoadSurfaceMeasurement(values=[1.0, 2.0, 3.0])
    msg.header.frame_id = 'sensor'
    data = serialize_message(msg)
    decode = decoder(RoadSurfaceMeasurement)
    for bad in (b'', data[:3], data[:-1], data[:20], b'\x00\x05' + data[2:],
                data[:12] + b'\xff\xff\xff\x7f' + data[16:]):      # a string length past the end
        with pytest.raises(MalformedMessage):
            decode(bad)
    with pytest.raises(MalformedMessage):
        decoder(ChassisSignals)(data)            # bytes of another type: too short


@pytest.mark.parametrize('seed', [0, 1])
def test_carried_fields_equal_the_message_read_back(seed):
    """What friction_io.handover gives an in-process consumer equals what it would read from the
    message the producer publishes (friction_io.convert.carried_fields)."""
    from friction_io.convert import carried_fields, message_to_fields, to_rclpy
    for cls, msg in _random_messages(seed):
        fields = message_to_fields(msg)
        stamp, frame = fields.pop('stamp_ns'), fields.pop('frame_id')
        fields = {k: (v.tolist() if isinstance(v, np.ndarray) and seed else v) for k, v in fields.items()}
        _same_fields(carried_fields(cls, fields, stamp, frame),
                     message_to_fields(to_rclpy(cls, fields, stamp, frame)))


def test_carried_fields_name_the_missing_field_and_keep_a_converters_own_error():
    from friction_io.convert import _compiled_carrier, carried_fields
    from friction_msgs.msg import TyreFrictionMeasurement
    fields = {name: 0.5 for name in TyreFrictionMeasurement.get_fields_and_field_types() if name != 'header'}
    fields.update(mu_valid=True, source=0, driving_condition=3, excitation_start_ns=1, excitation_end_ns=2)
    del fields['normalized_force'], fields['mu']
    with pytest.raises(KeyError, match="TyreFrictionMeasurement: field 'normalized_force' missing"):
        carried_fields(TyreFrictionMeasurement, fields, 5, 'x')

    def broken(_value):
        raise KeyError('inner')
    carry = _compiled_carrier('Probe', False, [('a', float, False), ('b', broken, False)])
    with pytest.raises(KeyError, match="'inner'"):
        carry({'a': 1, 'b': 2}, None, '')
    with pytest.raises(KeyError, match="Probe: field 'b' missing"):
        carry({'a': 1}, None, '')
    assert _compiled_carrier('Probe', False, [('a', float, False)])({'a': 1}, None, '') == {'a': 1.0}


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_cdr_encoder_bytes_are_the_message_rclpy_builds(seed):
    """friction_io.cdr's encoder turns a field dict into bytes that rclpy deserializes into the
    message friction_io.convert.to_rclpy builds from the same fields, and that decode back to
    what the subscriber of that message reads: values (NaN too), strings, empty sequences."""
    from rclpy.serialization import deserialize_message, serialize_message

    from friction_io.cdr import decoder, encoder
    from friction_io.convert import message_to_fields, to_rclpy
    for cls, msg in _random_messages(seed):
        fields = message_to_fields(msg)
        stamp, frame = fields.pop('stamp_ns'), fields.pop('frame_id')
        fields = {k: (v.tolist() if isinstance(v, np.ndarray) and seed == 1 else v) for k, v in fields.items()}
        data = encoder(cls)(fields, stamp, frame)
        built = to_rclpy(cls, fields, stamp, frame)
        _same_fields(message_to_fields(deserialize_message(data, cls)), message_to_fields(built))
        _same_fields(decoder(cls)(data), message_to_fields(built))
        # and rclpy's own bytes of that message read the same
        _same_fields(decoder(cls)(serialize_message(built)), decoder(cls)(data))


def test_cdr_encoder_refuses_bad_fields_with_the_field_named():
    from friction_io.cdr import encoder
    from friction_msgs.msg import ChassisSignals, FrictionEstimate
    fields = _field_values(FrictionEstimate)
    encode = encoder(FrictionEstimate)
    assert encode(fields, 5, 'f')[:4] == b'\x00\x01\x00\x00'
    with pytest.raises(KeyError, match="'mu'"):
        encode({k: v for k, v in fields.items() if k != 'mu'}, 5, 'f')
    with pytest.raises(ValueError):
        encode({**fields, 'road_type': 300}, 5, 'f')              # uint8 out of range
    chassis = _field_values(ChassisSignals)
    fixed = next(name for name, kind in ChassisSignals.get_fields_and_field_types().items() if '[' in kind)
    with pytest.raises(ValueError, match='fixed array'):
        encoder(ChassisSignals)({**chassis, fixed: [1.0, 2.0]}, 5, 'f')
