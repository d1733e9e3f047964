"""The device: two flat palms of a given length, each turned by one motor about the common hinge.

Angles are degrees at the edges (files, CLI, reports) and radians inside. A palm angle is the
palm's angle above the horizontal, positive when the palm rises away from the hinge; the opening
of the V is ``180 - phi_left - phi_right`` degrees.

>>> device = Device()
>>> q = device.configuration(45, 45)
>>> round(q.opening_deg, 9), q.palm_direction("R").round(6).tolist()
(90.0, [0.707107, 0.707107])
>>> device.configuration(95, 45)
Traceback (most recent call last):
    ...
palmopt.errors.DeviceError: phi_left 95 deg is outside the left palm's joint limits [0, 90] deg
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .errors import DeviceError
from .geometry import FloatArray

Palm = Literal["L", "R"]
PALMS: tuple[Palm, Palm] = ("L", "R")
MAX_PALM_LENGTH_M = 10.0
HOME_DEG = (45.0, 45.0)
#: How far (degrees) an angle may lie outside its joint limits and still be accepted (rounding).
LIMIT_SLACK_DEG = 1e-9


@dataclass(frozen=True)
class Configuration:
    """Palm angles in radians. Build it through :meth:`Device.configuration` to get it checked."""

    phi_left: float
    phi_right: float

    @property
    def phi_left_deg(self) -> float:
        return math.degrees(self.phi_left)

    @property
    def phi_right_deg(self) -> float:
        return math.degrees(self.phi_right)

    @property
    def opening_deg(self) -> float:
        """180 - phi_left - phi_right, degrees."""
        return 180.0 - self.phi_left_deg - self.phi_right_deg

    @property
    def tilt_deg(self) -> float:
        """(phi_right - phi_left) / 2: the V's counter-clockwise rotation, degrees."""
        return 0.5 * (self.phi_right_deg - self.phi_left_deg)

    def phi(self, palm: Palm) -> float:
        """The angle of one palm, radians."""
        return self.phi_left if palm == "L" else self.phi_right

    def palm_direction(self, palm: Palm) -> FloatArray:
        """Unit vector along the palm, from the hinge outwards."""
        if palm == "L":
            return np.array([-math.cos(self.phi_left), math.sin(self.phi_left)])
        return np.array([math.cos(self.phi_right), math.sin(self.phi_right)])

    def palm_normal(self, palm: Palm) -> FloatArray:
        """Unit normal of the palm pointing into the V (the direction a contact pushes the part)."""
        if palm == "L":
            return np.array([math.sin(self.phi_left), math.cos(self.phi_left)])
        return np.array([-math.sin(self.phi_right), math.cos(self.phi_right)])

    def as_deg(self) -> tuple[float, float]:
        return (self.phi_left_deg, self.phi_right_deg)


def _limits(value: object, which: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise DeviceError(f"{which} joint limits must be a pair [low, high] of degrees, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise DeviceError(f"{which} joint limits must be finite, got {value!r}")
    if not 0.0 <= lo < hi < 180.0:
        raise DeviceError(f"{which} joint limits must satisfy 0 <= low < high < 180 deg, got [{lo:g}, {hi:g}]")
    return lo, hi


@dataclass(frozen=True)
class Device:
    """Two palms with a length (m) and joint limits per palm (degrees).

    Parameters
    ----------
    palm_length
        Length of each palm from the hinge, metres (default 0.3).
    left_limits_deg, right_limits_deg
        Joint limits [low, high] in degrees, each within [0, 180) (default [0, 90]).
    """

    palm_length: float = 0.3
    left_limits_deg: tuple[float, float] = (0.0, 90.0)
    right_limits_deg: tuple[float, float] = (0.0, 90.0)

    def __post_init__(self) -> None:
        length = self.palm_length
        if isinstance(length, bool) or not isinstance(length, (int, float)) or not math.isfinite(length):
            raise DeviceError(f"palm_length must be a finite number of metres, got {length!r}")
        if not 0.0 < length <= MAX_PALM_LENGTH_M:
            raise DeviceError(f"palm_length must be in (0, {MAX_PALM_LENGTH_M}] m, got {length!r}")
        object.__setattr__(self, "palm_length", float(length))
        object.__setattr__(self, "left_limits_deg", _limits(self.left_limits_deg, "left"))
        object.__setattr__(self, "right_limits_deg", _limits(self.right_limits_deg, "right"))

    def limits_deg(self, palm: Palm) -> tuple[float, float]:
        return self.left_limits_deg if palm == "L" else self.right_limits_deg

    def configuration(self, phi_left_deg: float, phi_right_deg: float) -> Configuration:
        """A checked palm configuration from angles in degrees.

        Raises :class:`DeviceError` for a non-finite angle, an angle outside its palm's joint
        limits, or an opening that is not in (0, 180) degrees.
        """
        for name, value, palm in (("phi_left", phi_left_deg, "L"), ("phi_right", phi_right_deg, "R")):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
                raise DeviceError(f"{name} must be a finite number of degrees, got {value!r}")
            lo, hi = self.limits_deg(palm)  # type: ignore[arg-type]
            if not lo - LIMIT_SLACK_DEG <= value <= hi + LIMIT_SLACK_DEG:
                side = "left" if palm == "L" else "right"
                raise DeviceError(f"{name} {value:g} deg is outside the {side} palm's joint limits [{lo:g}, {hi:g}] deg")
        opening = 180.0 - phi_left_deg - phi_right_deg
        if opening <= 0.0:
            raise DeviceError(f"the opening 180 - phi_left - phi_right must be positive, got {opening:g} deg")
        if opening >= 180.0:
            raise DeviceError(
                f"the opening must be below 180 deg (at least one palm must rise from the hinge), got {opening:g} deg"
            )
        return Configuration(math.radians(phi_left_deg), math.radians(phi_right_deg))

    def accepts(self, phi_left_deg: np.ndarray, phi_right_deg: np.ndarray) -> np.ndarray:
        """Elementwise, whether :meth:`configuration` accepts each pair of angles (degrees, arrays
        of one shape): its tests (finite, within the joint limits, an opening in (0, 180)) on
        whole arrays at once.

        >>> Device().accepts(np.array([45.0, 95.0, 90.0, np.nan]), np.array([45.0, 45.0, 90.0, 10.0])).tolist()
        [True, False, False, False]
        """
        left, right = np.asarray(phi_left_deg, dtype=float), np.asarray(phi_right_deg, dtype=float)
        ok = np.isfinite(left) & np.isfinite(right)
        for value, palm in ((left, "L"), (right, "R")):
            lo, hi = self.limits_deg(palm)  # type: ignore[arg-type]
            ok &= (lo - LIMIT_SLACK_DEG <= value) & (value <= hi + LIMIT_SLACK_DEG)
        opening = 180.0 - left - right
        return ok & (opening > 0.0) & (opening < 180.0)

    def home(self) -> Configuration:
        """The home configuration (45, 45) degrees."""
        return self.configuration(*HOME_DEG)

    def contains(self, phi_left_deg: float, phi_right_deg: float) -> bool:
        """Whether the configuration is within the limits and has an opening in (0, 180)."""
        try:
            self.configuration(phi_left_deg, phi_right_deg)
        except DeviceError:
            return False
        return True
