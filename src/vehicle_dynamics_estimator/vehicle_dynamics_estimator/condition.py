"""Classification of the driving condition (Fig. 3, 'classification of driving condition').

The longitudinal model (eq. 1-3 and the brush model) holds only in straight traction at speed;
every other state is named so that nothing is estimated from it.
"""
from __future__ import annotations

from collections import deque

# TyreFrictionMeasurement.CONDITION_* values (kept here so the core needs no ROS import)
INVALID_INPUT = 0
STANDSTILL = 1
FREE_ROLLING = 2
TRACTION = 3
BRAKING = 4
CORNERING = 5
WHEEL_SPIN = 6
TORQUE_TRANSIENT = 7

CONDITION_NAMES = {INVALID_INPUT: 'invalid_input', STANDSTILL: 'standstill', FREE_ROLLING: 'free_rolling',
                   TRACTION: 'traction', BRAKING: 'braking', CORNERING: 'cornering',
                   WHEEL_SPIN: 'wheel_spin', TORQUE_TRANSIENT: 'torque_transient'}


class ConditionClassifier:
    """Priority rules, first match wins: standstill, braking, cornering, wheel spin, torque
    transient, free rolling, traction. Wheel-spin and transient states are held for
    ``transient_hold`` seconds: after a gear shift or a traction-control event the driveline
    and the tyre are not yet back on the steady curve.

    Wheel spin: slip beyond ``wheel_spin_slip``, or the front wheels' circumferential acceleration
    exceeding the car's by ``wheel_spin_acceleration`` (default 1 g: a gripping tyre cannot
    accelerate its contact patch away from the road faster than friction allows, a free-spinning
    one can)."""

    def __init__(self, p: dict):
        self.times: deque = deque()     # stamps [s] and torques of the last torque_rate_span seconds
        self.torques: deque = deque()
        self.spin_until = -1.0
        self.transient_until = -1.0
        # the thresholds by their parameter names, taken once (classify runs per 100 Hz sample)
        for name in ('torque_rate_span', 'torque_rate_transient', 'transient_hold', 'standstill_speed',
                     'wheel_spin_slip', 'wheel_spin_acceleration', 'free_rolling_torque',
                     'cornering_steering_angle', 'cornering_yaw_rate', 'cornering_lateral_acceleration'):
            setattr(self, name, p[name])

    def reset(self) -> None:
        self.times.clear()
        self.torques.clear()

    def torque_rate(self, t: float, torque: float) -> float:
        """Torque change over the last ``torque_rate_span`` seconds: a difference over one 10 ms
        step would turn torque noise into false transients."""
        span = self.torque_rate_span
        times, torques = self.times, self.torques
        times.append(t)
        torques.append(torque)
        while len(times) > 2 and t - times[1] >= span:
            times.popleft()
            torques.popleft()
        t0 = times[0]
        return (torque - torques[0]) / (t - t0) if t - t0 >= 0.5 * span else 0.0

    def classify(self, t: float, dt: float, speed: float, torque: float, brake: bool, steer: float,
                 yaw_rate: float, lateral_acceleration: float, slip: float,
                 front_wheel_acceleration: float, acceleration: float) -> int:
        rate = self.torque_rate(t, torque)
        # a fast torque drop is a gear shift or an engine intervention: clutch and driveline are not
        # in steady state until the torque is back; a fast rise from steady state (tip-in) is not
        if rate < -self.torque_rate_transient:
            self.transient_until = t + self.transient_hold
        standstill_speed = self.standstill_speed
        if speed == speed and speed >= standstill_speed and (
                slip > self.wheel_spin_slip
                or front_wheel_acceleration - acceleration > self.wheel_spin_acceleration):
            self.spin_until = t + self.transient_hold
        if not speed >= standstill_speed:
            return STANDSTILL
        if brake or torque < -self.free_rolling_torque:
            return BRAKING
        if (abs(steer) > self.cornering_steering_angle or abs(yaw_rate) > self.cornering_yaw_rate
                or abs(lateral_acceleration) > self.cornering_lateral_acceleration):
            return CORNERING
        if t <= self.spin_until:
            return WHEEL_SPIN
        if t <= self.transient_until:
            return TORQUE_TRANSIENT
        if abs(torque) <= self.free_rolling_torque:
            return FREE_ROLLING
        return TRACTION
