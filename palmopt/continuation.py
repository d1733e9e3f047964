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

The computation is the direct one (a curve and :func:`palmopt.states.find_state` wherever the
state is probed, every minimum built) taken in cheaper steps that give the same results to the
bit: the probes are decided in plain floats with rounding bounds (:func:`palmopt.states.probe_held`,
the exact curve only where the bounds do not settle it), a bisection reuses the curve's breakpoint
order where it is proved the same along its interval, the tracked state and the minima at an event
are built only where they are reported, descend skips the palm-end check where no contact can reach
a palm's end, and what was computed for a part is kept across calls (the planner follows many
states along the same moves). tests/test_follow_fast.py and benchmarks/follow_speed.py compare with
the direct computation.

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
import weakref
from dataclasses import dataclass, field
from typing import Literal, Sequence

import numpy as np

from .device import Configuration, Device
from .errors import MechanicsError
from .flush import flush_state_exists
from .frozen import fast_constructor
from .potential import COINCIDENT_BREAKPOINTS_RAD, PotentialCurve, com_velocity, part_geometry, wedged_hulls, wrap
from .states import (SLOPE_TOLERANCE, UNDECIDED, Contact, CurveStructure, State, find_state, is_kink_minimum, kink_formation,
                     kink_identities, kink_state, minima, minimum_breakpoints, probe_held_structure, probe_held_with,
                     same_structure_between)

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


class _Memo:
    """What :func:`follow` found for one part, kept across calls (the planner follows every start
    state along the same moves, nominally and shifted): per configuration the answers of
    :func:`palmopt.states.probe_held` and the states found; per segment the existence scans and
    the events resolved. Every entry is a pure function of its key (the part is immutable; of the
    device only the palm length counts; of a tracked state what :func:`_resolve` reads), so a hit
    returns what the computation would; states are kept as templates and handed out as fresh
    copies (:func:`_fresh`), never shared between results. Nothing kept refers to the part (curves
    and existence rules do, so they are not kept), so the memo goes with the part. Configurations
    with a zero palm angle are not kept (0.0 and -0.0 are equal keys but not the same input). A
    full table is emptied."""

    #: entries per table (a state takes some 2 kB, a probe's answer or a scan little)
    LIMITS = {"held": 100_000, "scans": 20_000, "states": 20_000, "events": 20_000}

    __slots__ = ("held", "scans", "states", "events")

    def __init__(self) -> None:
        self.held: dict[tuple, bool] = {}
        self.scans: dict[tuple, tuple[int, np.ndarray]] = {}
        self.states: dict[tuple, State] = {}
        self.events: dict[tuple, tuple] = {}

    def put(self, name: str, key, value) -> None:
        table = getattr(self, name)
        if len(table) >= self.LIMITS[name]:
            table.clear()
        table[key] = value


_MEMO: "weakref.WeakKeyDictionary[object, _Memo]" = weakref.WeakKeyDictionary()
#: Contact(...) and State(...) without the frozen dataclasses' per-field __setattr__
_contact, _state = fast_constructor(Contact), fast_constructor(State)


def _fresh(state: State) -> State:
    """A copy of ``state`` with copies of its arrays (contacts on one palm sharing one normal
    array, as :func:`palmopt.states.kink_state` builds them): equal in every number, shared with
    nothing."""
    arrays: dict[int, np.ndarray] = {}

    def copy(a: np.ndarray) -> np.ndarray:
        if id(a) not in arrays:
            arrays[id(a)] = a.copy()
        return arrays[id(a)]

    contacts = tuple(_contact(c.palm, c.vertex, copy(c.point), c.distance, copy(c.normal)) for c in state.contacts)
    return _state(**{**state.__dict__, "position": copy(state.position), "com": copy(state.com), "contacts": contacts})


def _memo(part) -> _Memo:
    try:
        return _MEMO[part]
    except KeyError:
        memo = _MEMO[part] = _Memo()
        return memo


class _Segment:
    """One straight segment of the path: its curves (per parameter value, for this call) and the part's memo."""

    def __init__(self, part, device: Device, a: Configuration, b: Configuration) -> None:
        self.part, self.device, self.a, self.b = part, device, a, b
        self.memo = _memo(part)
        self.geo = part_geometry(part)
        self._curves: dict[float, PotentialCurve] = {}
        self._keep = all((a.phi_left, a.phi_right, b.phi_left, b.phi_right))  # no zero angle (see _Memo)

    def config(self, s: float) -> Configuration:
        return _interpolate(self.a, self.b, s)

    def curve(self, s: float) -> PotentialCurve:
        try:
            return self._curves[s]
        except KeyError:
            curve = self._curves[s] = PotentialCurve(self.part, self.config(s))
            return curve

    def first_failure(self, identities: frozenset[str], k: int, steps: int) -> int:
        """The first step index >= k at which the scan finds none of the tracked state's flush
        edges (``identities``) holding (the last step if all hold). A fast pre-scan: every step it
        reports is re-examined exactly by :meth:`held`.

        The scan of a segment is kept from the lowest ``k`` asked: every operation in it is
        elementwise (or a reduction within one configuration's row), so a step's verdict does not
        depend on which other steps share its array."""
        if k >= steps:
            return k
        key = (self.device.palm_length, self.a.phi_left, self.a.phi_right, self.b.phi_left, self.b.phi_right, steps, identities)
        kept = self.memo.scans.get(key) if self._keep else None
        if kept is None or kept[0] > k:
            ks = np.arange(k, steps + 1)
            s = ks / steps
            phi_l = np.degrees(self.a.phi_left + s * (self.b.phi_left - self.a.phi_left))
            phi_r = np.degrees(self.a.phi_right + s * (self.b.phi_right - self.a.phi_right))
            ok = np.zeros(len(ks), dtype=bool)
            for identity in identities:
                palm, edge = identity.split(":")
                i, j = (int(x) for x in edge.split("-"))
                ok |= flush_state_exists(self.part, self.device, palm, (i, j), phi_l, phi_r)  # type: ignore[arg-type]
            kept = (k, ks[~ok])
            if self._keep:
                self.memo.put("scans", key, kept)
        bad = kept[1]
        at = int(np.searchsorted(bad, k))
        return int(bad[at]) if at < len(bad) else steps

    def holds(self, s: float, identities: frozenset[str]) -> State | None:
        """The state of one of ``identities`` at ``s`` if it lies on the palms (exactly)."""
        m = find_state(self.curve(s), self.device, identities)
        return m if m is not None and m.on_palms else None

    def structure(self, s: float) -> CurveStructure | None:
        """The curve structure at ``s`` (None where there is no curve)."""
        q = self.config(s)
        if not 0.0 < q.opening_deg < 180.0:
            return None
        return CurveStructure(self.geo, q.phi_left, q.phi_right)

    def held(self, s: float, identities: frozenset[str], structure: CurveStructure | None = None
             ) -> tuple[bool, CurveStructure | None]:
        """Whether :meth:`holds` finds a state: the same decision, mostly taken by
        :func:`palmopt.states.probe_held` without building the curve (with ``structure``, valid
        at ``s``, by :func:`palmopt.states.probe_held_with`). Also the curve structure at ``s``
        where the probe computed it (else None)."""
        a, b = self.a, self.b
        phi_l, phi_r = a.phi_left + s * (b.phi_left - a.phi_left), a.phi_right + s * (b.phi_right - a.phi_right)  # config(s)
        key = (self.device.palm_length, phi_l, phi_r, identities)
        keep = phi_l and phi_r
        table = self.memo.held
        if keep and key in table:
            return table[key], None
        q = Configuration(phi_l, phi_r)
        computed = None
        if structure is None:
            found, computed = probe_held_structure(self.part, self.device, q, identities)
        else:
            found = probe_held_with(structure, self.part, self.device, q, identities)
        if found is UNDECIDED:  # decided on the curve: the State built is the one _current() would build
            state = self.holds(s, identities)
            held = state is not None
            if held and keep:
                self.memo.put("states", key, state)
        else:
            held = found is not None
        if keep:
            self.memo.put("held", key, held)
        return held, computed


def _within_palms(part, config: Configuration, device: Device) -> bool:
    """Whether no contact of the part wedged at ``config`` can lie beyond a palm's end, whatever its
    orientation: the contacts c_P, c_Q on the palms are part points, so ``|c_P - c_Q| <= diameter``,
    and c_Q lies on the other palm's line, at least ``d_P sin(opening)`` from c_P, so a contact's
    distance ``d_P`` from the hinge is at most ``diameter / sin(opening)``. Required with a margin of
    a tenth of the palm, far beyond the rounding of any computed contact."""
    sine = math.sin(config.phi_left + config.phi_right)  # sin(opening)
    return sine > 0.0 and part.diameter < 0.9 * device.palm_length * sine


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
    # the nearest minimum ahead: the breakpoints in order of their distance ahead (ties by index,
    # as min() of (distance, index) pairs), the first kink minimum beyond SAME_MINIMUM_RAD
    bps = curve.breakpoints
    diameter = curve.part.diameter
    nearest = None
    for distance, k in sorted([(wrap(direction * (b.theta - theta)), k) for k, b in enumerate(bps)]):
        if distance > SAME_MINIMUM_RAD and is_kink_minimum(*curve.slopes_at_breakpoint(k), diameter):
            nearest = k
            break
    if nearest is None:
        if not minimum_breakpoints(curve):
            return None, "uncertain", "no minimum of U to descend to"
        return None, "uncertain", "no minimum of U ahead in the downhill direction"
    # every contact on the way must stay on the palms
    if not _within_palms(curve.part, curve.config, device):
        hulls = wedged_hulls(curve.part, curve.config, theta + direction * np.linspace(0.0, distance, 65))
        for palm in ("L", "R"):
            n, u = curve.config.palm_normal(palm), curve.config.palm_direction(palm)
            support = np.argmin(hulls @ n, axis=1)
            reach = (hulls @ u)[np.arange(len(hulls)), support]
            if float(reach.max()) > device.palm_length:
                return None, "left the palms", f"a contact passes the end of palm {palm} while the part descends"
    target = kink_state(curve, device, nearest)
    assert target is not None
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
    tracked = _start_state(part, path[0], device, start)
    result = Continuation(start=tracked)
    # The tracked state is known by one identity (its flush edge; see _pose_identity); the State
    # itself is built only where it is needed (an event, the end), from where it was last found:
    # ``found`` = (segment, s), None while ``tracked`` is current.
    identities = _pose_identity(tracked.identities, start if isinstance(start, str) else None)
    found: tuple[_Segment, float] | None = None
    unsplit = len(tracked.identities) == 2  # a double flush no motion has split yet (see _split)
    for a, b in zip(path[:-1], path[1:]):
        seg = _Segment(part, device, a, b)
        if unsplit:
            tracked, found = _current(tracked, found, identities), None
            unsplit, why = _split(part, tracked, a, b)
            if why:
                return _undecided(result, tracked, why)
        span = max(abs(b.phi_left_deg - a.phi_left_deg), abs(b.phi_right_deg - a.phi_right_deg))
        steps = max(1, math.ceil(span / step_deg))
        s_prev, at_prev = 0.0, None  # at_prev: the curve structure at s_prev where known
        k = 1
        while k <= steps:
            skip_to = seg.first_failure(identities, k, steps)  # a vectorised scan skips the steps that hold
            if skip_to > k:
                k, s_prev, at_prev = skip_to, (skip_to - 1) / steps, None
            s = k / steps
            held, at_s = seg.held(s, identities)
            if held:  # (a double flush holds two identities: the pose keeps its own)
                found, s_prev, at_prev, k = (seg, s), s, at_s, k + 1
                continue
            lo, hi = s_prev, s
            # Where the curve structure (breakpoint order, supports) is provably the same all over
            # [lo, hi], the probes in between reuse it (same_structure_between); until then each
            # probe's own structure replaces the one at the end it moves.
            at_lo, at_hi = at_prev or seg.structure(lo), at_s or seg.structure(hi)
            same = at_lo if at_lo is not None and at_hi is not None and same_structure_between(at_lo, at_hi, seg.geo) else None
            while hi - lo > BISECTION_TOLERANCE:
                mid = 0.5 * (lo + hi)
                held, at_mid = seg.held(mid, identities, same)
                if same is None:
                    at_mid = at_mid or seg.structure(mid)
                if held:
                    found, lo, at_lo = (seg, mid), mid, at_mid
                else:
                    hi, at_hi = mid, at_mid
                if same is None and at_lo is not None and at_hi is not None and same_structure_between(at_lo, at_hi, seg.geo):
                    same = at_lo
            tracked, found = _current(tracked, found, identities), None
            event = _resolve(seg, device, tracked, hi)
            result.events.append(event)
            if event.kind in ("left the palms", "uncertain"):
                result.outcome = event.kind  # type: ignore[assignment]
                result.final = None
                return result
            assert event.after is not None
            tracked, s_prev, at_prev = event.after, hi, at_hi
            identities = _pose_identity(tracked.identities, None, identities)
            unsplit, why = _split(part, tracked, a, b)
            if why:
                return _undecided(result, tracked, why)
    result.final = _current(tracked, found, identities)
    return result


def _split(part, state: State, a: Configuration, b: Configuration) -> tuple[bool, str]:
    """Whether ``state``, if a double flush, is left unsplit by the motion from ``a`` towards
    ``b``, and why which minimum the part keeps past it is not decided ("" if it is or ``state``
    is no double flush).

    The two flush breakpoints move with their palms' angles, theta by -dphi_L for the left
    palm's edge and by +dphi_R for the right one's, so they part unless the opening stays the
    same (then the double flush persists: still unsplit, to be checked where a later motion
    parts it). Between them a piece is born: the left edge's first vertex on the left palm and
    the right edge's second on the right one where the left breakpoint comes first in theta,
    else the left edge's second and the right edge's first. Its slope at the double flush decides
    which breakpoint stays the minimum (rising: the first; falling: the second); only where it is
    within twice :func:`palmopt.states.is_kink_minimum`'s zero band of zero, a split that needs
    U's slope to vanish there (the square's symmetric one in a 90 degree V), may both stay minima,
    and :func:`_pose_identity`'s choice would decide where the part goes: that is reported as
    doubt (MECHANICS.md), not guessed.
    """
    if len(state.identities) != 2:
        return False, ""
    rate = (b.phi_left - a.phi_left) + (b.phi_right - a.phi_right)  # theta_L - theta_R moves by -rate
    if abs(rate) <= COINCIDENT_BREAKPOINTS_RAD:
        return True, ""
    edges = dict(_flush_edge(identity) for identity in state.identities)
    (i_l, j_l), (i_r, j_r) = edges["L"], edges["R"]
    middle = (i_l, j_r) if rate > 0 else (j_l, i_r)
    slope = float(com_velocity(part, state.config, middle, state.theta)[1])
    if abs(slope) > 2.0 * SLOPE_TOLERANCE * part.diameter:
        return False, ""
    return False, (f"the double flush {state.label} splits into two breakpoints that may both stay minima (the piece "
                   f"L:{middle[0]}|R:{middle[1]} between them has slope {slope:.3g} m/rad): where the part goes is not decided")


def _flush_edge(identity: str) -> tuple[str, tuple[int, int]]:
    """``"L:2-3"`` -> ``("L", (2, 3))``."""
    palm, _, edge = identity.partition(":")
    i, j = edge.split("-")
    return palm, (int(i), int(j))


def _undecided(result: Continuation, state: State, why: str) -> Continuation:
    """``result`` ended as uncertain at ``state``'s configuration, for the reason ``why``."""
    result.events.append(Event("uncertain", state.config, state, None, reason=why))
    result.outcome, result.final = "uncertain", None
    return result


def _pose_identity(identities: frozenset[str], named: str | None = None, ceased: frozenset[str] = frozenset()
                   ) -> frozenset[str]:
    """The one identity by which :func:`follow` tracks a state with these ``identities``.

    A pose is one minimum of U, a kink at one flush edge's breakpoint, whose theta moves
    continuously with its palm's angle. At a double flush two such breakpoints coincide and the
    state carries both identities, but on either side of it they are two breakpoints, of which at
    most the one continuous with the tracked pose is the same pose. So a pose is tracked by one
    identity throughout: at a double flush it keeps its own (:func:`follow` does not widen it), and
    past one, where its own breakpoint is no longer a minimum, the probe fails, the bisection
    locates where (the edge of the double flush) and :func:`_resolve` finds the other breakpoint's
    minimum within ``SAME_MINIMUM_RAD``: a formation change. Tracking both identities instead let
    the pose jump to the other edge's minimum born elsewhere (the scan asks whether either holds).

    A state that is a double flush when tracking begins (the start, the state after an event) has
    no own identity yet: ``named`` (the start's label) if it is one of them, else one that is not
    the identity that just ceased (``ceased``), the first in sorted order; if that is the one that
    does not continue, the first probe past the double flush fails and the formation change is
    found as above, so the choice changes no final state, only whether that formation change is
    an event. (Only where both breakpoints stay minima past the double flush, a split that needs
    U's slope between them to vanish there, would the choice decide: :func:`_split` finds that
    and :func:`follow` reports it as uncertain where tracking begins at the double flush or an
    event leaves it there; a tracked state that moves into such a double flush and on is not
    checked, and the choice decides.)
    """
    if len(identities) == 1:
        return identities
    if named in identities:
        return frozenset({named})  # type: ignore[arg-type]
    return frozenset({min(identities - ceased or identities)})


def _current(tracked: State, found: tuple[_Segment, float] | None, asked: frozenset[str]) -> State:
    """The tracked state: ``tracked`` itself, or the state of identity ``asked`` found at ``found``."""
    if found is None:
        return tracked
    seg, s = found
    q = seg.config(s)
    key = (seg.device.palm_length, q.phi_left, q.phi_right, asked)
    keep = q.phi_left and q.phi_right
    template = seg.memo.states.get(key) if keep else None
    if template is None:
        template = seg.holds(s, asked)
        assert template is not None, "probe_held and find_state disagree"
        if keep:
            seg.memo.put("states", key, template)
    return _fresh(template)


def _start_state(part, config: Configuration, device: Device, start: State | str) -> State:
    """The state on the palms at ``config`` that ``start`` names (a label or formation) or
    continues: the first such in theta order. Only candidates are built."""
    memo = _memo(part)
    key = (device.palm_length, config.phi_left, config.phi_right, start if isinstance(start, str) else start.identities)
    keep = config.phi_left and config.phi_right
    template = memo.states.get(key) if keep else None
    if template is None:
        curve = PotentialCurve(part, config)
        template = _first_state(curve, device, start)
        if keep:
            memo.put("states", key, template)
    return _fresh(template)


def _first_state(curve: PotentialCurve, device: Device, start: State | str) -> State:
    """:func:`_start_state` on the curve (raises if there is no such state)."""
    for k in minimum_breakpoints(curve):
        if isinstance(start, str):
            wanted = start in kink_identities(curve, k) or start == kink_formation(curve, k)
        else:
            wanted = bool(kink_identities(curve, k) & start.identities)
        if wanted:
            state = kink_state(curve, device, k)
            assert state is not None
            if state.on_palms:
                return state
    if isinstance(start, str):
        labels = ", ".join(s.label for s in minima(curve, device) if s.on_palms)
        raise MechanicsError(f"no state {start!r} at the start configuration (states there: {labels})")
    raise MechanicsError(f"state {start.label!r} does not exist at the start configuration")


def _resolve(seg: _Segment, device: Device, tracked: State, s: float) -> Event:
    """Decide what happens just past the point ``s`` where ``tracked`` ceased to hold."""
    a, b = seg.a, seg.b
    key = (device.palm_length, a.phi_left, a.phi_right, b.phi_left, b.phi_right, s, tracked.identities, tracked.theta,
           tracked.potential)
    kept = seg.memo.events.get(key) if seg._keep else None
    if kept is None:
        event = _resolve_event(seg, device, tracked, s)
        kept = (event.kind, event.at, event.after, event.released_energy, event.reason)
        if seg._keep:
            seg.memo.put("events", key, kept)
    kind, at, after, released, reason = kept
    return Event(kind, at, tracked, None if after is None else _fresh(after), released, reason)


def _resolve_event(seg: _Segment, device: Device, tracked: State, s: float) -> Event:
    """:func:`_resolve`'s computation: what the potential says at ``s`` and just past it."""
    at = seg.config(s)
    curve = seg.curve(s)
    here = minimum_breakpoints(curve)  # the minima there, built only where needed
    same = next((k for k in here if kink_identities(curve, k) & tracked.identities), None)
    if same is not None:
        state = kink_state(curve, device, same)
        assert state is not None
        if not state.on_palms:
            return Event("left the palms", at, tracked, None, reason=f"a contact of {state.formation} passes a palm end")
    for k in here:
        gap = abs(wrap(curve.breakpoints[k].theta - tracked.theta + math.pi) - math.pi)
        if gap < SAME_MINIMUM_RAD:
            m = kink_state(curve, device, k)
            assert m is not None
            if m.on_palms:
                return Event("formation change", at, tracked, m)
    s_past = min(1.0, s + 1e-9)
    curve = seg.curve(s_past)
    target, kind, why = descend(curve, device, tracked.theta)
    if target is None:
        return Event(kind, at, tracked, None, reason=why)
    return Event("transition", at, tracked, target, tracked.potential - target.potential)
