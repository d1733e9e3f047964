"""Where a state goes along a straight palm motion, read off the region map.

A state persists while the configuration stays inside its region; where the motion leaves the
region it crosses a boundary piece, whose label says what follows. :func:`walk` chains these
crossings along one straight segment of the (phi_L, phi_R) plane. It is the fast, geometric
counterpart of :func:`palmopt.continuation.follow` (which tracks U itself); the tests check that
the two agree.

How: each region's boundary chords are kept once as arrays (:class:`_Boundary`); a motion is
tested against all of them with a few vectorised operations (which side of the motion's line
each chord end lies on), and the few chords it may meet are intersected exactly as GEOS does
it (the same orientation tests, the same endpoint rules, the intersection point rounded from
exact arithmetic), so the answers are those of the shapely implementation kept as
:func:`_walk_reference`, at a fraction of the cost (``benchmarks/walk_speed.py`` checks both).

>>> from palmopt.parts import default_part
>>> from palmopt.device import Device
>>> from palmopt.regions import regions
>>> m = regions(default_part(), Device())
>>> w = walk(m, "L:1-2", (20.0, 40.0), (80.0, 40.0))
>>> w.outcome, [(c.to_label, round(c.at[0], 3)) for c in w.crossings]   # tips over onto the roof
('resting', [('R:3-4', 67.162)])
"""

from __future__ import annotations

import math
import weakref
from bisect import bisect_left, bisect_right
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Literal, Sequence

import numpy as np
import shapely

from .regions import BoundaryPiece, Region

WalkOutcome = Literal["resting", "left the palms", "uncertain", "joint limit"]
#: How far past a crossing the walk continues in the next region, degrees.
STEP_PAST_DEG = 1e-7
MAX_CROSSINGS = 64
#: Chords closer than this (degrees) to a crossed chord are looked at when naming the piece crossed.
_NEIGHBOUR_DEG = 1e-6


@dataclass(frozen=True)
class Crossing:
    """One boundary crossing along a walk.

    ``at`` is the configuration (degrees) where the motion leaves the region of ``from_label``;
    ``piece`` is the boundary piece crossed; ``piece_clearance_deg`` the distance from ``at`` to
    the nearest end of that piece (how far a shifted motion may slide along the boundary and still
    cross the same piece); ``fraction`` the position along the segment.
    """

    from_label: str
    to_label: str | None
    at: tuple[float, float]
    fraction: float
    piece: BoundaryPiece
    piece_clearance_deg: float


@dataclass
class Walk:
    """The result of :func:`walk`: crossings in order and the state at the end."""

    start_label: str
    crossings: list[Crossing] = field(default_factory=list)
    final_label: str | None = None
    outcome: WalkOutcome = "resting"
    reason: str = ""


# --- exact segment geometry, as GEOS computes it ------------------------------------------------
# The reference implementation takes crossings from GEOS (shapely.intersection, distance,
# line_locate_point); these functions give the same numbers without building geometries.


def _sign(x: float) -> int:
    return (x > 0.0) - (x < 0.0)


def _orientation(p1x: float, p1y: float, p2x: float, p2y: float, qx: float, qy: float) -> int:
    """Side of q relative to the directed line p1 -> p2: 1 left, -1 right, 0 on it.

    GEOS's ``CGAlgorithmsDD::orientationIndex``: its floating-point filter decides whenever the
    determinant is safely away from zero; otherwise the determinant is evaluated exactly.

    >>> _orientation(0.0, 0.0, 1.0, 0.0, 0.5, 1e-300), _orientation(0.0, 0.0, 3.0, 3.0, 0.1, 0.1)
    (1, 0)
    """
    detleft = (p1x - qx) * (p2y - qy)
    detright = (p1y - qy) * (p2x - qx)
    det = detleft - detright
    if detleft > 0.0:
        if detright <= 0.0:
            return _sign(det)
        detsum = detleft + detright
    elif detleft < 0.0:
        if detright >= 0.0:
            return _sign(det)
        detsum = -detleft - detright
    else:
        return _sign(det)
    errbound = 1e-15 * detsum
    if det >= errbound or -det >= errbound:
        return _sign(det)
    F = Fraction
    exact = (F(p2x) - F(p1x)) * (F(qy) - F(p2y)) - (F(p2y) - F(p1y)) * (F(qx) - F(p2x))
    return (exact > 0) - (exact < 0)


def _homogeneous(x1: float, y1: float, x2: float, y2: float) -> tuple[int, int, int, int]:
    """The line through two points in exact homogeneous coordinates: integers (lx, ly, lw, k) with
    lx = (y1 - y2) 2^k, ly = (x2 - x1) 2^k, lw = (x1 y2 - x2 y1) 2^2k (every double is an integer
    times a power of two)."""
    if x1.is_integer() and y1.is_integer() and x2.is_integer() and y2.is_integer():  # k = 0 (grid motions)
        a, b, c, d = int(x1), int(y1), int(x2), int(y2)
        return b - d, c - a, a * d - c * b, 0
    ratios = [v.as_integer_ratio() for v in (x1, y1, x2, y2)]
    k = max(den.bit_length() for _, den in ratios) - 1
    a, b, c, d = [num << (k - den.bit_length() + 1) for num, den in ratios]
    return b - d, c - a, a * d - c * b, k


def _meet(p: tuple[int, int, int, int], q: tuple[int, int, int, int]) -> tuple[float, float] | None:
    """Where two lines from :func:`_homogeneous` meet, correctly rounded to doubles; None if parallel."""
    px, py, pw, kp = p
    qx, qy, qw, kq = q
    if kp < kq:
        s = kq - kp
        px, py, pw, kp = px << s, py << s, pw << (2 * s), kq
    elif kq < kp:
        s = kp - kq
        qx, qy, qw = qx << s, qy << s, qw << (2 * s)
    w = px * qy - qx * py
    if w == 0:
        return None
    scale = w << kp
    return (py * qw - qy * pw) / scale, (qx * pw - px * qw) / scale


def _line_intersection(p1x: float, p1y: float, p2x: float, p2y: float,
                       q1x: float, q1y: float, q2x: float, q2y: float) -> tuple[float, float] | None:
    """The intersection of the lines p1 p2 and q1 q2, exact and then rounded to doubles; None if parallel.

    GEOS computes it in double-double arithmetic (``CGAlgorithmsDD::intersection``), whose value
    rounds to these same doubles but where the lines are within about 1e-9 rad of parallel (then
    the two may differ in the last bit); here the homogeneous-coordinate formula is evaluated in
    integers and divided once, correctly rounded (Python's int division is).

    >>> _line_intersection(0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.0)
    (0.5, 0.5)
    """
    return _meet(_homogeneous(p1x, p1y, p2x, p2y), _homogeneous(q1x, q1y, q2x, q2y))


def _point_distance(px: float, py: float, qx: float, qy: float) -> float:
    dx, dy = px - qx, py - qy
    return math.sqrt(dx * dx + dy * dy)


def _point_segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from p to the segment a b, with GEOS's formula (``Distance::pointToSegment``).

    >>> _point_segment_distance(1.0, 1.0, 0.0, 0.0, 2.0, 0.0)
    1.0
    """
    if ax == bx and ay == by:
        return _point_distance(px, py, ax, ay)
    len2 = (bx - ax) * (bx - ax) + (by - ay) * (by - ay)
    r = ((px - ax) * (bx - ax) + (py - ay) * (by - ay)) / len2
    if r <= 0.0:
        return _point_distance(px, py, ax, ay)
    if r >= 1.0:
        return _point_distance(px, py, bx, by)
    s = ((ay - py) * (bx - ax) - (ax - px) * (by - ay)) / len2
    return abs(s) * math.sqrt(len2)


def _segment_distances(px: np.ndarray, py: np.ndarray, ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    """:func:`_point_segment_distance` elementwise (the same arithmetic, so the same doubles).

    >>> _segment_distances(np.array([1.0, 3.0]), np.array([1.0, 0.0]), np.zeros(2), np.zeros(2), np.array([2.0, 2.0]), np.zeros(2)).tolist()
    [1.0, 1.0]
    """
    ux, uy = bx - ax, by - ay
    len2 = ux * ux + uy * uy
    point = (ax == bx) & (ay == by)
    safe = np.where(point, 1.0, len2)
    r = ((px - ax) * ux + (py - ay) * uy) / safe
    s = ((ay - py) * ux - (ax - px) * uy) / safe
    dax, day, dbx, dby = px - ax, py - ay, px - bx, py - by
    to_a, to_b = np.sqrt(dax * dax + day * day), np.sqrt(dbx * dbx + dby * dby)
    return np.where(point | (r <= 0.0), to_a, np.where(r >= 1.0, to_b, np.abs(s) * np.sqrt(len2)))


def _orientations(p1x: np.ndarray, p1y: np.ndarray, p2x: np.ndarray, p2y: np.ndarray,
                  qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
    """:func:`_orientation` elementwise: its floating-point filter on arrays, the exact test for
    the few it cannot decide.

    >>> _orientations(np.array([0.0, 0.0]), np.zeros(2), np.array([1.0, 3.0]), np.array([0.0, 3.0]),
    ...               np.array([0.5, 0.1]), np.array([1e-300, 0.1])).tolist()
    [1, 0]
    """
    detleft = (p1x - qx) * (p2y - qy)
    detright = (p1y - qy) * (p2x - qx)
    det = detleft - detright
    side = np.sign(det).astype(np.intp)
    pos = (detleft > 0.0) & (detright > 0.0)
    neg = (detleft < 0.0) & (detright < 0.0)
    errbound = 1e-15 * np.where(pos, detleft + detright, -detleft - detright)
    for k in np.nonzero((pos | neg) & ~((det >= errbound) | (-det >= errbound)))[0].tolist():
        side[k] = _orientation(float(p1x[k]), float(p1y[k]), float(p2x[k]), float(p2y[k]), float(qx[k]), float(qy[k]))
    return side


def _in_envelope(p1x: float, p1y: float, p2x: float, p2y: float, qx: float, qy: float) -> bool:
    """Whether q lies in the bounding box of p1 and p2."""
    return (p1x <= qx <= p2x or p2x <= qx <= p1x) and (p1y <= qy <= p2y or p2y <= qy <= p1y)


def _nearest_endpoint(p1x: float, p1y: float, p2x: float, p2y: float,
                      q1x: float, q1y: float, q2x: float, q2y: float) -> tuple[float, float]:
    """GEOS's fallback for an ill-conditioned intersection: the endpoint nearest the other segment."""
    best, nearest = _point_segment_distance(p1x, p1y, q1x, q1y, q2x, q2y), (p1x, p1y)
    for dist, pt in ((_point_segment_distance(p2x, p2y, q1x, q1y, q2x, q2y), (p2x, p2y)),
                     (_point_segment_distance(q1x, q1y, p1x, p1y, p2x, p2y), (q1x, q1y)),
                     (_point_segment_distance(q2x, q2y, p1x, p1y, p2x, p2y), (q2x, q2y))):
        if dist < best:
            best, nearest = dist, pt
    return nearest


def _segment_points(p1x: float, p1y: float, p2x: float, p2y: float,
                    q1x: float, q1y: float, q2x: float, q2y: float) -> list[tuple[float, float]]:
    """The coordinates of the intersection of segments p and q (none, a point, or an overlap's two ends).

    The points ``shapely.intersection`` gives (GEOS's ``LineIntersector``): an endpoint lying on
    the other segment is returned exactly, a proper crossing as the rounded exact intersection.

    >>> _segment_points(0.0, 0.0, 2.0, 2.0, 0.0, 2.0, 2.0, 0.0)
    [(1.0, 1.0)]
    >>> _segment_points(0.0, 0.0, 2.0, 0.0, 1.0, 0.0, 3.0, 0.0)   # collinear: the overlap's ends
    [(1.0, 0.0), (2.0, 0.0)]
    """
    if (min(p1x, p2x) > max(q1x, q2x) or max(p1x, p2x) < min(q1x, q2x)
            or min(p1y, p2y) > max(q1y, q2y) or max(p1y, p2y) < min(q1y, q2y)):
        return []
    pq1 = _orientation(p1x, p1y, p2x, p2y, q1x, q1y)
    pq2 = _orientation(p1x, p1y, p2x, p2y, q2x, q2y)
    if (pq1 > 0 and pq2 > 0) or (pq1 < 0 and pq2 < 0):
        return []
    qp1 = _orientation(q1x, q1y, q2x, q2y, p1x, p1y)
    qp2 = _orientation(q1x, q1y, q2x, q2y, p2x, p2y)
    if (qp1 > 0 and qp2 > 0) or (qp1 < 0 and qp2 < 0):
        return []
    if pq1 == 0 and pq2 == 0 and qp1 == 0 and qp2 == 0:
        q1_in_p = _in_envelope(p1x, p1y, p2x, p2y, q1x, q1y)
        q2_in_p = _in_envelope(p1x, p1y, p2x, p2y, q2x, q2y)
        p1_in_q = _in_envelope(q1x, q1y, q2x, q2y, p1x, p1y)
        p2_in_q = _in_envelope(q1x, q1y, q2x, q2y, p2x, p2y)
        for first, second, ends in ((q1_in_p, q2_in_p, ((q1x, q1y), (q2x, q2y))), (p1_in_q, p2_in_q, ((p1x, p1y), (p2x, p2y))),
                                    (q1_in_p, p1_in_q, ((q1x, q1y), (p1x, p1y))), (q1_in_p, p2_in_q, ((q1x, q1y), (p2x, p2y))),
                                    (q2_in_p, p1_in_q, ((q2x, q2y), (p1x, p1y))), (q2_in_p, p2_in_q, ((q2x, q2y), (p2x, p2y)))):
            if first and second:
                return [ends[0]] if ends[0] == ends[1] else sorted(ends)
        return []
    if pq1 == 0 or pq2 == 0 or qp1 == 0 or qp2 == 0:
        if (p1x == q1x and p1y == q1y) or (p1x == q2x and p1y == q2y):
            return [(p1x, p1y)]
        if (p2x == q1x and p2y == q1y) or (p2x == q2x and p2y == q2y):
            return [(p2x, p2y)]
        if pq1 == 0:
            return [(q1x, q1y)]
        if pq2 == 0:
            return [(q2x, q2y)]
        return [(p1x, p1y)] if qp1 == 0 else [(p2x, p2y)]
    point = _line_intersection(p1x, p1y, p2x, p2y, q1x, q1y, q2x, q2y)
    if point is None or not (_in_envelope(p1x, p1y, p2x, p2y, *point) and _in_envelope(q1x, q1y, q2x, q2y, *point)):
        point = _nearest_endpoint(p1x, p1y, p2x, p2y, q1x, q1y, q2x, q2y)
    return [point]


def _locate(coords: Sequence[Sequence[float]], px: float, py: float) -> float:
    """Distance along a polyline to the point on it nearest p (``shapely.line_locate_point``)."""
    best, measure, start = math.inf, -1.0, 0.0
    for (ax, ay), (bx, by) in zip(coords[:-1], coords[1:]):
        dist = _point_segment_distance(px, py, ax, ay, bx, by)
        length = _point_distance(ax, ay, bx, by)
        if dist < best:
            best, measure = dist, _measure(start, length, _projection_factor(px, py, ax, ay, bx, by))
        start += length
    return measure


def _projection_factor(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Where p projects on the line a b, 0 at a and 1 at b (GEOS's ``LineSegment::projectionFactor``)."""
    if px == ax and py == ay:
        return 0.0
    if px == bx and py == by:
        return 1.0
    dx, dy = bx - ax, by - ay
    len2 = dx * dx + dy * dy
    return ((px - ax) * dx + (py - ay) * dy) / len2 if len2 > 0.0 else math.nan


def _measure(start: float, length: float, r: float) -> float:
    """Length along a polyline to the point nearest p on a chord starting at ``start`` (GEOS's
    ``LengthIndexOfPoint::segmentNearestMeasure``; r the projection factor)."""
    if r <= 0.0:
        return start
    return start + r * length if r <= 1.0 else start + length


# --- a region's boundary as arrays ---------------------------------------------------------------

#: A crossing point farther than this from every other chord decides inside/outside by its side of
#: the chord crossed (the walk looks STEP_PAST_DEG beyond a crossing), degrees.
_CLEAR_DEG = 4.0 * STEP_PAST_DEG
#: Start points whose containment each region remembers (the memo is emptied when it grows past this).
_MEMO_POINTS = 20000
#: Chords per block in :meth:`_Boundary.hits_many` (a motion is tested against blocks' boxes first).
_BLOCK = 16
#: Padding of a block's box for its side-of-the-line test, degrees (far more than its rounding error).
_BLOCK_PAD_DEG = 1e-9
#: Runs in one region from which :func:`_step` tests them all with arrays (:meth:`_Boundary.hits_many`).
_VECTOR_MIN = 8


class _Hits:
    """Where many runs meet a region's chords (:meth:`_Boundary.hits_many`): the runs' starts,
    directions and lengths, the runs only GEOS can step (``bad``), and per point met its run,
    fraction, chord, coordinates and whether it is a proper crossing."""

    __slots__ = ("a0", "a1", "d0", "d1", "length", "bad", "run", "f", "chord", "x", "y", "proper")

    def __init__(self, a0: np.ndarray, a1: np.ndarray, d0: np.ndarray, d1: np.ndarray, length: np.ndarray) -> None:
        self.a0, self.a1, self.d0, self.d1, self.length = a0, a1, d0, d1, length
        self.bad: list[int] = []
        self.run = self.chord = np.empty(0, dtype=np.intp)
        self.f = self.x = self.y = np.empty(0)
        self.proper = np.empty(0, dtype=bool)


class _Boundary:
    """A region's boundary pieces as arrays of chords, for :func:`walk` (built once per region).

    Vertices of all pieces are stacked in ``xy`` (piece by piece, in each piece's own order, a
    row of NaN after each piece), so chord ``j`` runs from row ``j`` to row ``j + 1`` and the NaN
    rows make the chords between pieces vanish from every comparison. Per chord: its piece, its
    position in the piece, the piece's length up to it (for the clearance), the chords within
    ``_NEIGHBOUR_DEG`` of it (the only ones that can be nearest to a point on it), and how far from
    its ends a crossing must lie for its side of the chord to say whether it is inside the region.
    """

    def __init__(self, region: Region) -> None:
        rows, piece, pos, start, length = [], [], [], [], []
        for k, p in enumerate(region.pieces):
            coords = [tuple(c) for c in np.asarray(p.line.coords, dtype=float)[:, :2].tolist()]
            run = 0.0
            for i, ((ax, ay), (bx, by)) in enumerate(zip(coords[:-1], coords[1:])):
                seg = _point_distance(ax, ay, bx, by)
                piece.append(k), pos.append(i), start.append(run), length.append(seg)
                run += seg
            rows += coords + [(math.nan, math.nan)]
            for _ in range(2):  # the chords to and from the NaN row
                piece.append(-1), pos.append(-1), start.append(0.0), length.append(0.0)
        self.xy = np.array(rows, dtype=float).reshape(-1, 2)
        self.x, self.y = self.xy[:, 0].tolist(), self.xy[:, 1].tolist()
        self.piece, self.pos, self.start, self.length = piece, pos, start, length
        finite = self.xy[np.isfinite(self.xy[:, 0])]
        self.scale = float(np.abs(finite).max()) if len(finite) else 1.0
        lines = np.array([p.line for p in region.pieces] + [None], dtype=object)[:-1]
        self.piece_lengths = [float(v) for v in shapely.length(lines)]
        self.piece_rings = [bool(v) for v in shapely.is_ring(lines)]
        self.lines: list[tuple[int, int, int, int] | None] = [None] * len(piece)
        chords = [j for j in range(len(piece)) if piece[j] >= 0]
        self.neighbours: dict[int, list[int]] = {j: [] for j in chords}
        # a crossing of chord j decides by its side iff its distances from the ends exceed these
        self.side_from = [math.inf] * len(piece)
        self.side_to = [math.inf] * len(piece)
        if chords:
            self._neighbourhoods(region, chords)
        self.exact = self._same_chords(region, chords)
        self.xa, self.ya = self.xy[:, 0].copy(), self.xy[:, 1].copy()
        self.side_from_a, self.side_to_a = np.array(self.side_from), np.array(self.side_to)
        self.piece_a, self.start_a, self.length_a = np.array(piece, dtype=np.intp), np.array(start), np.array(length)
        self.piece_lengths_a, self.piece_rings_a = np.array(self.piece_lengths + [0.0]), np.array(self.piece_rings + [False])
        self.pos_a = np.array(pos, dtype=np.intp)
        # the neighbour lists in one array: chord j's are near_index[near_first[j]:near_first[j + 1]]
        sizes = [len(self.neighbours.get(j, ())) for j in range(len(piece))]
        self.near_first = np.concatenate([[0], np.cumsum(sizes)]).astype(np.intp)
        self.near_index = np.array([c for j in range(len(piece)) for c in self.neighbours.get(j, ())], dtype=np.intp)
        self.prepared = region._prepared
        self.inside_at: dict[tuple[float, float], bool] = {}
        # per axis, the chords sorted by their low end on it, with their end sums and differences
        # [A + B, A - B]: a motion meets only chords whose low end lies in a window of that order
        valid = np.array(chords, dtype=np.intp)
        ends_a, ends_b = self.xy[valid], self.xy[valid + 1]
        low, high = np.minimum(ends_a, ends_b), np.maximum(ends_a, ends_b)
        self.axes: list[tuple[list[float], float, np.ndarray, np.ndarray]] = []
        for axis in (0, 1):
            order = np.argsort(low[:, axis], kind="stable")
            width = float((high[:, axis] - low[:, axis]).max()) if len(valid) else 0.0
            sums_diffs = np.ascontiguousarray(np.concatenate([ends_a + ends_b, ends_a - ends_b], 1)[order])
            self.axes.append((low[order, axis].tolist(), width, sums_diffs, valid[order]))
        # for many motions at once (:meth:`hits_many`): the chords in their own order as arrays, and
        # blocks of _BLOCK consecutive chords (compact: consecutive along a piece) with their boxes
        self.rows = valid
        self.px, self.py = ends_a[:, 0].copy(), ends_a[:, 1].copy()
        self.qx, self.qy = ends_b[:, 0].copy(), ends_b[:, 1].copy()
        self.xlo, self.ylo = low[:, 0].copy(), low[:, 1].copy()
        self.xhi, self.yhi = high[:, 0].copy(), high[:, 1].copy()
        first = np.arange(0, len(valid), _BLOCK)
        self.block_first = first
        self.block_count = np.minimum(_BLOCK, len(valid) - first)
        if len(valid):
            self.block_xlo, self.block_xhi = np.minimum.reduceat(self.xlo, first), np.maximum.reduceat(self.xhi, first)
            self.block_ylo, self.block_yhi = np.minimum.reduceat(self.ylo, first), np.maximum.reduceat(self.yhi, first)
        else:
            self.block_xlo = self.block_xhi = self.block_ylo = self.block_yhi = np.empty(0)
        # centre and half-size, the half-size padded by _BLOCK_PAD_DEG (more than their rounding)
        self.block_cx, self.block_cy = 0.5 * (self.block_xlo + self.block_xhi), 0.5 * (self.block_ylo + self.block_yhi)
        self.block_hw = 0.5 * (self.block_xhi - self.block_xlo) + _BLOCK_PAD_DEG
        self.block_hh = 0.5 * (self.block_yhi - self.block_ylo) + _BLOCK_PAD_DEG

    def _neighbourhoods(self, region: Region, chords: list[int]) -> None:
        x, y = self.x, self.y
        ends = np.stack([self.xy[chords], self.xy[np.add(chords, 1)]], 1)
        lines = shapely.linestrings(ends)
        near = shapely.STRtree(lines).query(lines, predicate="dwithin", distance=_NEIGHBOUR_DEG)
        clear = dict.fromkeys(chords, _NEIGHBOUR_DEG)
        need = {j: [2.0 * STEP_PAST_DEG, 2.0 * STEP_PAST_DEG] for j in chords}  # at an end: how far from it
        gaps = []
        for i, n in zip(near[0].tolist(), near[1].tolist()):
            j, c = chords[i], chords[n]
            self.neighbours[j].append(c)
            if c == j:
                continue
            shared = False
            for end, (ex, ey, ox, oy) in enumerate(((x[j], y[j], x[j + 1], y[j + 1]), (x[j + 1], y[j + 1], x[j], y[j]))):
                for cx, cy, fx, fy in ((x[c], y[c], x[c + 1], y[c + 1]), (x[c + 1], y[c + 1], x[c], y[c])):
                    if (cx, cy) != (ex, ey):
                        continue
                    shared = True
                    # chord c leaves this end of j: a point of j at distance r from the end is
                    # r sin(angle) from c (r if the angle is obtuse)
                    uj, uc = (ox - ex, oy - ey), (fx - cx, fy - cy)
                    nj, nc = math.hypot(*uj), math.hypot(*uc)
                    if nj == 0.0 or nc == 0.0:
                        need[j][end] = math.inf
                        continue
                    cos = (uj[0] * uc[0] + uj[1] * uc[1]) / (nj * nc)
                    sin = abs(uj[0] * uc[1] - uj[1] * uc[0]) / (nj * nc)
                    factor = 1.0 if cos <= 0.0 else sin
                    need[j][end] = max(need[j][end], _CLEAR_DEG / factor if factor > 0.0 else math.inf)
            if not shared:
                gaps.append((i, n))
        if gaps:
            g = np.array(gaps)
            for (i, n), dist in zip(gaps, shapely.distance(lines[g[:, 0]], lines[g[:, 1]]).tolist()):
                clear[chords[i]] = min(clear[chords[i]], dist)
        # check that the region lies on the left of every chord where the test will be used
        ok = [j for j in chords if clear[j] > _CLEAR_DEG and 0.5 * self.length[j] > max(need[j]) + _CLEAR_DEG]
        if not ok:
            return
        ax, ay = self.xy[ok, 0], self.xy[ok, 1]
        bx, by = self.xy[np.add(ok, 1), 0], self.xy[np.add(ok, 1), 1]
        mx, my = 0.5 * (ax + bx), 0.5 * (ay + by)
        norm = np.hypot(bx - ax, by - ay)
        nx, ny = -(by - ay) / norm * STEP_PAST_DEG, (bx - ax) / norm * STEP_PAST_DEG
        left = shapely.contains_xy(region._prepared, mx + nx, my + ny)
        right = shapely.contains_xy(region._prepared, mx - nx, my - ny)
        for j, lft, rgt in zip(ok, left.tolist(), right.tolist()):
            if lft and not rgt:
                self.side_from[j], self.side_to[j] = need[j][0] + STEP_PAST_DEG, need[j][1] + STEP_PAST_DEG

    def _same_chords(self, region: Region, chords: list[int]) -> bool:
        """Whether the pieces' chords are exactly the region geometry's boundary chords (they are
        built from the same rings; if not, :func:`walk` falls back on the reference for this region)."""
        lines, _ = region.segments
        theirs = shapely.get_coordinates(lines).reshape(-1, 4) if len(lines) else np.empty((0, 4))
        mine = np.concatenate([self.xy[chords], self.xy[np.add(chords, 1)]], 1) if chords else np.empty((0, 4))

        def canonical(ends: np.ndarray) -> np.ndarray:
            swap = (ends[:, 0] > ends[:, 2]) | ((ends[:, 0] == ends[:, 2]) & (ends[:, 1] > ends[:, 3]))
            ends = np.where(swap[:, None], ends[:, [2, 3, 0, 1]], ends)
            return ends[np.lexsort(ends.T[::-1])]

        return len(theirs) == len(mine) and bool(np.array_equal(canonical(theirs), canonical(mine)))

    def candidates(self, runs: list[_Run]) -> list[list[int]]:
        """Per run, the chords near its motion's extent with ends on both sides of (or near) its
        line: a superset of the chords the motion meets.

        Chords are taken from a window of the chords sorted along the axis the motions extend
        least on (those whose low end is within the widest chord's width of the motions' range),
        then kept iff min(lo, hi) <= tol and max(lo, hi) >= -tol, with lo, hi the ends' offsets
        n . A - c, n . B - c from the motion's line n . p = c, i.e. iff
        |n . (A + B) - 2 c| <= |n . (A - B)| + 2 tol.
        """
        if len(runs) == 1:
            r = runs[0]
            d0, d1 = r.d0, r.d1
            if abs(d0) <= abs(d1):
                keys, width, sums_diffs, chord = self.axes[0]
                lo, hi = (r.a0, r.b0) if r.a0 <= r.b0 else (r.b0, r.a0)
            else:
                keys, width, sums_diffs, chord = self.axes[1]
                lo, hi = (r.a1, r.b1) if r.a1 <= r.b1 else (r.b1, r.a1)
            i0, i1 = bisect_left(keys, lo - width), bisect_right(keys, hi)
            if i0 >= i1:
                return [[]]
            w = sums_diffs[i0:i1] @ np.array([[d1, 0.0], [-d0, 0.0], [0.0, d1], [0.0, -d0]])
            w[:, 0] -= 2.0 * (r.a0 * d1 - r.a1 * d0)
            np.abs(w, out=w)
            return [chord[i0:i1][w[:, 0] <= w[:, 1] + 4.0 * r.tol].tolist()]
        extent0 = max(abs(r.d0) for r in runs) + max(r.a0 for r in runs) - min(r.a0 for r in runs)
        extent1 = max(abs(r.d1) for r in runs) + max(r.a1 for r in runs) - min(r.a1 for r in runs)
        axis = 0 if extent0 <= extent1 else 1
        keys, width, sums_diffs, chord = self.axes[axis]
        if axis == 0:
            lo = min(min(r.a0, r.b0) for r in runs)
            hi = max(max(r.a0, r.b0) for r in runs)
        else:
            lo = min(min(r.a1, r.b1) for r in runs)
            hi = max(max(r.a1, r.b1) for r in runs)
        i0, i1 = bisect_left(keys, lo - width), bisect_right(keys, hi)
        if i0 >= i1:
            return [[] for _ in runs]
        g = len(runs)
        normal = np.zeros((4, 2 * g))
        normal[0, :g] = normal[2, g:] = [r.d1 for r in runs]
        normal[1, :g] = normal[3, g:] = [-r.d0 for r in runs]
        w = sums_diffs[i0:i1] @ normal  # columns: n . (A + B) per run, then n . (A - B) per run
        w[:, :g] -= [2.0 * (r.a0 * r.d1 - r.a1 * r.d0) for r in runs]
        np.abs(w, out=w)
        keep = w[:, :g] <= w[:, g:] + [4.0 * r.tol for r in runs]
        window = chord[i0:i1]
        if g == 1:
            return [window[keep[:, 0]].tolist()]
        cols, rows = np.nonzero(keep.T)
        bounds = np.searchsorted(cols, np.arange(g + 1)).tolist()
        found = window[rows].tolist()
        return [found[bounds[i]:bounds[i + 1]] for i in range(g)]

    def hits(self, r: _Run, candidates: list[int]) -> list[tuple[float, int, float, float, bool]] | None:
        """(fraction, chord, x, y, proper) of each point after ``r.fraction`` where the motion meets a
        chord (``proper``: a crossing inside both, away from their ends); None if the motion runs
        along a chord (both its ends within rounding of the motion's line) or crosses one at an
        angle below 1e-6 rad: there GEOS may snap vertices together, and only GEOS gives its answer."""
        x, y = self.x, self.y
        a0, a1, b0, b1, d0, d1 = r.a0, r.a1, r.b0, r.b1, r.d0, r.d1
        after, tol, err, big = r.fraction, r.tol, r.err, r.big
        length2 = r.length * r.length
        size = abs(d0) + abs(d1)
        xmin, xmax = (a0, b0) if a0 <= b0 else (b0, a0)
        ymin, ymax = (a1, b1) if a1 <= b1 else (b1, a1)
        found: list[tuple[float, int, float, float, bool]] = []
        for j in candidates:
            px, qx, py, qy = x[j], x[j + 1], y[j], y[j + 1]
            if ((px < xmin and qx < xmin) or (px > xmax and qx > xmax)
                    or (py < ymin and qy < ymin) or (py > ymax and qy > ymax)):
                continue  # envelopes apart: no intersection (GEOS's first test)
            sp = (px - a0) * d1 - (py - a1) * d0
            sq = (qx - a0) * d1 - (qy - a1) * d0
            if not ((sp <= tol or sq <= tol) and (sp >= -tol or sq >= -tol)):
                continue  # both ends beyond tol on one side (the rule hits_many applies too)
            if (sp > tol and sq < -tol) or (sp < -tol and sq > tol):  # the chord's ends strictly straddle the motion's line
                den = sp - sq
                if abs(den) < 1e-6 * size * (abs(qx - px) + abs(qy - py)):
                    return None  # nearly parallel
                u = sp / den
                t = ((px + u * (qx - px) - a0) * d0 + (py + u * (qy - py) - a1) * d1) / length2
                # bound on |t - the exact fraction| (and on the fraction computed from the rounded point)
                slack = 4.0 * ((err * (abs(qx - px) + abs(qy - py)) / abs(den) + 1e-15 * big) * size) / length2 + 1e-15
                if t + slack < 0.0 or t - slack > 1.0 or t + slack < after:
                    continue  # off the motion, or before where the walk is
                if slack < t < 1.0 - slack:  # a proper crossing
                    line = self.lines[j]
                    if line is None:
                        line = self.lines[j] = _homogeneous(px, py, qx, qy)
                    if r.line is None:
                        r.line = _homogeneous(a0, a1, b0, b1)
                    point = _meet(r.line, line)
                    if point is not None and xmin <= point[0] <= xmax and ymin <= point[1] <= ymax and _in_envelope(px, py, qx, qy, *point):
                        ix, iy = point
                        f = ((ix - a0) * d0 + (iy - a1) * d1) / length2
                        if f > after:
                            found.append((f, j, ix, iy, True))
                        continue
            elif -tol <= sp <= tol and -tol <= sq <= tol:
                return None  # along the motion's line
            for ix, iy in _segment_points(a0, a1, b0, b1, px, py, qx, qy):
                f = ((ix - a0) * d0 + (iy - a1) * d1) / length2
                if f > after:
                    found.append((f, j, ix, iy, False))
        return found

    def hits_many(self, runs: list[_Run]) -> _Hits:
        """:meth:`hits` of many runs at once, with arrays over runs x chords; only the exact
        intersection points (and GEOS's rules at chord ends) are left to Python.

        Each run is tested against the blocks' boxes first (the boxes overlap, and the block's box
        reaches within 2 tol of the run's line), then against the chords of those blocks with
        exactly the floating-point expressions of :meth:`hits`, elementwise (so the same
        decisions, bit for bit): envelope, side of each end, straddle, near-parallel, the fraction
        t and its slack.
        """
        g = len(runs)
        a0, a1, b0, b1, length, after = np.array([(r.a0, r.a1, r.b0, r.b1, r.length, r.fraction) for r in runs]).reshape(g, 6).T
        d0, d1 = b0 - a0, b1 - a1
        found = _Hits(a0, a1, d0, d1, length)
        if not len(self.rows):
            return found
        size = np.abs(d0) + np.abs(d1)
        big = np.maximum(np.maximum(np.abs(a0), np.abs(a1)), max(self.scale, 1.0))
        err = 4e-15 * big * size
        tol = 250.0 * err
        xmin, xmax = np.minimum(a0, b0), np.maximum(a0, b0)
        ymin, ymax = np.minimum(a1, b1), np.maximum(a1, b1)
        # runs x blocks: boxes overlap, and the block's box reaches the run's line
        keep = ((self.block_xlo <= xmax[:, None]) & (self.block_xhi >= xmin[:, None])
                & (self.block_ylo <= ymax[:, None]) & (self.block_yhi >= ymin[:, None]))
        ri, bi = np.nonzero(keep)
        sc = (self.block_cx[bi] - a0[ri]) * d1[ri] - (self.block_cy[bi] - a1[ri]) * d0[ri]
        near = np.abs(sc) <= self.block_hw[bi] * np.abs(d1[ri]) + self.block_hh[bi] * np.abs(d0[ri]) + 2.0 * tol[ri]
        ri, bi = ri[near], bi[near]
        if not len(ri):
            return found
        # runs x the chords of their blocks
        counts = self.block_count[bi]
        pr = np.repeat(ri, counts)
        pc = np.arange(len(pr)) + np.repeat(self.block_first[bi] - (np.cumsum(counts) - counts), counts)
        env = (self.xhi[pc] >= xmin[pr]) & (self.xlo[pc] <= xmax[pr]) & (self.yhi[pc] >= ymin[pr]) & (self.ylo[pc] <= ymax[pr])
        pr, pc = pr[env], pc[env]
        px, py, qx, qy = self.px[pc], self.py[pc], self.qx[pc], self.qy[pc]
        A0, A1, D0, D1, T = a0[pr], a1[pr], d0[pr], d1[pr], tol[pr]
        sp = (px - A0) * D1 - (py - A1) * D0
        sq = (qx - A0) * D1 - (qy - A1) * D0
        side = ((sp <= T) | (sq <= T)) & ((sp >= -T) | (sq >= -T))
        if not side.all():
            pr, pc, px, py, qx, qy, A0, A1, D0, D1, T, sp, sq = (
                v[side] for v in (pr, pc, px, py, qx, qy, A0, A1, D0, D1, T, sp, sq))
        if not len(pr):
            return found
        straddle = ((sp > T) & (sq < -T)) | ((sp < -T) & (sq > T))
        along = ~straddle & (np.abs(sp) <= T) & (np.abs(sq) <= T)
        den = np.where(straddle, sp - sq, 1.0)
        ext = np.abs(qx - px) + np.abs(qy - py)
        S = size[pr]
        parallel = straddle & (np.abs(den) < 1e-6 * S * ext)
        found.bad = np.unique(pr[along | parallel]).tolist()  # GEOS's answer: along the line, or nearly parallel
        u = sp / den
        L2 = length[pr] * length[pr]
        t = ((px + u * (qx - px) - A0) * D0 + (py + u * (qy - py) - A1) * D1) / L2
        slack = 4.0 * ((err[pr] * ext / np.abs(den) + 1e-15 * big[pr]) * S) / L2 + 1e-15
        off = (t + slack < 0.0) | (t - slack > 1.0) | (t + slack < after[pr])
        proper = (slack < t) & (t < 1.0 - slack)
        # 0: no point; 1: a proper crossing (exact point, GEOS's rules if it fails); 2: GEOS's rules
        code = np.where(straddle, np.where(off, 0, np.where(proper, 1, 2)), 2)
        if found.bad:
            code[np.isin(pr, found.bad)] = 0
        rows = self.rows[pc]
        B0, B1, L2, F = b0[pr], b1[pr], L2, after[pr]
        x, y, lines = self.x, self.y, self.lines
        got: list[tuple[np.ndarray, ...]] = []  # (runs, fractions, chords, x, y, proper)
        # 1: proper crossings, at the exact intersection point correctly rounded
        one = np.nonzero(code == 1)[0]
        if len(one):
            points = []
            for i, j in zip(pr[one].tolist(), rows[one].tolist()):
                line = lines[j]
                if line is None:
                    line = lines[j] = _homogeneous(x[j], y[j], x[j + 1], y[j + 1])
                r = runs[i]
                if r.line is None:
                    r.line = _homogeneous(r.a0, r.a1, r.b0, r.b1)
                points.append(_meet(r.line, line) or (math.nan, math.nan))
            ix, iy = np.array(points).reshape(-1, 2).T
            lo0, hi0, lo1, hi1 = xmin[pr[one]], xmax[pr[one]], ymin[pr[one]], ymax[pr[one]]
            cx0, cx1, cy0, cy1 = px[one], qx[one], py[one], qy[one]
            inside = ((lo0 <= ix) & (ix <= hi0) & (lo1 <= iy) & (iy <= hi1)
                      & (np.minimum(cx0, cx1) <= ix) & (ix <= np.maximum(cx0, cx1)) & (np.minimum(cy0, cy1) <= iy) & (iy <= np.maximum(cy0, cy1)))
            f = ((ix - A0[one]) * D0[one] + (iy - A1[one]) * D1[one]) / L2[one]
            k = inside & (f > F[one])
            got.append((pr[one][k], f[k], rows[one][k], ix[k], iy[k], np.ones(int(k.sum()), dtype=bool)))
            code[one[~inside]] = 2  # GEOS's rules decide
        # 2: GEOS's rules (_segment_points): none, or an end of one on the other's line, vectorised;
        # a crossing point near the ends, in Python
        two = np.nonzero(code == 2)[0]
        if len(two):
            a0t, a1t, b0t, b1t = A0[two], A1[two], B0[two], B1[two]
            p0, p1, q0, q1 = px[two], py[two], qx[two], qy[two]
            pq1, pq2 = _orientations(a0t, a1t, b0t, b1t, p0, p1), _orientations(a0t, a1t, b0t, b1t, q0, q1)
            qp1, qp2 = _orientations(p0, p1, q0, q1, a0t, a1t), _orientations(p0, p1, q0, q1, b0t, b1t)
            apart = (pq1 * pq2 > 0) | (qp1 * qp2 > 0)
            zero = (pq1 == 0) | (pq2 == 0) | (qp1 == 0) | (qp2 == 0)
            collinear = (pq1 == 0) & (pq2 == 0) & (qp1 == 0) & (qp2 == 0)
            touch = ~apart & zero & ~collinear
            a_end = ((a0t == p0) & (a1t == p1)) | ((a0t == q0) & (a1t == q1))
            b_end = ((b0t == p0) & (b1t == p1)) | ((b0t == q0) & (b1t == q1))
            which = [a_end, b_end, pq1 == 0, pq2 == 0, qp1 == 0]
            ix = np.select(which, [a0t, b0t, p0, q0, a0t], b0t)
            iy = np.select(which, [a1t, b1t, p1, q1, a1t], b1t)
            f = ((ix - a0t) * D0[two] + (iy - a1t) * D1[two]) / L2[two]
            k = touch & (f > F[two])
            got.append((pr[two][k], f[k], rows[two][k], ix[k], iy[k], np.zeros(int(k.sum()), dtype=bool)))
            hi, hf, hj, hx, hy = [], [], [], [], []
            for i, j in zip(pr[two][~apart & ~touch].tolist(), rows[two][~apart & ~touch].tolist()):
                r = runs[i]
                for sx, sy in _segment_points(r.a0, r.a1, r.b0, r.b1, x[j], y[j], x[j + 1], y[j + 1]):
                    fs = ((sx - r.a0) * r.d0 + (sy - r.a1) * r.d1) / (r.length * r.length)
                    if fs > r.fraction:
                        hi.append(i), hf.append(fs), hj.append(j), hx.append(sx), hy.append(sy)
            if hi:
                got.append((np.array(hi, dtype=np.intp), np.array(hf), np.array(hj, dtype=np.intp), np.array(hx), np.array(hy),
                            np.zeros(len(hi), dtype=bool)))
        if got:
            found.run, found.f, found.chord, found.x, found.y, found.proper = (np.concatenate(v) for v in zip(*got))
        return found

    def exits_many(self, region: Region, found: _Hits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Of the hits of many runs, each run's first exit (where the motion goes from inside to
        outside): (runs, fractions, chords), as :func:`_step` decides them for one run (by the side
        of the chord crossed where no other chord is near, else by shapely, all in one call)."""
        i, f, j = found.run, found.f, found.chord
        if not len(i):
            return i, f, j
        s = np.minimum(f + STEP_PAST_DEG / found.length[i], 1.0)
        sx, sy = found.a0[i] + s * found.d0[i], found.a1[i] + s * found.d1[i]
        x0, y0, x1, y1 = self.xa[j], self.ya[j], self.xa[j + 1], self.ya[j + 1]
        dx, dy = found.x - x0, found.y - y0
        ex, ey = found.x - x1, found.y - y1
        clear = found.proper & (np.sqrt(dx * dx + dy * dy) > self.side_from_a[j]) & (np.sqrt(ex * ex + ey * ey) > self.side_to_a[j])
        side = np.zeros(len(i), dtype=np.intp)
        if clear.any():
            side[clear] = _orientations(x0[clear], y0[clear], x1[clear], y1[clear], sx[clear], sy[clear])
        decided = side != 0
        leaves = decided & (side < 0)
        first = np.full(len(found.a0), math.inf)
        np.minimum.at(first, i[leaves], f[leaves])
        probe = ~decided & (f <= first[i])  # a later point cannot be the first exit
        if probe.any():
            leaves[probe] = ~shapely.contains_xy(region._prepared, sx[probe], sy[probe])
        k = np.nonzero(leaves)[0]
        k = k[np.lexsort((j[k], f[k], i[k]))]  # by run, then fraction, then chord: min((f, j)) per run
        keep = np.ones(len(k), dtype=bool)
        keep[1:] = i[k[1:]] != i[k[:-1]]
        k = k[keep]
        return i[k], f[k], j[k]

    def inside(self, j: int, ix: float, iy: float, sx: float, sy: float) -> bool | None:
        """Whether s, within STEP_PAST_DEG of the crossing (ix, iy) of chord j, is inside the region,
        from its side of the chord; None where that does not decide it (near another chord)."""
        x, y = self.x, self.y
        if not (_point_distance(ix, iy, x[j], y[j]) > self.side_from[j] and _point_distance(ix, iy, x[j + 1], y[j + 1]) > self.side_to[j]):
            return None
        side = _orientation(x[j], y[j], x[j + 1], y[j + 1], sx, sy)
        return None if side == 0 else side > 0

    def contains(self, points: list[tuple[float, float]]) -> list[bool]:
        """``shapely.contains_xy`` of the region at each point, remembered (walks start again and
        again at the same waypoints)."""
        known = self.inside_at
        todo = [q for q in points if q not in known]
        if todo:
            if len(known) > _MEMO_POINTS:
                known.clear()
            xs, ys = zip(*todo)
            known.update(zip(todo, shapely.contains_xy(self.prepared, xs, ys).tolist()))
        return [known[q] for q in points]

    def pieces_and_clearances(self, j: np.ndarray, at0: np.ndarray, at1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`piece_and_clearance` of points on chords ``j``, elementwise (the same arithmetic);
        piece -1 where none of the chords near ``j`` passes within 1e-7 degrees (ask that method).

        >>> from palmopt.parts import default_part
        >>> from palmopt.device import Device
        >>> from palmopt.regions import regions
        >>> b = _boundary(regions(default_part(), Device())["L:1-2"])
        >>> j = b.rows[:3]; at0, at1 = b.xa[j], b.ya[j]   # at chord ends: the neighbours decide
        >>> k, clearance = b.pieces_and_clearances(j, at0, at1)
        >>> list(zip(k.tolist(), clearance.tolist())) == [b.piece_and_clearance(None, *v) for v in zip(j.tolist(), at0.tolist(), at1.tolist())]
        True
        """
        if not len(j):
            return j, np.empty(0)
        x0, y0, x1, y1 = self.xa[j], self.ya[j], self.xa[j + 1], self.ya[j + 1]
        dx, dy, ex, ey = at0 - x0, at1 - y0, at0 - x1, at1 - y1
        alone = (np.sqrt(dx * dx + dy * dy) > self.side_from_a[j]) & (np.sqrt(ex * ex + ey * ey) > self.side_to_a[j])
        k = np.where(alone, self.piece_a[j], -1)
        c = j.copy()  # the chord along which to measure
        crowd = np.nonzero(~alone)[0]
        if len(crowd):
            # the chords near j: the nearest (its first piece, its first chord there) is the one
            counts = self.near_first[j[crowd] + 1] - self.near_first[j[crowd]]
            m = np.repeat(crowd, counts)
            near = self.near_index[np.arange(len(m)) + np.repeat(self.near_first[j[crowd]] - (np.cumsum(counts) - counts), counts)]
            dist = _segment_distances(at0[m], at1[m], self.xa[near], self.ya[near], self.xa[near + 1], self.ya[near + 1])
            starts = np.cumsum(counts) - counts
            best = np.minimum.reduceat(dist, starts)
            ok = best < 0.1 * _NEIGHBOUR_DEG
            on = dist == np.repeat(best, counts)
            pieces = self.piece_a[near]
            kk = np.minimum.reduceat(np.where(on, pieces, np.iinfo(np.intp).max), starts)
            mine = np.nonzero(on & (pieces == np.repeat(kk, counts)))[0]
            mine = mine[np.lexsort((near[mine], self.pos_a[near[mine]], m[mine]))]
            first = np.ones(len(mine), dtype=bool)
            first[1:] = m[mine[1:]] != m[mine[:-1]]
            mine = mine[first]  # one per crowded crossing, in the order of crowd
            k[crowd] = np.where(ok, kk, -1)
            c[crowd] = near[mine]
        # _projection_factor of the point on chord c, then _measure
        cx0, cy0, cx1, cy1 = self.xa[c], self.ya[c], self.xa[c + 1], self.ya[c + 1]
        ux, uy = cx1 - cx0, cy1 - cy0
        len2 = ux * ux + uy * uy
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(len2 > 0.0, ((at0 - cx0) * ux + (at1 - cy0) * uy) / np.where(len2 > 0.0, len2, 1.0), math.nan)
        r = np.where((at0 == cx0) & (at1 == cy0), 0.0, np.where((at0 == cx1) & (at1 == cy1), 1.0, r))
        start, length = self.start_a[c], self.length_a[c]
        s = np.where(r <= 0.0, start, np.where(r <= 1.0, start + r * length, start + length))
        total = self.piece_lengths_a[np.maximum(k, 0)]
        clearance = np.where(self.piece_rings_a[np.maximum(k, 0)], math.inf, np.minimum(s, total - s))
        return k, clearance

    def piece_and_clearance(self, region: Region, j: int, at0: float, at1: float) -> tuple[int, float]:
        """The piece nearest to ``at`` (a point on chord ``j``; the first piece on a tie, as
        :meth:`Region.piece_index_at`) and the distance along it to its nearer end."""
        x, y = self.x, self.y
        if _point_distance(at0, at1, x[j], y[j]) > self.side_from[j] and _point_distance(at0, at1, x[j + 1], y[j + 1]) > self.side_to[j]:
            # every other chord is farther than _CLEAR_DEG: chord j is the nearest, alone
            k = self.piece[j]
            if self.piece_rings[k]:
                return k, math.inf
            s = _measure(self.start[j], self.length[j], _projection_factor(at0, at1, x[j], y[j], x[j + 1], y[j + 1]))
            return k, float(min(s, self.piece_lengths[k] - s))
        near = self.neighbours[j]
        dist = [_point_segment_distance(at0, at1, x[c], y[c], x[c + 1], y[c + 1]) for c in near]
        best = min(dist)
        if not best < 0.1 * _NEIGHBOUR_DEG:  # pragma: no cover - a crossing lies on its chord
            k = region.piece_index_at(at0, at1)
            assert k is not None
            return k, _clearance_reference(region, k, np.array([at0, at1]))
        k = min(self.piece[c] for c, v in zip(near, dist) if v == best)
        if self.piece_rings[k]:
            return k, math.inf
        # line_locate_point: the first chord of piece k nearest to ``at``, and the length up to there
        mine = sorted((self.pos[c], c, v) for c, v in zip(near, dist) if self.piece[c] == k)
        least = min(v for _, _, v in mine)
        c = next(c for _, c, v in mine if v == least)
        s = _measure(self.start[c], self.length[c], _projection_factor(at0, at1, x[c], y[c], x[c + 1], y[c + 1]))
        return k, float(min(s, self.piece_lengths[k] - s))


_BOUNDARIES: dict[int, tuple[weakref.ref, _Boundary]] = {}


def _boundary(region: Region) -> _Boundary:
    """The cached :class:`_Boundary` of a region (dropped when the region is collected)."""
    key = id(region)
    entry = _BOUNDARIES.get(key)
    if entry is not None and entry[0]() is region:
        return entry[1]
    built = _Boundary(region)

    def forget(ref: weakref.ref, key: int = key) -> None:
        if _BOUNDARIES.get(key, (None,))[0] is ref:
            del _BOUNDARIES[key]

    _BOUNDARIES[key] = (weakref.ref(region, forget), built)
    return built


# --- the walk --------------------------------------------------------------------------------------


class _Run:
    """One motion being walked: where it is (label, fraction) and its result so far."""

    __slots__ = ("result", "label", "fraction", "a0", "a1", "b0", "b1", "d0", "d1", "length", "big", "err", "tol", "line", "done")

    def __init__(self, label: str, start_deg: tuple[float, float], end_deg: tuple[float, float], measure: bool = True) -> None:
        self.result = Walk(label)
        self.label: str | None = label
        self.fraction = 0.0
        self.a0, self.a1 = float(start_deg[0]), float(start_deg[1])
        self.b0, self.b1 = float(end_deg[0]), float(end_deg[1])
        self.d0, self.d1 = self.b0 - self.a0, self.b1 - self.a1
        # np.hypot, elementwise the same on arrays (walks() measures many runs in one call)
        self.length = float(np.hypot(self.d0, self.d1)) if measure else math.nan
        self.big = self.err = self.tol = 0.0  # set per region in _step
        self.line: tuple[int, int, int, int] | None = None
        self.done = False

    def finish(self, outcome: WalkOutcome, reason: str) -> None:
        self.result.outcome, self.result.reason, self.done = outcome, reason, True


def _start_check(region: Region, label: str, runs: list[_Run]) -> None:
    """Finish as uncertain the runs whose state does not exist at their start (outside its region
    by more than 1e-9 degrees)."""
    for r in runs:
        if region.depth(r.a0, r.a1) < -1e-9:
            r.finish("uncertain", f"state {label} does not exist at {tuple(np.array([r.a0, r.a1]).round(6))}")


def _step(region: Region, label: str, runs: list[_Run]) -> None:
    """Advance every run (all in ``region``, of state ``label``) to its next crossing, or finish it.

    A run that has not moved yet (fraction 0) must start where its state exists.
    """
    bnd = _boundary(region)
    if bnd.exact and len(runs) >= _VECTOR_MIN:
        _step_many(region, label, runs, bnd)
        return
    if not bnd.exact:  # the pieces are cut from the region's own rings, so never seen yet
        starting = [r for r in runs if r.fraction == 0.0]
        inside = shapely.contains_xy(region._prepared, [r.a0 for r in starting], [r.a1 for r in starting]).tolist()
        _start_check(region, label, [r for r, v in zip(starting, inside) if not v])
        for r in runs:
            if not r.done:
                _reference_step(region, r)
        return
    for r in runs:
        r.big = max(bnd.scale, abs(r.a0), abs(r.a1), 1.0)
        r.err = 4e-15 * r.big * (abs(r.d0) + abs(r.d1))  # bounds the rounding error of a chord end's side of the motion's line
        r.tol = 250.0 * r.err
    starting = [r for r in runs if r.fraction == 0.0]
    if starting:  # a + 0 d: the start, where the state must exist
        _start_check(region, label, [r for r, v in zip(starting, bnd.contains([(r.a0, r.a1) for r in starting]), strict=True) if not v])
        runs = [r for r in runs if not r.done]
    tiny = [r for r in runs if r.length * r.length == 0.0]  # its square underflows: GEOS's arithmetic copes
    for r in tiny:
        _reference_step(region, r)
    runs = [r for r in runs if r.length * r.length != 0.0]
    found = [bnd.hits(r, bnd.candidates([r])[0]) for r in runs]
    for r, hits in zip(runs, found):
        if hits is None:
            _reference_step(region, r)
    kept = [(r, h) for r, h in zip(runs, found) if h is not None]
    runs, found = [r for r, _ in kept], [h for _, h in kept]  # type: ignore[misc]
    # only a point where the motion goes from inside to outside is an exit: each hit's side of its
    # chord says which where no other chord is near; the others ask shapely, all in one call
    exits: list[list[tuple[float, int]]] = []
    probes: list[tuple[int, float, int, float, float]] = []  # (run, f, chord, x, y)
    for i, (r, hits) in enumerate(zip(runs, found)):
        decided: list[tuple[float, int]] = []
        exits.append(decided)
        if r.done or not hits:
            continue
        step = STEP_PAST_DEG / r.length
        undecided = []
        for f, j, ix, iy, proper in hits:
            s = f + step
            if s > 1.0:
                s = 1.0
            sx, sy = r.a0 + s * r.d0, r.a1 + s * r.d1
            inside = bnd.inside(j, ix, iy, sx, sy) if proper else None
            if inside is None:
                undecided.append((i, f, j, sx, sy))
            elif not inside:
                decided.append((f, j))
        if undecided:
            first = min(decided)[0] if decided else math.inf
            probes += [p for p in undecided if p[1] <= first]  # a later point cannot be the first exit
    if probes:
        inside = shapely.contains_xy(region._prepared, [p[3] for p in probes], [p[4] for p in probes]).tolist()
        for (i, f, j, _, _), v in zip(probes, inside):
            if not v:
                exits[i].append((f, j))
    for r, decided in zip(runs, exits):
        if r.done:
            continue
        if not decided:
            r.result.final_label, r.done = r.label, True
            continue
        f, j = min(decided)
        at0, at1 = r.a0 + f * r.d0, r.a1 + f * r.d1
        k, clearance = bnd.piece_and_clearance(region, j, at0, at1)
        _cross(r, region, f, at0, at1, k, clearance)


def _step_many(region: Region, label: str, runs: list[_Run], bnd: _Boundary) -> None:
    """:func:`_step` for many runs in one region, with arrays (:meth:`_Boundary.hits_many`,
    :meth:`_Boundary.exits_many`); the same decisions, so the same crossings bit for bit."""
    starting = [r for r in runs if r.fraction == 0.0]
    if starting:  # a + 0 d: the start, where the state must exist
        _start_check(region, label, [r for r, v in zip(starting, bnd.contains([(r.a0, r.a1) for r in starting]), strict=True) if not v])
        runs = [r for r in runs if not r.done]
    if not all(r.length * r.length != 0.0 and math.isfinite(r.a0 + r.a1 + r.b0 + r.b1) for r in runs):
        for r in runs:  # its square underflows: GEOS's arithmetic copes (or not a number: one by one)
            if r.length * r.length == 0.0:
                _reference_step(region, r)
        odd = [r for r in runs if not r.done and not math.isfinite(r.a0 + r.a1 + r.b0 + r.b1)]
        if odd:
            _step(region, label, odd)
        runs = [r for r in runs if not r.done]
    if not runs:
        return
    found = bnd.hits_many(runs)
    for i in found.bad:
        _reference_step(region, runs[i])
    crossed = [False] * len(runs)
    i, f, j = bnd.exits_many(region, found)
    at0, at1 = found.a0[i] + f * found.d0[i], found.a1[i] + f * found.d1[i]
    k, clearance = bnd.pieces_and_clearances(j, at0, at1)
    for i, f, j, at0, at1, k, clearance in zip(*(v.tolist() for v in (i, f, j, at0, at1, k, clearance))):
        crossed[i] = True
        if k < 0:  # pragma: no cover - a crossing lies on its chord
            k, clearance = bnd.piece_and_clearance(region, j, at0, at1)
        _cross(runs[i], region, f, at0, at1, k, clearance)
    for i in found.bad:
        crossed[i] = True
    for r, c in zip(runs, crossed):
        if not c:
            r.result.final_label, r.done = r.label, True


def _reference_step(region: Region, r: _Run) -> None:
    """One step of ``r`` as :func:`_walk_reference` takes it (shapely/GEOS throughout)."""
    a, b = np.array([r.a0, r.a1]), np.array([r.b0, r.b1])
    f = _exit_fraction_reference(region, a, b, r.fraction, shapely.linestrings([a, b]), r.length)
    if f is None:
        r.result.final_label, r.done = r.label, True
        return
    at0, at1 = r.a0 + f * r.d0, r.a1 + f * r.d1
    k = region.piece_index_at(at0, at1)
    assert k is not None
    _cross(r, region, f, at0, at1, k, _clearance_reference(region, k, np.array([at0, at1])))


def _cross(r: _Run, region: Region, f: float, at0: float, at1: float, k: int, clearance: float) -> None:
    piece = region.pieces[k]
    r.result.crossings.append(Crossing(r.label, piece.next_label, (at0, at1), f, piece, clearance))  # type: ignore[arg-type]
    if piece.kind not in ("transition", "formation change"):
        r.finish(piece.kind, piece.reason or piece.kind)  # type: ignore[arg-type]
        return
    r.label, r.fraction = piece.next_label, f


def walks(region_map: dict[str, Region], start_label: str,
          motions: Sequence[tuple[tuple[float, float], tuple[float, float]]]) -> list[Walk]:
    """:func:`walk` for several motions of one state, computed together (the same results as one
    call each, in less time: the motions that are in one region share its vectorised tests).

    The planner checks a motion with its copies shifted by the corners of the calibration box:
    ``walks(m, label, [(a, b)] + [((a[0] + dl, a[1] + dr), (b[0] + dl, b[1] + dr)) for dl, dr in corners])``.

    >>> [(w.outcome, w.reason) for w in walks({}, "L:0-1", [((10.0, 10.0), (20.0, 20.0)), ((0.0, 0.0), (0.0, 0.0))])]
    [('uncertain', "no region for state 'L:0-1'"), ('uncertain', "no region for state 'L:0-1'")]
    """
    return walks_from(region_map, [(start_label, a, b) for a, b in motions])


def walks_from(region_map: dict[str, Region],
               motions: Sequence[tuple[str, tuple[float, float], tuple[float, float]]]) -> list[Walk]:
    """:func:`walk` for several motions, each ``(start_label, start_deg, end_deg)``, computed
    together: the motions in one region at each step share its vectorised tests, whichever state
    they started from (the same results as one call each).

    >>> [w.final_label for w in walks_from({}, [("L:0-1", (10.0, 10.0), (10.0, 10.0))])]
    [None]
    """
    runs = [_Run(start_label, a, b, measure=False) for start_label, a, b in motions]
    if runs:
        for r, length in zip(runs, np.hypot([r.d0 for r in runs], [r.d1 for r in runs]).tolist()):
            r.length = length
    active = runs
    for _ in range(MAX_CROSSINGS):
        if not active:
            break
        groups: dict[str, list[_Run]] = {}
        for r in active:
            region = region_map.get(r.label)  # type: ignore[arg-type]
            if region is None:
                r.finish("uncertain", f"no region for state {r.label!r}")
            elif r.length == 0.0:
                r.result.final_label, r.done = r.label, True
            else:
                groups.setdefault(r.label, []).append(r)  # type: ignore[arg-type]
        for label, group in groups.items():
            _step(region_map[label], label, group)
        active = [r for r in active if not r.done]
    for r in active:
        r.finish("uncertain", f"more than {MAX_CROSSINGS} crossings on one motion")
    return [r.result for r in runs]


def walk(region_map: dict[str, Region], start_label: str, start_deg: tuple[float, float], end_deg: tuple[float, float]) -> Walk:
    """Follow a state along the straight motion from ``start_deg`` to ``end_deg`` (degrees).

    Parameters
    ----------
    region_map
        From :func:`palmopt.regions.regions`.
    start_label
        The state at the start; it must be inside (or on the boundary of) its region there.
    start_deg, end_deg
        (phi_left, phi_right) in degrees.

    Where two regions' boundaries meet the motion at one representable point, both give exactly
    the same fraction (each crossing is computed from the chord's coordinates alone, exactly
    rounded), so the walk neither skips nor double-counts a crossing: the next region is searched
    strictly after it.
    """
    return walks(region_map, start_label, [(start_deg, end_deg)])[0]


# --- the reference implementation (shapely/GEOS throughout), kept for checks -----------------------


def _exit_fraction_reference(region: Region, a: np.ndarray, b: np.ndarray, after: float, seg: shapely.LineString,
                             length: float) -> float | None:
    """Smallest fraction > ``after`` at which the segment a->b (``seg``, of ``length``) leaves the region, or None.

    The boundary chords the motion meets are found with an STR tree (GEOS's exact ``intersects``
    predicate) and intersected with it by GEOS: the same points as intersecting it with the whole
    boundary, at a fraction of the cost. (Points are taken from GEOS, never solved here: where two
    regions' boundaries cross the motion at one representable point, both give exactly the same
    fraction.)
    """
    lines, tree = region.segments
    hit = tree.query(seg, predicate="intersects")
    if len(hit) == 0:
        return None
    # points, or a stretch of the motion along the boundary (its ends and inner vertices)
    coords = shapely.get_coordinates(shapely.intersection(seg, lines[hit]))
    d = b - a
    f = ((coords[:, 0] - a[0]) * d[0] + (coords[:, 1] - a[1]) * d[1]) / (length * length)
    f = f[f > after]
    if len(f) == 0:
        return None
    # only a point where the motion goes from inside to outside is an exit
    s = np.minimum(1.0, f + STEP_PAST_DEG / length)
    outside = ~shapely.contains_xy(region._prepared, a[0] + s * d[0], a[1] + s * d[1])
    return float(f[outside].min()) if outside.any() else None


def _clearance_reference(region: Region, k: int, at: np.ndarray) -> float:
    """Distance along the boundary from ``at`` to the nearer end of piece ``k`` (degrees)."""
    lines, lengths, rings = region._piece_lines
    if rings[k]:
        return math.inf
    s = float(shapely.line_locate_point(lines[k], shapely.points(at)))
    return float(min(s, float(lengths[k]) - s))


def _walk_reference(region_map: dict[str, Region], start_label: str, start_deg: tuple[float, float],
                    end_deg: tuple[float, float]) -> Walk:
    """:func:`walk` as it was first written, on shapely/GEOS calls (slow; kept to check :func:`walk`)."""
    a, b = np.asarray(start_deg, dtype=float), np.asarray(end_deg, dtype=float)
    result = Walk(start_label)
    label: str | None = start_label
    fraction = 0.0
    length = float(np.hypot(*(b - a)))
    seg: shapely.LineString | None = None
    for _ in range(MAX_CROSSINGS):
        region = region_map.get(label)  # type: ignore[arg-type]
        if region is None:
            result.outcome, result.reason = "uncertain", f"no region for state {label!r}"
            return result
        if length == 0.0:
            break
        here = a + fraction * (b - a)
        if fraction == 0.0 and not region.contains(*here) and region.depth(*here) < -1e-9:  # outside by > 1e-9 deg
            result.outcome, result.reason = "uncertain", f"state {label} does not exist at {tuple(here.round(6))}"
            return result
        if seg is None:
            seg = shapely.linestrings([a, b])
        f = _exit_fraction_reference(region, a, b, fraction, seg, length)
        if f is None:
            break
        at = a + f * (b - a)
        k = region.piece_index_at(*at)
        assert k is not None
        piece = region.pieces[k]
        crossing = Crossing(label, piece.next_label, (float(at[0]), float(at[1])), f, piece, _clearance_reference(region, k, at))  # type: ignore[arg-type]
        result.crossings.append(crossing)
        if piece.kind not in ("transition", "formation change"):
            result.outcome, result.reason = piece.kind, piece.reason or piece.kind  # type: ignore[assignment]
            return result
        label = piece.next_label
        fraction = f
    else:
        result.outcome, result.reason = "uncertain", f"more than {MAX_CROSSINGS} crossings on one motion"
        return result
    result.final_label = label
    return result
