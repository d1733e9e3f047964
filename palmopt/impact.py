"""How much kinetic energy a transition keeps after the inelastic impacts on its way down.

A state released at a crossing descends along U(theta) (:mod:`palmopt.potential`) towards the
landing minimum (:func:`palmopt.continuation.descend`): frictionless, wedged between the palms on
one support vertex per palm, a one-degree-of-freedom motion with pose (t(theta), theta). Its
kinetic energy grows by the potential energy released, but every breakpoint it reaches is an
impact: a hull edge becomes flush on a palm, so a new vertex hits that palm. Moreau's perfectly
inelastic impact law (:func:`formulations.impact.inelastic_impact`, mass matrix
``diag(m, m, I_com)``, one normal-velocity row per vertex touching a palm at the breakpoint)
takes kinetic energy away; the pre-impact velocity is ``theta_dot`` times the tangent
``(d com / d theta, 1)`` of the piece the part arrives on, with ``1/2 I_eff theta_dot^2`` the
energy carried, ``I_eff = m |d com / d theta|^2 + I_com``. The landing minimum is a kink, hence an
impact too; what is left after it must climb the barrier beyond (the next maximum of U in the
direction of motion):

    impact_energy_margin_j = barrier_j - kinetic_energy_j      (kinetic energy after the landing impact)

A negative margin says the part may pass the barrier: ``beyond`` names the state it would
descend into. The impact law is positively homogeneous in the velocity, so every impact keeps a
fixed fraction of the kinetic energy whatever the speed; ``climb_energy_needed_j`` uses that to
count the impacts on the way up too (breakpoints between the landing and the barrier): the least
kinetic energy after the landing impact that still reaches the top (>= the barrier).

Model limits (docs/planning.md): the part is assumed to stay in two-palm contact between impacts
(no flight), palms at rest, no friction (a frictionless impact dissipates least, see
formulations.impact), and the full kinetic energy after an impact is carried on even when the
impact would lift a contact the model keeps closed (``lift_off``; conservative for the margin).

>>> from palmopt.parts import default_part
>>> from palmopt.device import Device
>>> d = transition_impact(default_part(), Device(), "L:2-3", (15.944, 20.925), (14.591, 17.16))
>>> d.landing, [e.kind for e in d.events], d.beyond
('L:1-2', ['switch', 'landing'], 'R:1-2')
>>> [round(v * 1000, 2) for v in (d.released_energy_j, d.kinetic_energy_j, d.barrier_j)]   # mJ
[6.91, 1.18, 4.44]
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Callable, Hashable, Literal, NamedTuple

import numpy as np

import formulations as fm
from formulations.impact import inelastic_impacts
from formulations.memo import MISSING, Memo

from .continuation import SAME_MINIMUM_RAD, descend
from .device import PALMS, Configuration, Device
from .errors import MechanicsError
from .flush import FlushMargins, FlushRule
from .bisection import midpoint_tree
from .geometry import rotation
from .part import Part
from .potential import GRAVITY, Piece, PotentialCurve, com_velocity, wrap, wrap_signed
from .states import SLOPE_TOLERANCE, find_state, is_kink_minimum, maxima

ImpactKind = Literal["switch", "landing", "climb"]
#: A post-impact velocity farther than this (relative, M-norm) from the next piece's tangent lifts a
#: contact off (``ImpactEvent.lift_off``).
LIFT_OFF_TOLERANCE = 1e-6
#: Descents kept in the cache (keyed on part, configuration and from-label).
CACHE_SIZE = 4096


@dataclass(frozen=True)
class ImpactEvent:
    """One impact on the way: at ``theta_deg`` the vertices in ``formation`` touch the palms."""

    kind: ImpactKind
    theta_deg: float
    formation: str
    kinetic_energy_before_j: float
    kinetic_energy_after_j: float
    lift_off: bool

    @property
    def ratio(self) -> float:
        """Kinetic energy kept by the impact (after / before; the same at every speed)."""
        before = self.kinetic_energy_before_j
        return self.kinetic_energy_after_j / before if before > 0 else 1.0

    def to_dict(self) -> dict:
        return {"kind": self.kind, "theta_deg": self.theta_deg, "formation": self.formation,
                "kinetic_energy_before_j": self.kinetic_energy_before_j,
                "kinetic_energy_after_j": self.kinetic_energy_after_j, "lift_off": self.lift_off}


@dataclass(frozen=True)
class ImpactDescent:
    """The descent of ``from_label`` released at ``config`` with its impacts (module docstring).

    ``kinetic_energy_j`` is what is left after the landing impact, ``barrier_j`` the rise of U from
    the landing to the next maximum ahead, ``climb_energy_needed_j`` the least kinetic energy after
    the landing impact that gets over it counting the impacts on the climb (inf if an impact on the
    climb stops the part), ``beyond`` the state the part would reach past the barrier.
    """

    from_label: str
    landing: str
    released_energy_j: float
    barrier_j: float
    kinetic_energy_j: float
    climb_energy_needed_j: float
    beyond: str | None
    events: tuple[ImpactEvent, ...]

    @property
    def impact_energy_margin_j(self) -> float:
        """barrier - kinetic energy after the landing impact (J); negative: it may pass."""
        return self.barrier_j - self.kinetic_energy_j

    @property
    def climb_energy_margin_j(self) -> float:
        """The same counting the impacts on the climb to the barrier (J, >= the impact margin)."""
        return self.climb_energy_needed_j - self.kinetic_energy_j

    @property
    def lift_off(self) -> bool:
        """Whether an impact on the way down or at the landing lifts a contact the model keeps."""
        return any(e.lift_off for e in self.events if e.kind != "climb")


def _tangent(part: Part, config: Configuration, piece: Piece, theta: float) -> np.ndarray:
    """(d com/d theta, 1) on ``piece`` at ``theta``: the wedged pose with the piece's support
    vertices (:func:`palmopt.potential.com_velocity`)."""
    dcom = com_velocity(part, config, piece.support, theta)
    return np.array([dcom[0], dcom[1], 1.0])


def _touching(curve: PotentialCurve, k: int) -> tuple[np.ndarray, np.ndarray, str]:
    """World points, inward normals and the formation of every vertex on a palm at breakpoint k."""
    b, piece = curve.breakpoints[k], curve.pieces[k]
    t, _ = curve.pose(b.theta)
    rot = rotation(b.theta)
    points, normals, sides = [], [], []
    for n_palm, palm in enumerate(PALMS):
        edge = b.edge_on(palm)
        vertices = edge if edge is not None else (piece.support[n_palm],)
        for v in vertices:
            points.append(t + rot @ curve.part.vertices[v])
            normals.append(curve.config.palm_normal(palm))
        sides.append(f"{palm}:{edge[0]}-{edge[1]}" if edge is not None else f"{palm}:{vertices[0]}")
    return np.array(points), np.array(normals), "|".join(sides)


#: One impact to compute: (curve, breakpoint k, arriving piece, leaving piece, direction, kinetic
#: energy before (J), kind).
ImpactRequest = tuple


def _impact_events(part: Part, requests: list[ImpactRequest]) -> list[ImpactEvent | MechanicsError]:
    """The impact of each request (curves of one part): at breakpoint k, the part arriving on the
    arriving piece with the given joules (the pre-impact velocity along that piece's
    :func:`_tangent`, the contacts of :func:`_touching`). The poses come from each curve, the rest
    (contact rows, tangents, speeds, the impacts' numpy work) is computed for all requests at once
    in stacked numpy operations that give each request the numbers it would get alone, to the bit
    (stacked matrix products and solves run the same kernels per item; tests/test_graph_batched.py).
    An impact the solver cannot answer gives its MechanicsError in place of the event."""
    count = len(requests)
    if not count:
        return []
    mass = fm.planar_mass_matrix(part.mass, part.inertia)
    vertices = part.vertices
    thetas, formations, rots, ts, coms = [], [], [], [], []
    pair_request, pair_vertex, pair_normal, counts = [], [], [], []
    normals_of, support_a, support_b = [], [], []
    for n, (curve, k, arriving, leaving, _, _, _) in enumerate(requests):
        theta = curve.breakpoints[k].theta
        t, com = curve.pose(theta)
        thetas.append(theta)
        rots.append(rotation(theta))
        ts.append(t)
        coms.append(com)
        palm_normals = (curve.config.palm_normal("L"), curve.config.palm_normal("R"))
        normals_of.append(palm_normals)
        b, piece = curve.breakpoints[k], curve.pieces[k]
        sides, before = [], len(pair_request)
        for n_palm, palm in enumerate(PALMS):  # as _touching: each vertex on a palm at the breakpoint
            edge = b.edge_on(palm)
            touching = edge if edge is not None else (piece.support[n_palm],)
            for v in touching:
                pair_request.append(n)
                pair_vertex.append(vertices[v])
                pair_normal.append(palm_normals[n_palm])
            sides.append(f"{palm}:{edge[0]}-{edge[1]}" if edge is not None else f"{palm}:{touching[0]}")
        counts.append(len(pair_request) - before)
        formations.append("|".join(sides))
        support_a.append((vertices[arriving.support[0]], vertices[arriving.support[1]]))
        support_b.append((vertices[leaving.support[0]], vertices[leaving.support[1]]))
    rot, t_all, com_all = np.array(rots), np.array(ts), np.array(coms)
    pr = np.array(pair_request)
    # the touching points t + R v and their normal rows (n, (p - com) x n), as _touching and planar_rows
    points = t_all[pr] + (rot[pr] @ np.array(pair_vertex)[:, :, None])[..., 0]
    normals = np.array(pair_normal)
    r = points - com_all[pr]
    cross_n = r[:, 0] * normals[:, 1] - r[:, 1] * normals[:, 0]
    rows_all = np.concatenate([normals, cross_n[:, None]], axis=1)
    # tangents (d com / d theta, 1) on the arriving and the leaving piece, as _tangent
    palm_normals = np.array([np.array(p) for p in normals_of])                 # (N, 2 palms, 2)
    com_turn = _perp_rows((rot @ np.broadcast_to(part.center_of_mass, (count, 2))[:, :, None])[..., 0])
    tangent = _tangents(rot, palm_normals, com_turn, np.array(support_a))
    ahead = _tangents(rot, palm_normals, com_turn, np.array(support_b))
    quad = ((tangent[:, None, :] @ mass) @ tangent[:, :, None])[:, 0, 0]
    events: list[ImpactEvent | MechanicsError | None] = [None] * count
    hits, velocities, rows = [], [], []
    start = 0
    for n, (_, _, _, _, direction, kinetic, kind) in enumerate(requests):
        rows_n = rows_all[start:start + counts[n]]
        start += counts[n]
        if kinetic <= 0.0:
            events[n] = ImpactEvent(kind, math.degrees(thetas[n]), formations[n], 0.0, 0.0, False)
            continue
        speed = direction * math.sqrt(2.0 * kinetic / float(quad[n]))
        hits.append(n)
        velocities.append(speed * tangent[n])
        rows.append(rows_n)
    results = inelastic_impacts(mass, rows, velocities)
    if hits:
        h = np.array(hits)
        V = np.array([res.velocity for res in results])
        A = ahead[h]
        along = ((A[:, None, :] @ mass) @ V[:, :, None])[:, 0, 0] / ((A[:, None, :] @ mass) @ A[:, :, None])[:, 0, 0]
        off = V - along[:, None] * A
        v_norm = ((V[:, None, :] @ mass) @ V[:, :, None])[:, 0, 0]
        off_norm = ((off[:, None, :] @ mass) @ off[:, :, None])[:, 0, 0]
    for m, (n, result) in enumerate(zip(hits, results)):
        kind = requests[n][6]
        if result.status != "feasible":
            events[n] = MechanicsError(f"the impact at theta {math.degrees(thetas[n]):.6f} deg ({formations[n]}) is uncertain: "
                                       f"{result.message}")
            continue
        norm = math.sqrt(max(float(v_norm[m]), 0.0))
        lift = norm > 0 and math.sqrt(max(float(off_norm[m]), 0.0)) > LIFT_OFF_TOLERANCE * norm
        events[n] = ImpactEvent(kind, math.degrees(thetas[n]), formations[n], float(result.kinetic_energy_before),
                                float(result.kinetic_energy_after), bool(lift))
    return events  # type: ignore[return-value]


def _perp_rows(v: np.ndarray) -> np.ndarray:
    """:func:`palmopt.geometry.perp` of each row of ``v`` (N, 2), as it computes it."""
    return np.stack([-v[:, 1], v[:, 0]], axis=1)


def _tangents(rot: np.ndarray, palm_normals: np.ndarray, com_turn: np.ndarray, supports: np.ndarray) -> np.ndarray:
    """:func:`_tangent` for N requests: rotations (N, 2, 2), palm normals (N, 2, 2) as rows,
    perp(R com) (N, 2) and the support vertices (N, 2 palms, 2)."""
    turned_a = _perp_rows((rot @ supports[:, 0, :, None])[..., 0])
    turned_b = _perp_rows((rot @ supports[:, 1, :, None])[..., 0])
    rhs = np.stack([(palm_normals[:, 0, None, :] @ turned_a[:, :, None])[:, 0, 0],
                    (palm_normals[:, 1, None, :] @ turned_b[:, :, None])[:, 0, 0]], axis=1)
    dt = -np.linalg.solve(palm_normals, rhs[:, :, None])[..., 0]
    dcom = dt + com_turn
    return np.concatenate([dcom, np.ones((len(dcom), 1))], axis=1)


def _pieces_at(curve: PotentialCurve, k: int, direction: float) -> tuple[Piece, Piece]:
    """(arriving, leaving) pieces at breakpoint k for motion in ``direction``."""
    return (curve.pieces[k - 1], curve.pieces[k]) if direction > 0 else (curve.pieces[k], curve.pieces[k - 1])


def _breakpoints_between(curve: PotentialCurve, start: float, end: float, direction: float) -> list[int]:
    """Indices of breakpoints strictly between ``start`` and ``end`` going in ``direction``, in order."""
    span = wrap(direction * (end - start))
    found = []
    for k, b in enumerate(curve.breakpoints):
        d = wrap(direction * (b.theta - start))
        if 1e-12 < d < span - 1e-12:
            found.append((d, k))
    return [k for _, k in sorted(found)]


def _breakpoint_at(curve: PotentialCurve, theta: float) -> int:
    return min(range(len(curve.breakpoints)), key=lambda k: abs(wrap(curve.breakpoints[k].theta - theta + math.pi) - math.pi))


#: Potential curves (with their descents) kept for the configurations released at last: a
#: transition's certification releases its state at a configuration (release_landing) and the
#: impact descent is computed there again (release_point usually ends on the same bits).
RELEASE_CURVES = 16
#: (curve, what was derived from it: descents, find_state answers, maxima) per (part, configuration)
_RELEASES = Memo(RELEASE_CURVES)


def release_curve(part: Part, config: Configuration) -> PotentialCurve:
    """``PotentialCurve(part, config)``, the same object for the same part and configuration while
    it is among the last ``RELEASE_CURVES`` asked for (a curve is a pure function of the two)."""
    return _RELEASES.lookup((id(part), config.phi_left, config.phi_right), lambda: (PotentialCurve(part, config), {}), part)[0]


def _derived(curve: PotentialCurve, key: Hashable, compute: Callable[[], object]):
    """``compute()``, once per curve of :func:`release_curve` and ``key`` (what callers derive
    from the curve: read, never changed); computed afresh for another curve."""
    entry = _RELEASES.get((id(curve.part), curve.config.phi_left, curve.config.phi_right), curve.part, refresh=False)
    if entry is MISSING or entry[0] is not curve:
        return compute()
    found = entry[1].get(key, MISSING)
    if found is MISSING:
        found = entry[1][key] = compute()
    return found


def release_descent(curve: PotentialCurve, device: Device, theta: float):
    """``continuation.descend(curve, device, theta)``, once per curve of :func:`release_curve`,
    device and theta (its result is read, never changed, by the callers)."""
    return _derived(curve, (device, theta), lambda: descend(curve, device, theta))


def release_find(curve: PotentialCurve, device: Device, identities: frozenset[str]):
    """``states.find_state(curve, device, identities)``, once per curve of :func:`release_curve`,
    device and identities (its result is read, never changed, by the callers)."""
    return _derived(curve, ("find", device, identities), lambda: find_state(curve, device, identities))


def release_maxima(curve: PotentialCurve) -> list:
    """``states.maxima(curve)``, once per curve of :func:`release_curve` (read, never changed)."""
    return _derived(curve, "maxima", lambda: maxima(curve))


def _descent(part: Part, device: Device, config: Configuration, label: str) -> ImpactDescent | None:
    result = _run_descents(part, [_descent_steps(part, device, config, label)])[0]
    if isinstance(result, MechanicsError):
        raise result
    return result


def _run_descents(part: Part, searches: list) -> list:
    """Run :func:`_descent_steps` generators side by side: each round computes the impacts all of
    them ask for in one :func:`_impact_events` call. Returns each one's ImpactDescent (or None),
    or the MechanicsError it raised."""
    out: list = [None] * len(searches)
    pending: dict[int, list] = {}
    for n, search in enumerate(searches):
        try:
            pending[n] = next(search)
        except StopIteration as done:
            out[n] = done.value
        except MechanicsError as error:
            out[n] = error
    while pending:
        order = list(pending)
        events = _impact_events(part, [request for n in order for request in pending[n]])
        start = 0
        for n in order:
            mine, start = events[start:start + len(pending[n])], start + len(pending[n])
            try:
                pending[n] = searches[n].send(mine)
            except StopIteration as done:
                del pending[n]
                out[n] = done.value
            except MechanicsError as error:
                del pending[n]
                out[n] = error
    return out


def _checked(events: list) -> list[ImpactEvent]:
    """The events, raising the first impact the solver could not answer (as the impacts in turn would)."""
    for event in events:
        if isinstance(event, MechanicsError):
            raise event
    return events


def _descent_steps(part: Part, device: Device, config: Configuration, label: str):
    """The descent of ``label`` released at ``config`` (module docstring) as a generator: it yields
    the impacts it needs next (the ones on the way down one by one, since each starts with the
    kinetic energy the last one left; those on the climb together), is sent their events, and
    returns the ImpactDescent or None."""
    palm, edge = label.split(":")[0], tuple(int(v) for v in label.split(":")[1].split("-"))
    curve = release_curve(part, config)
    start = next((k for k, b in enumerate(curve.breakpoints) if b.edge_on(palm) == edge), None)  # type: ignore[arg-type]
    if start is None:
        raise MechanicsError(f"{label!r} names no hull edge of the part")
    theta0 = curve.breakpoints[start].theta
    target, _, _ = release_descent(curve, device, theta0)
    if target is None:
        return None
    tol = 1e-12 * part.diameter
    right = curve.pieces[start].slope(theta0)
    direction = 1.0 if right < -tol else -1.0
    landing = _breakpoint_at(curve, target.theta)
    weight = part.mass * GRAVITY
    events: list[ImpactEvent] = []
    kinetic, theta, height = 0.0, theta0, curve.height(theta0)
    for k in _breakpoints_between(curve, theta0, target.theta, direction) + [landing]:
        h = curve.breakpoints[k].theta
        kinetic += weight * (height - curve.height(h))
        arriving, leaving = _pieces_at(curve, k, direction)
        event, = _checked((yield [(curve, k, arriving, leaving, direction, kinetic, "landing" if k == landing else "switch")]))
        events.append(event)
        kinetic, theta, height = event.kinetic_energy_after_j, h, curve.height(h)
    # the barrier ahead and the impacts on the climb
    tops = release_maxima(curve)
    if not tops:
        return ImpactDescent(label, target.label, float(weight * curve.height(theta0) - target.potential), math.inf,
                             kinetic, math.inf, None, tuple(events))
    top = min(tops, key=lambda m: wrap(direction * (m.theta - target.theta)))
    barrier = weight * (top.height - curve.height(target.theta))
    climb = _breakpoints_between(curve, target.theta, top.theta, direction)
    requests, rises, last = [], [], curve.height(target.theta)
    for k in climb:
        h = curve.breakpoints[k].theta
        rises.append(weight * (curve.height(h) - last))
        arriving, leaving = _pieces_at(curve, k, direction)
        requests.append((curve, k, arriving, leaving, direction, 1.0, "climb"))  # the ratio does not depend on speed
        last = curve.height(h)
    climbed = _checked((yield requests)) if requests else []
    events += climbed
    ratios = [event.ratio for event in climbed]
    need = weight * (top.height - last)                 # from the last impact on the climb to the top
    for rise, ratio in zip(reversed(rises), reversed(ratios)):
        need = rise + (need / ratio if ratio > 0 else math.inf)
    past, _, _ = descend(curve, device, top.theta + direction * 1e-6)
    return ImpactDescent(label, target.label, float(weight * curve.height(theta0) - target.potential), float(barrier),
                         float(kinetic), float(need), past.label if past is not None else None, tuple(events))


#: Bisection levels of :func:`release_point` judged by one vectorised existence call
#: (2**RELEASE_LEVELS_PER_CALL - 1 midpoints).
RELEASE_LEVELS_PER_CALL = 6
#: The vectorised rule leaves a point to find_state where a term of the rule is within this
#: fraction of (part diameter + palm length) / sin(opening) of its threshold: on thousands of
#: points along the example parts' crossings the two computations differ by at most ~2e-15 of it.
_CLOSE_CALL = 1e-12
#: ... or where another flush breakpoint lies within this (radians) of the state's: the curve may
#: merge them into a double flush or take the support on the other palm from either side.
_NEAR_BREAKPOINT_RAD = 1e-7


class _ExistenceJudge:
    """find_state's answer (``state is not None and state.on_palms``) for flush state ``label`` at
    points ``x + s (b - x)`` of a straight palm motion, judged for many ``s`` at once.

    The vectorised rule (:class:`palmopt.flush.FlushRule`'s terms against find_state's thresholds:
    :func:`palmopt.states.is_kink_minimum` and the contacts within ``[-slack, palm length +
    slack]``) decides every point whose terms are clear of the thresholds (``_CLOSE_CALL``);
    close calls, points near another flush breakpoint and points the device would refuse are
    judged by find_state itself, one at a time and only when the bisection visits them. So the
    answers are find_state's, bit for bit.

    A label that names no hull edge flush on a palm is left to find_state everywhere (it finds
    no state), as are the points of a part with hull edges within ``_NEAR_BREAKPOINT_RAD`` of
    parallel. What depends only on the part, device and label (the rule, the other edges' angle
    offsets) is computed once per part and kept while the part lives.

    >>> from palmopt.parts import default_part
    >>> judge = _ExistenceJudge(default_part(), Device(), "L:2-3", np.array([17.297, 24.69]),
    ...                         np.array([14.591, 17.16]))
    >>> verdict = judge.batch([0.0, 0.25, 0.5, 1.0])
    >>> [verdict(n) for n in range(4)], [verdict(n) for n in range(4)] == [judge.holds(s) for s in (0.0, 0.25, 0.5, 1.0)]
    ([True, True, False, False], True)
    """

    def __init__(self, part: Part, device: Device, label: str, x: np.ndarray, b: np.ndarray) -> None:
        self.part, self.device, self.label, self.x, self.b = part, device, label, x, b
        self.identities = frozenset({label})
        #: :func:`_judge_constants` of the label (None: it names no hull edge flush on a palm)
        self.constants = _judge_constants(part, label)
        self.rule: FlushRule | None = None if self.constants is None else self.constants[2]

    def holds(self, s: float) -> bool:
        """find_state's answer at ``s`` (the scalar reference)."""
        q = self.x + s * (self.b - self.x)
        curve = PotentialCurve(self.part, self.device.configuration(float(q[0]), float(q[1])))
        state = find_state(curve, self.device, self.identities)
        return state is not None and state.on_palms

    def batch(self, s: list[float]) -> Callable[[int], bool]:
        """A function ``verdict(n)``: find_state's answer at ``s[n]``, from one vectorised call
        (find_state is called for a close call when its verdict is asked for)."""
        return _batch_many([self], [s])[0]

    def points(self, values: np.ndarray) -> np.ndarray:
        """The configurations ``x + s (b - x)`` (degrees, (N, 2)) of the motion at ``values``."""
        return self.x[None, :] + values[:, None] * (self.b - self.x)[None, :]

    def classify(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the rule's verdict, whether it is clear of every threshold) at configurations ``q``
        ((N, 2) degrees); elementwise and row by row, so a point's answer does not depend on the
        other points of the array."""
        assert self.rule is not None
        terms = _flush_terms(self.part, self.device, self.constants, q)  # type: ignore[arg-type]
        return terms.exists, terms.clear


class _FlushTerms(NamedTuple):
    """:func:`_flush_terms`' answers, per configuration."""

    rule: FlushMargins      # the rule's terms
    kink: np.ndarray        # the kink at the state's breakpoint is a minimum (is_kink_minimum)
    kink_clear: np.ndarray  # ... and that is clear of its thresholds (and of every close call)
    on_palms: np.ndarray    # every contact of the state's formation lies on the palms
    on_palms_clear: np.ndarray
    margin: np.ndarray      # how far clear a term must be (m, or m/rad for the slopes)

    @property
    def exists(self) -> np.ndarray:
        """find_state's verdict by the rule: the kink is a minimum with every contact on the palms."""
        return self.kink & self.on_palms

    @property
    def clear(self) -> np.ndarray:
        """Whether :attr:`exists` is clear of every threshold (and close call)."""
        return self.kink_clear & self.on_palms_clear


def _flush_terms(part: Part, device: Device, constants: tuple[float, np.ndarray, FlushRule], q: np.ndarray) -> _FlushTerms:
    """The terms of find_state's tests for a flush state (``constants``: :func:`_judge_constants`')
    at configurations ``q`` ((N, 2) degrees), from the vectorised rule, and whether each verdict
    is clear: its terms are ``_CLOSE_CALL`` clear of the thresholds, no other flush breakpoint is
    within ``_NEAR_BREAKPOINT_RAD``, and the point is a configuration the device accepts. Row by row."""
    sign, offsets, rule = constants
    left, right = q[:, 0], q[:, 1]
    m = rule(left, right)
    length, tol, slack = device.palm_length, SLOPE_TOLERANCE * part.diameter, 1e-9 * part.diameter
    kink = is_kink_minimum(m.slope_before, m.slope_after, part.diameter)
    on_palms = (m.flush_near >= -slack) & (m.flush_far <= length + slack) & (m.other >= -slack) & (m.other <= length + slack)
    opening = 180.0 - left - right
    rad = np.radians(left) + np.radians(right)
    margin = _CLOSE_CALL * (part.diameter + length) / np.maximum(np.abs(np.sin(rad)), 1e-300)
    gap = np.abs(np.remainder(sign * rad[:, None] - offsets[None, :] + math.pi, 2 * math.pi) - math.pi)
    sound = (m.valid & (gap.min(axis=1) >= _NEAR_BREAKPOINT_RAD) & (opening > 1e-6) & (opening < 180.0 - 1e-6)
             & device.accepts(left, right))
    kink_near = np.minimum(np.abs(np.abs(m.slope_before) - tol), np.abs(np.abs(m.slope_after) - tol))
    on_near = np.minimum.reduce([np.abs(m.flush_near + slack), np.abs(m.flush_far - length - slack), np.abs(m.other + slack),
                                 np.abs(m.other - length - slack)])
    return _FlushTerms(m, kink, sound & (kink_near >= margin), on_palms, sound & (on_near >= margin), margin)


def released_into(part: Part, device: Device, label: str, expected: str, qs: np.ndarray) -> np.ndarray:
    """Per configuration of ``qs`` ((N, 2) degrees): True where flush state ``label`` released
    there certainly does not end elsewhere than in ``expected`` (labels of flush states), from the
    vectorised rule: either it still exists there on the palms (find_state finds it: not released
    yet), or the frictionless descent from its breakpoint (:func:`palmopt.continuation.descend`:
    downhill, to the nearest kink minimum ahead beyond ``SAME_MINIMUM_RAD``) ends in ``expected``
    with its contacts on the palms. False where that is not certain (the caller asks the potential
    curve): any term within ``_CLOSE_CALL`` of its threshold, a breakpoint near another or near
    ``SAME_MINIMUM_RAD`` ahead, contacts that might pass a palm end on the way, a label that is
    not a flush state's.

    >>> from palmopt.parts import default_part
    >>> released_into(default_part(), Device(), "L:1-2", "R:2-3", np.array([[30.0, 50.0], [80.0, 40.0]])).tolist()
    [True, False]
    """
    qs = np.asarray(qs, dtype=float).reshape(-1, 2)
    own, aim = _judge_constants(part, label), _judge_constants(part, expected)
    if own is None or aim is None or own[2] is None or aim[2] is None:
        return np.zeros(len(qs), dtype=bool)
    labels = [f"{palm}:{i}-{j}" for i, j in part.hull_edges() for palm in PALMS]
    constants = [_judge_constants(part, lab) for lab in labels]
    if any(c is None or c[2] is None for c in constants):
        return np.zeros(len(qs), dtype=bool)
    terms = [_flush_terms(part, device, c, qs) for c in constants]  # type: ignore[arg-type]
    me, target = terms[labels.index(label)], labels.index(expected)
    still = me.clear & me.exists
    tol = 1e-12 * part.diameter  # descend's test of a downhill direction
    before, after = me.rule.slope_before, me.rule.slope_after
    direction = np.where((before > tol) & (after > tol), -1.0, np.where((before < -tol) & (after < -tol), 1.0, 0.0))
    steady = np.minimum.reduce([np.abs(v - w) for v in (before, after) for w in (tol, -tol)]) >= me.margin
    distance = np.stack([np.remainder(direction * (t.rule.theta - me.rule.theta), 2 * math.pi) for t in terms], 1)
    distance[:, labels.index(label)] = 0.0
    candidate = np.stack([t.kink for t in terms], 1) & (distance > SAME_MINIMUM_RAD)
    nearest = np.argmin(np.where(candidate, distance, np.inf), axis=1)
    away = np.abs(np.delete(distance, labels.index(label), axis=1) - SAME_MINIMUM_RAD) >= 1e-9
    clear = np.stack([t.kink_clear for t in terms], 1).all(axis=1) & away.all(axis=1) & steady & (direction != 0.0)
    sine = np.sin(np.radians(qs[:, 0]) + np.radians(qs[:, 1]))  # continuation._within_palms, with room for rounding
    within = part.diameter < 0.9 * device.palm_length * sine * (1.0 - 1e-9)
    lands = (clear & within & candidate.any(axis=1) & (nearest == target) & terms[target].on_palms
             & terms[target].on_palms_clear & ~me.kink & me.kink_clear)
    return still | lands


def _verdicts(judge: _ExistenceJudge, values: np.ndarray, exists: np.ndarray | None,
              clear: np.ndarray | None) -> Callable[[int], bool]:
    """``verdict(n)``: the rule's answer where it is clear, else find_state's (asked once, when needed)."""
    answers: dict[int, bool] = {}

    def verdict(n: int) -> bool:
        if clear is not None and clear[n]:
            return bool(exists[n])  # type: ignore[index]
        if n not in answers:
            answers[n] = judge.holds(float(values[n]))
        return answers[n]

    return verdict


def _batch_many(judges: list[_ExistenceJudge], s_lists: list[list[float]]) -> list[Callable[[int], bool]]:
    """:meth:`_ExistenceJudge.batch` of each judge (one label, one part and device) at its ``s``, in
    one vectorised call of the rule for all of them (the same answers: the rule works point by point)."""
    values = [np.asarray(s, dtype=float) for s in s_lists]
    if judges[0].rule is None:
        return [_verdicts(j, v, None, None) for j, v in zip(judges, values)]
    q = np.concatenate([j.points(v) for j, v in zip(judges, values)]) if len(judges) > 1 else judges[0].points(values[0])
    exists, clear = judges[0].classify(q)
    out, start = [], 0
    for judge, v in zip(judges, values):
        out.append(_verdicts(judge, v, exists[start:start + len(v)], clear[start:start + len(v)]))
        start += len(v)
    return out


_JUDGE_CONSTANTS: "weakref.WeakKeyDictionary[Part, dict]" = weakref.WeakKeyDictionary()


def _judge_constants(part: Part, label: str) -> tuple[float, np.ndarray, FlushRule | None] | None:
    """(sign, the other hull edges' breakpoint offsets, the FlushRule or None) of flush label
    ``label``, once per part; None if the label names no hull edge flush on a palm."""
    table = _JUDGE_CONSTANTS.get(part)
    if table is None:
        table = _JUDGE_CONSTANTS[part] = {}
    if label not in table:
        table[label] = _compute_judge_constants(part, label)
    return table[label]


def _compute_judge_constants(part: Part, label: str) -> tuple[float, np.ndarray, FlushRule | None] | None:
    flush = _flush_label(label, part)
    if flush is None:
        return None
    palm, edge = flush
    sign = -1.0 if palm == "L" else 1.0
    outward = {}  # each hull edge's outward normal angle, as PotentialCurve computes it
    for i, j in part.hull_edges():
        d = part.vertices[j] - part.vertices[i]
        outward[(i, j)] = math.atan2(-d[0], d[1])
    #: the other palm's breakpoint of hull edge e meets the state's where sign (phi_L + phi_R) = offset_e (mod 2 pi)
    offsets = np.array([outward[edge] - o for o in outward.values()])
    rule = None
    if not any(0.0 < abs(wrap_signed(o)) < _NEAR_BREAKPOINT_RAD for o in offsets):
        rule = FlushRule(part, palm, edge)  # type: ignore[arg-type]
    return sign, offsets, rule


def _flush_label(label: str, part: Part) -> tuple[str, tuple[int, int]] | None:
    """``"L:2-3"`` -> ``("L", (2, 3))`` if it names a hull edge of ``part`` on a palm, else None."""
    palm, _, rest = label.partition(":")
    ends = rest.split("-")
    if palm not in PALMS or len(ends) != 2 or not all(e.isdigit() for e in ends):
        return None
    edge = (int(ends[0]), int(ends[1]))
    return (palm, edge) if edge in part.hull_edges() else None


def _release_search(judge: _ExistenceJudge, x: np.ndarray, b: np.ndarray, step: float,
                    levels: int = RELEASE_LEVELS_PER_CALL, first_levels: int = RELEASE_LEVELS_PER_CALL):
    """The bisection of :func:`release_point` as a generator: it yields the ``s`` it wants judged
    (one list per vectorised call: the ends and the midpoints of the first ``first_levels``
    halvings, then those of the next ``levels`` at a time), is sent their verdict function, and
    returns the release point. The points it visits, and so its answer, do not depend on the
    levels per call."""
    first = min(step, 1.0)
    lo, hi = step, 1.0
    tree = midpoint_tree(lo, hi, first_levels)
    verdict = yield [first, 1.0] + tree
    if not verdict(0):
        q = x + first * (b - x)
        return float(q[0]), float(q[1])
    if verdict(1):
        return None
    offset, depth = 2, first_levels  # where the tree starts in the batch, and its levels
    while hi - lo > 1e-3 * step:
        node = 0  # the tree in heap order: node n has children 2n + 1 (towards lo) and 2n + 2 (towards hi)
        for _ in range(depth):
            if not hi - lo > 1e-3 * step:
                break
            mid = tree[node]  # = 0.5 * (lo + hi), computed in that bracket
            if verdict(offset + node):
                lo, node = mid, 2 * node + 2
            else:
                hi, node = mid, 2 * node + 1
        if hi - lo > 1e-3 * step:
            tree = midpoint_tree(lo, hi, levels)
            verdict, offset, depth = (yield tree), 0, levels
    q = x + min(hi + step, 1.0) * (b - x)
    return float(q[0]), float(q[1])


def release_point(part: Part, device: Device, label: str, crossing_deg: tuple[float, float],
                  end_deg: tuple[float, float]) -> tuple[float, float] | None:
    """Where flush state ``label`` is released on the straight motion from its (region-map)
    crossing ``crossing_deg`` to ``end_deg``: a millionth of a degree past the point where its
    minimum of U vanishes (the region map locates crossings to about 0.01 deg, so the state may
    still exist just past ``crossing_deg``; then the vanishing point is bisected). None if the
    state persists to ``end_deg``.

    The bisection halves ``[lo, hi]`` until it is 1e-3 of a millionth of a degree wide, judging
    each midpoint by :func:`palmopt.states.find_state`; every midpoint the next
    ``RELEASE_LEVELS_PER_CALL`` halvings may visit is judged by one vectorised call of the same
    rule (:class:`_ExistenceJudge`, find_state itself for the close calls), so it visits the same
    points and returns the same release point as one find_state per midpoint.
    :func:`release_points` finds many at once.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> q = release_point(default_part(), Device(), "L:2-3", (15.944, 20.925), (14.591, 17.16))
    >>> [round(v, 6) for v in q]      # already past at the rounded crossing: a millionth of a degree on
    [15.944, 20.924999]
    """
    return release_points(part, device, label, [(crossing_deg, end_deg)])[0]


def release_points(part: Part, device: Device, label: str,
                   motions: list[tuple[tuple[float, float], tuple[float, float]]]) -> list[tuple[float, float] | None]:
    """:func:`release_point` of flush state ``label`` on each motion (crossing, end), the
    bisections run side by side: each round judges every motion's next midpoints in one
    vectorised call (each answer the one a call of its own gives).

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> motions = [((15.944, 20.925), (14.591, 17.16)), ((17.297, 24.69), (14.591, 17.16))]
    >>> release_points(default_part(), Device(), "L:2-3", motions) == [release_point(default_part(), Device(), "L:2-3", *m) for m in motions]
    True
    """
    out: list[tuple[float, float] | None] = [None] * len(motions)
    searches: dict[int, tuple] = {}  # motion index -> (judge, generator, s it asks for)
    for n, (crossing, end) in enumerate(motions):
        x, b = np.asarray(crossing, dtype=float), np.asarray(end, dtype=float)
        length = float(np.hypot(*(b - x)))
        if length <= 0.0:
            continue
        searches[n] = (_ExistenceJudge(part, device, label, x, b), x, b, length)
    # alone: six levels per call, the first with the ends; side by side the batch's cost grows with
    # its points, so fewer levels per call, and the ends first (most motions end there)
    levels, first_levels = ((RELEASE_LEVELS_PER_CALL, RELEASE_LEVELS_PER_CALL) if len(searches) <= 1
                            else (4 if len(searches) <= 4 else 3, 0))
    for n, (judge, x, b, length) in list(searches.items()):
        search = _release_search(judge, x, b, 1e-6 / length, levels, first_levels)
        searches[n] = (judge, search, next(search))
    while searches:
        active = list(searches)
        verdicts = _batch_many([searches[n][0] for n in active], [searches[n][2] for n in active])
        for n, verdict in zip(active, verdicts):
            judge, search, _ = searches[n]
            try:
                searches[n] = (judge, search, search.send(verdict))
            except StopIteration as done:
                del searches[n]
                out[n] = done.value
    return out


def transition_impact(part: Part, device: Device, label: str, crossing_deg: tuple[float, float],
                      end_deg: tuple[float, float]) -> ImpactDescent | None:
    """:func:`impact_descent` of ``label`` released on the motion crossing its boundary at
    ``crossing_deg`` towards ``end_deg`` (at :func:`release_point`); None without a release or a
    landing.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> d = transition_impact(default_part(), Device(), "L:2-3", (15.944, 20.925), (14.591, 17.16))
    >>> d.landing, d.impact_energy_margin_j > 0
    ('L:1-2', True)
    """
    q = release_point(part, device, label, crossing_deg, end_deg)
    if q is None:
        return None
    return impact_descent(part, device, device.configuration(*q), label)


_CACHE = Memo(CACHE_SIZE)


def _part_key(part: Part) -> tuple:
    return (part.name, part.vertices.tobytes(), part.center_of_mass.tobytes(), part.mass, part.inertia)


def _descent_key(part: Part, device: Device, config: Configuration, label: str) -> tuple:
    """The cache key of :func:`impact_descent`: what a descent depends on (the part by value)."""
    return (_part_key(part), device.palm_length, config.phi_left, config.phi_right, label)


def impact_descents(part: Part, device: Device, releases: list[tuple[Configuration, str]]) -> list[ImpactDescent | None]:
    """:func:`impact_descent` of each (configuration, label), the descents run side by side (each
    round computes the next impacts of all of them at once: :func:`_impact_events`), with the same
    results; kept in the same cache. A release whose impact the solver cannot answer is not kept:
    :func:`impact_descent` raises its MechanicsError when asked for it.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> releases = [(Device().configuration(15.944, 20.925), "L:2-3"), (Device().configuration(15.944, 20.924999), "L:2-3")]
    >>> impact_descents(default_part(), Device(), releases) == [impact_descent(default_part(), Device(), *r) for r in releases]
    True
    """
    out: list[ImpactDescent | None] = [None] * len(releases)
    keys, searches, where = [], [], []
    for n, (config, label) in enumerate(releases):
        key = _descent_key(part, device, config, label)
        kept = _CACHE.get(key)
        if kept is not MISSING:
            out[n] = kept
            continue
        keys.append(key)
        searches.append(_descent_steps(part, device, config, label))
        where.append(n)
    results = _run_descents(part, searches)
    for key, n, result in zip(keys, where, results):
        if isinstance(result, MechanicsError):
            continue
        out[n] = result
        _CACHE.put(key, result)
    return out


def impact_descent(part: Part, device: Device, config: Configuration, label: str) -> ImpactDescent | None:
    """The descent of flush state ``label`` released at ``config`` (module docstring), with the
    kinetic energy left after each impact; None where the frictionless descent has no landing
    state (it leaves the palms or has no downhill direction). Cached on (part, configuration,
    label).

    Parameters
    ----------
    part, device
        The part and the device (palm length, for the landing).
    config
        The palms, held where the state is released (just past its crossing).
    label
        The released state's flush edge, e.g. ``"R:1-2"``.

    Examples
    --------
    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> d = impact_descent(default_part(), Device(), Device().configuration(15.944, 20.925), "L:2-3")
    >>> d.landing, round(d.impact_energy_margin_j * 1000, 2)   # barrier - energy left, mJ
    ('L:1-2', 3.26)
    """
    return _CACHE.lookup(_descent_key(part, device, config, label), lambda: _descent(part, device, config, label))
