"""One-sided information: every excitation episode proves mu_max >= the friction it used.

A tyre that transmits the normalised forces (f_x, f_y) without sliding has mu_max >= |(f_x, f_y)|
for an isotropic friction circle. The bound here is the larger component, max(|f_x|, |f_y|),
which holds for any friction region that contains the pure-slip limits (an anisotropic tyre, a
tyre whose lateral limit differs from its longitudinal one, or a model without combined slip).
f_x is the filtered F_norm of eq. 2; f_y the front axle's lateral share m a_y l_r / (l F_zf).

An episode starts at the first usable sample whose utilisation reaches ``bound_force_min``; it
is over when for ``episode_gap`` seconds no usable sample came within ``episode_end_ratio`` of its
peak. Its bound is the peak utilisation less its noise margin,

    u_lower = u_peak (1 - force_scale_error_relative) - bound_noise_sigmas * sigma_u,

where ``force_scale_error_relative`` covers the multiplicative errors of F_norm (torque map, mass,
rolling radius) and sigma_u the white noise left in the filtered utilisation at the peak. Its span
is the filter's memory before the peak (3 time constants): the road the bound belongs to.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class EpisodeBound:
    bound: float            # mu_max >= bound
    peak: float             # highest utilisation reached (before the margin)
    start_ns: int           # span of the data behind the peak
    end_ns: int
    episode_start_t: float  # [s] when the episode began (a valid mu fitted after it supersedes it)


class ExcitationBound:
    """Tracks the current excitation episode's peak utilisation; :meth:`poll` closes it."""

    def __init__(self, p: dict):
        self.p = p
        self.bound_force_min = p['bound_force_min']      # taken once: add and poll run per sample
        self.episode_end_ratio = p['episode_end_ratio']
        self.episode_gap = p['episode_gap']
        self.reset()

    def reset(self) -> None:
        self.peak = 0.0
        self.peak_std = 0.0
        self.peak_ns = 0
        self.start_t = math.nan
        self.last_excited_t = -math.inf

    def add(self, t: float, stamp_ns: int, utilisation: float, std: float) -> None:
        """One usable sample's filtered utilisation and the std of its white noise."""
        if not math.isfinite(utilisation) or (utilisation < self.bound_force_min and self.peak <= 0.0):
            return
        if self.peak <= 0.0:
            self.start_t = t
        if utilisation > self.peak:
            self.peak, self.peak_std, self.peak_ns = utilisation, std, int(stamp_ns)
        if utilisation >= self.episode_end_ratio * self.peak:
            self.last_excited_t = t

    def poll(self, t: float) -> EpisodeBound | None:
        """The bound of the episode that ended by ``t`` (once), else None."""
        if self.peak <= 0.0 or t - self.last_excited_t <= self.episode_gap:
            return None
        p = self.p
        bound = (self.peak * (1.0 - p['force_scale_error_relative'])
                 - p['bound_noise_sigmas'] * self.peak_std)
        memory_ns = int(3.0 * p['force_filter_time'] * 1e9)
        out = EpisodeBound(max(bound, 0.0), self.peak, max(self.peak_ns - memory_ns, 1), self.peak_ns,
                           self.start_t)
        self.reset()
        return out
