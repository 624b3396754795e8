"""A CAN mapping file read against its DBC: which DBC signal gives each ChassisSignals field, and how.

The mapping (YAML, docs/can.md) names a message and a signal of the DBC for each field, with the
unit the signal is in, a sign, the wheel each wheel-speed signal belongs to, a steering ratio for a
steering-wheel angle, a gear ratio (constant or a signal) for an engine torque and the brake
flag's threshold. :func:`load_mapping` checks every name against the DBC and compiles the
conversions; :meth:`CanMapping.raw_values` runs them backwards (physical fields -> raw signal
values), for the simulator's CAN log and the tests.

Errors are ``ValueError`` with one line naming the file and the entry.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')   # ChassisSignals index order
FIELDS = ('wheel_speed', 'driveshaft_torque', 'steering_angle', 'yaw_rate',
          'longitudinal_acceleration', 'lateral_acceleration', 'brake_active')
OPTIONAL_FIELDS = ('longitudinal_acceleration', 'lateral_acceleration')   # NaN when not mapped
KMH = 1.0 / 3.6
MPH = 0.44704
G = 9.80665

# unit -> factor to SI of a field's quantity; a linear wheel speed ('linear', factor to m/s) is
# divided by the radius the ECU assumes (the mapping's ``wheel_radius``)
UNITS = {
    'wheel_speed': {'rad/s': 1.0, 'rpm': 2.0 * math.pi / 60.0, 'km/h': ('linear', KMH),
                    'm/s': ('linear', 1.0), 'mph': ('linear', MPH)},
    'driveshaft_torque': {'N m': 1.0, 'Nm': 1.0, 'kN m': 1000.0},
    'steering_angle': {'rad': 1.0, 'deg': math.pi / 180.0},
    'yaw_rate': {'rad/s': 1.0, 'deg/s': math.pi / 180.0},
    'longitudinal_acceleration': {'m/s^2': 1.0, 'g': G},
    'lateral_acceleration': {'m/s^2': 1.0, 'g': G},
    'brake_active': {'': 1.0},
}
ENTRY_KEYS = {'message', 'signal', 'unit', 'sign', 'sign_signal', 'timeout', 'not_available',
              'steering_ratio', 'gear_ratio', 'gear_ratio_signal', 'active_above'}
SIM_DBC, SIM_MAPPING = 'friction_sim.dbc', 'friction_sim_can.yaml'
TOP_KEYS = {'timeout', 'wheel_radius', 'fields', 'description'}


@dataclass
class Slot:
    """One (message, signal) of the latest-value table."""
    index: int
    message: str
    signal: str
    scale: float
    offset: float
    minimum: float | None
    maximum: float | None
    timeout_ns: int
    not_available: frozenset = frozenset()


@dataclass
class FieldPlan:
    """How one ChassisSignals value (a wheel for wheel_speed) is computed from slots."""
    name: str                 # 'wheel_speed.front_left', 'yaw_rate', ...
    value: Slot
    factor: float             # unit x sign / steering ratio x constant gear ratio
    sign_slot: Slot | None = None
    ratio_slot: Slot | None = None
    active_above: float = 0.5

    @property
    def slots(self) -> tuple:
        return tuple(s for s in (self.value, self.sign_slot, self.ratio_slot) if s is not None)


@dataclass
class MessagePlan:
    """A DBC message the mapping reads: its cantools object and the slots it fills."""
    frame_id: int
    is_extended: bool
    name: str
    length: int
    message: object                       # cantools Message
    slots: list = field(default_factory=list)


@dataclass
class CanMapping:
    path: str
    dbc_path: str
    database: object                      # cantools Database
    slots: list                           # Slot, by index
    fields: dict                          # ChassisSignals field -> FieldPlan (wheel_speed: list of 4)
    messages: dict                        # key (frame_id | extended << 31) -> MessagePlan

    def message_key(self, frame_id: int, is_extended: bool) -> int:
        return frame_id | (int(is_extended) << 31)

    def raw_values(self, fields: dict, extra: dict | None = None) -> dict:
        """Raw DBC values {message: {signal: int}} that decode to the physical ``fields``
        (ChassisSignals names; wheel_speed a 4-sequence). ``extra`` {(message, signal): physical}
        supplies a gear-ratio signal's value. Values beyond a signal's range are clipped to it, as
        an ECU saturates; a NaN field is the signal's not-available value (ValueError without one)."""
        extra = extra or {}
        out: dict = {}

        def put(slot: Slot, physical: float) -> None:
            if math.isnan(physical):
                if not slot.not_available:
                    raise ValueError(f'{slot.message}.{slot.signal} has no not-available value for NaN')
                raw = min(slot.not_available)
            else:
                if slot.minimum is not None:
                    physical = min(max(physical, slot.minimum), slot.maximum)
                raw = int(round((physical - slot.offset) / slot.scale))
            out.setdefault(slot.message, {})[slot.signal] = raw

        for name, plan in self.fields.items():
            plans = plan if isinstance(plan, list) else [plan]
            values = fields[name]
            values = list(values) if name == 'wheel_speed' else [values]
            for p, v in zip(plans, values):
                if name == 'brake_active':
                    put(p.value, p.active_above + 0.5 if v else p.active_above - 0.5)
                    continue
                v = float(v)
                ratio = 1.0
                if p.ratio_slot is not None:
                    ratio = float(extra[(p.ratio_slot.message, p.ratio_slot.signal)])
                    put(p.ratio_slot, ratio)
                    ratio = _quantised(p.ratio_slot, ratio)
                physical = v / (p.factor * ratio) if ratio else 0.0
                if p.sign_slot is not None:
                    put(p.sign_slot, 1.0 if physical < 0 else 0.0)
                    physical = abs(physical)
                put(p.value, physical)
        return out


def default_paths() -> tuple[Path, Path]:
    """(DBC, mapping) of the simulated car: the installed package's config, or the source tree's."""
    directory = None
    try:
        from ament_index_python.packages import get_package_share_directory
        directory = Path(get_package_share_directory('vehicle_dynamics_estimator')) / 'config'
    except Exception:  # noqa: BLE001 - not installed: the source tree
        pass
    if directory is None or not (directory / SIM_DBC).is_file():
        directory = Path(__file__).resolve().parent.parent / 'config'
    return directory / SIM_DBC, directory / SIM_MAPPING


def _quantised(slot: Slot, physical: float) -> float:
    if slot.minimum is not None:
        physical = min(max(physical, slot.minimum), slot.maximum)
    return round((physical - slot.offset) / slot.scale) * slot.scale + slot.offset


def load_dbc(path: str | Path):
    """A cantools database of a DBC file; ValueError with one line when it cannot be read or parsed.

    Not strict: production DBCs (opendbc's vw_mqb.dbc among them) define overlapping signals in
    messages a mapping may not even read, which cantools' strict check refuses."""
    import cantools
    path = Path(path)
    if not path.is_file():
        raise ValueError(f'DBC file not found: {path}')
    try:
        return cantools.database.load_file(str(path), database_format='dbc', strict=False)
    except Exception as exc:  # noqa: BLE001 - cantools raises many kinds for a bad file
        text = ' '.join(str(exc).split())[:200]
        raise ValueError(f'cannot parse DBC {path}: {type(exc).__name__}: {text}') from None


def load_mapping(mapping_path: str | Path, dbc_path: str | Path, database=None) -> CanMapping:
    """Read and check a mapping file against its DBC; ValueError (one line) for any mistake."""
    import yaml
    mapping_path = Path(mapping_path)
    database = database if database is not None else load_dbc(dbc_path)
    where = f'mapping {mapping_path}'
    try:
        document = yaml.safe_load(mapping_path.read_text())
    except FileNotFoundError:
        raise ValueError(f'mapping file not found: {mapping_path}') from None
    except OSError as exc:
        raise ValueError(f'cannot read mapping {mapping_path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{where} is not valid YAML: {" ".join(str(exc).split())[:200]}') from None
    if not isinstance(document, dict) or not isinstance(document.get('fields'), dict):
        raise ValueError(f'{where} has no `fields:` mapping')
    unknown = set(document) - TOP_KEYS
    if unknown:
        raise ValueError(f'{where}: unknown key(s) {", ".join(sorted(unknown))} (known: {", ".join(sorted(TOP_KEYS))})')
    default_timeout = _positive(document.get('timeout', 0.1), f'{where}: timeout')
    wheel_radius = document.get('wheel_radius')
    entries = document['fields']
    unknown = set(entries) - set(FIELDS)
    if unknown:
        raise ValueError(f'{where}: unknown field(s) {", ".join(sorted(unknown))} (ChassisSignals: {", ".join(FIELDS)})')
    missing = [f for f in FIELDS if f not in entries and f not in OPTIONAL_FIELDS]
    if missing:
        raise ValueError(f'{where}: field(s) {", ".join(missing)} not mapped')

    slots: list = []
    slot_of: dict = {}
    messages: dict = {}

    def slot(message_name, signal_name, entry_where, timeout=None, not_available=()):
        try:
            message = database.get_message_by_name(message_name)
        except KeyError:
            raise ValueError(f'{entry_where}: the DBC {dbc_path} has no message {message_name!r}') from None
        signals = {s.name: s for s in message.signals}
        if signal_name not in signals:
            raise ValueError(f'{entry_where}: the DBC {dbc_path} has no signal {signal_name!r} in message '
                             f'{message_name} (signals: {", ".join(sorted(signals))})')
        key = (message_name, signal_name)
        if key in slot_of:
            return slot_of[key]
        sig = signals[signal_name]
        if timeout is None:
            timeout = 3e-3 * message.cycle_time if message.cycle_time else default_timeout
        low, high = sig.minimum, sig.maximum
        if low is None or high is None or (low == 0 and high == 0):    # [0|0]: no range given
            low = high = None
        s = Slot(len(slots), message_name, signal_name, float(sig.scale), float(sig.offset),
                 None if low is None else float(low), None if high is None else float(high),
                 int(round(timeout * 1e9)), frozenset(int(v) for v in not_available))
        slots.append(s)
        slot_of[key] = s
        mkey = message.frame_id | (int(message.is_extended_frame) << 31)
        plan = messages.get(mkey)
        if plan is None:
            plan = messages[mkey] = MessagePlan(message.frame_id, message.is_extended_frame, message.name,
                                                message.length, message)
        plan.slots.append(s)
        return s

    def compile_entry(name, unit_group, entry, entry_where):
        if not isinstance(entry, dict):
            raise ValueError(f'{entry_where} must be a mapping with message and signal')
        unknown_keys = set(entry) - ENTRY_KEYS
        if unknown_keys:
            raise ValueError(f'{entry_where}: unknown key(s) {", ".join(sorted(unknown_keys))} '
                             f'(known: {", ".join(sorted(ENTRY_KEYS))})')
        for key in ('message', 'signal'):
            if not isinstance(entry.get(key), str):
                raise ValueError(f'{entry_where}: `{key}` (a name in the DBC) missing')
        units = UNITS[unit_group]
        unit = entry.get('unit', '' if unit_group == 'brake_active' else None)
        if unit not in units:
            raise ValueError(f'{entry_where}: unit {unit!r} not one of {", ".join(repr(u) for u in units)}')
        factor = units[unit]
        if isinstance(factor, tuple):
            if not isinstance(wheel_radius, (int, float)) or not 0.05 <= wheel_radius <= 2.0:
                raise ValueError(f'{where}: wheel speeds in {unit} need `wheel_radius` [m] (0.05 to 2), the '
                                 f'radius the ECU turns wheel rotation into speed with')
            factor = factor[1] / float(wheel_radius)
        sign = entry.get('sign', 1)
        if sign not in (1, -1):
            raise ValueError(f'{entry_where}: sign must be 1 or -1, got {sign!r}')
        factor *= sign
        if 'steering_ratio' in entry:
            if unit_group != 'steering_angle':
                raise ValueError(f'{entry_where}: steering_ratio belongs to steering_angle only')
            factor /= _positive(entry['steering_ratio'], f'{entry_where}: steering_ratio')
        if 'gear_ratio' in entry or 'gear_ratio_signal' in entry:
            if unit_group != 'driveshaft_torque':
                raise ValueError(f'{entry_where}: gear_ratio belongs to driveshaft_torque only')
            factor *= _positive(entry.get('gear_ratio', 1.0), f'{entry_where}: gear_ratio')
        if 'active_above' in entry and unit_group != 'brake_active':
            raise ValueError(f'{entry_where}: active_above belongs to brake_active only')
        timeout = entry.get('timeout')
        if timeout is not None:
            timeout = _positive(timeout, f'{entry_where}: timeout')
        not_available = entry.get('not_available', [])
        if not isinstance(not_available, list) or not all(isinstance(v, int) for v in not_available):
            raise ValueError(f'{entry_where}: not_available must be a list of raw integer values')
        plan = FieldPlan(name, slot(entry['message'], entry['signal'], entry_where, timeout, not_available),
                         float(factor), active_above=float(entry.get('active_above', 0.5)))
        sign_signal = entry.get('sign_signal')
        if sign_signal is not None:
            if not isinstance(sign_signal, str):
                raise ValueError(f'{entry_where}: sign_signal must be a signal name of message {entry["message"]}')
            plan.sign_slot = slot(entry['message'], sign_signal, entry_where + '.sign_signal', timeout)
        ratio_signal = entry.get('gear_ratio_signal')
        if ratio_signal is not None:
            if not isinstance(ratio_signal, dict) or not all(isinstance(ratio_signal.get(k), str)
                                                             for k in ('message', 'signal')):
                raise ValueError(f'{entry_where}: gear_ratio_signal must be {{message: ..., signal: ...}}')
            plan.ratio_slot = slot(ratio_signal['message'], ratio_signal['signal'],
                                   entry_where + '.gear_ratio_signal', ratio_signal.get('timeout'))
        return plan

    fields: dict = {}
    for name in FIELDS:
        if name not in entries:
            continue
        entry_where = f'{where}: fields.{name}'
        if name == 'wheel_speed':
            wheels = entries[name]
            if not isinstance(wheels, dict) or set(wheels) != set(WHEELS):
                raise ValueError(f'{entry_where} must name the signal of each wheel: {", ".join(WHEELS)}')
            fields[name] = [compile_entry(f'{name}.{w}', name, wheels[w], f'{entry_where}.{w}') for w in WHEELS]
        else:
            fields[name] = compile_entry(name, name, entries[name], entry_where)
    return CanMapping(str(mapping_path), str(dbc_path), database, slots, fields, messages)


def _positive(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ValueError(f'{where} must be a positive number, got {value!r}')
    return float(value)
