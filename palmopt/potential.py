"""The part wedged in the V and its potential energy U(theta), as exact sinusoidal pieces.

For an orientation ``theta`` the part touching both palms has a unique position ``t`` (a 2x2
solve, MECHANICS.md section 2). Its centre-of-mass height is ``alpha cos(theta) + beta sin(theta)``
on every interval of ``theta`` over which the support vertex on each palm stays the same (a
*piece*). Pieces end at *breakpoints*, the orientations where a hull edge lies flush on a palm;
they are computed in closed form, never by sampling.

A curve is built tens of thousands of times per plan, so construction avoids per-call numpy work
on tiny arrays: what depends only on the part (hull edges, their outward-normal angles, the
vertices and their quarter turns) is computed once per part and kept while the part lives; the
support vertices of the pieces follow from the breakpoints (after the breakpoint of edge
``(i, j)`` on a palm, vertex ``i`` touches that palm); the rest is plain float arithmetic in the
same operations and order as the direct numpy formulation, so the numbers are the same to the bit
(``benchmarks/potential_speed.py`` checks that against the earlier code).

>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> square = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
>>> curve = PotentialCurve(square, Device().configuration(45, 45))
>>> sorted(round(float(np.degrees(b.theta)) % 90, 9) for b in curve.breakpoints)
[45.0, 45.0, 45.0, 45.0]
>>> round(curve.height(np.radians(45)), 12)  # centre of mass sqrt(2) half-widths above the hinge
0.014142135624
"""

from __future__ import annotations

import bisect
import math
import weakref
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .device import PALMS, Configuration, Palm
from .errors import MechanicsError
from .frozen import fast_constructor
from .geometry import FloatArray, perp, rotation
from .part import Part

GRAVITY = 9.81
TWO_PI = 2.0 * math.pi
#: Breakpoints of the two palms closer than this (radians) are one double-flush breakpoint.
COINCIDENT_BREAKPOINTS_RAD = 1e-10
#: Pieces shorter than this (radians), or so short against the shortest hull edge that the
#: support could not be told apart numerically, get their support vertices from the midpoint solve.
_SHORT_PIECE_RAD = 1e-7
_SHORT_PIECE_EDGE = 1e-10
#: Within this (radians) of a piece's ends, :meth:`PotentialCurve.piece_at` scans every piece.
_PIECE_END_RAD = 1e-13


def wrap(theta: float) -> float:
    """Angle wrapped into [0, 2 pi)."""
    w = math.fmod(theta, TWO_PI)
    return w + TWO_PI if w < 0 else (0.0 if w >= TWO_PI else w)


def wrap_signed(theta: float) -> float:
    """Angle wrapped into (-pi, pi]."""
    w = wrap(theta)
    return w - TWO_PI if w > math.pi else w


def _normal_matrix(config: Configuration) -> FloatArray:
    return np.array([config.palm_normal("L"), config.palm_normal("R")])


def wedged_position(part: Part, config: Configuration, theta: float) -> FloatArray:
    """Translation ``t`` of the part at orientation ``theta`` touching both palms.

    A part point ``v`` is at ``t + R(theta) v``; the hull lies inside the V and touches each palm.
    Computed directly from all hull vertices (independently of the pieces).

    >>> from palmopt.part import Part
    >>> from palmopt.device import Device
    >>> tri = Part.from_vertices([[0, 0], [0.02, 0], [0, 0.02]])
    >>> wedged_position(tri, Device().configuration(45, 45), math.radians(45)).round(12).tolist() == [0.0, 0.0]
    True
    """
    return _wedged_translation(part.hull_points, _normal_matrix(config), theta)


def _wedged_translation(hull_points: FloatArray, n: FloatArray, theta: float, rot: FloatArray | None = None) -> FloatArray:
    """The 2x2 solve of :func:`wedged_position` with the palm normals ``n`` as rows (``rot``:
    ``rotation(theta)`` if the caller has it)."""
    pts = hull_points @ (rotation(theta) if rot is None else rot).T
    b = -np.min(pts @ n.T, axis=0)
    return np.linalg.solve(n, b)


def wedged_hulls(part: Part, config: Configuration, thetas: FloatArray) -> FloatArray:
    """World positions of the hull corners of the wedged part at many orientations, (N, h, 2)."""
    n = _normal_matrix(config)
    th = np.asarray(thetas, dtype=float)
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    v = part.hull_points
    rotated = np.stack([c * v[None, :, 0] - s * v[None, :, 1], s * v[None, :, 0] + c * v[None, :, 1]], -1)
    b = -np.min(rotated @ n.T, axis=1)  # (N, 2): per palm
    t = np.linalg.solve(n, b.T).T
    return rotated + t[:, None, :]


def support_vertex(part: Part, config: Configuration, palm: Palm, theta: float) -> int:
    """Hull vertex (file index) touching ``palm`` at orientation ``theta`` (the first in hull order
    on a tie): the lowest hull corner over that palm, whatever the pieces say.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> support_vertex(default_part(), Device().configuration(30, 50), "R", math.radians(240))
    3
    """
    n = config.palm_normal(palm)
    heights = part.hull_points @ (rotation(theta).T @ n)
    return int(part.hull[int(np.argmin(heights))])


def com_velocity(part: Part, config: Configuration, support: tuple[int, int], theta: float) -> FloatArray:
    """d com / d theta (metres per radian, (2,)) of the part wedged at ``theta`` on the support
    vertices ``support`` (on L, on R): the motion along U's piece with those supports, whether the
    curve has that piece or not (e.g. the piece a double flush splits into). Its second component
    is that piece's :meth:`Piece.slope` (to rounding).

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> curve = PotentialCurve(default_part(), Device().configuration(30, 55))
    >>> piece = curve.piece_at(1.0)
    >>> abs(float(com_velocity(curve.part, curve.config, piece.support, 1.0)[1]) - piece.slope(1.0)) < 1e-15
    True
    """
    normals = _normal_matrix(config)
    rot = rotation(theta)
    va, vb = part.vertices[support[0]], part.vertices[support[1]]
    # n_P . (t + R v_P) = 0 on both palms  =>  dt/dtheta = -N^-1 (n_P . J R v_P)
    dt = -np.linalg.solve(normals, np.array([normals[0] @ perp(rot @ va), normals[1] @ perp(rot @ vb)]))
    return dt + perp(rot @ part.center_of_mass)


def com_world(part: Part, config: Configuration, theta: float) -> FloatArray:
    """World position of the centre of mass of the wedged part at ``theta``."""
    return wedged_position(part, config, theta) + rotation(theta) @ part.center_of_mass


def potential(part: Part, config: Configuration, theta: float) -> float:
    """U(theta) = m g y_com of the wedged part, joules (computed directly, for checks)."""
    return part.mass * GRAVITY * float(com_world(part, config, theta)[1])


@dataclass(frozen=True)
class Breakpoint:
    """An orientation where hull edge(s) lie flush on palm(s).

    ``edges`` maps a palm to the hull edge (i, j), counter-clockwise, flush on it; two entries
    make a double-flush breakpoint.
    """

    theta: float
    edges: tuple[tuple[Palm, tuple[int, int]], ...]

    def edge_on(self, palm: Palm) -> tuple[int, int] | None:
        for p, e in self.edges:
            if p == palm:
                return e
        return None


@dataclass(frozen=True)
class Piece:
    """An interval [start, start + length) of theta with fixed support vertices.

    The centre-of-mass height is ``alpha cos(theta) + beta sin(theta)`` on the piece.
    """

    start: float
    length: float
    support: tuple[int, int]  # vertex index on L, on R (the part file's numbering)
    alpha: float
    beta: float

    @property
    def end(self) -> float:
        return self.start + self.length

    def height(self, theta: float) -> float:
        return self.alpha * math.cos(theta) + self.beta * math.sin(theta)

    def slope(self, theta: float) -> float:
        """d(height)/d(theta), metres per radian."""
        return -self.alpha * math.sin(theta) + self.beta * math.cos(theta)

    def contains(self, theta: float) -> bool:
        return wrap(theta - self.start) < self.length


#: Breakpoint(...) and Piece(...) without the frozen dataclasses' per-field __setattr__
_breakpoint, _piece = fast_constructor(Breakpoint), fast_constructor(Piece)


class PartGeometry:
    """What a potential curve needs of a part that does not depend on the palm configuration
    (computed once per part by :func:`part_geometry`): the hull edges (counter-clockwise) and
    their outward normals' angles, the breakpoint entries (entry 2e: edge e flush on the left
    palm, 2e + 1: on the right one) and their state labels, the vertices as rows and as floats.

    >>> from palmopt.parts import default_part
    >>> geo = PartGeometry(default_part())
    >>> geo.edges[:2], geo.labels[:3], geo.entry_of["R:1-2"]
    ([(0, 1), (1, 2)], ['L:0-1', 'R:0-1', 'L:1-2'], 3)
    """

    __slots__ = ("edges", "entries", "firsts", "singles", "outward", "rows", "hull_points", "com", "min_edge", "diameter",
                 "labels", "entry_of", "vx", "vy", "hx", "hy", "hull", "reach", "_wanted")

    def __init__(self, part: Part) -> None:
        pts = part.vertices
        self.edges = part.hull_edges()
        outward = []
        for i, j in self.edges:
            d = pts[j] - pts[i]
            outward.append(math.atan2(-d[0], d[1]))  # (d_y, -d_x) for a counter-clockwise hull
        self.outward = outward
        #: breakpoint entry 2e is edge e on the left palm, 2e + 1 the same edge on the right one
        self.entries = [((palm, edge),) for edge in self.edges for palm in PALMS]
        #: per entry, the vertex that touches its palm after the entry's breakpoint (the edge's first)
        self.firsts = [edge[0] for edge in self.edges for _ in PALMS]
        #: per entry, the breakpoint group of that entry alone
        self.singles = [(e,) for e in range(len(self.entries))]
        #: the state label of each entry ("L:i-j") and the entry of each label
        self.labels = [f"{palm}:{edge[0]}-{edge[1]}" for edge in self.edges for palm in PALMS]
        self.entry_of = {label: e for e, label in enumerate(self.labels)}
        vertices = np.ascontiguousarray(pts, dtype=float)
        #: every vertex and, below them, its quarter turn: ``rows @ n`` gives n . v and n . J v
        self.rows = np.ascontiguousarray(np.concatenate([vertices, perp(vertices)]))
        self.hull_points = np.ascontiguousarray(part.hull_points)
        self.com = (float(part.center_of_mass[0]), float(part.center_of_mass[1]))
        self.min_edge = min(math.hypot(*(pts[j] - pts[i])) for i, j in self.edges)
        self.diameter = part.diameter
        #: the same numbers as Python floats (vertices by file index, hull corners in hull order)
        self.vx, self.vy = vertices[:, 0].tolist(), vertices[:, 1].tolist()
        self.hx, self.hy = self.hull_points[:, 0].tolist(), self.hull_points[:, 1].tolist()
        self.hull = [int(k) for k in part.hull]
        #: the largest |x| + |y| of a vertex (a scale for rounding-error bounds)
        self.reach = max(abs(x) + abs(y) for x, y in zip(self.vx, self.vy))
        self._wanted: dict[frozenset[str], frozenset[int]] = {}

    def wanted(self, identities: frozenset[str]) -> frozenset[int]:
        """The breakpoint entries whose state label is one of ``identities``."""
        try:
            return self._wanted[identities]
        except KeyError:
            found = self._wanted[identities] = frozenset(self.entry_of[x] for x in identities if x in self.entry_of)
            return found


_GEOMETRY: "weakref.WeakKeyDictionary[Part, PartGeometry]" = weakref.WeakKeyDictionary()


def part_geometry(part: Part) -> PartGeometry:
    """The part's :class:`PartGeometry`, computed once per part object (kept while it lives).

    >>> from palmopt.parts import default_part
    >>> house = default_part()
    >>> part_geometry(house) is part_geometry(house), sorted(part_geometry(house).wanted(frozenset({"L:1-2", "R:0-1"})))
    (True, [1, 2])
    """
    try:
        return _GEOMETRY[part]
    except KeyError:
        geometry = _GEOMETRY[part] = PartGeometry(part)
        return geometry


def into_angle(phi: float, right: bool) -> float:
    """The angle of a palm's inward normal reversed (``-n``), for the palm at angle ``phi``
    (radians; the right palm if ``right``): a hull edge whose outward normal has angle ``a`` lies
    flush on that palm at orientation ``wrap(into - a)`` (:func:`entry_theta`).

    >>> round(math.degrees(into_angle(math.radians(30), False)), 9)   # the left palm's normal points at 60 deg
    -120.0
    """
    return math.atan2(-math.cos(phi), math.sin(phi) if right else -math.sin(phi))


def entry_theta(geo: PartGeometry, entry: int, phi_left: float, phi_right: float) -> float:
    """The orientation in [0, 2 pi) of breakpoint entry ``entry`` (hull edge ``entry // 2`` on the
    left palm if ``entry`` is even, on the right one if odd) at palm angles ``phi_left``,
    ``phi_right``: the same float as that entry's theta in :func:`breakpoint_entries`.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> house, config = default_part(), Device().configuration(30, 50)
    >>> theta = entry_theta(part_geometry(house), part_geometry(house).entry_of["L:1-2"], config.phi_left, config.phi_right)
    >>> round(math.degrees(theta), 9), theta in [b.theta for b in PotentialCurve(house, config).breakpoints]
    (240.0, True)
    """
    into = into_angle(phi_right, True) if entry & 1 else into_angle(phi_left, False)
    w = math.fmod(into - geo.outward[entry >> 1], TWO_PI)  # wrap(), inlined
    return w + TWO_PI if w < 0 else (0.0 if w >= TWO_PI else w)


def breakpoint_entries(geo: PartGeometry, phi_left: float, phi_right: float) -> tuple[list[float], list[tuple[int, ...]]]:
    """The breakpoints of the curve at palm angles ``phi_left``, ``phi_right`` (radians): their
    thetas in [0, 2 pi), sorted, and per breakpoint the entries flush there (entry 2e is hull edge e
    on the left palm, 2e + 1 on the right one; two entries make a double flush, in sorted order of
    theta). The one computation behind :attr:`PotentialCurve.breakpoints` and the probes of
    :mod:`palmopt.states`, in plain floats; each entry's theta is :func:`entry_theta`'s (inlined).
    """
    into_l, into_r = into_angle(phi_left, False), into_angle(phi_right, True)
    fmod = math.fmod
    thetas: list[float] = []
    append = thetas.append
    for outward in geo.outward:  # entry 2e: edge e on L, 2e + 1: on R (wrap() inlined)
        w = fmod(into_l - outward, TWO_PI)
        append(w + TWO_PI if w < 0 else (0.0 if w >= TWO_PI else w))
        w = fmod(into_r - outward, TWO_PI)
        append(w + TWO_PI if w < 0 else (0.0 if w >= TWO_PI else w))
    order = sorted(range(len(thetas)), key=thetas.__getitem__)  # stable, as list.sort
    singles = geo.singles
    merged_t: list[float] = []
    merged_e: list[tuple[int, ...]] = []
    last_t = -math.inf
    for idx in order:
        theta = thetas[idx]
        if theta - last_t < COINCIDENT_BREAKPOINTS_RAD:  # sorted: |theta - last_t| = theta - last_t
            last = merged_e[-1]
            # another palm's entry: a double flush (a group of two holds both palms' already)
            if len(last) == 1 and (last[0] ^ idx) & 1:
                merged_e[-1] = last + (idx,)
                continue
        merged_t.append(theta)
        merged_e.append(singles[idx])
        last_t = theta
    if len(merged_t) > 1 and TWO_PI - merged_t[-1] + merged_t[0] < COINCIDENT_BREAKPOINTS_RAD:
        last_theta, last = merged_t.pop(), merged_e.pop()
        if all((e ^ last[0]) & 1 for e in merged_e[0]):
            merged_e[0] = merged_e[0] + last
        else:  # pragma: no cover - two edges of one palm cannot be flush at once
            merged_t.append(last_theta)
            merged_e.append(last)
    return merged_t, merged_e


class CurveStructure:
    """The discrete part of :class:`PotentialCurve` at palm angles ``phi_left``, ``phi_right``
    (radians), in plain floats: the breakpoints' thetas and entries
    (:func:`breakpoint_entries`, as :attr:`PotentialCurve.breakpoints`), each piece's length and
    support vertices (L, R) as found from the breakpoints (after the breakpoint of edge (i, j) on a
    palm, vertex i touches it), the shortest piece, and whether the curve is degenerate (pieces too
    short for that: the curve takes the supports from the heights at the pieces' midpoints
    instead). :class:`PotentialCurve` is built on it (:attr:`PotentialCurve.structure`);
    :mod:`palmopt.states`' probes read it without building the curve."""

    __slots__ = ("phi_left", "phi_right", "thetas", "groups", "supports", "lengths", "shortest", "degenerate", "plain",
                 "position")

    def __init__(self, geo: PartGeometry, phi_left: float, phi_right: float) -> None:
        self.phi_left, self.phi_right = phi_left, phi_right
        self.thetas, self.groups = thetas, groups = breakpoint_entries(geo, phi_left, phi_right)
        firsts = geo.firsts
        cur: dict[int, int] = {}
        for group in reversed(groups):  # the support at 0: the one left by each palm's last breakpoint
            for e in group:
                cur.setdefault(e & 1, firsts[e])
            if len(cur) == 2:
                break
        i, j = cur.get(0, -1), cur.get(1, -1)
        supports = []
        lengths = []
        nexts = thetas[1:]
        nexts.append(thetas[0])
        for group, start, nxt in zip(groups, thetas, nexts):
            for e in group:
                if e & 1:
                    j = firsts[e]
                else:
                    i = firsts[e]
            supports.append((i, j))
            length = (nxt - start) % TWO_PI
            lengths.append(length if length != 0.0 else TWO_PI)  # 0: a single breakpoint (not a polygon's)
        shortest = min(lengths)
        self.supports, self.lengths, self.shortest = supports, lengths, shortest
        self.degenerate = not (len(cur) == 2 and shortest > _SHORT_PIECE_RAD
                               and shortest * geo.min_edge > _SHORT_PIECE_EDGE * geo.diameter)
        #: whether no two entries share a breakpoint (no double flush)
        self.plain = len(thetas) == len(geo.entries)
        self.position: dict[int, int] | None = None  # the breakpoint of each entry, for a plain curve (on demand)

    def positions(self) -> dict[int, int]:
        """The breakpoint of each entry of a plain curve."""
        if self.position is None:
            self.position = {group[0]: k for k, group in enumerate(self.groups)}
        return self.position


def _inverse_second_row(n: FloatArray) -> tuple[float, float]:
    """Row 1 of ``inv(n)`` for a 2x2 matrix, in the operations of LAPACK's ``getrf``/``getrs``
    (partial pivoting, division by a pivot as multiplication by its reciprocal), so the result is
    the same as ``np.linalg.inv(n)[1]``.

    >>> n = np.array([[0.6, 0.8], [-0.28, 0.96]])
    >>> np.allclose(_inverse_second_row(n), np.linalg.inv(n)[1], rtol=1e-15, atol=0)
    True
    """
    (a, b), (c, d) = n.tolist()
    return inverse_second_row(a, b, c, d)


def inverse_second_row(a: float, b: float, c: float, d: float) -> tuple[float, float]:
    """:func:`_inverse_second_row` of the matrix ``[[a, b], [c, d]]`` given as floats."""
    if abs(a) >= abs(c):  # the first row is the pivot
        low = c * (1.0 / a)
        inv_u = 1.0 / (d - low * b)
        return (-low) * inv_u, inv_u
    low = a * (1.0 / c)
    inv_u = 1.0 / (b - low * d)
    return inv_u, (-low) * inv_u


class PotentialCurve:
    """U(theta) of one part at one palm configuration, as exact pieces.

    Parameters
    ----------
    part, config
        The part and the palm configuration (opening in (0, 180) degrees).

    Attributes
    ----------
    breakpoints : list of Breakpoint
        Sorted by theta in [0, 2 pi).
    pieces : list of Piece
        ``pieces[k]`` starts at ``breakpoints[k]``.
    structure : CurveStructure
        The breakpoints' entries and the pieces' supports in plain floats, which both are built
        from (a degenerate curve's supports: from the pieces' midpoints).
    geometry : PartGeometry
        The part's :func:`part_geometry`.

    Examples
    --------
    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> curve = PotentialCurve(default_part(), Device().configuration(30, 55))
    >>> len(curve.breakpoints), len(curve.pieces)
    (10, 10)
    >>> piece = curve.piece_at(1.0)
    >>> abs(piece.height(1.0) - float(com_world(curve.part, curve.config, 1.0)[1])) < 1e-15
    True
    """

    def __init__(self, part: Part, config: Configuration) -> None:
        opening = config.opening_deg
        if not 0.0 < opening < 180.0:
            raise MechanicsError(f"no wedged pose: the opening must be in (0, 180) deg, got {opening:g}")
        self.part = part
        self.config = config
        self.geometry = part_geometry(part)
        s_l, c_l, s_r, c_r = math.sin(config.phi_left), math.cos(config.phi_left), math.sin(config.phi_right), math.cos(config.phi_right)
        self._n = np.array([[s_l, c_l], [-s_r, c_r]])  # the palm normals as rows (Configuration.palm_normal)
        #: the breakpoints' entries and the pieces' supports, in plain floats
        self.structure = CurveStructure(self.geometry, config.phi_left, config.phi_right)
        self.breakpoints = self._breakpoints()
        self.pieces = self._pieces()

    # construction -----------------------------------------------------------------------------
    def _breakpoints(self) -> list[Breakpoint]:
        entries = self.geometry.entries
        out = []
        structure = self.structure
        for t, group in zip(structure.thetas, structure.groups):
            # Breakpoint(t, edges), sorted by palm when two
            out.append(_breakpoint(t, entries[group[0]] if len(group) == 1 else tuple(sorted(entries[e][0] for e in group))))
        return out

    def support_vertex(self, palm: Palm, theta: float) -> int:
        """Hull vertex (file index) touching ``palm`` at ``theta`` (the first in hull order on a tie:
        :func:`support_vertex`)."""
        return support_vertex(self.part, self.config, palm, theta)

    def _support_at_midpoints(self, starts: list[float]) -> tuple[list[int], list[int]]:
        """Support vertices (L, R) per piece from the hull's heights at each piece's midpoint."""
        start = np.array(starts)
        lengths = (np.roll(start, -1) - start) % TWO_PI
        lengths[lengths == 0.0] = TWO_PI  # a single breakpoint (cannot happen for a polygon)
        mids = start + 0.5 * lengths
        hull, pts = self.part.hull, self.part.hull_points
        cos_m, sin_m = np.cos(mids), np.sin(mids)
        support = []
        for row in self._n:  # n . R(theta) v = cos (n . v) + sin (n . J v), per piece and vertex
            heights = np.outer(cos_m, pts @ row) + np.outer(sin_m, perp(pts) @ row)
            support.append(hull[np.argmin(heights, axis=1)].tolist())
        return support[0], support[1]

    def _pieces(self) -> list[Piece]:
        """The pieces between consecutive breakpoints, with the supports and lengths of
        :attr:`structure`.

        The support vertices follow from the breakpoints: after the breakpoint of edge (i, j) on a
        palm, vertex i touches it (n . R(theta) (v_j - v_i) grows through zero there). Where a
        piece is too short for the heights at its midpoint to tell the vertices apart reliably, the
        heights at the midpoints decide instead, as a sampled check would.
        """
        structure = self.structure
        geo = self.geometry
        n = self._n
        rows = geo.rows
        count_v = len(rows) // 2
        on_l, on_r = (rows @ n[0]).tolist(), (rows @ n[1]).tolist()  # n . v, then n . J v, per vertex
        m0, m1 = _inverse_second_row(n)  # only the height of t is needed
        c0, c1 = geo.com
        starts = structure.thetas
        supports = structure.supports
        if structure.degenerate:  # the midpoints decide
            supports = list(zip(*self._support_at_midpoints(starts)))
        pieces = []
        for start, length, support in zip(starts, structure.lengths, supports):
            i, j = support
            pieces.append(_piece(start, length, support, c1 - (m0 * on_l[i] + m1 * on_r[j]),
                                 c0 - (m0 * on_l[count_v + i] + m1 * on_r[count_v + j])))
        return pieces

    # evaluation -------------------------------------------------------------------------------
    def piece_at(self, theta: float, side: int = +1) -> Piece:
        """The piece containing ``theta``; at a breakpoint, the one after (side=+1) or before (-1)."""
        th = wrap(theta)
        starts, pieces = self.structure.thetas, self.pieces
        near = 10.0 * _PIECE_END_RAD  # every breakpoint within 1e-15 of th is in this window
        lo, hi = bisect.bisect_left(starts, th - near), bisect.bisect_right(starts, th + near)
        candidates = list(range(lo, hi))
        if th < near:
            candidates += range(bisect.bisect_left(starts, TWO_PI - near), len(starts))
        elif th > TWO_PI - near:
            candidates = list(range(bisect.bisect_right(starts, near))) + candidates
        for k in sorted(set(candidates)):  # the lowest index first, as a scan would find them
            if abs(wrap(th - starts[k] + math.pi) - math.pi) < 1e-15:
                return pieces[k] if side > 0 else pieces[k - 1]
        piece = pieces[bisect.bisect_right(starts, th) - 1]
        if _PIECE_END_RAD < wrap(th - piece.start) < piece.length - _PIECE_END_RAD:
            return piece
        for p in pieces:  # within rounding of a piece's end: the first piece that contains it
            if p.contains(th):
                return p
        return pieces[-1]  # pragma: no cover - rounding at 2 pi

    def height(self, theta: float) -> float:
        """Centre-of-mass height of the wedged part at ``theta`` (metres), from the pieces."""
        return self.piece_at(theta).height(theta)

    def energy(self, theta: float) -> float:
        """U(theta), joules, from the pieces."""
        return self.part.mass * GRAVITY * self.height(theta)

    def slopes_at_breakpoint(self, k: int) -> tuple[float, float]:
        """d(height)/d(theta) just before and just after breakpoint ``k`` (metres per radian)."""
        theta = self.breakpoints[k].theta
        return self.pieces[k - 1].slope(theta), self.pieces[k].slope(theta)

    def pose(self, theta: float, rot: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        """(t, com) of the wedged part at ``theta``: translation and world centre of mass (``rot``:
        ``rotation(theta)`` if the caller has it)."""
        if rot is None:
            rot = rotation(theta)
        t = _wedged_translation(self.geometry.hull_points, self._n, theta, rot)
        return t, t + rot @ self.part.center_of_mass

    def sample(self, count: int) -> Iterator[tuple[float, float]]:
        """(theta, height) on an even grid of ``count`` orientations, from the direct pose solve."""
        for theta in np.linspace(0.0, TWO_PI, count, endpoint=False):
            yield float(theta), float(com_world(self.part, self.config, float(theta))[1])
