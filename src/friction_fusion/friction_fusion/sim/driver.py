"""The driver: a random schedule of cruising and excitation episodes, and the curves of the road.

Calm cruising (speed-keeping with gentle demands) most of the time; now and then an episode:
``accelerate`` (a demanded acceleration for a few seconds), ``launch`` (brake down to a low speed,
then full throttle: at low speed the engine's power limit allows high friction utilisation),
``brake`` and ``coast`` (no torque, no brake: free rolling, which the estimator needs to identify
the front/rear rolling-radius ratio). The schedule is drawn before the drive; the car's control
loop (:mod:`.car`) turns it into torque and brake demands.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import DriverParameters

CRUISE, ACCELERATE, LAUNCH, BRAKE, COAST = range(5)
MODE_NAMES = ('cruise', 'accelerate', 'launch', 'brake', 'coast')
_EPISODES = ('accelerate', 'launch', 'brake', 'coast')
LAUNCH_MAX_BRAKING = 6.0   # [s] a launch's braking phase ends at its target speed or after this
_MODE_OF = {'accelerate': ACCELERATE, 'launch': LAUNCH, 'brake': BRAKE, 'coast': COAST}


@dataclass
class DriverSchedule:
    """Per chassis sample (n,): what the driver does.

    ``mode``: CRUISE/ACCELERATE/LAUNCH/BRAKE/COAST; ``level``: cruise target speed [m/s],
    demanded acceleration [m/s^2] (accelerate), target low speed [m/s] (launch) or demanded
    deceleration [m/s^2] (brake); ``episode``: episode counter (a launch restarts at each new
    value); ``lateral_demand``: lateral acceleration the road's curves ask for [m/s^2].
    """
    mode: np.ndarray
    level: np.ndarray
    episode: np.ndarray
    lateral_demand: np.ndarray


def _uniform(rng, bounds) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def plan_driver(params: DriverParameters, n: int, dt: float, segment_starts, segment_ends,
                rng: np.random.Generator) -> DriverSchedule:
    """Draw the driver's episodes and the road's curves for ``n`` samples of ``dt`` seconds."""
    mode = np.full(n, CRUISE, dtype=np.int8)
    level = np.zeros(n)
    episode = np.zeros(n, dtype=np.int64)
    names = list(_EPISODES)
    probs = np.array([params.probabilities[k] for k in names], dtype=float)
    probs /= probs.sum()
    duration = n * dt
    counter = 0

    def put(t0, t1, m, value):
        nonlocal counter
        counter += 1
        i0, i1 = int(round(t0 / dt)), min(int(round(t1 / dt)), n)
        mode[i0:i1], level[i0:i1], episode[i0:i1] = m, value, counter

    def launch_length(value, from_speed):
        braking = min(max(from_speed - value, 0.0) / params.launch_deceleration + 1.0,
                      LAUNCH_MAX_BRAKING)
        return braking + _uniform(rng, params.launch_duration)

    t, cruise_speed = 0.0, _uniform(rng, params.cruise_speed)
    launches = []
    while t < duration:
        spell = _uniform(rng, params.cruise_duration)
        cruise_speed = _uniform(rng, params.cruise_speed)
        put(t, t + spell, CRUISE, cruise_speed)
        t += spell
        kind = names[rng.choice(len(names), p=probs)]
        if kind == 'accelerate':
            length, value = _uniform(rng, params.accelerate_duration), _uniform(rng, params.accelerate_acceleration)
        elif kind == 'launch':
            value = _uniform(rng, params.launch_speed)
            length = launch_length(value, cruise_speed)
            launches.append(t)
        elif kind == 'brake':
            length, value = _uniform(rng, params.brake_duration), _uniform(rng, params.brake_deceleration)
        else:
            length, value = _uniform(rng, params.coast_duration), 0.0
        put(t, t + length, _MODE_OF[kind], value)
        t += length

    # Each segment gets its quota of launches (strong excitation), so every mu is identifiable.
    for start, end in zip(segment_starts, segment_ends):
        have = sum(start <= s < end for s in launches)
        for k in range(have, params.strong_episodes_per_segment):
            value = _uniform(rng, params.launch_speed)
            length = launch_length(value, params.cruise_speed[1])
            slot = (end - start) / params.strong_episodes_per_segment
            t0 = start + slot * (k + _uniform(rng, (0.1, 0.3)))
            put(t0, min(t0 + length, end), LAUNCH, value)
            launches.append(t0)

    lateral = _curves(params, n, dt, rng)
    return DriverSchedule(mode=mode, level=level, episode=episode, lateral_demand=lateral)


def _curves(params: DriverParameters, n: int, dt: float, rng) -> np.ndarray:
    """Curves as half-sine bumps of lateral acceleration demand, Poisson in time, random sign."""
    lateral = np.zeros(n)
    if params.curve_rate <= 0:
        return lateral
    t, duration = 0.0, n * dt
    while True:
        t += rng.exponential(1.0 / params.curve_rate)
        if t >= duration:
            break
        length = _uniform(rng, params.curve_duration)
        peak = _uniform(rng, params.curve_lateral_acceleration) * rng.choice((-1.0, 1.0))
        i0, i1 = int(round(t / dt)), min(int(round((t + length) / dt)), n)
        phase = (np.arange(i0, i1) * dt - t) / length
        lateral[i0:i1] = peak * np.sin(np.pi * np.clip(phase, 0.0, 1.0))
        t += length
    return lateral
