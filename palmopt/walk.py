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
Where a chord runs along the motion or crosses it at an angle below 1e-6 rad, GEOS may snap
vertices together, so that chord alone is left to GEOS (``shapely.intersection`` of the two, as
the reference asks it).

Many motions (:func:`walks_from`, 32 or more) are walked as arrays: all regions' boundaries
stacked (:class:`_Stack`, with a tree of boxes of consecutive chords), every motion in every
region stepped by the same vectorised calls, the same floating-point expressions elementwise;
proper crossings are met at the exactly rounded intersection computed in long doubles where a
rigorous error bound certifies the rounding (:func:`_meet_many`; the few it cannot certify in
exact integer arithmetic). The collector is paused meanwhile (the results are many small objects).
The results are those of one :func:`walk` per motion, bit for bit.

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

from .forked import paused_gc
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
    cross the same piece); ``fraction`` the position along the segment; ``piece_along_deg`` the
    length along the piece from its start to ``at`` (``shapely.line_locate_point``, in GEOS's
    arithmetic).
    """

    from_label: str
    to_label: str | None
    at: tuple[float, float]
    fraction: float
    piece: BoundaryPiece
    piece_clearance_deg: float
    piece_along_deg: float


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


#: Unit roundoff of numpy's long double (2^-64 for x86's 80-bit format). :func:`_meet_many` uses it
#: only where long doubles carry at least 11 bits more than doubles (:func:`_long_doubles_wide`).
_LONG_U = 0.5 * float(np.finfo(np.longdouble).eps)
_PROBE = np.array([1.0, 2.0 ** -62], dtype=np.longdouble)


def _long_doubles_wide() -> bool:
    """Whether long double arithmetic rounds to 64 bits now (the format has them, and the x87
    precision control, which a library could lower, keeps them): 1 + 2^-62 - 1 is 2^-62."""
    return bool(np.finfo(np.longdouble).nmant >= 63 and (_PROBE[:1] + _PROBE[1:] - _PROBE[:1])[0] == _PROBE[1])


_LONG_OK = _long_doubles_wide()


def _meet_many(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray,
               px: np.ndarray, py: np.ndarray, qx: np.ndarray, qy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_line_intersection` of the lines a b and p q elementwise, where it can be certified:
    (x, y, certified); the uncertified elements (few: those within the error bound, some 2^-10 of
    a double's spacing for lines not nearly parallel, of a midpoint between doubles; all where
    long doubles are no wider than doubles) must be computed by :func:`_line_intersection`.

    The intersection is evaluated in long doubles, with a rigorous bound on its error (first-order
    bounds of each rounding, 3 % added for the second-order terms and the bound's own rounding);
    where the interval it spans lies strictly inside the rounding interval of the nearest double
    (so away from the midpoints between doubles), that double is the exactly rounded
    intersection, i.e. :func:`_line_intersection`'s answer.

    >>> x, y, ok = _meet_many(*(np.array([v]) for v in (0.0, 0.0, 3.0, 3.0, 0.0, 1.0, 1.0, 0.0)))
    >>> (float(x[0]), float(y[0])) == _line_intersection(0.0, 0.0, 3.0, 3.0, 0.0, 1.0, 1.0, 0.0) or not _LONG_OK, bool(ok[0]) or not _LONG_OK
    (True, True)
    """
    f64, L, u = np.float64, np.longdouble, _LONG_U
    if not _long_doubles_wide():
        nan = np.full(len(a0), math.nan)
        return nan, nan.copy(), np.zeros(len(a0), dtype=bool)
    A0, A1, P0, P1 = a0.astype(L), a1.astype(L), px.astype(L), py.astype(L)
    dx, dy = b0.astype(L) - A0, b1.astype(L) - A1
    ex, ey = qx.astype(L) - P0, qy.astype(L) - P1
    wx, wy = P0 - A0, P1 - A1
    p1, p2, n1, n2 = dx * ey, dy * ex, wx * ey, wy * ex
    den, num = p1 - p2, n1 - n2
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = num / den
        tx, ty = t * dx, t * dy
        X, Y = A0 + tx, A1 + ty
        # error bounds (in doubles): each difference, product and quotient rounds with relative error <= u
        ad, at = np.abs(den.astype(f64)), np.abs(t.astype(f64))
        e_den = u * (3.0 * (np.abs(p1.astype(f64)) + np.abs(p2.astype(f64))) + ad)
        e_num = u * (3.0 * (np.abs(n1.astype(f64)) + np.abs(n2.astype(f64))) + np.abs(num.astype(f64)))
        e_t = u * at + (e_num + at * e_den) / ad
        ok = 1000.0 * e_den < ad  # the second-order terms are below 0.3 % of the first-order ones
        out = []
        for V, d, td in ((X, dx, tx), (Y, dy, ty)):
            r = V.astype(f64)
            e = 1.03 * (e_t * np.abs(d.astype(f64)) + u * (2.0 * np.abs(td.astype(f64)) + np.abs(r)))
            half_up = 0.5 * (np.nextafter(r, np.inf) - r) - e
            half_down = 0.5 * (r - np.nextafter(r, -np.inf)) - e
            delta = V - r.astype(L)  # exact (r is within a double's rounding of V)
            ok &= (delta < half_up) & (-delta < half_down) & (r != 0.0)  # (0: Python's 0 / -w is -0.0)
            out.append(r)
    return out[0], out[1], ok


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
#: Chords per block, blocks per group, groups per group of groups ... in :meth:`_Stack.hits_many`
#: (a motion is tested against the boxes of its region's top groups, then of their members met, and
#: so on down to the chords of the blocks met).
_FANOUT = (8, 4, 4)
#: Proper crossings in one step from which :func:`_meet_many` computes their points (fewer: :func:`_meet`).
_MEET_MANY_MIN = 24
#: Padding of a block's box for its side-of-the-line test, degrees (far more than its rounding error).
_BLOCK_PAD_DEG = 1e-9
#: Motions of a :func:`walks_from` call (and runs in one of its steps) from which they are stepped as
#: arrays (:func:`_step_many`; fewer: one by one, :func:`_step`).
_VECTOR_MIN = 32


class _Hits:
    """Where many runs meet their regions' chords (:meth:`_Stack.hits_many`): the runs' starts,
    directions and lengths, and per point met its run, fraction, chord, coordinates and whether
    it is a proper crossing."""

    __slots__ = ("a0", "a1", "d0", "d1", "length", "run", "f", "chord", "x", "y", "proper")

    def __init__(self, a0: np.ndarray, a1: np.ndarray, d0: np.ndarray, d1: np.ndarray, length: np.ndarray) -> None:
        self.a0, self.a1, self.d0, self.d1, self.length = a0, a1, d0, d1, length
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
        self.piece_rows: list[int] = []  # per piece, the row of its first vertex in ``xy``
        self.piece_ids = {id(p): k for k, p in enumerate(region.pieces)}  # (the region keeps its pieces)
        for k, p in enumerate(region.pieces):
            self.piece_rows.append(len(rows))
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
        self.piece_a, self.start_a, self.length_a = np.array(piece, dtype=np.intp), np.array(start), np.array(length)
        # a crossing of chord j decides by its side iff its distances from the ends exceed these
        self.side_from_a, self.side_to_a = np.full(len(piece), math.inf), np.full(len(piece), math.inf)
        # the neighbour lists in one array: chord j's are near_index[near_first[j]:near_first[j + 1]]
        if chords:  # (per chord in order, each one's in the order found)
            counts, found = self._neighbourhoods(region, chords)
            self.near_first = np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)
            self.near_index = found.astype(np.intp)
        else:
            self.near_first, self.near_index = np.zeros(len(piece) + 1, dtype=np.intp), np.zeros(0, dtype=np.intp)
        self.side_from, self.side_to = self.side_from_a.tolist(), self.side_to_a.tolist()
        self.exact = self._same_chords(region, chords)
        self.xa, self.ya = self.xy[:, 0].copy(), self.xy[:, 1].copy()
        self.piece_lengths_a, self.piece_rings_a = np.array(self.piece_lengths + [0.0]), np.array(self.piece_rings + [False])
        self.pos_a = np.array(pos, dtype=np.intp)
        self.prepared = region._prepared
        self._geos: np.ndarray | None = None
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
        # for many motions at once (:meth:`_Stack.hits_many`): the chords in their own order as arrays
        self.rows = valid
        self.px, self.py = ends_a[:, 0].copy(), ends_a[:, 1].copy()
        self.qx, self.qy = ends_b[:, 0].copy(), ends_b[:, 1].copy()
        self.xlo, self.ylo = low[:, 0].copy(), low[:, 1].copy()
        self.xhi, self.yhi = high[:, 0].copy(), high[:, 1].copy()

    def _neighbourhoods(self, region: Region, chords: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Per chord, the chords within ``_NEIGHBOUR_DEG`` of it (itself among them): how many
        (per row), and all of them, chord by chord, each one's in the order the STR tree found them.
        Sets ``side_from_a`` and ``side_to_a`` of the chords whose side decides."""
        ends = np.stack([self.xy[chords], self.xy[np.add(chords, 1)]], 1)
        lines = shapely.linestrings(ends)
        near = shapely.STRtree(lines).query(lines, predicate="dwithin", distance=_NEIGHBOUR_DEG)
        rows = len(self.piece)
        clear = np.full(rows, _NEIGHBOUR_DEG)
        need = np.full((2, rows), 2.0 * STEP_PAST_DEG)  # per chord, at each end: how far from it
        chord = np.array(chords, dtype=np.intp)
        J, C = chord[near[0]], chord[near[1]]
        # each chord's neighbours in the order found: the pairs sorted stably by chord
        found = C[np.argsort(J, kind="stable")]
        counts = np.bincount(J, minlength=rows)
        other = J != C
        J, C, I, N = J[other], C[other], near[0][other], near[1][other]
        xa, ya = self.xy[:, 0], self.xy[:, 1]
        shared = np.zeros(len(J), dtype=bool)
        # where chord c leaves an end of j: a point of j at distance r from the end is r sin(angle)
        # from c (r if the angle is obtuse); per end of j, per end of c that is the same point
        for end in (0, 1):
            ex, ey, ox, oy = xa[J + end], ya[J + end], xa[J + 1 - end], ya[J + 1 - end]
            for at in (0, 1):
                cx, cy, fx, fy = xa[C + at], ya[C + at], xa[C + 1 - at], ya[C + 1 - at]
                same = np.nonzero((cx == ex) & (cy == ey))[0]
                if not len(same):
                    continue
                shared[same] = True
                ujx, ujy, ucx, ucy = (ox - ex)[same], (oy - ey)[same], (fx - cx)[same], (fy - cy)[same]
                nj = np.array(list(map(math.hypot, ujx.tolist(), ujy.tolist())))  # math.hypot, as for one
                nc = np.array(list(map(math.hypot, ucx.tolist(), ucy.tolist())))
                with np.errstate(divide="ignore", invalid="ignore"):
                    cos = (ujx * ucx + ujy * ucy) / (nj * nc)
                    sin = np.abs(ujx * ucy - ujy * ucx) / (nj * nc)
                    factor = np.where(cos <= 0.0, 1.0, sin)
                    value = np.where(factor > 0.0, _CLEAR_DEG / factor, math.inf)
                value = np.where((nj == 0.0) | (nc == 0.0), math.inf, value)
                np.fmax.at(need[end], J[same], value)  # the largest (a NaN never counts, as v > need did not)
        gaps = np.nonzero(~shared)[0]
        if len(gaps):
            np.fmin.at(clear, J[gaps], shapely.distance(lines[I[gaps]], lines[N[gaps]]))  # the least, NaN never
        # check that the region lies on the left of every chord where the test will be used
        length = self.length_a
        ok = chord[(clear[chord] > _CLEAR_DEG) & (0.5 * length[chord] > np.maximum(need[0, chord], need[1, chord]) + _CLEAR_DEG)]
        if not len(ok):
            return counts, found
        ax, ay = self.xy[ok, 0], self.xy[ok, 1]
        bx, by = self.xy[np.add(ok, 1), 0], self.xy[np.add(ok, 1), 1]
        mx, my = 0.5 * (ax + bx), 0.5 * (ay + by)
        norm = np.hypot(bx - ax, by - ay)
        nx, ny = -(by - ay) / norm * STEP_PAST_DEG, (bx - ax) / norm * STEP_PAST_DEG
        left = shapely.contains_xy(region._prepared, mx + nx, my + ny)
        right = shapely.contains_xy(region._prepared, mx - nx, my - ny)
        deciding = ok[left & ~right]
        self.side_from_a[deciding], self.side_to_a[deciding] = need[0, deciding] + STEP_PAST_DEG, need[1, deciding] + STEP_PAST_DEG
        return counts, found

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

    def hits(self, region: Region, r: _Run, candidates: list[int]) -> list[tuple[float, int, float, float, bool]]:
        """(fraction, chord, x, y, proper) of each point after ``r.fraction`` where the motion meets a
        chord (``proper``: a crossing inside both, away from their ends). Where the motion runs
        along a chord (both its ends within rounding of the motion's line) or crosses one at an
        angle below 1e-6 rad, GEOS may snap vertices together, and only GEOS gives its answer: the
        points of ``shapely.intersection`` of the motion with the region's own boundary segment
        (where ``shapely.intersects`` says they meet), as the reference asks it."""
        x, y = self.x, self.y
        a0, a1, b0, b1, d0, d1 = r.a0, r.a1, r.b0, r.b1, r.d0, r.d1
        after, tol, err, big = r.fraction, r.tol, r.err, r.big
        length2 = r.length * r.length
        size = abs(d0) + abs(d1)
        xmin, xmax = (a0, b0) if a0 <= b0 else (b0, a0)
        ymin, ymax = (a1, b1) if a1 <= b1 else (b1, a1)
        found: list[tuple[float, int, float, float, bool]] = []
        geos: list[int] = []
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
                    geos.append(j)  # nearly parallel
                    continue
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
                geos.append(j)  # along the motion's line
                continue
            for ix, iy in _segment_points(a0, a1, b0, b1, px, py, qx, qy):
                f = ((ix - a0) * d0 + (iy - a1) * d1) / length2
                if f > after:
                    found.append((f, j, ix, iy, False))
        if geos:
            seg = shapely.linestrings([(a0, a1), (b0, b1)])
            theirs = self.geos_segments(region)[np.searchsorted(self.rows, geos)]
            meet = shapely.intersects(seg, theirs)
            coords, which = shapely.get_coordinates(shapely.intersection(seg, theirs[meet]), return_index=True)
            for (ix, iy), j in zip(coords.tolist(), np.asarray(geos)[meet][which].tolist()):
                f = ((ix - a0) * d0 + (iy - a1) * d1) / length2
                if f > after:
                    found.append((f, j, ix, iy, False))
        return found

    def geos_segments(self, region: Region) -> np.ndarray:
        """Per chord (in the order of ``rows``), the region's own boundary segment with its ends
        (``Region.segments``, which the reference walk intersects the motion with)."""
        if self._geos is None:
            lines, _ = region.segments
            ends = shapely.get_coordinates(lines).reshape(-1, 4).tolist() if len(lines) else []
            where: dict[tuple[float, ...], list[int]] = {}
            for n, e in enumerate(ends):
                where.setdefault(tuple(e), []).append(n)
            order = []
            for ax, ay, bx, by in zip(self.px.tolist(), self.py.tolist(), self.qx.tolist(), self.qy.tolist()):
                same = where.get((ax, ay, bx, by)) or where[(bx, by, ax, ay)]
                order.append(same.pop() if len(same) > 1 else same[0])
            self._geos = lines[np.array(order, dtype=np.intp)] if order else np.empty(0, dtype=object)
        return self._geos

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

    def piece_and_clearance(self, region: Region, j: int, at0: float, at1: float) -> tuple[int, float, float]:
        """The piece nearest to ``at`` (a point on chord ``j``; the first piece on a tie, as
        :meth:`Region.piece_index_at`), the distance along it to its nearer end (inf on a ring) and
        the length along it to ``at`` (``shapely.line_locate_point``)."""
        x, y = self.x, self.y
        if _point_distance(at0, at1, x[j], y[j]) > self.side_from[j] and _point_distance(at0, at1, x[j + 1], y[j + 1]) > self.side_to[j]:
            # every other chord is farther than _CLEAR_DEG: chord j is the nearest, alone
            k = self.piece[j]
            s = _measure(self.start[j], self.length[j], _projection_factor(at0, at1, x[j], y[j], x[j + 1], y[j + 1]))
            return k, math.inf if self.piece_rings[k] else float(min(s, self.piece_lengths[k] - s)), s
        near = self.near_index[self.near_first[j]:self.near_first[j + 1]].tolist()
        dist = [_point_segment_distance(at0, at1, x[c], y[c], x[c + 1], y[c + 1]) for c in near]
        best = min(dist)
        if not best < 0.1 * _NEIGHBOUR_DEG:  # pragma: no cover - a crossing lies on its chord
            k = region.piece_index_at(at0, at1)
            assert k is not None
            return (k, *_clearance_reference(region, k, np.array([at0, at1])))
        k = min(self.piece[c] for c, v in zip(near, dist) if v == best)
        # line_locate_point: the first chord of piece k nearest to ``at``, and the length up to there
        mine = sorted((self.pos[c], c, v) for c, v in zip(near, dist) if self.piece[c] == k)
        least = min(v for _, _, v in mine)
        c = next(c for _, c, v in mine if v == least)
        s = _measure(self.start[c], self.length[c], _projection_factor(at0, at1, x[c], y[c], x[c + 1], y[c + 1]))
        return k, math.inf if self.piece_rings[k] else float(min(s, self.piece_lengths[k] - s)), s

    def piece_path(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Piece ``k``'s vertices (rows of (x, y)), its chords' lengths and the length along it at
        each vertex: the numbers :meth:`piece_and_clearance` measures with."""
        r0 = self.piece_rows[k]
        r1 = (self.piece_rows[k + 1] if k + 1 < len(self.piece_rows) else len(self.xy)) - 1  # (a NaN row after each)
        lengths = self.length_a[r0:r1 - 1]
        along = np.append(self.start_a[r0:r1 - 1], self.start_a[r1 - 2] + self.length_a[r1 - 2])  # a piece has >= 2 vertices
        return self.xy[r0:r1], lengths, along


_BOUNDARIES: dict[int, tuple[weakref.ref, _Boundary]] = {}


def piece_path(region: Region, piece: BoundaryPiece) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vertices (rows of (x, y)) of ``piece``, one of ``region``'s pieces, its chords' lengths and
    the length along it at each vertex, as GEOS measures along a line (the lengths added chord by
    chord): the numbers a :class:`Crossing`'s ``piece_along_deg`` is measured with.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> from palmopt.regions import regions
    >>> region = regions(default_part(), Device())["L:1-2"]
    >>> xy, lengths, along = piece_path(region, region.pieces[0])
    >>> len(xy) == len(lengths) + 1 == len(along), float(along[-1]) == float(np.add.accumulate(lengths)[-1])
    (True, True)
    """
    bnd = _boundary(region)
    return bnd.piece_path(bnd.piece_ids[id(piece)])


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


def _members(start: np.ndarray, count: np.ndarray, width: int, pad: int) -> np.ndarray:
    """A table (width, rows + 1) of consecutive members: per range (start, count) of members, rows
    of ``width`` (the last of a range filled with ``pad``), and a last row of ``pad``."""
    first = np.concatenate([np.arange(a, a + n, width) for a, n in zip(start.tolist(), count.tolist())] + [np.empty(0)]).astype(np.intp)
    ends = np.repeat(start + count, (count + width - 1) // width) if width else np.empty(0, dtype=np.intp)
    slot = first[None, :] + np.arange(width)[:, None]
    return np.concatenate([np.where(slot < ends[None, :], slot, pad), np.full((width, 1), pad)], 1).astype(np.intp)


def _boxes(members: np.ndarray, lo_hi: np.ndarray) -> np.ndarray:
    """The boxes of the columns of a table of members (indices into the members' boxes ``lo_hi``,
    rows xlo, xhi, ylo, yhi; -1: none; a column of none gets NaN): rows xlo, xhi, ylo, yhi,
    centre x, centre y, half width, half height (the half sizes padded by _BLOCK_PAD_DEG)."""
    some = members >= 0
    at = np.maximum(members, 0)
    with np.errstate(invalid="ignore"):
        values = lo_hi[:, at] if lo_hi.shape[1] else np.zeros((4,) + members.shape)
        lo_x, lo_y = (np.where(some, values[k], np.inf).min(0) for k in (0, 2))
        hi_x, hi_y = (np.where(some, values[k], -np.inf).max(0) for k in (1, 3))
        empty = ~some.any(0)
        lo_x, hi_x, lo_y, hi_y = (np.where(empty, np.nan, v) for v in (lo_x, hi_x, lo_y, hi_y))
        return np.stack([lo_x, hi_x, lo_y, hi_y, 0.5 * (lo_x + hi_x), 0.5 * (lo_y + hi_y),
                         0.5 * (hi_x - lo_x) + _BLOCK_PAD_DEG, 0.5 * (hi_y - lo_y) + _BLOCK_PAD_DEG])


class _Stack:
    """The :class:`_Boundary` arrays of several regions stacked, so that motions in different
    regions are stepped by the same vectorised calls (:func:`_step_many`).

    Vertex rows, chords, pieces and blocks of region ``r`` follow those of the regions before it:
    a chord ``j`` (a vertex row, as in :class:`_Boundary`) and a piece ``k`` are global indices
    here, and every array is its region's array with those offsets, so elementwise the same
    numbers. Per region the range of its blocks; per run its region, an index into ``regions``.
    """

    def __init__(self, regions: list[Region]) -> None:
        self.bounds = bounds = [_boundary(r) for r in regions]
        rows_at = np.cumsum([0] + [len(b.xa) for b in bounds])  # vertex rows before each region
        chords_at = np.cumsum([0] + [len(b.rows) for b in bounds])
        pieces_at = np.cumsum([0] + [len(r.pieces) for r in regions])
        self.rows_at, self.pieces_at = rows_at, pieces_at

        def stack(name: str, offsets: np.ndarray | None = None) -> np.ndarray:
            parts = [getattr(b, name) for b in bounds]
            if offsets is not None:
                parts = [p + o for p, o in zip(parts, offsets)]
            return np.concatenate(parts) if parts else np.empty(0)

        self.xa, self.ya = stack("xa"), stack("ya")
        self.x, self.y = self.xa.tolist(), self.ya.tolist()
        self.lines: list[tuple[int, int, int, int] | None] = [None] * len(self.xa)
        self.rows = stack("rows", rows_at).astype(np.intp)
        self.px, self.py, self.qx, self.qy = stack("px"), stack("py"), stack("qx"), stack("qy")
        self.xlo, self.xhi, self.ylo, self.yhi = stack("xlo"), stack("xhi"), stack("ylo"), stack("yhi")
        self.chord_table = np.stack([self.px, self.py, self.qx, self.qy, self.xlo, self.xhi, self.ylo, self.yhi]).reshape(8, -1)
        self.side_from_a, self.side_to_a = stack("side_from_a"), stack("side_to_a")
        self.piece_a = np.concatenate([np.where(b.piece_a >= 0, b.piece_a + o, -1) for b, o in zip(bounds, pieces_at)]
                                      ).astype(np.intp) if bounds else np.empty(0, dtype=np.intp)
        self.start_a, self.length_a, self.pos_a = stack("start_a"), stack("length_a"), stack("pos_a").astype(np.intp)
        near_sizes = np.concatenate([np.diff(b.near_first) for b in bounds]) if bounds else np.empty(0, dtype=np.intp)
        self.near_first = np.concatenate([[0], np.cumsum(near_sizes)]).astype(np.intp)
        self.near_index = np.concatenate([b.near_index + o for b, o in zip(bounds, rows_at)] + [np.empty(0, dtype=np.intp)]).astype(np.intp)
        self.piece_lengths_a = np.array([v for b in bounds for v in b.piece_lengths] + [0.0])
        self.piece_rings_a = np.array([v for b in bounds for v in b.piece_rings] + [False])
        self.pieces = [p for r in regions for p in r.pieces]
        self.piece_region = np.repeat(np.arange(len(regions)), np.diff(pieces_at)).astype(np.intp)
        self.piece_moves = np.array([p.kind in ("transition", "formation change") for p in self.pieces], dtype=bool)
        self.row_region = np.repeat(np.arange(len(regions)), np.diff(rows_at)).astype(np.intp)
        # a tree of boxes per region: blocks of _FANOUT[0] consecutive chords of a region (compact:
        # consecutive along a piece), groups of _FANOUT[1] consecutive blocks, and so on; per region
        # its top groups. Every table is laid out with its members first, then its rows, so that one
        # gather gives (member, row) arrays with contiguous rows; each pads with a last, empty row
        # (a NaN box, which meets nothing).
        start, count = chords_at[:-1].astype(np.intp), np.diff(chords_at).astype(np.intp)
        members = self.block_chord = _members(start, count, _FANOUT[0], -1)
        self.block_ends = np.where(members >= 0, np.stack([self.px, self.py, self.qx, self.qy])[:, np.maximum(members, 0)]
                                   if len(self.px) else 0.0, np.nan)
        box = _boxes(members, np.stack([self.xlo, self.xhi, self.ylo, self.yhi]))
        self.levels: list[tuple[np.ndarray | None, np.ndarray]] = [(None, box)]  # (members, boxes), from the top down
        for below, width in zip(_FANOUT[:-1], _FANOUT[1:]):
            count = (count + below - 1) // below  # per region, its nodes of the level below
            start = np.concatenate([[0], np.cumsum(count)])[:-1].astype(np.intp)
            pad = box.shape[1] - 1
            members = _members(start, count, width, pad)
            box = _boxes(np.where(members < pad, members, -1), box[:4])
            self.levels.insert(0, (members, box))
        count = (count + _FANOUT[-1] - 1) // _FANOUT[-1]
        start = np.concatenate([[0], np.cumsum(count)])[:-1].astype(np.intp)
        self.region_top = _members(start, count, int(count.max()) if len(count) else 0, box.shape[1] - 1)[:, :-1]
        # the boxes again in single precision (half the memory traffic), widened by far more than
        # single-precision rounding of the tests can err, for motions within ``limit32`` of 0
        extent = np.abs(self.chord_table[4:]) if self.chord_table.size else np.zeros((4, 1))
        self.limit32 = 2.0 * float(extent.max()) + 1.0
        pad = 2.0 ** -16 * self.limit32
        widen = np.array([-pad, pad, -pad, pad, 0.0, 0.0, pad, pad])[:, None]
        self.levels32 = [(members, (box + widen).astype(np.float32)) for members, box in self.levels]
        self.scale = np.array([max(b.scale, 1.0) for b in bounds])
        self.prepared = np.array([b.prepared for b in bounds] + [None], dtype=object)[:-1]
        self._geos: np.ndarray | None = None

    def hits_many(self, a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray, length: np.ndarray,
                  after: np.ndarray, reg: np.ndarray, regions: list[Region]) -> _Hits:
        """:meth:`_Boundary.hits` of many runs at once (their starts, ends, lengths, the fractions
        they are at, their regions: indices into ``regions``, the regions stacked), with arrays
        over runs x chords of their regions.

        Each run is tested against its region's blocks' boxes first (the boxes overlap, and the
        block's box reaches within 2 tol of the run's line), then against the chords of those
        blocks with exactly the floating-point expressions of :meth:`_Boundary.hits`, elementwise
        (so the same decisions, bit for bit): envelope, side of each end, straddle, near-parallel,
        the fraction t and its slack. Proper crossings are met at the exactly rounded intersection
        (:func:`_meet_many`, :func:`_meet` for the few it cannot certify); GEOS's rules at chord
        ends are applied vectorised. Where :meth:`_Boundary.hits` gives up on a run (a chord along
        the motion's line, or crossing it at an angle below 1e-6 rad), only those chords are left
        to GEOS, as the reference asks it: ``shapely.intersection`` of the motion with the region's
        own boundary segment, where ``shapely.intersects`` says they meet.
        """
        d0, d1 = b0 - a0, b1 - a1
        found = _Hits(a0, a1, d0, d1, length)
        size = np.abs(d0) + np.abs(d1)
        big = np.maximum(np.maximum(np.abs(a0), np.abs(a1)), self.scale[reg])
        err = 4e-15 * big * size
        tol = 250.0 * err
        xmin, xmax = np.minimum(a0, b0), np.maximum(a0, b0)
        ymin, ymax = np.minimum(a1, b1), np.maximum(a1, b1)
        # runs x the top groups of their regions, then x the members of the groups met, down to the
        # blocks met: boxes overlap, and the box reaches within 2 tol of the run's line
        # (the box's centre c is within hw |d1| + hh |d0| + 2 tol of the line, as (c - a) x d, here
        # c x d - a x d: its rounding differs by far less than the boxes' padding)
        run = np.stack([xmin, xmax, ymin, ymax, d1, d0, a0 * d1 - a1 * d0, np.abs(d1), np.abs(d0), 2.0 * tol])
        levels = self.levels
        if max(-float(xmin.min()), float(xmax.max()), -float(ymin.min()), float(ymax.max())) <= self.limit32:
            # single precision: its rounding (below 2^-24 of the terms, some 1e-4 (|d0| + |d1|)
            # degrees here) is far inside the boxes' widening (2^-16 limit32 (|d0| + |d1|))
            run, levels = run.astype(np.float32), self.levels32
        ri = np.arange(len(a0))
        kids = self.region_top[:, reg]
        for members, box in levels:
            xlo, xhi, ylo, yhi, cx, cy, hw, hh = np.take(box, kids, axis=1)
            X0, X1, Y0, Y1, D1, D0, C, AD1, AD0, T2 = np.take(run, ri, axis=1)
            meet = ((xlo <= X1) & (xhi >= X0) & (ylo <= Y1) & (yhi >= Y0)
                    & (np.abs(cx * D1 - cy * D0 - C) <= hw * AD1 + hh * AD0 + T2))
            n, m = np.nonzero(meet)
            ri, kids = ri[m], kids[n, m]
            if members is not None:
                kids = members[:, kids]
        # per pair (run, block met) its chords, with the side of each end of the run's line
        T, A0, A1, D0, D1 = tol[ri], a0[ri], a1[ri], d0[ri], d1[ri]
        px, py, qx, qy = np.take(self.block_ends, kids, axis=2)
        sp = (px - A0) * D1 - (py - A1) * D0  # (NaN for the empty places of blocks)
        sq = (qx - A0) * D1 - (qy - A1) * D0
        side = ((sp <= T) | (sq <= T)) & ((sp >= -T) | (sq >= -T))
        n, m = np.nonzero(side)
        pr, pc, sp, sq = ri[m], self.block_chord[n, kids[m]], sp[n, m], sq[n, m]
        # per pair (run, chord) from here: the run's values and the chord's, gathered in one go each
        runs = np.stack([a0, a1, b0, b1, d0, d1, tol, err, size, big, length * length, after, xmin, xmax, ymin, ymax])
        A0, A1, B0, B1, D0, D1, T, E, S, BIG, L2, F, X0, X1, Y0, Y1 = pair = np.take(runs, pr, axis=1)
        px, py, qx, qy, xlo, xhi, ylo, yhi = chord = np.take(self.chord_table, pc, axis=1)
        env = (xhi >= X0) & (xlo <= X1) & (yhi >= Y0) & (ylo <= Y1)
        if not env.all():
            pr, pc, sp, sq, pair, chord = pr[env], pc[env], sp[env], sq[env], pair[:, env], chord[:, env]
            A0, A1, B0, B1, D0, D1, T, E, S, BIG, L2, F, X0, X1, Y0, Y1 = pair
            px, py, qx, qy, xlo, xhi, ylo, yhi = chord
        if not len(pr):
            return found
        straddle = ((sp > T) & (sq < -T)) | ((sp < -T) & (sq > T))
        along = ~straddle & (np.abs(sp) <= T) & (np.abs(sq) <= T)
        den = np.where(straddle, sp - sq, 1.0)
        ext = np.abs(qx - px) + np.abs(qy - py)
        parallel = straddle & (np.abs(den) < 1e-6 * S * ext)
        u = sp / den
        t = ((px + u * (qx - px) - A0) * D0 + (py + u * (qy - py) - A1) * D1) / L2
        slack = 4.0 * ((E * ext / np.abs(den) + 1e-15 * BIG) * S) / L2 + 1e-15
        off = (t + slack < 0.0) | (t - slack > 1.0) | (t + slack < F)
        proper = (slack < t) & (t < 1.0 - slack)
        # 0: no point; 1: a proper crossing (exact point, GEOS's rules if it fails); 2: GEOS's rules;
        # 3: GEOS itself (along the motion's line, or nearly parallel)
        code = np.where(straddle, np.where(off, 0, np.where(proper, 1, 2)), 2)
        code[along | parallel] = 3
        rows = self.rows[pc]
        x, y, lines = self.x, self.y, self.lines
        got: list[tuple[np.ndarray, ...]] = []  # (runs, fractions, chords, x, y, proper)
        # 1: proper crossings, at the exact intersection point correctly rounded
        one = np.nonzero(code == 1)[0]
        if len(one):
            a0o, a1o, b0o, b1o, d0o, d1o, _, _, _, _, l2o, fo, x0o, x1o, y0o, y1o = pair[:, one]
            p0, p1, q0, q1, lo0, hi0, lo1, hi1 = chord[:, one]
            if len(one) >= _MEET_MANY_MIN:
                ix, iy, exact = _meet_many(a0o, a1o, b0o, b1o, p0, p1, q0, q1)
            else:  # a few: one by one is quicker
                ix, iy, exact = np.empty(len(one)), np.empty(len(one)), np.zeros(len(one), dtype=bool)
            for m in np.nonzero(~exact)[0].tolist():
                i, j = int(pr[one[m]]), int(rows[one[m]])
                line = lines[j]
                if line is None:
                    line = lines[j] = _homogeneous(x[j], y[j], x[j + 1], y[j + 1])
                ix[m], iy[m] = _meet(_homogeneous(float(a0[i]), float(a1[i]), float(b0[i]), float(b1[i])), line) or (math.nan, math.nan)
            inside = ((x0o <= ix) & (ix <= x1o) & (y0o <= iy) & (iy <= y1o) & (lo0 <= ix) & (ix <= hi0) & (lo1 <= iy) & (iy <= hi1))
            f = ((ix - a0o) * d0o + (iy - a1o) * d1o) / l2o
            k = inside & (f > fo)
            got.append((pr[one][k], f[k], rows[one][k], ix[k], iy[k], np.ones(int(k.sum()), dtype=bool)))
            code[one[~inside]] = 2  # GEOS's rules decide
        # 2: GEOS's rules (_segment_points): none, or an end of one on the other's line, vectorised;
        # a crossing point near the ends, in Python
        two = np.nonzero(code == 2)[0]
        if len(two):
            a0t, a1t, b0t, b1t, d0t, d1t, _, _, _, _, l2t, ft = pair[:12, two]
            p0, p1, q0, q1 = chord[:4, two]
            pq1, pq2 = _orientations(a0t, a1t, b0t, b1t, p0, p1), _orientations(a0t, a1t, b0t, b1t, q0, q1)
            qp1, qp2 = _orientations(p0, p1, q0, q1, a0t, a1t), _orientations(p0, p1, q0, q1, b0t, b1t)
            apart = (pq1 * pq2 > 0) | (qp1 * qp2 > 0)
            zero = (pq1 == 0) | (pq2 == 0) | (qp1 == 0) | (qp2 == 0)
            collinear = (pq1 == 0) & (pq2 == 0) & (qp1 == 0) & (qp2 == 0)
            touch = ~apart & zero & ~collinear
            a_end = ((a0t == p0) & (a1t == p1)) | ((a0t == q0) & (a1t == q1))
            b_end = ((b0t == p0) & (b1t == p1)) | ((b0t == q0) & (b1t == q1))
            # the first that holds of: a is an end of the chord, b is, p on the motion's line, q, a on the chord's (else b)
            ix, iy = b0t, b1t
            for holds, vx, vy in ((qp1 == 0, a0t, a1t), (pq2 == 0, q0, q1), (pq1 == 0, p0, p1), (b_end, b0t, b1t), (a_end, a0t, a1t)):
                ix, iy = np.where(holds, vx, ix), np.where(holds, vy, iy)
            f = ((ix - a0t) * d0t + (iy - a1t) * d1t) / l2t
            k = touch & (f > ft)
            got.append((pr[two][k], f[k], rows[two][k], ix[k], iy[k], np.zeros(int(k.sum()), dtype=bool)))
            hi, hf, hj, hx, hy = [], [], [], [], []
            for m in np.nonzero(~apart & ~touch)[0].tolist():
                i, j = int(pr[two[m]]), int(rows[two[m]])
                ra0, ra1, rd0, rd1, length2 = float(a0[i]), float(a1[i]), float(d0[i]), float(d1[i]), float(l2t[m])
                for sx, sy in _segment_points(ra0, ra1, float(b0[i]), float(b1[i]), x[j], y[j], x[j + 1], y[j + 1]):
                    fs = ((sx - ra0) * rd0 + (sy - ra1) * rd1) / length2
                    if fs > after[i]:
                        hi.append(i), hf.append(fs), hj.append(j), hx.append(sx), hy.append(sy)
            if hi:
                got.append((np.array(hi, dtype=np.intp), np.array(hf), np.array(hj, dtype=np.intp), np.array(hx), np.array(hy),
                            np.zeros(len(hi), dtype=bool)))
        # 3: GEOS, pair by pair, as the reference: the points of shapely.intersection of the motion
        # and the region's own segment (where shapely.intersects says they meet)
        three = np.nonzero(code == 3)[0]
        if len(three):
            segs = shapely.linestrings(pair[:4, three].T.reshape(-1, 2, 2))
            theirs = self.geos_segments(regions)[pc[three]]
            meet = shapely.intersects(segs, theirs)
            three, segs, theirs = three[meet], segs[meet], theirs[meet]
            coords, m = shapely.get_coordinates(shapely.intersection(segs, theirs), return_index=True)
            w = three[m]
            f = ((coords[:, 0] - A0[w]) * D0[w] + (coords[:, 1] - A1[w]) * D1[w]) / L2[w]
            k = f > F[w]
            got.append((pr[w][k], f[k], rows[w][k], coords[k, 0], coords[k, 1], np.zeros(int(k.sum()), dtype=bool)))
        if got:
            found.run, found.f, found.chord, found.x, found.y, found.proper = (np.concatenate(v) for v in zip(*got))
        return found

    def geos_segments(self, regions: list[Region]) -> np.ndarray:
        """Per chord (in the order of ``rows``), its region's own boundary segment with its ends
        (:meth:`_Boundary.geos_segments`; ``regions`` are the regions stacked)."""
        if self._geos is None:
            parts = [b.geos_segments(region) for region, b in zip(regions, self.bounds)]
            self._geos = np.concatenate(parts) if parts else np.empty(0, dtype=object)
        return self._geos

    def exits_many(self, found: _Hits, reg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Of the hits of many runs (in regions ``reg``), each run's first exit (where the motion
        goes from inside to outside): (runs, fractions, chords), as :func:`_step` decides them for
        one run (by the side of the chord crossed where no other chord is near, else by shapely,
        one call per region)."""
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
        probe = np.nonzero(~decided & (f <= first[i]))[0]  # a later point cannot be the first exit
        if len(probe):  # each in its region, in one call
            leaves[probe] = ~shapely.contains_xy(self.prepared[reg[i[probe]]], sx[probe], sy[probe])
        k = np.nonzero(leaves)[0]
        k = k[np.lexsort((j[k], f[k], i[k]))]  # by run, then fraction, then chord: min((f, j)) per run
        keep = np.ones(len(k), dtype=bool)
        keep[1:] = i[k[1:]] != i[k[:-1]]
        k = k[keep]
        return i[k], f[k], j[k]

    def pieces_and_clearances(self, j: np.ndarray, at0: np.ndarray, at1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`piece_and_clearance` of points on chords ``j``, elementwise (the same arithmetic);
        piece -1 where none of the chords near ``j`` passes within 1e-7 degrees (ask that method).

        >>> from palmopt.parts import default_part
        >>> from palmopt.device import Device
        >>> from palmopt.regions import regions
        >>> region = regions(default_part(), Device())["L:1-2"]
        >>> b, one = _boundary(region), _Stack([region])  # one region: its chords and pieces keep their indices
        >>> j = b.rows[:3]; at0, at1 = b.xa[j], b.ya[j]   # at chord ends: the neighbours decide
        >>> k, clearance, along = one.pieces_and_clearances(j, at0, at1)
        >>> list(zip(k.tolist(), clearance.tolist(), along.tolist())) == [b.piece_and_clearance(None, *v) for v in zip(j.tolist(), at0.tolist(), at1.tolist())]
        True
        """
        if not len(j):
            return j, np.empty(0), np.empty(0)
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
        return k, clearance, s


_STACKS: list[tuple[tuple[weakref.ref, ...], _Stack]] = []
#: Stacks kept (the planner walks one region map again and again; tests make many).
_STACKS_KEPT = 4


def _stack(regions: list[Region]) -> _Stack:
    """The cached :class:`_Stack` of these regions, in this order (held by weak references)."""
    _STACKS[:] = [e for e in _STACKS if all(ref() is not None for ref in e[0])]
    for refs, stack in _STACKS:
        if len(refs) == len(regions) and all(ref() is r for ref, r in zip(refs, regions)):
            return stack
    stack = _Stack(regions)
    _STACKS.insert(0, (tuple(weakref.ref(r) for r in regions), stack))
    del _STACKS[_STACKS_KEPT:]
    return stack


# --- the walk --------------------------------------------------------------------------------------


class _Run:
    """One motion being walked: where it is (label, fraction) and its result so far."""

    __slots__ = ("result", "label", "fraction", "a0", "a1", "b0", "b1", "d0", "d1", "length", "big", "err", "tol", "line", "done")

    def __init__(self, label: str, start_deg: tuple[float, float], end_deg: tuple[float, float]) -> None:
        self.result = Walk(label)
        self.label: str | None = label
        self.fraction = 0.0
        self.a0, self.a1 = float(start_deg[0]), float(start_deg[1])
        self.b0, self.b1 = float(end_deg[0]), float(end_deg[1])
        self.d0, self.d1 = self.b0 - self.a0, self.b1 - self.a1
        self.length = math.nan  # np.hypot(d0, d1), set for many runs in one call by their maker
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
    found = [bnd.hits(region, r, bnd.candidates([r])[0]) for r in runs]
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
        _cross(r, region, f, at0, at1, *bnd.piece_and_clearance(region, j, at0, at1))


class _Batch:
    """The motions of one :func:`walks_from` call as arrays (starts, ends, lengths; per motion the
    state it is in, as an index into ``names``, and the fraction it has reached) and their results
    so far (crossings; outcome and reason of those that ended otherwise than resting)."""

    def __init__(self, motions: Sequence[tuple[str, tuple[float, float], tuple[float, float]]]) -> None:
        n = len(motions)
        self.start = [m[0] for m in motions]
        ends = np.array([(a[0], a[1], b[0], b[1]) for _, a, b in motions], dtype=float).reshape(n, 4).T
        self.a0, self.a1, self.b0, self.b1 = (np.ascontiguousarray(v) for v in ends)
        self.d0, self.d1 = self.b0 - self.a0, self.b1 - self.a1
        self.length = np.hypot(self.d0, self.d1)  # as _Run measures one
        self.names: list[str | None] = list(dict.fromkeys(self.start))
        self.ids: dict[str | None, int] = {label: k for k, label in enumerate(self.names)}
        self.state = np.fromiter(map(self.ids.__getitem__, self.start), dtype=np.intp, count=n)
        self.fraction = np.zeros(n)
        self.alive = np.ones(n, dtype=bool)
        self.final = np.full(n, -1, dtype=np.intp)  # state at the end (index into names), -1 for none
        self.crossings: list[list[Crossing]] = [[] for _ in range(n)]
        self.outcome: dict[int, tuple[WalkOutcome, str]] = {}
        self.next_state: tuple[_Stack, np.ndarray] | None = None
        self.region_of: list[Region | None] = []
        self.exact: list[bool] = []
        self.exact_a = np.zeros(0, dtype=bool)

    def id(self, label: str | None) -> int:
        """The index of a state in ``names`` (added if new)."""
        k = self.ids.get(label)
        if k is None:
            k = self.ids[label] = len(self.names)
            self.names.append(label)
        return k

    def regions(self, region_map: dict[str, Region]) -> tuple[list[Region | None], np.ndarray]:
        """Per state (index into ``names``): its region (None if the map has none), and whether
        that region's boundary is exact (:attr:`_Boundary.exact`)."""
        if len(self.region_of) < len(self.names):
            for label in self.names[len(self.region_of):]:
                region = region_map.get(label)  # type: ignore[arg-type]
                self.region_of.append(region)
                self.exact.append(region is not None and _boundary(region).exact)
            self.exact_a = np.array(self.exact, dtype=bool)
        return self.region_of, self.exact_a

    def finish(self, i: int, outcome: WalkOutcome, reason: str) -> None:
        self.outcome[i] = (outcome, reason)
        self.alive[i] = False

    def rest(self, idx: np.ndarray, state: int) -> None:
        """Motions ``idx`` end in ``state``, resting."""
        self.final[idx] = state
        self.alive[idx] = False

    def runs(self, idx: np.ndarray, label: str) -> list[_Run]:
        """Motions ``idx`` (all in state ``label``) as :class:`_Run` objects, for the one-by-one steps."""
        out = []
        for i in idx.tolist():
            r = _Run.__new__(_Run)
            r.result = Walk(self.start[i], self.crossings[i])
            r.label, r.fraction = label, float(self.fraction[i])
            r.a0, r.a1, r.b0, r.b1 = float(self.a0[i]), float(self.a1[i]), float(self.b0[i]), float(self.b1[i])
            r.d0, r.d1, r.length = float(self.d0[i]), float(self.d1[i]), float(self.length[i])
            r.big = r.err = r.tol = 0.0
            r.line, r.done = None, False
            out.append(r)
        return out

    def absorb(self, idx: np.ndarray, runs: list[_Run]) -> None:
        """Take back the state of motions ``idx`` from their :class:`_Run` objects after a step."""
        for i, r in zip(idx.tolist(), runs):
            if r.done:
                self.alive[i] = False
                if r.result.outcome == "resting":
                    self.final[i] = self.id(r.result.final_label)
                else:
                    self.outcome[i] = (r.result.outcome, r.result.reason)
            else:
                self.state[i], self.fraction[i] = self.id(r.label), r.fraction

    def one_by_one(self, region: Region, label: str, idx: np.ndarray, step) -> None:  # type: ignore[no-untyped-def]
        """Step motions ``idx`` with ``step(region, label, runs)`` on :class:`_Run` objects."""
        runs = self.runs(idx, label)
        step(region, label, runs)
        self.absorb(idx, runs)

    def cross(self, stack: _Stack, regions: list[Region], idx: np.ndarray, f: np.ndarray, j: np.ndarray,
              at0: np.ndarray, at1: np.ndarray) -> None:
        """Motions ``idx`` cross chords ``j`` of the stacked regions at fractions ``f``, points
        ``at``: each is in the state the piece crossed leads to, or ends as it says (:func:`_cross`)."""
        k, clearance, along = stack.pieces_and_clearances(j, at0, at1)
        if (k < 0).any():  # pragma: no cover - a crossing lies on its chord
            for m in np.nonzero(k < 0)[0].tolist():
                r = int(stack.row_region[j[m]])
                kk, clearance[m], along[m] = stack.bounds[r].piece_and_clearance(regions[r], int(j[m] - stack.rows_at[r]), float(at0[m]), float(at1[m]))
                k[m] = kk + stack.pieces_at[r]
        if self.next_state is None or self.next_state[0] is not stack:  # per piece: the state it leads to
            self.next_state = (stack, np.array([self.id(p.next_label) for p in stack.pieces], dtype=np.intp))
        pieces, names, crossings, new = stack.pieces, self.names, self.crossings, object.__new__
        for i, s, ff, x, y, kk, c, sa in zip(idx.tolist(), self.state[idx].tolist(), f.tolist(), at0.tolist(), at1.tolist(),
                                             k.tolist(), clearance.tolist(), along.tolist()):
            # Crossing(names[s], piece.next_label, (x, y), ff, piece, c, sa), its fields set as the
            # frozen dataclass's __init__ sets them (object.__setattr__ each), in less time
            piece = pieces[kk]
            crossing = new(Crossing)
            fields = crossing.__dict__
            fields["from_label"] = names[s]
            fields["to_label"] = piece.next_label
            fields["at"] = (x, y)
            fields["fraction"] = ff
            fields["piece"] = piece
            fields["piece_clearance_deg"] = c
            fields["piece_along_deg"] = sa
            crossings[i].append(crossing)
        moves = stack.piece_moves[k]
        self.state[idx[moves]], self.fraction[idx[moves]] = self.next_state[1][k[moves]], f[moves]
        for i, kk in zip(idx[~moves].tolist(), k[~moves].tolist()):
            piece = pieces[kk]
            self.finish(i, piece.kind, piece.reason or piece.kind)  # type: ignore[arg-type]

    def walks(self) -> list[Walk]:
        names = self.names + [None]  # final -1: none
        walks = [Walk(s, c, names[k]) for s, c, k in zip(self.start, self.crossings, self.final.tolist())]
        for i, (outcome, reason) in self.outcome.items():
            walks[i].outcome, walks[i].reason = outcome, reason
        return walks


def _groups(keys: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(key, positions) per distinct key of an int array, keys ascending, positions in order."""
    if not len(keys):
        return []
    if (keys == keys[0]).all():
        return [(int(keys[0]), np.arange(len(keys)))]
    order = np.argsort(keys, kind="stable")
    ordered = keys[order]
    cuts = [0] + (np.flatnonzero(ordered[1:] != ordered[:-1]) + 1).tolist() + [len(order)]
    return [(int(ordered[c]), order[c:e]) for c, e in zip(cuts[:-1], cuts[1:])]


def _step_many(stack: _Stack, regions: list[Region], batch: _Batch, idx: np.ndarray, reg: np.ndarray) -> None:
    """:func:`_step` for many motions ``idx`` of a batch, each in region ``regions[reg]`` (of its
    state), with arrays over all of them at once (:meth:`_Stack.hits_many`,
    :meth:`_Stack.exits_many`): the same decisions, so the same crossings bit for bit."""
    starting = batch.fraction[idx] == 0.0
    if starting.any():  # a + 0 d: the start, where the state must exist
        first, where = idx[starting], reg[starting]
        for r, pos in _groups(where):
            mine = first[pos]
            if len(mine) > 64:  # the start points, each asked once
                z = np.empty(len(mine), dtype=complex)
                z.real, z.imag = batch.a0[mine], batch.a1[mine]
                points, which = np.unique(z, return_inverse=True)
                inside = np.array(stack.bounds[r].contains(list(zip(points.real.tolist(), points.imag.tolist()))), dtype=bool)[which]
            else:
                inside = np.array(stack.bounds[r].contains(list(zip(batch.a0[mine].tolist(), batch.a1[mine].tolist()))), dtype=bool)
            for i in mine[~inside].tolist():
                x, y = float(batch.a0[i]), float(batch.a1[i])
                if regions[r].depth(x, y) < -1e-9:
                    label = batch.names[batch.state[i]]
                    batch.finish(i, "uncertain", f"state {label} does not exist at {tuple(np.array([x, y]).round(6))}")
        alive = batch.alive[idx]
        idx, reg = idx[alive], reg[alive]
    a0, a1, b0, b1, length = batch.a0[idx], batch.a1[idx], batch.b0[idx], batch.b1[idx], batch.length[idx]
    tiny = length * length == 0.0  # its square underflows: GEOS's arithmetic copes
    odd = tiny | ~np.isfinite(a0 + a1 + b0 + b1)  # (not a number: one by one)
    if odd.any():
        lost, slots, small = idx[odd], reg[odd], tiny[odd]
        for state, pos in _groups(batch.state[lost]):
            region, label = regions[int(slots[pos[0]])], batch.names[state]
            batch.one_by_one(region, label, lost[pos][small[pos]], lambda region, label, runs: [_reference_step(region, r) for r in runs])
            batch.one_by_one(region, label, lost[pos][~small[pos]], _step)
        idx, reg, a0, a1, b0, b1, length = (v[~odd] for v in (idx, reg, a0, a1, b0, b1, length))
        if not len(idx):
            return
    found = stack.hits_many(a0, a1, b0, b1, length, batch.fraction[idx], reg, regions)
    i, f, j = stack.exits_many(found, reg)
    crossed = np.zeros(len(idx), dtype=bool)
    crossed[i] = True
    batch.rest(idx[~crossed], batch.state[idx[~crossed]])
    batch.cross(stack, regions, idx[i], f, j, found.a0[i] + f * found.d0[i], found.a1[i] + f * found.d1[i])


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
    _cross(r, region, f, at0, at1, k, *_clearance_reference(region, k, np.array([at0, at1])))


def _cross(r: _Run, region: Region, f: float, at0: float, at1: float, k: int, clearance: float, along: float) -> None:
    piece = region.pieces[k]
    r.result.crossings.append(Crossing(r.label, piece.next_label, (at0, at1), f, piece, clearance, along))  # type: ignore[arg-type]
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
    together: at each step the motions share vectorised tests, whichever state they started from
    and whichever region they are in (the same results as one call each).

    >>> [w.final_label for w in walks_from({}, [("L:0-1", (10.0, 10.0), (10.0, 10.0))])]
    [None]
    """
    if len(motions) < _VECTOR_MIN:  # never enough for the arrays: one by one, without the batch's arrays
        return _walks_one_by_one(region_map, motions)
    with paused_gc():  # the results are many small objects: the collector would traverse the heap again and again
        return _walks_from(region_map, motions)


def _walks_one_by_one(region_map: dict[str, Region],
                      motions: Sequence[tuple[str, tuple[float, float], tuple[float, float]]]) -> list[Walk]:
    """:func:`walks_from` for a few motions: :func:`_step` on :class:`_Run` objects, per state."""
    runs = [_Run(start_label, a, b) for start_label, a, b in motions]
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


def _walks_from(region_map: dict[str, Region],
                motions: Sequence[tuple[str, tuple[float, float], tuple[float, float]]]) -> list[Walk]:
    batch = _Batch(motions)
    stacked: tuple[_Stack, list[Region], dict[int, int]] | None = None
    for _ in range(MAX_CROSSINGS):
        active = np.flatnonzero(batch.alive)
        if not len(active):
            break
        region_of, exact = batch.regions(region_map)
        states = batch.state[active]
        if not exact[states].all():
            for state, pos in _groups(states[~exact[states]]):
                label, idx = batch.names[state], active[~exact[states]][pos]
                region = region_of[state]
                if region is None:
                    for i in idx.tolist():
                        batch.finish(i, "uncertain", f"no region for state {label!r}")
                    continue
                still = batch.length[idx] == 0.0
                batch.rest(idx[still], state)
                if not still.all():
                    batch.one_by_one(region, label, idx[~still], _step)  # type: ignore[arg-type]
            active, states = active[exact[states]], states[exact[states]]
        still = batch.length[active] == 0.0
        if still.any():
            batch.rest(active[still], states[still])
            active, states = active[~still], states[~still]
        if len(active) >= _VECTOR_MIN:
            if stacked is None:
                regions = [r for r in region_map.values() if _boundary(r).exact]
                stacked = (_stack(regions), regions, {id(r): n for n, r in enumerate(regions)})
            stack, regions, slot = stacked
            slots = np.array([slot.get(id(r), -1) for r in region_of], dtype=np.intp)
            _step_many(stack, regions, batch, active, slots[states])
        else:
            for state, pos in _groups(states):
                batch.one_by_one(region_of[state], batch.names[state], active[pos], _step)  # type: ignore[arg-type]
    for i in np.flatnonzero(batch.alive).tolist():
        batch.finish(i, "uncertain", f"more than {MAX_CROSSINGS} crossings on one motion")
    return batch.walks()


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


def _clearance_reference(region: Region, k: int, at: np.ndarray) -> tuple[float, float]:
    """Distance along the boundary from ``at`` to the nearer end of piece ``k`` (degrees; inf on a
    ring) and the length along the piece to ``at``."""
    lines, lengths, rings = region._piece_lines
    s = float(shapely.line_locate_point(lines[k], shapely.points(at)))
    return math.inf if rings[k] else float(min(s, float(lengths[k]) - s)), s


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
        crossing = Crossing(label, piece.next_label, (float(at[0]), float(at[1])), f, piece, *_clearance_reference(region, k, at))  # type: ignore[arg-type]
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
