"""CAN frames -> ChassisSignals samples: DBC decoding, the latest-value table and staleness.

The core of ``can_bridge`` and ``import_can`` (no ROS): :meth:`ChassisDecoder.feed` takes one
frame with its receive time and stores the mapped signals it carries; :meth:`ChassisDecoder.sample`
builds a ChassisSignals field dict from the latest value of every signal at a given time.

A signal not received within its timeout is stale. A sample with a stale signal is invalid in the
way the estimator already reads (signals.py): the stale field is NaN and so are the wheel speeds,
so the estimator rejects it (``nan_wheel_speed``) whichever field went stale (an acceleration's
NaN alone would read as "no such sensor"). When every signal is stale the bus is silent and
:meth:`sample` returns None: nothing to publish. Every rejection is counted in ``counters``: frames
of unknown ID (ignored), of the wrong length, that do not decode, error and remote frames, values
outside the DBC range (not stored), frames received before an instant whose sample had already
gone out (``late_frames``, can_sampling), stale samples and the field that made each stale.
"""
from __future__ import annotations

from .can_mapping import FIELDS, CanMapping

NAN = float('nan')
COUNTERS = ('frames', 'mapped_frames', 'unknown_id', 'wrong_length', 'undecodable', 'error_frames',
            'remote_frames', 'out_of_range', 'not_available', 'late_frames', 'samples', 'stale_samples',
            'silent_samples')


class ChassisDecoder:
    def __init__(self, mapping: CanMapping):
        self.mapping = mapping
        n = len(mapping.slots)
        self.values = [NAN] * n
        self.deadline_ns = [-1] * n          # receive time + timeout; -1: never received
        self.timeout_ns = [s.timeout_ns for s in mapping.slots]
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.stale_by_field = {name: 0 for name in _field_names(mapping)}
        self.out_of_range_by_signal: dict = {}
        self._plans = {key: (plan.message, plan.length,
                             tuple((s.index, s.signal, s.scale, s.offset, s.minimum, s.maximum, s.not_available)
                                   for s in plan.slots))
                       for key, plan in mapping.messages.items()}
        self._field_plans = [(name, plan) for name, plan in mapping.fields.items()]
        self._fresh = _compile_fresh(mapping)

    def feed(self, arbitration_id: int, data, t_ns: int, is_extended: bool = False,
             is_error: bool = False, is_remote: bool = False) -> bool:
        """One frame received at ``t_ns``; True when it carried a mapped signal. Never raises."""
        counters = self.counters
        counters['frames'] += 1
        if is_error:
            counters['error_frames'] += 1
            return False
        plan = self._plans.get(arbitration_id | (is_extended << 31))
        if plan is None:
            counters['unknown_id'] += 1
            return False
        if is_remote:
            counters['remote_frames'] += 1
            return False
        message, length, slots = plan
        if data is None or len(data) != length:
            counters['wrong_length'] += 1
            return False
        try:
            raw = message.decode(bytes(data), decode_choices=False, scaling=False)
        except Exception:  # noqa: BLE001 - a corrupt frame is a counted rejection, never a crash
            counters['undecodable'] += 1
            return False
        counters['mapped_frames'] += 1
        values, deadline, timeout = self.values, self.deadline_ns, self.timeout_ns
        for index, name, scale, offset, low, high, not_available in slots:
            value = raw.get(name)
            if value is None:
                counters['undecodable'] += 1
                continue
            if not_available and value in not_available:
                counters['not_available'] += 1
                values[index] = NAN
                deadline[index] = t_ns + timeout[index]
                continue
            physical = value * scale + offset
            if low is not None and not (low - 1e-9 * abs(low) - 1e-12 <= physical <= high + 1e-9 * abs(high) + 1e-12):
                counters['out_of_range'] += 1
                key = f'{message.name}.{name}'
                self.out_of_range_by_signal[key] = self.out_of_range_by_signal.get(key, 0) + 1
                continue
            values[index] = physical
            deadline[index] = t_ns + timeout[index]
        return True

    def count_unknown(self, n: int) -> None:
        """``n`` frames of IDs the mapping does not read, sorted out before :meth:`feed` (the
        bridge's batches: one set lookup per frame, nothing more)."""
        self.counters['frames'] += n
        self.counters['unknown_id'] += n

    def silent_at(self, t_ns: int) -> bool:
        """Every signal stale at ``t_ns``: :meth:`sample` would return None."""
        return max(self.deadline_ns) < t_ns

    def stale_slots(self, t_ns: int) -> list:
        return [i for i, d in enumerate(self.deadline_ns) if d < t_ns]

    def sample(self, t_ns: int) -> dict | None:
        """The ChassisSignals fields (with ``stamp_ns``) from the latest values at ``t_ns``; None
        when every signal is stale (a silent bus)."""
        deadline = self.deadline_ns
        if min(deadline) >= t_ns:              # nothing stale: 100 times a second, kept short
            self.counters['samples'] += 1
            out = self._fresh(self.values)
            out['stamp_ns'] = int(t_ns)
            return out
        stale = [d < t_ns for d in deadline]
        if all(stale):
            self.counters['silent_samples'] += 1
            return None
        self.counters['samples'] += 1
        values = self.values
        out = {'stamp_ns': int(t_ns), 'longitudinal_acceleration': NAN, 'lateral_acceleration': NAN}
        invalid = False
        for name, plan in self._field_plans:
            if name == 'wheel_speed':
                wheels = []
                for p in plan:
                    value, was_stale = _value(p, values, stale)
                    if was_stale:
                        self.stale_by_field[p.name] += 1
                        invalid = True
                    wheels.append(value)
                out[name] = wheels
                continue
            if name == 'brake_active':
                index = plan.value.index
                if stale[index]:
                    self.stale_by_field[name] += 1
                    invalid = True
                out[name] = bool(values[index] > plan.active_above) if not stale[index] else False
                continue
            value, was_stale = _value(plan, values, stale)
            if was_stale:
                self.stale_by_field[name] += 1
                invalid = True
            out[name] = value
        if invalid:
            self.counters['stale_samples'] += 1
            out['wheel_speed'] = [NAN] * 4
        return out

    def summary(self) -> dict:
        """Counters for /diagnostics and the import summary: every count, stale by field, out of
        range by signal (only those that occurred)."""
        out = dict(self.counters)
        out.update({f'stale_{k}': v for k, v in self.stale_by_field.items() if v})
        out.update({f'out_of_range_{k}': v for k, v in self.out_of_range_by_signal.items()})
        return out


def _value(plan, values, stale) -> tuple[float, bool]:
    """(physical field value, whether a slot it needs is stale)."""
    if any(stale[s.index] for s in plan.slots):
        return NAN, True
    value = values[plan.value.index] * plan.factor
    if plan.sign_slot is not None and values[plan.sign_slot.index] >= 0.5:
        value = -value
    if plan.ratio_slot is not None:
        value *= values[plan.ratio_slot.index]
    return value, False


def _compile_fresh(mapping: CanMapping):
    """``values -> fields`` for a sample with nothing stale: one generated function, the per-field
    work of :func:`_value` unrolled (the bridge's timer calls it 100 times a second)."""
    constants = {'NAN': NAN}

    def expression(plan) -> str:
        key = f'k{len(constants)}'
        constants[key] = plan.factor
        text = f'v[{plan.value.index}] * {key}'
        if plan.sign_slot is not None:
            text = f'(-({text}) if v[{plan.sign_slot.index}] >= 0.5 else {text})'
        if plan.ratio_slot is not None:
            text = f'({text}) * v[{plan.ratio_slot.index}]'
        return text

    items = []
    for name, plan in mapping.fields.items():
        if name == 'wheel_speed':
            items.append(f"'wheel_speed': [{', '.join(expression(p) for p in plan)}]")
        elif name == 'brake_active':
            key = f'k{len(constants)}'
            constants[key] = plan.active_above
            items.append(f"'brake_active': v[{plan.value.index}] > {key}")
        else:
            items.append(f"'{name}': {expression(plan)}")
    for name in ('longitudinal_acceleration', 'lateral_acceleration'):
        if name not in mapping.fields:
            items.append(f"'{name}': NAN")
    source = 'def fresh(v):\n    return {' + ', '.join(items) + '}\n'
    exec(compile(source, '<can_decoder.fresh>', 'exec'), constants)    # noqa: S102 - our own source
    return constants['fresh']


def _field_names(mapping: CanMapping) -> list:
    names = []
    for name in FIELDS:
        plan = mapping.fields.get(name)
        if isinstance(plan, list):
            names += [p.name for p in plan]
        elif plan is not None:
            names.append(name)
    return names

