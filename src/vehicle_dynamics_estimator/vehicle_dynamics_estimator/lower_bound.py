"""One-sided information: every excitation episode proves mu_max >= the friction it used.

A tyre that transmits the normalised forces (f_x, f_y) without sliding has mu_max >= |(f_x, f_y)|
for an isotropic friction circle. The bound here is the larger component, max(|f_x|, |f_y|),
which holds for any friction region that contains the pure-slip limits (an anisotropic tyre, a
tyre whose lateral limit differs from its longitudinal one, or a model without combined slip).
f_x is the filtered F_norm of eq. 2; f_y the front axle's lateral share m a_y l_r / (l F_zf).

An episode starts at the first usable sample whose utilisation reaches ``bound_force_min``; it
is over when for ``episode_gap`` seconds no usable sample came within ``episode_end_ratio`` of its
highest utilisation. Its bound is the utilisation the tyre *sustained*, not one sample's peak: the
highest level the filtered utilisation stayed at or above for ``bound_hold_time`` seconds of
consecutive samples that passed the consistency checks (consistency.py) with no CAN gap among
them (a sliding minimum over the hold time, maximised over the episode), less its noise margin,

    u_lower = (u_held - max(r_mean, 0)) (1 - max(force_scale_error_relative, 2 s_M)) - bound_noise_sigmas * sigma_u,

where s_M is the effective mass's relative standard deviation (the prior's until it has converged:
a car heavier than configured reads every utilisation high), r_mean the mean torque-acceleration residual of the run (consistency.py: a torque that
reads more than the motion explains is not believed), ``force_scale_error_relative`` covers the multiplicative errors of F_norm (torque map, mass,
rolling radius) and sigma_u the white noise left in the filtered utilisation. A spike, however
high, lasts one sample and moves a sliding minimum not at all; a sample that fails a check or a
CAN gap ends the run of consecutive samples (:meth:`ExcitationBound.cut`), so no sustained level
spans one. The bound's variance is sigma_u^2 plus the mean square of the torque-acceleration
residuals over the run (how well the signals agreed while it was sustained). Its span is the hold
time and the filter's memory (3 time constants) before the end of the held stretch: the road the
bound belongs to. An episode that never sustained a level gives no bound.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass
class EpisodeBound:
    bound: float            # mu_max >= bound
    peak: float             # highest sustained utilisation (before the margin)
    start_ns: int           # span of the data behind the sustained level
    end_ns: int
    episode_start_t: float  # [s] when the episode began (a valid mu fitted after it supersedes it)
    variance: float = 0.0   # of the bound: noise and the checks' residuals


class ExcitationBound:
    """Tracks the current excitation episode's sustained utilisation; :meth:`poll` closes it."""

    def __init__(self, p: dict):
        self.p = p
        self.bound_force_min = p['bound_force_min']      # taken once: add and poll run per sample
        self.episode_end_ratio = p['episode_end_ratio']
        self.episode_gap = p['episode_gap']
        self.hold = p['bound_hold_time']
        self.not_sustained = 0          # episodes that ended without a sustained level
        self.reset()

    def reset(self) -> None:
        self.active = False
        self.top = 0.0                  # highest filtered utilisation (the end rule's reference)
        self.peak = 0.0                 # highest sustained level
        self.peak_std = 0.0
        self.peak_residual_variance = 0.0
        self.peak_residual_mean = 0.0
        self.peak_ns = 0
        self.start_t = math.nan
        self.last_excited_t = -math.inf
        self.cut()

    def cut(self) -> None:
        """The run of consecutive checked samples ends (a rejected sample, a CAN gap)."""
        self.run: deque = deque()       # (t, utilisation): increasing utilisations, the sliding minimum's
        self.run_start_t = math.nan
        self.residual_sum = 0.0          # of torque-acceleration residuals over the run
        self.residual_square_sum = 0.0
        self.residual_count = 0

    def add(self, t: float, stamp_ns: int, utilisation: float, std: float, residual: float = 0.0) -> None:
        """One usable, checked sample's filtered utilisation, the std of its white noise and its
        torque-acceleration residual (utilisation units; 0 where unchecked)."""
        if not math.isfinite(utilisation):
            return
        run = self.run
        if not run and self.run_start_t != self.run_start_t:
            self.run_start_t = t
        while run and run[-1][1] >= utilisation:
            run.pop()
        run.append((t, utilisation))
        while run[0][0] < t - self.hold:
            run.popleft()
        self.residual_sum += residual
        self.residual_square_sum += residual * residual
        self.residual_count += 1
        if not self.active:
            if utilisation < self.bound_force_min:
                return
            self.active = True
            self.start_t = t
        if t - self.run_start_t >= self.hold and run[0][1] > self.peak:
            self.peak, self.peak_std, self.peak_ns = run[0][1], std, int(stamp_ns)
            self.peak_residual_mean = self.residual_sum / self.residual_count
            self.peak_residual_variance = self.residual_square_sum / self.residual_count
        if utilisation > self.top:
            self.top = utilisation
        if utilisation >= self.episode_end_ratio * self.top:
            self.last_excited_t = t

    def due(self, t: float) -> bool:
        """An episode has ended by ``t``: :meth:`poll` has something to say (a bound, or that the
        episode was not sustained)."""
        return self.active and t - self.last_excited_t > self.episode_gap

    def poll(self, t: float, mass_scale_error: float = 0.0) -> EpisodeBound | None:
        """The bound of the episode that ended by ``t`` (once), else None; ``mass_scale_error``:
        the relative error of F_norm the effective mass's uncertainty allows (2 of its relative
        standard deviations: the prior's until it has converged), taken where it exceeds
        ``force_scale_error_relative``."""
        if not self.due(t):
            return None
        if self.peak <= 0.0:
            self.not_sustained += 1
            self.reset()
            return None
        p = self.p
        # a torque reading above what the motion explains (positive mean residual) is not trusted
        sustained = self.peak - max(self.peak_residual_mean, 0.0)
        bound = (sustained * (1.0 - max(p['force_scale_error_relative'], mass_scale_error))
                 - p['bound_noise_sigmas'] * self.peak_std)
        memory_ns = int((3.0 * p['force_filter_time'] + self.hold) * 1e9)
        out = EpisodeBound(max(bound, 0.0), self.peak, max(self.peak_ns - memory_ns, 1), self.peak_ns,
                           self.start_t, self.peak_std ** 2 + self.peak_residual_variance)
        self.reset()
        return out
