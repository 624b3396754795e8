"""CAN decoding without DDS: mapping checks, the latest-value table, staleness, rejections, the bus
reader's reconnection, import_can's logs and its user errors, the opendbc VW MQB mapping."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import run_exe

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'src' / 'vehicle_dynamics_estimator' / 'config'
SIM_DBC, SIM_MAPPING = CONFIG / 'friction_sim.dbc', CONFIG / 'friction_sim_can.yaml'
VW_DBC, VW_MAPPING = ROOT / 'test' / 'can' / 'vw_mqb_subset.dbc', CONFIG / 'vw_mqb_can.yaml'
FIELDS = {'wheel_speed': [60.1, 60.2, 60.0, 59.9], 'driveshaft_torque': 812.3, 'steering_angle': -0.0123,
          'yaw_rate': 0.05, 'longitudinal_acceleration': 1.1, 'lateral_acceleration': -1.234, 'brake_active': True}


def mapping(dbc=SIM_DBC, path=SIM_MAPPING):
    from vehicle_dynamics_estimator.can_mapping import load_mapping
    return load_mapping(path, dbc)


def frames_of(plan, fields, extra=None):
    """(frame id, data) of every mapped message carrying ``fields``."""
    out = []
    for name, raw in plan.raw_values(fields, extra).items():
        message = plan.database.get_message_by_name(name)
        values = {s.name: 0 for s in message.signals}
        values.update(raw)
        out.append((message.frame_id, message.encode(values, scaling=False, strict=False)))
    return out


def fed_decoder(plan, fields, t_ns=0, extra=None):
    from vehicle_dynamics_estimator.can_decoder import ChassisDecoder
    decoder = ChassisDecoder(plan)
    for frame_id, data in frames_of(plan, fields, extra):
        assert decoder.feed(frame_id, data, t_ns)
    return decoder


@pytest.mark.parametrize('dbc, path, extra, wheel_step', [
    (SIM_DBC, SIM_MAPPING, None, 0.01 / 3.6 / 0.31),
    (VW_DBC, VW_MAPPING, {('Getriebe_11', 'GE_Uefkt'): 8.3}, 0.0075 / 3.6 / 0.316)])
def test_fields_come_back_within_the_dbc_resolution(dbc, path, extra, wheel_step):
    plan = mapping(dbc, path)
    sample = fed_decoder(plan, FIELDS, 1000, extra).sample(2000)
    assert sample['stamp_ns'] == 2000 and sample['brake_active'] is True
    assert np.max(np.abs(np.array(sample['wheel_speed']) - FIELDS['wheel_speed'])) <= wheel_step / 2 + 1e-12
    ratio = 8.3 if extra else 1.0
    torque_step = 1.0 * ratio if extra else 0.25
    assert abs(sample['driveshaft_torque'] - FIELDS['driveshaft_torque']) <= torque_step / 2 + 1e-9
    assert abs(sample['steering_angle'] - FIELDS['steering_angle']) <= math.radians(0.1) / 15.0 / 2 + 1e-12
    assert abs(sample['yaw_rate'] - FIELDS['yaw_rate']) <= math.radians(0.01) / 2 + 1e-12
    lateral_step = 0.01 * 9.80665 if extra else 0.01
    assert abs(sample['lateral_acceleration'] - FIELDS['lateral_acceleration']) <= lateral_step / 2 + 1e-9
    assert abs(sample['longitudinal_acceleration'] - 1.1) <= 0.03125 / 2 + 1e-9


def test_wheel_order_sign_and_not_available():
    plan = mapping()
    from vehicle_dynamics_estimator.can_decoder import ChassisDecoder
    decoder = ChassisDecoder(plan)
    fields = {**FIELDS, 'longitudinal_acceleration': float('nan')}
    raw = plan.raw_values(fields)
    assert raw['INERTIAL']['LONG_ACCEL'] == -32768           # the DBC's "no sensor" value
    assert raw['INERTIAL']['YAW_RATE'] == -286                # positive clockwise on this bus
    assert raw['WHEEL_SPEEDS']['WHEEL_SPEED_RR'] == round(59.9 * 0.31 * 3.6 / 0.01)
    vw = mapping(VW_DBC, VW_MAPPING).raw_values(FIELDS, {('Getriebe_11', 'GE_Uefkt'): 8.3})
    assert vw['ESP_19']['ESP_HL_Radgeschw_02'] == round(60.0 * 0.316 * 3.6 / 0.0075)   # rear left first
    assert vw['LWI_01']['LWI_VZ_Lenkradwinkel'] == 1 and vw['ESP_02']['ESP_VZ_Gierrate'] == 0
    for frame_id, data in frames_of(plan, fields):
        decoder.feed(frame_id, data, 0)
    sample = decoder.sample(1)
    assert math.isnan(sample['longitudinal_acceleration']) and math.isfinite(sample['wheel_speed'][0])
    assert decoder.counters['not_available'] == 1 and decoder.counters['stale_samples'] == 0


def test_stale_signals_invalidate_the_sample_and_a_silent_bus_publishes_nothing():
    plan = mapping()
    decoder = fed_decoder(plan, FIELDS, t_ns=0)
    assert math.isfinite(decoder.sample(25_000_000)['wheel_speed'][0])     # within 3 x 10 ms
    for frame_id, data in frames_of(plan, FIELDS):
        if frame_id in (176, 320):                  # wheel speeds and brake again, the rest not
            decoder.feed(frame_id, data, t_ns=40_000_000)
    sample = decoder.sample(45_000_000)             # steering, torque 45 ms old: stale
    assert all(math.isnan(w) for w in sample['wheel_speed'])
    assert math.isnan(sample['steering_angle']) and math.isnan(sample['driveshaft_torque'])
    assert sample['brake_active'] is True           # fresh, reported; the sample is invalid all the same
    assert decoder.counters['stale_samples'] == 1
    assert decoder.stale_by_field['steering_angle'] == 1 and decoder.stale_by_field['brake_active'] == 0
    summary = decoder.summary()
    assert summary['stale_driveshaft_torque'] == 1 and 'stale_brake_active' not in summary
    assert decoder.sample(200_000_000) is None
    assert decoder.counters['silent_samples'] == 1 and decoder.counters['samples'] == 2


def test_rejected_frames_are_counted_and_never_raise():
    plan = mapping()
    decoder = fed_decoder(plan, FIELDS)
    message = plan.database.get_message_by_name('INERTIAL')
    too_fast = message.encode({'YAW_RATE': 0, 'LONG_ACCEL': 5000, 'LAT_ACCEL': 0, 'INERTIAL_COUNTER': 0},
                              scaling=False, strict=False)              # 50 m/s^2: beyond [-40, 40]
    feeds = [(0x7FF, b'\x00' * 8, False), (176, b'\x01\x02', False), (176, None, False),
             (304, too_fast, False), (176, b'\x00' * 8, True), (0x1ABCDEF, b'\x00' * 8, False)]
    for frame_id, data, error in feeds:
        assert decoder.feed(frame_id, data, 1, is_error=error, is_extended=frame_id > 0x7FF) is (frame_id == 304)
    c = decoder.counters
    assert (c['unknown_id'], c['wrong_length'], c['out_of_range'], c['error_frames']) == (2, 2, 1, 1)
    assert decoder.summary()['out_of_range_INERTIAL.LONG_ACCEL'] == 1
    assert decoder.sample(2)['longitudinal_acceleration'] == pytest.approx(1.1, abs=0.005)   # kept the last good


def test_mapping_and_dbc_mistakes_are_one_line(tmp_path):
    from vehicle_dynamics_estimator.can_mapping import load_dbc
    text = SIM_MAPPING.read_text()
    cases = {
        'no signal': (text.replace('signal: YAW_RATE', 'signal: YAW_RATE_X'), "no signal 'YAW_RATE_X' in message INERTIAL"),
        'no message': (text.replace('message: BRAKE', 'message: BRAKES'), "has no message 'BRAKES'"),
        'bad unit': (text.replace('unit: deg/s', 'unit: furlong/s'), "unit 'furlong/s' not one of"),
        'unmapped': (text.replace('  brake_active:', '  # brake_active:'), 'brake_active not mapped'),
        'bad ratio': (text.replace('steering_ratio: 15.0', 'steering_ratio: -1'), 'steering_ratio must be a positive'),
    }
    for name, (body, expected) in cases.items():
        path = tmp_path / f'{name.replace(" ", "_")}.yaml'
        path.write_text(body)
        with pytest.raises(ValueError) as info:
            mapping(SIM_DBC, path)
        assert expected in str(info.value) and '\n' not in str(info.value), name
    broken = tmp_path / 'broken.dbc'
    broken.write_text('BO_ 12 X: 8 Y\n SG_ A : 0|8@1+ (1,0 [0|1] "" Z\n')
    with pytest.raises(ValueError, match='cannot parse DBC'):
        load_dbc(broken)


def test_bus_reader_counts_a_lost_bus_and_reconnects():
    import can
    from vehicle_dynamics_estimator.can_reader import BusReader
    channel = f'can_core_{time.monotonic_ns()}'
    opened = []

    from can.interfaces.virtual import VirtualBus

    class Flaky(VirtualBus):
        def recv(self, timeout=None):
            if len(opened) == 2 and not getattr(self, 'failed', False):
                self.failed = True
                raise can.CanOperationError('interface went down')
            return super().recv(timeout)

    def open_bus():
        opened.append(1)
        if len(opened) == 1:
            raise can.CanInitializationError('no such device')
        return Flaky(channel=channel)

    got, logs = [], []
    reader = BusReader(open_bus, got.extend, reconnect_period=0.05, log=lambda level, text: logs.append(text))
    reader.start()
    sender = can.Bus(interface='virtual', channel=channel)
    try:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not got:
            sender.send(can.Message(arbitration_id=0x10, data=b'\x01', is_extended_id=False))
            time.sleep(0.02)
    finally:
        reader.stop()
        sender.shutdown()
    assert got and got[0].arbitration_id == 0x10
    assert reader.counters['open_failures'] == 1 and reader.counters['bus_losses'] == 1
    assert reader.counters['reconnects'] == 1
    assert any('CAN bus lost: interface went down' in line for line in logs)
    assert any('reconnected' in line for line in logs)


@pytest.fixture(scope='module')
def tiny_drive():
    from friction_fusion.sim.drive import simulate_drive
    from friction_fusion.sim.scenario import load_scenario
    scenario = load_scenario(ROOT / 'test' / 'scenarios' / 'can_tiny.yaml')
    return simulate_drive(scenario, seed=1)


def test_several_logs_of_several_formats_are_read_in_time_order(tiny_drive, tmp_path):
    import can
    from friction_fusion.sim.can_log import write_can_log
    from friction_io.bag import read_bag
    from vehicle_dynamics_estimator.can_import import import_can
    whole = tmp_path / 'drive.blf'
    assert write_can_log(tiny_drive, whole) == 5 * 1200      # five messages at 100 Hz
    frames = list(can.LogReader(str(whole)))
    half = len(frames) // 2
    for name, part in (('a.asc', frames[:half]), ('b.log', frames[half:])):
        with can.Logger(str(tmp_path / name)) as log:
            for frame in part:
                log.on_message_received(frame)
    one = import_can([whole], tmp_path / 'one')
    two = import_can([tmp_path / 'b.log', tmp_path / 'a.asc'], tmp_path / 'two')
    assert one['written']['/vehicle/chassis'] == two['written']['/vehicle/chassis'] == 1200
    assert one['decoder']['stale_samples'] == 0 and one['decoder']['mapped_frames'] == len(frames)
    a = [(m.stamp_ns, tuple(m.msg.wheel_speed)) for m in read_bag(tmp_path / 'one')]
    b = [(m.stamp_ns, tuple(m.msg.wheel_speed)) for m in read_bag(tmp_path / 'two')]
    assert [s for s, _ in a] == tiny_drive.chassis_stamp_ns.tolist()   # the log's own clock
    # .asc keeps its start to the millisecond: the second half's stamps may move by under 1 ms
    assert np.max(np.abs(np.array([s for s, _ in a]) - [s for s, _ in b])) < 1_000_000
    assert [w for _, w in a] == [w for _, w in b]
    error = np.abs(np.array([w for _, w in a]) - np.maximum(tiny_drive.wheel_speed, 0.0))
    assert error.max() <= 0.01 / 3.6 / 0.31 / 2 + 1e-9


def test_vw_mqb_mapping_reproduces_a_simulated_drive(tiny_drive, tmp_path):
    """The opendbc VW MQB mapping through the test DBC that reproduces its messages."""
    from friction_fusion.sim.can_log import write_can_log
    from friction_io.bag import read_bag
    from vehicle_dynamics_estimator.can_import import import_can
    speed = tiny_drive.truth['true_speed']
    gear = lambda k: {('Getriebe_11', 'GE_Uefkt'): 14.0 if speed[k] < 8 else 9.0 if speed[k] < 16 else 6.5}
    write_can_log(tiny_drive, tmp_path / 'vw.log', VW_DBC, VW_MAPPING, extra=gear)
    summary = import_can([tmp_path / 'vw.log'], tmp_path / 'vw', VW_DBC, VW_MAPPING)
    assert summary['written']['/vehicle/chassis'] == 1200 and summary['decoder']['stale_samples'] == 0
    messages = [m.msg for m in read_bag(tmp_path / 'vw')]
    # ESP_02 and ESP_05 every 20 ms: the samples between hold the last value; compare the sent ones
    even = slice(0, None, 2)
    got = lambda name: np.array([getattr(m, name) for m in messages])[even]
    want = lambda name: getattr(tiny_drive, name)[even]
    wheels = np.array([m.wheel_speed for m in messages])
    assert np.max(np.abs(wheels - np.maximum(tiny_drive.wheel_speed, 0))) <= 0.0075 / 3.6 / 0.316 / 2 + 1e-9
    torque_step = np.array([gear(k)[('Getriebe_11', 'GE_Uefkt')] for k in range(1200)])
    clipped = np.clip(tiny_drive.driveshaft_torque / torque_step, -509, 509) * torque_step
    assert np.all(np.abs(np.array([m.driveshaft_torque for m in messages]) - clipped) <= torque_step / 2 + 1e-6)
    assert np.max(np.abs(got('yaw_rate') - want('yaw_rate'))) <= math.radians(0.01) / 2 + 1e-9
    assert np.max(np.abs(got('lateral_acceleration') - want('lateral_acceleration'))) <= 0.0981 / 2 + 1e-6
    assert np.max(np.abs(np.array([m.steering_angle for m in messages]) - tiny_drive.steering_angle)) \
        <= math.radians(0.1) / 15 / 2 + 1e-9
    assert np.array_equal(got('brake_active'), want('brake_active'))


def test_import_can_user_errors_are_one_line_exit_2(tmp_path, capsys):
    from friction_io.cli import run_cli
    from vehicle_dynamics_estimator.can_import import main
    log = tmp_path / 'garbage.blf'
    log.write_bytes(b'this is no BLF file' * 10)
    broken = tmp_path / 'broken.dbc'
    broken.write_text('BO_ 12 X: 8 Y\n SG_ A : 0|8@1+ (1,0 [0|1] "" Z\n')
    lacking = tmp_path / 'lacking.yaml'
    lacking.write_text(SIM_MAPPING.read_text().replace('signal: LAT_ACCEL', 'signal: LATERAL'))
    good_log = tmp_path / 'one.log'
    good_log.write_text('(1700000000.000000) can0 0B0#0000000000000000\n')
    cases = [
        ([str(log)], 'cannot read CAN log'),
        ([str(good_log), '--dbc', str(broken), '--mapping', str(SIM_MAPPING)], 'cannot parse DBC'),
        ([str(good_log), '--dbc', str(SIM_DBC), '--mapping', str(lacking)], "no signal 'LATERAL'"),
        ([str(good_log), '--dbc', str(SIM_DBC)], '--dbc and --mapping go together'),
        ([str(tmp_path / 'none.blf')], 'CAN log not found'),
    ]
    for i, (args, expected) in enumerate(cases):
        code = run_cli(main, [*args, '-o', str(tmp_path / f'out{i}')], prog='import_can')
        err = capsys.readouterr().err
        assert code == 2 and expected in err and len(err.strip().splitlines()) == 1, (args, err)
        assert not (tmp_path / f'out{i}').exists()
    proc = run_exe('vehicle_dynamics_estimator', 'import_can', log, '-o', tmp_path / 'out', timeout=60)
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and 'cannot read CAN log' in proc.stderr


def test_can_mapping_tool_compares_a_dbc(tmp_path):
    from vehicle_dynamics_estimator.can_check import differences
    from vehicle_dynamics_estimator.can_mapping import load_dbc
    plan = mapping(VW_DBC, VW_MAPPING)
    assert differences(plan, load_dbc(VW_DBC)) == []
    altered = tmp_path / 'altered.dbc'
    altered.write_text(VW_DBC.read_text().replace('ESP_Gierrate : 40|14@1+ (0.01,0)', 'ESP_Gierrate : 40|14@1+ (0.02,0)'))
    assert differences(plan, load_dbc(altered)) == ['ESP_02.ESP_Gierrate: scale 0.01 here, 0.02 there']


def test_simulate_refuses_a_bad_can_log_before_simulating(tmp_path, capsys):
    from friction_fusion.sim.cli import main
    from friction_io.cli import run_cli
    lacking = tmp_path / 'lacking.yaml'
    lacking.write_text(SIM_MAPPING.read_text().replace('signal: BRAKE_PRESSED', 'signal: BRAKE_ON'))
    cases = [(['--can-log', str(tmp_path / 'drive.xyz')], 'python-can writes'),
             (['--can-log', str(tmp_path / 'drive.blf'), '--dbc', str(SIM_DBC), '--mapping', str(lacking)],
              "no signal 'BRAKE_ON'")]
    for i, (args, expected) in enumerate(cases):
        code = run_cli(main, ['--scenario', str(ROOT / 'test' / 'scenarios' / 'can_tiny.yaml'),
                              '-o', str(tmp_path / f'bag{i}'), *args], prog='simulate')
        err = capsys.readouterr().err
        assert code == 2 and expected in err and len(err.strip().splitlines()) == 1, err
        assert not (tmp_path / f'bag{i}').exists()
