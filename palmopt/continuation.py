"""Following a state along a palm path under the frictionless low-energy rule.

Along a straight segment in the (phi_L, phi_R) plane a stable state changes continuously until its
minimum of U vanishes (merges with a maximum). The part then descends in U, on the side where U
falls, to the neighbouring minimum, which becomes the tracked state (a *transition*). A minimum
that moves through a piece boundary keeps existing under another formation (a *formation
change*, e.g. a vertex-vertex state that becomes edge-flush): no energy is released. A state whose
contact runs beyond a palm's end, before or after a descent, has *left the palms*.

Vanishing points are located by bisection on the path parameter to about 1e-13 of the segment, so
the reported palm angles are exact to far better than 1e-6 degrees; events shorter than
``step_deg`` of palm motion can be missed (a stated resolution, not a tolerance on the angles).

>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> box = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.02], [0, 0.02]])
>>> device = Device()
>>> run = follow(box, device, "L:3-0", [device.configuration(10, 5), device.configuration(40, 5)])
>>> [e.kind for e in run.events], run.final.label
(['transition'], 'R:0-1')
>>> round(run.events[0].at.phi_left_deg, 6)   # tips where the centre of mass passes over vertex 0
26.565051
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Sequence

import numpy as np

from .device import Configuration, Device
from .errors import MechanicsError
from .flush import flush_state_exists
from .potential import PotentialCurve, wedged_hulls, wrap
from .states import State, find_state, is_kink_minimum, kink_state, minima

EventKind = Literal["transition", "formation change", "left the palms", "uncertain"]
Outcome = Literal["resting", "left the palms", "uncertain"]
#: Path-parameter resolution of the bisection that locates a vanishing point.
BISECTION_TOLERANCE = 1e-13
#: A minimum within this angle (rad) of the vanished one is the same minimum, continued.
SAME_MINIMUM_RAD = 1e-6


@dataclass(frozen=True)
class Event:
    """Something that happened to the tracked state along the path.

    ``at`` is the configuration where the old state ceased (to ~1e-13 of the segment);
    ``released_energy`` is U before minus U after (joules) for a transition.
    """

    kind: EventKind
    at: Configuration
    before: State
    after: State | None
    released_energy: float = 0.0
    reason: str = ""


@dataclass
class Continuation:
    """The result of :func:`follow`: events in order and how it ended."""

    start: State
    events: list[Event] = field(default_factory=list)
    final: State | None = None
    outcome: Outcome = "resting"

    @property
    def transitions(self) -> list[Event]:
        return [e for e in self.events if e.kind == "transition"]


def _interpolate(a: Configuration, b: Configuration, s: float) -> Configuration:
    return Configuration(a.phi_left + s * (b.phi_left - a.phi_left), a.phi_right + s * (b.phi_right - a.phi_right))


def _match(states: list[State], tracked: State) -> State | None:
    for s in states:
        if s.identities & tracked.identities:
            return s
    return None


class _Segment:
    """One straight segment of the path with cached minima per parameter value."""

    def __init__(self, part, device: Device, a: Configuration, b: Configuration) -> None:
        self.part, self.device, self.a, self.b = part, device, a, b

    def config(self, s: float) -> Configuration:
        return _interpolate(self.a, self.b, s)

    def curve(self, s: float) -> PotentialCurve:
        return PotentialCurve(self.part, self.config(s))

    def minima(self, s: float) -> list[State]:
        return minima(self.curve(s), self.device)

    def first_failure(self, tracked: State, k: int, steps: int) -> int:
        """The first step index >= k at which the scan finds none of the tracked state's flush
        edges holding (the last step if all hold). A fast pre-scan: every step it reports is
        re-examined exactly by :meth:`holds`."""
        ks = np.arange(k, steps + 1)
        if len(ks) <= 1:
            return k
        s = ks / steps
        phi_l = np.degrees(self.a.phi_left + s * (self.b.phi_left - self.a.phi_left))
        phi_r = np.degrees(self.a.phi_right + s * (self.b.phi_right - self.a.phi_right))
        ok = np.zeros(len(ks), dtype=bool)
        for identity in tracked.identities:
            palm, edge = identity.split(":")
            i, j = (int(x) for x in edge.split("-"))
            ok |= flush_state_exists(self.part, self.device, palm, (i, j), phi_l, phi_r)  # type: ignore[arg-type]
        bad = np.flatnonzero(~ok)
        return int(ks[bad[0]]) if len(bad) else steps

    def holds(self, s: float, tracked: State) -> State | None:
        m = find_state(self.curve(s), self.device, tracked.identities)
        return m if m is not None and m.on_palms else None


def descend(curve: PotentialCurve, device: Device, theta: float) -> tuple[State | None, EventKind, str]:
    """Where the part comes to rest sliding down U from ``theta`` at the curve's configuration.

    Returns the state (None if there is none), the kind of event and, for a failure, why.
    """
    tol = 1e-12 * curve.part.diameter
    left = curve.piece_at(theta, -1).slope(theta)
    right = curve.piece_at(theta, +1).slope(theta)
    if left > tol and right > tol:
        direction = -1
    elif left < -tol and right < -tol:
        direction = +1
    else:
        return None, "uncertain", f"no downhill direction at theta {math.degrees(theta):.6f} deg (slopes {left:.3g}, {right:.3g})"
    kinks = [k for k in range(len(curve.breakpoints))
             if is_kink_minimum(*curve.slopes_at_breakpoint(k), curve.part.diameter)]
    if not kinks:
        return None, "uncertain", "no minimum of U to descend to"
    ahead = [(wrap(direction * (curve.breakpoints[k].theta - theta)), k) for k in kinks]
    ahead = [(d, k) for d, k in ahead if d > SAME_MINIMUM_RAD]
    if not ahead:
        return None, "uncertain", "no minimum of U ahead in the downhill direction"
    distance, nearest = min(ahead)
    target = kink_state(curve, device, nearest)
    assert target is not None
    # every contact on the way must stay on the palms
    hulls = wedged_hulls(curve.part, curve.config, theta + direction * np.linspace(0.0, distance, 65))
    for palm in ("L", "R"):
        n, u = curve.config.palm_normal(palm), curve.config.palm_direction(palm)
        support = np.argmin(hulls @ n, axis=1)
        reach = (hulls @ u)[np.arange(len(hulls)), support]
        if float(reach.max()) > device.palm_length:
            return None, "left the palms", f"a contact passes the end of palm {palm} while the part descends"
    if not target.on_palms:
        return None, "left the palms", f"the part would come to rest in {target.formation} with a contact beyond a palm end"
    return target, "transition", ""


def follow(part, device: Device, start: State | str, path: Sequence[Configuration], step_deg: float = 0.1) -> Continuation:
    """Follow a state along a path of straight segments in the (phi_L, phi_R) plane.

    Parameters
    ----------
    part, device
        The part and the device.
    start
        A :class:`State` at ``path[0]``, or its label.
    path
        Configurations (from :meth:`Device.configuration`), visited in order along straight lines.
    step_deg
        Sampling step in palm motion; events are then located exactly by bisection.

    Returns
    -------
    Continuation
        Its ``outcome`` is ``"resting"`` (``final`` is the state at the path's end), ``"left the
        palms"`` or ``"uncertain"`` (``final`` is None; the last event says why).
    """
    if len(path) < 1:
        raise MechanicsError("a path needs at least one configuration")
    if not step_deg > 0:
        raise MechanicsError(f"step_deg must be positive, got {step_deg!r}")
    for q in path:
        device.configuration(q.phi_left_deg, q.phi_right_deg)  # every waypoint within the limits
    first = [s for s in minima(PotentialCurve(part, path[0]), device) if s.on_palms]
    if isinstance(start, str):
        matches = [s for s in first if start in s.identities or start == s.formation]
        if not matches:
            labels = ", ".join(s.label for s in first)
            raise MechanicsError(f"no state {start!r} at the start configuration (states there: {labels})")
        tracked = matches[0]
    else:
        match = _match(first, start)
        if match is None:
            raise MechanicsError(f"state {start.label!r} does not exist at the start configuration")
        tracked = match
    result = Continuation(start=tracked)
    for a, b in zip(path[:-1], path[1:]):
        seg = _Segment(part, device, a, b)
        span = max(abs(b.phi_left_deg - a.phi_left_deg), abs(b.phi_right_deg - a.phi_right_deg))
        steps = max(1, math.ceil(span / step_deg))
        s_prev = 0.0
        k = 1
        while k <= steps:
            skip_to = seg.first_failure(tracked, k, steps)  # a vectorised scan skips the steps that hold
            if skip_to > k:
                k, s_prev = skip_to, (skip_to - 1) / steps
            s = k / steps
            nxt = seg.holds(s, tracked)
            if nxt is not None:
                tracked, s_prev, k = nxt, s, k + 1
                continue
            lo, hi = s_prev, s
            while hi - lo > BISECTION_TOLERANCE:
                mid = 0.5 * (lo + hi)
                held = seg.holds(mid, tracked)
                if held is not None:
                    tracked, lo = held, mid
                else:
                    hi = mid
            event = _resolve(seg, device, tracked, hi)
            result.events.append(event)
            if event.kind in ("left the palms", "uncertain"):
                result.outcome = event.kind  # type: ignore[assignment]
                result.final = None
                return result
            assert event.after is not None
            tracked, s_prev = event.after, hi
    result.final = tracked
    return result


def _resolve(seg: _Segment, device: Device, tracked: State, s: float) -> Event:
    """Decide what happens just past the point ``s`` where ``tracked`` ceased to hold."""
    at = seg.config(s)
    here = seg.minima(s)
    same = _match(here, tracked)
    if same is not None and not same.on_palms:
        return Event("left the palms", at, tracked, None, reason=f"a contact of {same.formation} passes a palm end")
    for m in here:
        gap = abs(wrap(m.theta - tracked.theta + math.pi) - math.pi)
        if gap < SAME_MINIMUM_RAD and m.on_palms:
            return Event("formation change", at, tracked, m)
    s_past = min(1.0, s + 1e-9)
    curve = seg.curve(s_past)
    target, kind, why = descend(curve, device, tracked.theta)
    if target is None:
        return Event(kind, at, tracked, None, reason=why)
    return Event("transition", at, tracked, target, tracked.potential - target.potential)
