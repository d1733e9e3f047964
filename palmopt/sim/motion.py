"""Smooth palm motions: a velocity profile with raised-cosine ramps that lands exactly on its end.

A move takes both palms along the straight line in (phi_L, phi_R) from one configuration to the
next, so that they start and arrive together. The palm with the longer way moves at the cruise
speed; the other at the proportionally lower one. Velocity rises from zero to the cruise speed
along half a cosine (no jerk at the start that would tip a part early) and falls back the same way.

>>> p = RampProfile(distance=10.0, speed=5.0, ramp_time=0.5)
>>> p.duration, p.fraction(0.0), p.fraction(p.duration)
(2.5, 0.0, 1.0)
>>> round(p.fraction(p.duration / 2), 12)
0.5
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import SimulationError

#: Default duration of each velocity ramp, seconds.
DEFAULT_RAMP_S = 0.25


@dataclass(frozen=True)
class RampProfile:
    """Fraction of a move done at time t: 0 -> 1 over ``duration``, speed ramped by half cosines.

    Parameters
    ----------
    distance
        Length of the move in the units of ``speed`` x seconds (degrees of the farther palm).
    speed
        Cruise speed, positive.
    ramp_time
        Nominal duration of each ramp, seconds; shortened for moves too short to reach cruise.
    """

    distance: float
    speed: float
    ramp_time: float = DEFAULT_RAMP_S

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed) and self.speed > 0.0):
            raise SimulationError(f"palm speed must be a positive number of deg/s, got {self.speed!r}")
        if not (math.isfinite(self.distance) and self.distance >= 0.0):
            raise SimulationError(f"move distance must be finite and non-negative, got {self.distance!r}")
        if not (math.isfinite(self.ramp_time) and self.ramp_time >= 0.0):
            raise SimulationError(f"ramp time must be finite and non-negative, got {self.ramp_time!r}")

    @property
    def ramp(self) -> float:
        """The ramp time actually used, seconds."""
        return min(self.ramp_time, self.distance / self.speed)

    @property
    def duration(self) -> float:
        """Total time of the move, seconds: distance / speed + one ramp time."""
        return self.distance / self.speed + self.ramp

    def _covered(self, t: float) -> float:
        """Distance covered after t seconds of the accelerating half (t within the first ramp)."""
        r = self.ramp
        if r == 0.0:
            return self.speed * t
        return self.speed * (0.5 * t - r / (2.0 * math.pi) * math.sin(math.pi * t / r))

    def fraction(self, t: float) -> float:
        """Fraction of the move done after t seconds, clamped to [0, 1]."""
        if self.distance == 0.0 or t >= self.duration:
            return 1.0
        if t <= 0.0:
            return 0.0
        r = self.ramp
        if t <= r:
            s = self._covered(t)
        elif t <= self.duration - r:
            s = 0.5 * self.speed * r + self.speed * (t - r)
        else:
            s = self.distance - self._covered(self.duration - t)
        return min(1.0, max(0.0, s / self.distance))
