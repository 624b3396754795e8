"""CAN faults a scenario injects into the simulated chassis signals, placed where they hurt.

A scenario's optional ``can_faults`` mapping holds one entry per kind of fault:

    can_faults:
      torque_spikes: {count: 40, magnitude: 2000.0, surfaces: [ice, snow]}
      stuck_wheel:   {count: 2, wheel: 0, value: 0.0, duration: 8.0, surfaces: [ice]}
      gaps:          {count: 8, duration: [0.5, 2.0], surfaces: [ice, snow]}
      bias:          {count: 1, signal: driveshaft_torque, value: 150.0, duration: 10.0}

- ``torque_spikes``: single samples of the driveshaft torque replaced by +-``magnitude`` [N m]
  (the sign drawn per spike), as a corrupted frame or an ECU glitch shows them;
- ``stuck_wheel``: wheel ``wheel`` (0 FL, 1 FR, 2 RL, 3 RR) reads ``value`` [rad/s] for
  ``duration`` seconds (a sensor that stopped, or a frame that is repeated with a frozen value);
- ``gaps``: no chassis frame at all for a ``duration`` drawn from [min, max] seconds;
- ``bias``: ``signal`` (driveshaft_torque, longitudinal_acceleration, steering_angle, yaw_rate,
  lateral_acceleration or wheel_speed_0..3) offset by ``value`` (its unit) for ``duration`` s.

Every fault starts at a sample drawn among those where it hurts most: on the listed ``surfaces``
(all when omitted) and, with ``during: excitation`` (the default), while the front axle uses at
least ``excitation_share`` (default 0.5) of the surface's mu, i.e. while the estimator is
forming a bound or a fit; ``during: anywhere`` draws among all samples on those surfaces.
The faults come from a random stream of their own, so a scenario without them simulates exactly
as before, and the faults of a seed do not move the drive's own noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ('torque_spikes', 'stuck_wheel', 'gaps', 'bias')
BIAS_SIGNALS = ('driveshaft_torque', 'longitudinal_acceleration', 'steering_angle', 'yaw_rate',
                'lateral_acceleration', 'wheel_speed_0', 'wheel_speed_1', 'wheel_speed_2', 'wheel_speed_3')
_COMMON = {'count', 'surfaces', 'during', 'excitation_share'}
_KEYS = {'torque_spikes': _COMMON | {'magnitude'},
         'stuck_wheel': _COMMON | {'wheel', 'value', 'duration'},
         'gaps': _COMMON | {'duration'},
         'bias': _COMMON | {'signal', 'value', 'duration'}}


@dataclass(frozen=True)
class FaultSpec:
    kind: str
    count: int
    surfaces: tuple          # surface names; empty: every surface
    during: str              # excitation | anywhere
    excitation_share: float
    magnitude: float = 0.0   # torque_spikes [N m]
    wheel: int = 0           # stuck_wheel
    value: float = 0.0       # stuck_wheel [rad/s], bias [the signal's unit]
    duration: tuple = (0.0, 0.0)   # [s] drawn from [min, max]
    signal: str = ''         # bias


@dataclass(frozen=True)
class Fault:
    """One injected fault: chassis samples ``start`` .. ``stop`` - 1 (indices into the drive)."""
    kind: str
    start: int
    stop: int
    detail: str


def parse_faults(check, spec, surface_names: set) -> tuple:
    """The checked FaultSpecs of a scenario's ``can_faults`` mapping (``check``: the scenario's
    checker, whose errors name the file and key)."""
    if spec is None:
        return ()
    spec = check.mapping(spec, 'can_faults')
    check.keys(spec, set(KINDS), 'can_faults', required=())
    out = []
    for kind in KINDS:
        if kind not in spec:
            continue
        where = f'can_faults.{kind}'
        entry = check.mapping(spec[kind], where)
        check.keys(entry, _KEYS[kind], where, required={'count'})
        count = entry['count']
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            check.fail(f'{where}.count', f'must be a non-negative integer, got {count!r}')
        surfaces = entry.get('surfaces', [])
        if not isinstance(surfaces, list) or any(s not in surface_names for s in surfaces):
            check.fail(f'{where}.surfaces', f'must list surfaces of the scenario ({", ".join(sorted(surface_names))}), '
                       f'got {surfaces!r}')
        during = entry.get('during', 'excitation')
        if during not in ('excitation', 'anywhere'):
            check.fail(f'{where}.during', f'must be excitation or anywhere, got {during!r}')
        share = check.positive(entry.get('excitation_share', 0.5), f'{where}.excitation_share')
        kwargs = dict(kind=kind, count=count, surfaces=tuple(surfaces), during=during, excitation_share=share)
        if kind == 'torque_spikes':
            kwargs['magnitude'] = check.positive(entry.get('magnitude', 2000.0), f'{where}.magnitude')
        if kind in ('stuck_wheel', 'gaps', 'bias'):
            duration = entry.get('duration', 1.0)
            kwargs['duration'] = (check.range(duration, f'{where}.duration') if isinstance(duration, list)
                                  else (check.positive(duration, f'{where}.duration'),) * 2)
        if kind == 'stuck_wheel':
            wheel = entry.get('wheel', 0)
            if wheel not in (0, 1, 2, 3) or isinstance(wheel, bool):
                check.fail(f'{where}.wheel', f'must be 0, 1, 2 or 3 (FL FR RL RR), got {wheel!r}')
            kwargs['wheel'] = wheel
            kwargs['value'] = check.number(entry.get('value', 0.0), f'{where}.value')
        if kind == 'bias':
            signal = entry.get('signal', 'driveshaft_torque')
            if signal not in BIAS_SIGNALS:
                check.fail(f'{where}.signal', f'must be one of {", ".join(BIAS_SIGNALS)}, got {signal!r}')
            kwargs['signal'] = signal
            kwargs['value'] = check.number(entry.get('value', 0.0), f'{where}.value')
        out.append(FaultSpec(**kwargs))
    return tuple(out)


def _candidates(spec: FaultSpec, surface_index: np.ndarray, surface_names: list, utilisation: np.ndarray,
                mu: np.ndarray) -> np.ndarray:
    """Sample indices where a fault of ``spec`` may start."""
    on = np.ones(surface_index.size, dtype=bool)
    if spec.surfaces:
        wanted = [j for j, name in enumerate(surface_names) if name in spec.surfaces]
        on = np.isin(surface_index, wanted)
    if spec.during == 'excitation':
        excited = on & (np.abs(utilisation) >= spec.excitation_share * mu)
        if excited.any():
            on = excited
    return np.flatnonzero(on)


def inject_faults(specs: tuple, signals: dict, present: np.ndarray, surface_index: np.ndarray,
                  surface_names: list, utilisation: np.ndarray, mu: np.ndarray, dt: float,
                  rng: np.random.Generator) -> list:
    """Apply ``specs`` in place to the noisy CAN ``signals`` (arrays by ChassisSignals field name)
    and to ``present`` (False: the frame is missing); returns the list of :class:`Fault`."""
    n = present.size
    faults = []
    for spec in specs:
        starts = _candidates(spec, surface_index, surface_names, utilisation, mu)
        if starts.size == 0 or spec.count == 0:
            continue
        for start in rng.choice(starts, size=spec.count, replace=starts.size < spec.count).tolist():
            length = max(1, int(round(rng.uniform(*spec.duration) / dt))) if spec.kind != 'torque_spikes' else 1
            stop = min(n, start + length)
            if spec.kind == 'torque_spikes':
                sign = 1.0 if rng.random() < 0.5 else -1.0
                signals['driveshaft_torque'][start] = sign * spec.magnitude
                detail = f'{sign * spec.magnitude:+.0f} N m'
            elif spec.kind == 'stuck_wheel':
                signals['wheel_speed'][start:stop, spec.wheel] = spec.value
                detail = f'wheel {spec.wheel} at {spec.value:g} rad/s'
            elif spec.kind == 'gaps':
                present[start:stop] = False
                detail = f'{(stop - start) * dt:.2f} s without frames'
            else:
                if spec.signal.startswith('wheel_speed_'):
                    signals['wheel_speed'][start:stop, int(spec.signal[-1])] += spec.value
                else:
                    signals[spec.signal][start:stop] += spec.value
                detail = f'{spec.signal} {spec.value:+g}'
            faults.append(Fault(spec.kind, int(start), int(stop), detail))
    faults.sort(key=lambda f: f.start)
    return faults
