"""Frictionless stable resting states of a part at one palm configuration.

The local minima of U(theta) (:mod:`palmopt.potential`) are the states:

* at a breakpoint, a kink minimum: a hull edge lies flush on a palm (kind ``edge_left`` or
  ``edge_right``), or an edge on each palm (``both``);
* never inside a piece: with both palms through the hinge the height on a piece is a sinusoid
  without constant term, whose minimum lies below the hinge (see :func:`minima`). Vertex-vertex
  formations are the maxima between states (:func:`maxima`) and, with friction, friction-held
  configurations (kind ``vertex_vertex``).

Labels use the part file's vertex indices. A *formation* says exactly what touches:
``"L:2-3|R:0"`` is hull edge 2-3 flush on the left palm and vertex 0 on the right one. A *state
label* identifies the equivalence region: while an edge is flush on a palm the vertex on the other
palm may change without the state changing, so the label keeps only the edge (``"L:2-3"``).
Vertex-vertex states are labelled ``"L:3|R:0"``, double flush ``"L:2-3|R:3-4"``.

>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> square = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
>>> [(s.label, s.kind, round(s.theta_deg, 6)) for s in stable_states(square, Device(), Device().home())]
[('L:3-0|R:0-1', 'both', 45.0), ('L:2-3|R:3-0', 'both', 135.0), ('L:1-2|R:2-3', 'both', -135.0), ('L:0-1|R:1-2', 'both', -45.0)]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from .device import PALMS, Configuration, Device, Palm
from .frozen import fast_constructor
from .geometry import FloatArray, rotation
from .part import Part
from .potential import (_SHORT_PIECE_EDGE, _SHORT_PIECE_RAD, GRAVITY, TWO_PI, CurveStructure, PartGeometry, PotentialCurve,
                        entry_theta, inverse_second_row, part_geometry, wrap, wrap_signed)

StateKind = Literal["edge_left", "edge_right", "both", "vertex_vertex"]
#: Slopes of the centre-of-mass height below this fraction of the part's diameter count as zero.
SLOPE_TOLERANCE = 1e-12
#: The unit roundoff of a double.
_UNIT_ROUNDOFF = 2.0 ** -53
#: :func:`probe_held` leaves to the exact computation configurations where the palm normals are this
#: close to parallel (the determinant of their matrix, the sine of the opening).
_PROBE_MIN_DETERMINANT = 1e-6


@dataclass(frozen=True)
class Contact:
    """A part vertex touching a palm: world point, distance along the palm, inward normal."""

    palm: Palm
    vertex: int
    point: FloatArray
    distance: float
    normal: FloatArray


@dataclass(frozen=True)
class State:
    """A stable resting state of the part at one configuration.

    Attributes
    ----------
    label : str
        Identity of the state's equivalence region (see the module docstring).
    formation : str
        What touches what, exactly.
    kind : str
        ``edge_left``, ``edge_right``, ``both`` or ``vertex_vertex``.
    theta : float
        The part's rotation, radians; ``theta_deg`` in (-180, 180].
    position : (2,) array
        Translation t: a part point v is at t + R(theta) v.
    com : (2,) array
        World position of the centre of mass.
    potential : float
        m g y_com, joules.
    contacts : tuple of Contact
        Every touching hull vertex (both ends of a flush edge).
    identities : frozenset of str
        The region labels this state belongs to (two for a double flush).
    stability : float
        How far from vanishing: the smaller |dy_com/dtheta| on the two sides of the kink
        (metres per radian); zero where the state vanishes.
    on_palms : bool
        Whether every contact lies within the palm length.
    config : Configuration
    """

    label: str
    formation: str
    kind: StateKind
    theta: float
    position: FloatArray
    com: FloatArray
    potential: float
    contacts: tuple[Contact, ...]
    identities: frozenset[str]
    stability: float
    on_palms: bool
    config: Configuration

    @property
    def theta_deg(self) -> float:
        return math.degrees(wrap_signed(self.theta))

    def relative_orientation_deg(self, palm: Palm) -> float:
        """The part's rotation in the palm's frame, degrees in (-180, 180].

        Constant while an edge stays flush on that palm: theta + phi_L on the left palm,
        theta - phi_R on the right one.
        """
        rel = self.theta + self.config.phi_left if palm == "L" else self.theta - self.config.phi_right
        return math.degrees(wrap_signed(rel))

    def to_dict(self) -> dict[str, object]:
        """The JSON form used by ``palmopt states --json``."""
        return {
            "label": self.label,
            "formation": self.formation,
            "kind": self.kind,
            "theta_deg": self.theta_deg,
            "com": [float(self.com[0]), float(self.com[1])],
            "potential_j": self.potential,
            "relative_orientation_deg": {p: self.relative_orientation_deg(p) for p in PALMS},
            "friction_held": False,
        }


def _side(palm: Palm, edge: tuple[int, int] | None, vertex: int) -> str:
    return f"{palm}:{edge[0]}-{edge[1]}" if edge is not None else f"{palm}:{vertex}"


#: Contact(...) and State(...) without the frozen dataclasses' per-field __setattr__
_contact, _state = fast_constructor(Contact), fast_constructor(State)


def _contacts(curve: PotentialCurve, rot: FloatArray, position: FloatArray, vertices: dict[Palm, tuple[int, ...]]) -> tuple[Contact, ...]:
    """The contacts of ``vertices`` (per palm) of the part rotated by ``rot`` and at ``position``."""
    out = []
    config, points = curve.config, curve.part.vertices
    for palm in PALMS:
        u = config.palm_direction(palm)
        n = config.palm_normal(palm)
        for k in vertices[palm]:
            p = position + rot @ points[k]
            out.append(_contact(palm, k, p, float(u @ p), n))
    return tuple(out)


def _make_state(curve: PotentialCurve, device: Device, theta: float, edges: dict[Palm, tuple[int, int] | None],
                support: dict[Palm, int], stability: float) -> State:
    rot = rotation(theta)
    position, com = curve.pose(theta, rot)
    touching = {p: (edges[p] if edges[p] is not None else (support[p],)) for p in PALMS}
    contacts = _contacts(curve, rot, position, touching)  # type: ignore[arg-type]
    formation = "|".join(_side(p, edges[p], support[p]) for p in PALMS)
    flush = [p for p in PALMS if edges[p] is not None]
    kind: StateKind
    if len(flush) == 2:
        kind, label = "both", formation
        identities = frozenset(_side(p, edges[p], 0) for p in PALMS)
    else:  # every frictionless minimum is a kink at a flush edge (see minima)
        kind = "edge_left" if flush[0] == "L" else "edge_right"
        label = _side(flush[0], edges[flush[0]], 0)
        identities = frozenset({label})
    slack = 1e-9 * curve.part.diameter  # a vertex exactly at the hinge is on both palms
    on_palms = all(-slack <= c.distance <= device.palm_length + slack for c in contacts)
    return _state(label, formation, kind, theta, position, com, curve.part.mass * GRAVITY * float(com[1]), contacts,
                  identities, stability, on_palms, curve.config)


def is_kink_minimum(before, after, diameter: float):
    """Whether one-sided slopes (m/rad) make a kink a minimum; works on numbers and arrays.

    Slopes within ``SLOPE_TOLERANCE * diameter`` of zero count as zero, and one zero side still
    makes a minimum (the state is on its region's boundary): the one rule for every caller.
    """
    tol = SLOPE_TOLERANCE * diameter
    return (before <= tol) & (after >= -tol) & ((before < -tol) | (after > tol))


def kink_state(curve: PotentialCurve, device: Device, k: int) -> State | None:
    """The state at breakpoint ``k`` if U has a minimum there, else None."""
    before, after = curve.slopes_at_breakpoint(k)
    if not is_kink_minimum(before, after, curve.part.diameter):
        return None
    b = curve.breakpoints[k]
    edges = {p: b.edge_on(p) for p in PALMS}
    piece = curve.pieces[k]
    support = {"L": piece.support[0], "R": piece.support[1]}
    return _make_state(curve, device, b.theta, edges, support, min(-before, after))


def minima(curve: PotentialCurve, device: Device) -> list[State]:
    """Every local minimum of U at the curve's configuration, on the palms or not.

    Every minimum is a kink at a breakpoint (an edge flush): inside a piece the centre-of-mass
    height is ``rho cos(theta - theta0)`` with no constant term (the V is a cone with its apex at
    the hinge), so its only critical point where the part is above the hinge is a maximum. Sorted
    by theta in [0, 2 pi).
    """
    found = (kink_state(curve, device, k) for k in range(len(curve.breakpoints)))
    return [s for s in found if s is not None]


def minimum_breakpoints(curve: PotentialCurve) -> list[int]:
    """The breakpoints (indices) where U has a kink minimum: where :func:`minima`'s states lie, in
    the same order, without building them."""
    diameter = curve.part.diameter
    return [k for k in range(len(curve.breakpoints)) if is_kink_minimum(*curve.slopes_at_breakpoint(k), diameter)]


def kink_identities(curve: PotentialCurve, k: int) -> frozenset[str]:
    """The ``identities`` of a state at breakpoint ``k`` (those :func:`kink_state` gives it)."""
    return frozenset(_side(p, e, 0) for p, e in curve.breakpoints[k].edges)


def kink_formation(curve: PotentialCurve, k: int) -> str:
    """The ``formation`` of a state at breakpoint ``k`` (the one :func:`kink_state` gives it)."""
    b, piece = curve.breakpoints[k], curve.pieces[k]
    return "|".join(_side(p, b.edge_on(p), piece.support[i]) for i, p in enumerate(PALMS))


def find_state(curve: PotentialCurve, device: Device, identities: frozenset[str]) -> State | None:
    """The minimum at the curve's configuration belonging to one of ``identities``, if any.

    Only the breakpoints of the named flush edges are examined (those holding an entry whose label
    is one of ``identities``), so this is cheap.
    """
    wanted = curve.geometry.wanted(identities)
    if not wanted:
        return None
    for k, group in enumerate(curve.structure.groups):
        if not wanted.isdisjoint(group):
            state = kink_state(curve, device, k)
            if state is not None and state.identities & identities:
                return state
    return None


class _Undecided:
    """The type of :data:`UNDECIDED`."""

    def __repr__(self) -> str:
        return "UNDECIDED"


#: What :func:`probe_held` returns when its rounding-error bounds do not settle the answer.
UNDECIDED = _Undecided()


#: Bound on the difference between a computed breakpoint theta and the exact one of the same
#: float palm angles (radians): the palm angle along a segment, sine, cosine, atan2, a subtraction
#: and the wrap each round by an ulp of 2 pi or less, some 5e-15 in all.
_THETA_ERROR = 1e-13


def same_structure_between(a: CurveStructure, b: CurveStructure, geo: PartGeometry) -> bool:
    """Whether every configuration on the straight segment between those of ``a`` and ``b`` has
    the same curve structure as ``a`` (breakpoint order, no double flush, the same supports, not
    degenerate), so that :func:`probe_held_with` may use ``a`` there.

    Each entry's theta is, exactly, an affine function of the segment parameter modulo 2 pi (its
    palm's angle, or minus it, plus a constant), and each computed theta is within
    ``_THETA_ERROR`` of it. An entry moves by at most the larger change of a palm angle between the
    ends, so where the lowest theta and 2 pi minus the highest exceed that at an end, no entry wraps
    through 0 in between; then every gap between consecutive entries (and the gap across 2 pi) is
    affine on the segment, so at least the smaller of its two end values, less rounding. Both
    curves must be plain (one entry per breakpoint, not degenerate), in the same order, with every
    gap above the degenerate threshold by a margin; then no gap in between changes sign or comes
    within the merge distance or the short-piece limits: the order, the breakpoints and the
    supports are those of ``a``.
    """
    if not (a.plain and b.plain) or a.degenerate or b.degenerate:
        return False
    if a.groups != b.groups:
        return False
    shift = max(abs(b.phi_left - a.phi_left), abs(b.phi_right - a.phi_right)) + 4 * _THETA_ERROR
    if not (a.thetas[0] > shift and TWO_PI - a.thetas[-1] > shift):
        return False
    limit = max(_SHORT_PIECE_RAD, _SHORT_PIECE_EDGE * geo.diameter / geo.min_edge) * (1.0 + 1e-9) + 8 * _THETA_ERROR
    return min(a.shortest, b.shortest) > limit


def probe_held(part: Part, device: Device, config: Configuration, identities: frozenset[str]) -> frozenset[str] | None | _Undecided:
    """What ``find_state(PotentialCurve(part, config), device, identities)`` decides, cheaply.

    Returns the found state's identities if it exists and lies on the palms, None if there is no
    such state or it does not lie on the palms, or :data:`UNDECIDED`: then only the exact
    computation can tell.

    The curve's breakpoints and support vertices are the same plain-float computation as
    :class:`PotentialCurve` (:class:`CurveStructure`), so which breakpoint is examined, and its
    kind, are exact. The kink's slopes and the contacts' distances along the palms are recomputed
    in plain floats where the exact path uses BLAS (whose fused multiply-adds round differently);
    every comparison they enter is decided only when its margin exceeds a bound on the difference
    of the two computations (both within a small multiple of the unit roundoff of the sum of the
    magnitudes of their terms, taken 4-8 times over), else the answer is :data:`UNDECIDED`.
    Degenerate curves take the supports they need from the midpoint heights when those are
    clearly apart; nearly parallel palms are always left undecided.
    """
    return probe_held_structure(part, device, config, identities)[0]


def probe_held_structure(part: Part, device: Device, config: Configuration, identities: frozenset[str]
                         ) -> tuple[frozenset[str] | None | _Undecided, CurveStructure | None]:
    """:func:`probe_held`, and the curve structure it computed at ``config`` (None if none)."""
    if not 0.0 < config.opening_deg < 180.0:
        return UNDECIDED, None  # the exact path says why there is no curve
    geo = part_geometry(part)
    structure = CurveStructure(geo, config.phi_left, config.phi_right)
    wanted = geo.wanted(identities)
    if not wanted:
        return None, structure
    groups = structure.groups
    candidates = [k for k, group in enumerate(groups) if not wanted.isdisjoint(group)]
    return _decide(geo, device, structure, config, [(k, structure.thetas[k]) for k in candidates]), structure


def probe_held_with(structure: CurveStructure, part: Part, device: Device, config: Configuration,
                    identities: frozenset[str]) -> frozenset[str] | None | _Undecided:
    """:func:`probe_held` at ``config`` using the curve structure of another configuration, valid
    here (:func:`same_structure_between`): only the examined breakpoints' thetas are computed, with
    the operations of :func:`palmopt.potential.breakpoint_entries`."""
    if not 0.0 < config.opening_deg < 180.0:
        return UNDECIDED
    geo = part_geometry(part)
    wanted = geo.wanted(identities)
    if not wanted:
        return None
    assert structure.plain
    position = structure.positions()
    phi_l, phi_r, groups = config.phi_left, config.phi_right, structure.groups
    order = [position[e] for e in wanted]
    if len(order) > 1:
        order.sort()
    candidates = [(k, entry_theta(geo, groups[k][0], phi_l, phi_r)) for k in order]
    return _decide(geo, device, structure, config, candidates)


def _decide(geo: PartGeometry, device: Device, structure: CurveStructure, config: Configuration,
            candidates: list[tuple[int, float]]) -> frozenset[str] | None | _Undecided:
    """The rest of :func:`probe_held`: the first candidate breakpoint (index, theta) with a kink
    minimum decides."""
    if not candidates:
        return None
    phi_l, phi_r = config.phi_left, config.phi_right
    s_l, c_l, s_r, c_r = math.sin(phi_l), math.cos(phi_l), math.sin(phi_r), math.cos(phi_r)
    nr0 = -s_r
    det = s_l * c_r - c_l * nr0
    if not det > _PROBE_MIN_DETERMINANT:
        return UNDECIDED
    supports = structure.supports
    if structure.degenerate:
        # PotentialCurve takes every piece's supports from the heights at its midpoint
        if len(set(e & 1 for g in structure.groups for e in g)) != 2:
            return UNDECIDED
        supports = list(supports)
        count = len(structure.thetas)
        for m in {(k + d) % count for k, _ in candidates for d in (-1, 0)}:
            support = _midpoint_support(geo, structure.thetas, m, ((s_l, c_l), (nr0, c_r)))
            if support is None:
                return UNDECIDED
            supports[m] = support
    m0, m1 = inverse_second_row(s_l, c_l, nr0, c_r)
    am0, am1 = abs(m0), abs(m1)
    c0, c1 = geo.com
    vx, vy = geo.vx, geo.vy
    u = _UNIT_ROUNDOFF
    tol = SLOPE_TOLERANCE * geo.diameter

    def slope(support: tuple[int, int], sin_t: float, cos_t: float) -> tuple[float, float]:
        """Piece.slope of the piece with these supports, and a bound on its difference from it."""
        a, b = support
        # n_L . v_a, n_R . v_b and the same of the quarter turns, as rows @ n (BLAS there)
        la, lb = vx[a] * s_l + vy[a] * c_l, vx[b] * nr0 + vy[b] * c_r
        pa, pb = (-vy[a]) * s_l + vx[a] * c_l, (-vy[b]) * nr0 + vx[b] * c_r
        alpha = c1 - (m0 * la + m1 * lb)
        beta = c0 - (m0 * pa + m1 * pb)
        sa = abs(vx[a] * s_l) + abs(vy[a] * c_l)
        sb = abs(vx[b] * nr0) + abs(vy[b] * c_r)
        qa = abs(vy[a] * s_l) + abs(vx[a] * c_l)
        qb = abs(vy[b] * nr0) + abs(vx[b] * c_r)
        size = abs(sin_t) * (abs(c1) + am0 * sa + am1 * sb) + abs(cos_t) * (abs(c0) + am0 * qa + am1 * qb)
        return -alpha * sin_t + beta * cos_t, 64.0 * u * size  # each side within 7 u * size

    for k, theta in candidates:
        sin_t, cos_t = math.sin(theta), math.cos(theta)
        before, e_before = slope(supports[k - 1], sin_t, cos_t)
        after, e_after = slope(supports[k], sin_t, cos_t)
        # is_kink_minimum: before <= tol, after >= -tol, and before < -tol or after > tol, each
        # comparison of a value known to within its error True, False or None (within the error:
        # not sure); a False term makes the conjunction False, else a None one makes it unsure
        first = True if before + e_before < tol else (False if before - e_before > tol else None)
        second = True if -tol + e_after < after else (False if -tol - e_after > after else None)
        left = True if before + e_before < -tol else (False if before - e_before > -tol else None)
        right = True if tol + e_after < after else (False if tol - e_after > after else None)
        either = True if (left or right) else (None if left is None or right is None else False)
        if first is False or second is False or either is False:
            continue
        if first is None or second is None or either is None:
            return UNDECIDED
        return _probe_on_palms(geo, device, structure.groups[k], supports[k], theta, (s_l, c_l, s_r, c_r), det)
    return None


def _midpoint_support(geo: PartGeometry, thetas: list[float], m: int, normals: tuple[tuple[float, float], ...]) -> tuple[int, int] | None:
    """The support vertices (L, R) of piece ``m`` as PotentialCurve._support_at_midpoints picks
    them (the lowest hull corner over each palm at the piece's midpoint, the first on a tie), or
    None where two corners are too nearly equally low for plain floats to be sure."""
    start = thetas[m]
    length = (thetas[(m + 1) % len(thetas)] - start) % TWO_PI  # as numpy's remainder
    if length == 0.0:
        length = TWO_PI
    mid = start + 0.5 * length
    cos_m, sin_m = math.cos(mid), math.sin(mid)
    gap = 512.0 * _UNIT_ROUNDOFF * geo.reach  # each height within about 40 u reach of the other computation's
    hull = geo.hull
    out = []
    for n0, n1 in normals:
        heights = [cos_m * (x * n0 + y * n1) + sin_m * ((-y) * n0 + x * n1) for x, y in zip(geo.hx, geo.hy)]
        best = min(range(len(heights)), key=heights.__getitem__)
        low = heights[best]
        if any(h - low <= gap for v, h in enumerate(heights) if v != best):
            return None
        out.append(hull[best])
    return out[0], out[1]


def _probe_on_palms(geo: PartGeometry, device: Device, group: tuple[int, ...], support: tuple[int, int], theta: float,
                    trig: tuple[float, float, float, float], det: float) -> frozenset[str] | None | _Undecided:
    """The rest of :func:`probe_held` for the kink minimum at a breakpoint with entries ``group``
    and the support vertices ``support`` after it: the state's identities if its contacts lie on
    the palms (as :func:`_make_state` decides from :meth:`PotentialCurve.pose`), else None."""
    s_l, c_l, s_r, c_r = trig
    nr0 = -s_r
    edges = geo.edges
    touching: list[tuple[int, ...]] = [(support[0],), (support[1],)]
    for e in group:
        touching[e & 1] = edges[e >> 1]
    c, s = math.cos(theta), math.sin(theta)
    low_l = low_r = math.inf
    for x, y in zip(geo.hx, geo.hy):  # the wedged pose: each palm touches the hull's lowest corner over it
        px, py = x * c - y * s, x * s + y * c
        h_l, h_r = px * s_l + py * c_l, px * nr0 + py * c_r
        if h_l < low_l:
            low_l = h_l
        if h_r < low_r:
            low_r = h_r
    b_l, b_r = -low_l, -low_r
    tx = (b_l * c_r - c_l * b_r) / det  # [n_L; n_R] t = b by Cramer's rule
    ty = (s_l * b_r - nr0 * b_l) / det
    scale = 1024.0 * _UNIT_ROUNDOFF / det
    size = max(abs(tx), abs(ty)) + geo.reach
    slack = 1e-9 * geo.diameter
    low, high = -slack, device.palm_length + slack
    vx, vy = geo.vx, geo.vy
    unsure = False  # whether some contact is within its error of a palm's end (and none beyond it for sure)
    for (ux, uy), vertices in (((-c_l, s_l), touching[0]), ((c_r, s_r), touching[1])):
        for k in vertices:
            px, py = tx + (vx[k] * c - vy[k] * s), ty + (vx[k] * s + vy[k] * c)
            distance = px * ux + py * uy
            error = scale * (size + abs(px) + abs(py))  # each side within about 100 u (size + |p|) / det
            if low - error > distance or distance - error > high:
                return None  # off the palms for sure (a False term decides the conjunction)
            if not (low + error < distance and distance + error < high):
                unsure = True
    if unsure:
        return UNDECIDED
    labels = geo.labels
    return frozenset(labels[e] for e in group)


@dataclass(frozen=True)
class Barrier:
    """A local maximum of U: the top of the barrier between two neighbouring states.

    ``formation`` is ``"L:3|R:0"`` for a smooth maximum inside a piece (the two contact normals
    and the vertical through the centre of mass are concurrent there), or an edge-flush
    formation for a kink maximum.
    """

    theta: float
    formation: str
    smooth: bool
    height: float


def maxima(curve: PotentialCurve) -> list[Barrier]:
    """Every local maximum of U at the curve's configuration, sorted by theta in [0, 2 pi)."""
    tol = SLOPE_TOLERANCE * curve.part.diameter
    found: list[Barrier] = []
    for k, b in enumerate(curve.breakpoints):
        before, after = curve.slopes_at_breakpoint(k)
        if before >= -tol and after <= tol and (before > tol or after < -tol):
            found.append(Barrier(b.theta, kink_formation(curve, k), False, curve.pieces[k].height(b.theta)))
        piece = curve.pieces[k]
        if piece.slope(piece.start) > tol and piece.slope(piece.end) < -tol:
            theta = piece.start + wrap(math.atan2(piece.beta, piece.alpha) - piece.start)
            formation = f"L:{piece.support[0]}|R:{piece.support[1]}"
            found.append(Barrier(theta % (2 * math.pi), formation, True, piece.height(theta)))
    found.sort(key=lambda m: m.theta)
    return found


def stable_states(part: Part, device: Device, config: Configuration) -> list[State]:
    """All frictionless stable resting states at ``config`` whose contacts lie on the palms.

    Parameters
    ----------
    part, device
        The part and the device (palm length, joint limits).
    config
        A configuration from :meth:`Device.configuration`.

    Returns
    -------
    list of State, sorted by theta in [0, 360) degrees.
    """
    return [s for s in minima(PotentialCurve(part, config), device) if s.on_palms]
