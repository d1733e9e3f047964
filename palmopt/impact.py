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
from collections import OrderedDict
from dataclasses import dataclass
from typing import Literal

import numpy as np

import formulations as fm

from .continuation import descend
from .device import PALMS, Configuration, Device
from .errors import MechanicsError
from .geometry import perp, rotation
from .part import Part
from .potential import GRAVITY, Piece, PotentialCurve, wrap
from .states import find_state, maxima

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
    """(d com/d theta, 1) on ``piece`` at ``theta``: the wedged pose with the piece's support vertices."""
    normals = np.array([config.palm_normal("L"), config.palm_normal("R")])
    rot = rotation(theta)
    va, vb = part.vertices[piece.support[0]], part.vertices[piece.support[1]]
    # n_P . (t + R v_P) = 0 on both palms  =>  dt/dtheta = -N^-1 (n_P . J R v_P)
    dt = -np.linalg.solve(normals, np.array([normals[0] @ perp(rot @ va), normals[1] @ perp(rot @ vb)]))
    dcom = dt + perp(rot @ part.center_of_mass)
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


def _impact(curve: PotentialCurve, k: int, arriving: Piece, leaving: Piece, direction: float,
            kinetic: float, kind: ImpactKind) -> ImpactEvent:
    """The impact at breakpoint k of the part arriving on ``arriving`` with ``kinetic`` joules."""
    part, theta = curve.part, curve.breakpoints[k].theta
    mass = fm.planar_mass_matrix(part.mass, part.inertia)
    points, normals, formation = _touching(curve, k)
    _, com = curve.pose(theta)
    rows, _ = fm.planar_rows(points, normals, com)
    tangent = _tangent(part, curve.config, arriving, theta)
    if kinetic <= 0.0:
        return ImpactEvent(kind, math.degrees(theta), formation, 0.0, 0.0, False)
    speed = direction * math.sqrt(2.0 * kinetic / float(tangent @ mass @ tangent))
    result = fm.inelastic_impact(mass, rows, speed * tangent)
    if result.status != "feasible":
        raise MechanicsError(f"the impact at theta {math.degrees(theta):.6f} deg ({formation}) is uncertain: {result.message}")
    v = result.velocity
    ahead = _tangent(part, curve.config, leaving, theta)
    along = float(ahead @ mass @ v) / float(ahead @ mass @ ahead)
    off = v - along * ahead
    norm = math.sqrt(max(float(v @ mass @ v), 0.0))
    lift = norm > 0 and math.sqrt(max(float(off @ mass @ off), 0.0)) > LIFT_OFF_TOLERANCE * norm
    return ImpactEvent(kind, math.degrees(theta), formation, float(result.kinetic_energy_before),
                       float(result.kinetic_energy_after), bool(lift))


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


def _descent(part: Part, device: Device, config: Configuration, label: str) -> ImpactDescent | None:
    palm, edge = label.split(":")[0], tuple(int(v) for v in label.split(":")[1].split("-"))
    curve = PotentialCurve(part, config)
    start = next((k for k, b in enumerate(curve.breakpoints) if b.edge_on(palm) == edge), None)  # type: ignore[arg-type]
    if start is None:
        raise MechanicsError(f"{label!r} names no hull edge of the part")
    theta0 = curve.breakpoints[start].theta
    target, _, _ = descend(curve, device, theta0)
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
        event = _impact(curve, k, arriving, leaving, direction, kinetic, "landing" if k == landing else "switch")
        events.append(event)
        kinetic, theta, height = event.kinetic_energy_after_j, h, curve.height(h)
    # the barrier ahead and the impacts on the climb
    tops = maxima(curve)
    if not tops:
        return ImpactDescent(label, target.label, float(weight * curve.height(theta0) - target.potential), math.inf,
                             kinetic, math.inf, None, tuple(events))
    top = min(tops, key=lambda m: wrap(direction * (m.theta - target.theta)))
    barrier = weight * (top.height - curve.height(target.theta))
    climb = _breakpoints_between(curve, target.theta, top.theta, direction)
    ratios, rises, last = [], [], curve.height(target.theta)
    for k in climb:
        h = curve.breakpoints[k].theta
        rises.append(weight * (curve.height(h) - last))
        arriving, leaving = _pieces_at(curve, k, direction)
        event = _impact(curve, k, arriving, leaving, direction, 1.0, "climb")  # the ratio does not depend on speed
        events.append(event)
        ratios.append(event.ratio)
        last = curve.height(h)
    need = weight * (top.height - last)                 # from the last impact on the climb to the top
    for rise, ratio in zip(reversed(rises), reversed(ratios)):
        need = rise + (need / ratio if ratio > 0 else math.inf)
    past, _, _ = descend(curve, device, top.theta + direction * 1e-6)
    return ImpactDescent(label, target.label, float(weight * curve.height(theta0) - target.potential), float(barrier),
                         float(kinetic), float(need), past.label if past is not None else None, tuple(events))


def release_point(part: Part, device: Device, label: str, crossing_deg: tuple[float, float],
                  end_deg: tuple[float, float]) -> tuple[float, float] | None:
    """Where flush state ``label`` is released on the straight motion from its (region-map)
    crossing ``crossing_deg`` to ``end_deg``: a millionth of a degree past the point where its
    minimum of U vanishes (the region map locates crossings to about 0.01 deg, so the state may
    still exist just past ``crossing_deg``; then the vanishing point is bisected). None if the
    state persists to ``end_deg``.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> q = release_point(default_part(), Device(), "L:2-3", (15.944, 20.925), (14.591, 17.16))
    >>> [round(v, 6) for v in q]      # already past at the rounded crossing: a millionth of a degree on
    [15.944, 20.924999]
    """
    x, b = np.asarray(crossing_deg, dtype=float), np.asarray(end_deg, dtype=float)
    length = float(np.hypot(*(b - x)))
    if length <= 0.0:
        return None
    step = 1e-6 / length

    def holds(s: float) -> bool:
        q = x + s * (b - x)
        curve = PotentialCurve(part, device.configuration(float(q[0]), float(q[1])))
        state = find_state(curve, device, frozenset({label}))
        return state is not None and state.on_palms

    if not holds(min(step, 1.0)):
        q = x + min(step, 1.0) * (b - x)
        return float(q[0]), float(q[1])
    if holds(1.0):
        return None
    lo, hi = step, 1.0
    while hi - lo > 1e-3 * step:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    q = x + min(hi + step, 1.0) * (b - x)
    return float(q[0]), float(q[1])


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


_CACHE: OrderedDict = OrderedDict()


def _part_key(part: Part) -> tuple:
    return (part.name, part.vertices.tobytes(), part.center_of_mass.tobytes(), part.mass, part.inertia)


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
    key = (_part_key(part), device.palm_length, config.phi_left, config.phi_right, label)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    result = _descent(part, device, config, label)
    _CACHE[key] = result
    if len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return result
