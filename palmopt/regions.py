"""Equivalence regions: where in the (phi_L, phi_R) plane each frictionless state exists.

Every frictionless state is an edge flush on a palm (:mod:`palmopt.states`), so the candidate
regions are one per hull edge and palm, labelled like the states (``"L:2-3"``). A region is shapely
geometry in **degrees** (x = phi_left, y = phi_right), clipped to the device's joint limits, and
its boundary is cut into pieces labelled with what crossing them does: the state that follows
under the frictionless low-energy rule, the part leaving the palms, or a joint limit.

How it is computed: the vectorised existence rule of :mod:`palmopt.flush` on a grid (1 degree),
filled contours of it (contourpy), every contour vertex moved onto the true boundary by bisection
along its grid edge, then chords refined by bisection along their normals until the polygon is
within ``BOUNDARY_TOLERANCE_DEG`` of the true boundary everywhere it was checked. Where a feature
thinner than a grid cell gave the contour the wrong topology (a notch or strip of non-existence
passing between grid nodes, as in the house's R:0-1; a band cut where it crosses a cell between
its nodes; a wedge cut where it gets thinner than a cell), the points the refinement sampled
disagree with the map: along chord normals, and either side of every chord (``CHORD_CHECK_DEG``,
0.03 degrees: a chord across which the rule does not change is a cut the truth does not have).
Those cells are contoured again on a grid 8 and then 64 times finer, and the windows' own samples
checked again, round after round (:func:`_repair`), so a wedge or strip is followed past a
window's border cell by cell. The repair also checks samples along the openings where the corner
on the other palm changes (every ``SEED_STEP_DEG``, 0.25 degrees; 0 turns it off), next to which
many of the many-vertex parts' strips thinner than the grid lie (:func:`_switch_seeds`). The tips
of wedges and notches thinner than the finest window grid, which the contour cuts off with a chord
oblique to the feature (both chord checks land beside it), are then traced by the rule itself
(:func:`_extend_tips`): the two boundary curves are bisected across the feature step after step
from the cut until they meet, and the traced polygon is added to the region or cut out of it.
Features that no grid node and no sample sees (a region thinner than a grid cell everywhere and
away from any boundary) can still be missed; that is the stated resolution
(tests/test_regions_scan.py names what the lattice checks).

Boundary pieces: the outcome of crossing the boundary is computed for every chord of the
boundary (``LABEL_SPACING_DEG = 0``; a positive spacing samples the boundary that often and
bisects between differing samples, which misses a stretch lying wholly between two equal samples:
benchmarks/results/regions_speed.md counts what it missed per part). The states of a part
are computed in groups (:data:`STATES_PER_BATCH`): their existence rules in shared numpy batches
(:class:`_Rules`), their crossing outcomes in numpy batches (:class:`_Curves`) that give the
scalar rule's answer, leaving to it (:func:`_crossing_outcome`) only what lies within rounding
margins of its thresholds. The maps are bit for bit those of the one-state, one-chord code.

>>> from palmopt.parts import default_part
>>> from palmopt.device import Device
>>> r = region(default_part(), Device(), "L", (1, 2))
>>> r.label, r.contains(20, 40), r.contains(80, 40)
('L:1-2', True, False)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np
import shapely
from contourpy import FillType, contour_generator
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from .continuation import SAME_MINIMUM_RAD, descend
from .device import PALMS, Configuration, Device, Palm
from .flush import FlushRule, kink_terms, wedged_translation
from .forked import checked_workers, forked_pool
from .part import Part
from .potential import COINCIDENT_BREAKPOINTS_RAD, TWO_PI, Breakpoint, PotentialCurve, wrap
from .states import SLOPE_TOLERANCE, State, is_kink_minimum, kink_state

GRID_STEP_DEG = 1.0
BOUNDARY_TOLERANCE_DEG = 0.01
BISECTION_STEPS = 26  # from a 1-degree bracket: 1.5e-8 degrees
MAX_REFINEMENT_DEPTH = 8
#: How far beyond the boundary a crossing is judged, degrees.
CROSSING_STEP_DEG = 1e-6

PieceKind = Literal["transition", "formation change", "left the palms", "joint limit", "uncertain"]


@dataclass(frozen=True)
class BoundaryPiece:
    """A stretch of a region's boundary with one outcome for crossing it outwards.

    ``line`` is in degrees; ``next_label`` is the state that follows a ``transition`` (the part
    moves to another minimum of U) or a ``formation change`` (the same minimum continues under
    another label, as where a flush edge's state meets a double flush and continues as the other
    palm's flush edge; no energy is released).
    """

    line: LineString
    kind: PieceKind
    next_label: str | None
    reason: str = ""

    @property
    def outcome(self) -> str:
        """Short text: the next state's label, or the kind."""
        return self.next_label if self.next_label is not None else self.kind  # type: ignore[return-value]


@dataclass
class Region:
    """The equivalence region of one frictionless state (degrees; x = phi_left, y = phi_right)."""

    label: str
    palm: Palm
    edge: tuple[int, int]
    geometry: BaseGeometry
    pieces: list[BoundaryPiece] = field(default_factory=list)

    @property
    def is_empty(self) -> bool:
        return self.geometry.is_empty

    @functools.cached_property
    def boundary(self) -> BaseGeometry:
        """The region's boundary (cached and prepared for repeated queries)."""
        b = self.geometry.boundary
        shapely.prepare(b)
        return b

    @functools.cached_property
    def _prepared(self) -> BaseGeometry:
        shapely.prepare(self.geometry)  # in place; answers are unchanged, repeated queries faster
        return self.geometry

    @functools.cached_property
    def segments(self) -> tuple[np.ndarray, shapely.STRtree]:
        """The boundary's chords as 2-point lines and an STR tree over them (cached).

        Used by :func:`palmopt.walk.walk` to find where a motion meets the boundary without
        intersecting it with the whole boundary.
        """
        chords = [np.stack([c[:-1], c[1:]], 1) for c in
                  (shapely.get_coordinates(ring) for ring in shapely.get_parts(self.geometry.boundary))]
        ends = np.concatenate(chords) if chords else np.empty((0, 2, 2))
        lines = shapely.linestrings(ends) if len(ends) else np.empty(0, dtype=object)
        return lines, shapely.STRtree(lines)

    @functools.cached_property
    def _piece_lines(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lines, lengths, is_ring) of the pieces, as arrays (cached)."""
        lines = np.array([p.line for p in self.pieces] + [None], dtype=object)[:-1]
        return lines, shapely.length(lines), shapely.is_ring(lines)

    def __getstate__(self) -> dict:
        # caches (prepared geometry, trees) are rebuilt on demand, never pickled
        return {k: v for k, v in self.__dict__.items() if k in ("label", "palm", "edge", "geometry", "pieces")}

    def contains(self, phi_left_deg: float, phi_right_deg: float, margin_deg: float = 0.0) -> bool:
        """Whether the configuration lies inside the region, at least ``margin_deg`` from its boundary."""
        if not shapely.contains_xy(self._prepared, phi_left_deg, phi_right_deg):
            return False
        return margin_deg <= 0.0 or float(shapely.distance(self.boundary, shapely.points(phi_left_deg, phi_right_deg))) >= margin_deg

    def depth(self, phi_left_deg: float, phi_right_deg: float) -> float:
        """Signed distance (degrees) from the boundary: positive inside, negative outside."""
        d = float(shapely.distance(self.boundary, shapely.points(phi_left_deg, phi_right_deg)))
        return d if shapely.contains_xy(self._prepared, phi_left_deg, phi_right_deg) else -d

    def piece_index_at(self, phi_left_deg: float, phi_right_deg: float) -> int | None:
        """Index in ``pieces`` of the boundary piece nearest to a configuration (the first on a tie)."""
        if not self.pieces:
            return None
        return int(np.argmin(shapely.distance(self._piece_lines[0], shapely.points(phi_left_deg, phi_right_deg))))

    def piece_at(self, phi_left_deg: float, phi_right_deg: float) -> BoundaryPiece | None:
        """The boundary piece nearest to a configuration (the first on a tie)."""
        k = self.piece_index_at(phi_left_deg, phi_right_deg)
        return None if k is None else self.pieces[k]


@functools.lru_cache(maxsize=32)
def domain(device: Device) -> Polygon:
    """The device's configurations in degrees: the joint-limit box with openings in (0, 180)."""
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    box = shapely.box(l0, r0, l1, r1)
    big = 1000.0
    valid = Polygon([(-big, big), (big, -big), (big, 180.0 - big), (180.0 - big, big)])  # phi_L + phi_R < 180
    if l0 + r0 <= 0.0:
        valid = valid.difference(Polygon([(0, 0), (1e-6, 0), (0, 1e-6)]))
    return box.intersection(valid)


#: Parts with at most this many hull corners are evaluated on every corner (gathering the three
#: that matter costs more than it saves).
_FEW_COLUMNS_MIN_HULL = 8
#: Angular guard (radians) around a change of the vertex touching the other palm: within it every
#: corner is evaluated, so that the support is the one the full rule finds.
_SUPPORT_GUARD_RAD = 1e-7
#: Rows per evaluation of :class:`_Rules` (bounds the (rows, hull) arrays).
_RULE_ROWS = 1 << 15


class _Rules:
    """The existence rules (:class:`palmopt.flush.FlushRule`) of several states of one part,
    evaluated together: row ``r`` of a call is tested against state ``which[r]``.

    Bitwise the same booleans as ``FlushRule.exists``: every row sees the very operations of the
    rule. For parts with more than ``_FEW_COLUMNS_MIN_HULL`` hull corners only three corners are
    evaluated per row: the flush edge's two ends (the lowest on palm P; every other corner lies
    higher by at least ``gap_p``, checked once per part) and the corner lowest on the other palm,
    found from the normal cone its direction falls in. Rows within ``_SUPPORT_GUARD_RAD`` of a
    change of that corner are evaluated on every corner. The minimum and argmin of the full rule
    then pick exactly the values computed here.

    >>> from palmopt.parts import default_part
    >>> rules = _Rules(default_part(), Device(), [("L", (1, 2)), ("R", (4, 0))])
    >>> rules(np.array([[20.0, 40.0], [20.0, 40.0]]), np.array([0, 1])).tolist()
    [True, False]
    """

    def __init__(self, part: Part, device: Device, states: list[tuple[Palm, tuple[int, int]]]) -> None:
        self.part, self.device, self.states = part, device, states
        self.rules = [FlushRule(part, palm, edge) for palm, edge in states]
        self.is_left = np.array([palm == "L" for palm, _ in states])
        self.outward = np.array([r.outward for r in self.rules])
        self.col_i = np.array([r.col_i for r in self.rules], dtype=int)
        self.col_j = np.array([r.col_j for r in self.rules], dtype=int)
        first = self.rules[0]
        self.hx, self.hy, self.cx, self.cy, self.slack = first.hx, first.hy, first.cx, first.cy, first.slack
        self.evaluations = 0
        hull = part.hull_points
        h = len(hull)
        radius = float(np.hypot(hull[:, 0], hull[:, 1]).max())
        edge_vectors = np.roll(hull, -1, axis=0) - hull
        outward = np.arctan2(-edge_vectors[:, 0], edge_vectors[:, 1])  # only for the lookup and guard
        self.outward_first = float(outward[0])
        self.cone = np.mod(outward - outward[0], TWO_PI)  # increasing for a counter-clockwise hull
        shortest = float(np.hypot(edge_vectors[:, 0], edge_vectors[:, 1]).min())
        # every corner off the flush edge lies above palm P by at least gap_p
        gap_p = min(float(np.min(np.delete((hull[r.col_i] - hull) @ np.array([math.cos(r.outward), math.sin(r.outward)]),
                                           [r.col_i, r.col_j]))) if h > 2 else math.inf for r in self.rules)
        self.few = (h > _FEW_COLUMNS_MIN_HULL and bool(np.all(np.diff(self.cone) > 0))
                    and gap_p > 1e-9 * radius and shortest * _SUPPORT_GUARD_RAD > 1e-11 * radius)

    def __call__(self, points: np.ndarray, which: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        which = np.asarray(which, dtype=int)
        self.evaluations += len(pts)
        if len(pts) <= _RULE_ROWS:
            return self._exists(pts, which)
        return np.concatenate([self._exists(pts[k:k + _RULE_ROWS], which[k:k + _RULE_ROWS]) for k in range(0, len(pts), _RULE_ROWS)])

    def _exists(self, pts: np.ndarray, which: np.ndarray) -> np.ndarray:
        """FlushRule.__call__ and .exists, row by row for the row's state (the same operations)."""
        phi_l = np.radians(pts[:, 0])
        phi_r = np.radians(pts[:, 1])
        cl, sl, cr, sr = np.cos(phi_l), np.sin(phi_l), np.cos(phi_r), np.sin(phi_r)
        nl0, nl1, nr0, nr1 = sl, cl, -sr, cr
        left = self.is_left[which]
        n0, n1 = np.where(left, nl0, nr0), np.where(left, nl1, nr1)
        no0, no1 = np.where(left, nr0, nl0), np.where(left, nr1, nl1)
        u0, u1 = np.where(left, -cl, cr), np.where(left, sl, sr)
        uo0, uo1 = np.where(left, cr, -cl), np.where(left, sr, sl)
        theta = np.where(left, -0.5 * math.pi - phi_l, phi_r - 0.5 * math.pi) - self.outward[which]
        c, s = np.cos(theta), np.sin(theta)
        col_i, col_j = self.col_i[which], self.col_j[which]
        rows = np.arange(len(pts))
        full = np.ones(len(pts), dtype=bool)
        if self.few:
            # the corner lowest on the other palm: the normal cone holding -R(-theta) n_Q, whose
            # angle is phi_L + phi_R + outward (P = L) or outward - phi_L - phi_R (P = R)
            opening_turn = phi_l + phi_r
            rel = np.mod(np.where(left, opening_turn, -opening_turn) + (self.outward[which] - self.outward_first), TWO_PI)
            k = np.searchsorted(self.cone, rel, side="right")
            lo = self.cone[k - 1]
            hi = np.where(k < len(self.cone), self.cone[np.minimum(k, len(self.cone) - 1)], TWO_PI)
            full = (rel - lo < _SUPPORT_GUARD_RAD) | (hi - rel < _SUPPORT_GUARD_RAD)
            w_col = k % len(self.cone)
            cols = np.stack([col_i, col_j, w_col], -1)
            rx = c[:, None] * self.hx[cols] - s[:, None] * self.hy[cols]
            ry = s[:, None] * self.hx[cols] + c[:, None] * self.hy[cols]
            on_p = rx[:, :2] * n0[:, None] + ry[:, :2] * n1[:, None]
            b_p = -np.minimum(on_p[:, 0], on_p[:, 1])
            b_q = -(rx[:, 2] * no0 + ry[:, 2] * no1)
            b_l, b_r = np.where(left, b_p, b_q), np.where(left, b_q, b_p)
            pi_x, pi_y, pj_x, pj_y, pw_x, pw_y = rx[:, 0], ry[:, 0], rx[:, 1], ry[:, 1], rx[:, 2], ry[:, 2]
        if full.any():
            f = np.flatnonzero(full)
            cf, sf = c[f, None], s[f, None]
            rx_all = cf * self.hx[None, :] - sf * self.hy[None, :]
            ry_all = sf * self.hx[None, :] + cf * self.hy[None, :]
            heights_l = rx_all * nl0[f, None] + ry_all * nl1[f, None]
            heights_r = rx_all * nr0[f, None] + ry_all * nr1[f, None]
            w_full = np.where(left[f], np.argmin(heights_r, axis=1), np.argmin(heights_l, axis=1))
            r_f = np.arange(len(f))
            if self.few:
                b_l[f], b_r[f] = -heights_l.min(axis=1), -heights_r.min(axis=1)
                pi_x[f], pi_y[f] = rx_all[r_f, col_i[f]], ry_all[r_f, col_i[f]]
                pj_x[f], pj_y[f] = rx_all[r_f, col_j[f]], ry_all[r_f, col_j[f]]
                pw_x[f], pw_y[f] = rx_all[r_f, w_full], ry_all[r_f, w_full]
            else:
                b_l, b_r = -heights_l.min(axis=1), -heights_r.min(axis=1)
                pi_x, pi_y = rx_all[rows, col_i], ry_all[rows, col_i]
                pj_x, pj_y = rx_all[rows, col_j], ry_all[rows, col_j]
                pw_x, pw_y = rx_all[rows, w_full], ry_all[rows, w_full]
        tx, ty, valid, cross_palms = wedged_translation((nl0, nl1, nr0, nr1), (n0, n1, no0, no1), b_l, b_r)
        pix, piy = tx + pi_x, ty + pi_y
        pjx, pjy = tx + pj_x, ty + pj_y
        pwx, pwy = tx + pw_x, ty + pw_y
        comx = tx + (c * self.cx - s * self.cy)

        before, after, near, far, dist_w = kink_terms(pix, piy, pjx, pjy, pwx, pwy, comx, (n0, no0, no1), cross_palms,
                                                      (u0, u1, uo0, uo1))
        opening = math.pi - phi_l - phi_r
        valid &= (opening > 0) & (opening < math.pi)
        slack, length = self.slack, self.device.palm_length
        return (valid & is_kink_minimum(before, after, self.part.diameter) & (near >= -slack)
                & (far <= length) & (dist_w >= -slack) & (dist_w <= length))


#: Rows per call below which a bisection's call to the rule takes several steps at once
#: (:func:`_advance`): a call costs ~0.1 ms plus ~0.3 us per row, so with few rows evaluating the
#: 3 (or 7) points that the next 2 (or 3) steps could ask about costs less than 2 (or 3) calls.
_TWO_STEPS_BELOW_ROWS = 160
_THREE_STEPS_BELOW_ROWS = 40


def _advance(exists: _Rules, which: np.ndarray, a: np.ndarray, b: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` steps of bisection between ``a`` (inside) and ``b`` (outside) in one call to the
    rule: every midpoint the steps could ask about, computed as the steps compute it, is evaluated
    at once and the steps then follow their answers, so the pairs are bitwise those of one call per step."""
    tree = [(a[:, None, :], b[:, None, :])]  # depth d: the 2^d pairs the first d steps can lead to
    for _ in range(steps - 1):
        lo, hi = tree[-1]
        mid = 0.5 * (lo + hi)
        tree.append((np.stack([lo, mid], 2).reshape(len(a), -1, 2), np.stack([mid, hi], 2).reshape(len(a), -1, 2)))
    mids = [0.5 * (lo + hi) for lo, hi in tree]
    flat = np.concatenate(mids, axis=1)  # (n, 2^steps - 1, 2)
    e = exists(flat.reshape(-1, 2), np.repeat(which, flat.shape[1])).reshape(len(a), -1)
    rows = np.arange(len(a))
    k = np.zeros(len(a), dtype=int)  # the pair reached at each depth
    offset = 0
    for d, mid in enumerate(mids):
        inside = e[rows, offset + k]
        m = mid[rows, k]
        a = np.where(inside[:, None], m, a)
        b = np.where(inside[:, None], b, m)
        k = 2 * k + inside  # inside: the pair (mid, hi), the second child
        offset += 1 << d
    return a, b


def _steps_per_call(rows: int) -> int:
    return 3 if rows < _THREE_STEPS_BELOW_ROWS else (2 if rows < _TWO_STEPS_BELOW_ROWS else 1)


def _bisect(exists: _Rules, which: np.ndarray, inside: np.ndarray, outside: np.ndarray,
            steps: int = BISECTION_STEPS) -> tuple[np.ndarray, np.ndarray]:
    """Batched bisection between points known inside and outside (row r: state ``which[r]``);
    returns the final pairs (``steps`` steps, several per call when the rows are few)."""
    a, b = inside.copy(), outside.copy()
    done = 0
    while done < steps:
        k = min(_steps_per_call(len(a)), steps - done)
        a, b = _advance(exists, which, a, b, k)
        done += k
    return a, b


def _bisect_unless_near(exists: _Rules, which: np.ndarray, inside: np.ndarray, outside: np.ndarray, centre: np.ndarray,
                        radius: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_bisect` for a question about its answer: does the boundary point it finds (the
    middle of the final pair) lie farther than ``radius`` from ``centre``? Returns (point, far).

    A row stops as soon as its whole bracket lies within ``radius`` of its centre (the point it
    would find lies on the bracket, so it is near: far False, point NaN); the others run every step
    and find the very point :func:`_bisect` finds (each row's steps depend on its own answers only).
    """
    a, b = inside.copy(), outside.copy()
    live = np.arange(len(a))
    within = radius * (1.0 - 1e-9)  # the final middle lies on the bracket to rounding (~1e-14 deg)
    done = 0
    while done < BISECTION_STEPS:
        near = (np.hypot(*(a[live] - centre[live]).T) < within) & (np.hypot(*(b[live] - centre[live]).T) < within)
        live = live[~near]
        if not len(live):
            break
        k = min(_steps_per_call(len(live)), BISECTION_STEPS - done)
        a[live], b[live] = _advance(exists, which[live], a[live], b[live], k)
        done += k
    point = np.full_like(a, np.nan)
    far = np.zeros(len(a), dtype=bool)
    if len(live):
        point[live] = 0.5 * (a[live] + b[live])
        far[live] = np.hypot(*(point[live] - centre[live]).T) > radius
    return point, far


#: Offsets (in units of the reach) at which a chord's normal line is searched for the boundary.
_OFFSETS = np.array([-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0])


def _straddle(exists: _Rules, which: np.ndarray, mids: np.ndarray, normals: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each midpoint, an inside and an outside point on its normal line, nearest the midpoint,
    with the inside point behind the outside one along the (outward) normal.

    The normal line is sampled at a few offsets so that a thin feature, which the line enters and
    leaves again, still yields a sign change. Only a change from inside to outside along the
    normal counts: a change the other way is the far side of a thin wedge, strip or notch, and a
    ring vertex put there folds the ring over the region (make_valid then splits the fold into
    zero-width holes and slivers whose pieces face the wrong way: on the house the holes near
    (90, 0), on the 30-gon thousands of parts; tests/test_regions_slivers.py). A chord whose line
    has no such change is left as it is. Returns (inside, outside, found).
    """
    n = len(mids)
    samples = mids[:, None, :] + (reach[:, None] * _OFFSETS[None, :])[:, :, None] * normals[:, None, :]
    e = exists(samples.reshape(-1, 2), np.repeat(which, len(_OFFSETS))).reshape(n, len(_OFFSETS))
    change = e[:, :-1] & ~e[:, 1:]
    centre = np.abs(0.5 * (_OFFSETS[:-1] + _OFFSETS[1:]))
    score = np.where(change, centre[None, :], np.inf)
    best = np.argmin(score, axis=1)
    found = np.isfinite(score[np.arange(n), best])
    a = samples[np.arange(n), best]
    b = samples[np.arange(n), best + 1]
    return a, b, found


class _Grid:
    """The contouring grid: nodes ``xs`` x ``ys`` over the device's joint-limit box, or over a
    window ``box`` = (x0, x1, y0, y1) of it (:func:`_repair`); ``border`` is the box."""

    def __init__(self, device: Device, step: float, box: tuple[float, float, float, float] | None = None) -> None:
        (l0, l1), (r0, r1) = (device.left_limits_deg, device.right_limits_deg) if box is None else (box[:2], box[2:])
        self.xs = np.linspace(l0, l1, max(2, math.ceil((l1 - l0) / step) + 1))
        self.ys = np.linspace(r0, r1, max(2, math.ceil((r1 - r0) / step) + 1))
        self.border = (l0, l1, r0, r1)

    def chord_on_border(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Per chord p -> q: do both ends lie on one joint-limit border?"""
        return _on_border(np.broadcast_to(np.asarray(self.border, dtype=float), (len(p), 4)), p, q)

    def cell_edges(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For contour vertices ``p`` (n, 2): which lie on a grid edge (not a node), and its two nodes."""
        on_x = np.abs(self.xs[None, :] - p[:, :1]) < 1e-9
        on_y = np.abs(self.ys[None, :] - p[:, 1:]) < 1e-9
        hx, hy = on_x.any(axis=1), on_y.any(axis=1)
        ix, iy = np.argmax(on_x, axis=1), np.argmax(on_y, axis=1)
        vertical, horizontal = hx & ~hy, hy & ~hx
        kv = (np.searchsorted(self.ys, p[:, 1]) - 1) % len(self.ys)
        kh = (np.searchsorted(self.xs, p[:, 0]) - 1) % len(self.xs)
        kv1, kh1 = np.minimum(kv + 1, len(self.ys) - 1), np.minimum(kh + 1, len(self.xs) - 1)
        a = np.where(vertical[:, None], np.stack([self.xs[ix], self.ys[kv]], -1), np.stack([self.xs[kh], self.ys[iy]], -1))
        b = np.where(vertical[:, None], np.stack([self.xs[ix], self.ys[kv1]], -1), np.stack([self.xs[kh1], self.ys[iy]], -1))
        return vertical | horizontal, a, b


def _per_grid(grids: list[_Grid], of_row: np.ndarray, method: str, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """``getattr(grids[g], method)(*rows)`` for the rows of each grid g (``of_row``), in row order."""
    if len(grids) == 1:
        out = getattr(grids[0], method)(*arrays)
        return out if isinstance(out, tuple) else (out,)
    order = np.argsort(of_row, kind="stable")
    bounds = np.searchsorted(of_row[order], np.arange(len(grids) + 1))
    result: list[np.ndarray] = []
    for g in np.flatnonzero(np.diff(bounds)).tolist():
        rows = order[bounds[g]:bounds[g + 1]]
        out = getattr(grids[g], method)(*(a[rows] for a in arrays))
        out = out if isinstance(out, tuple) else (out,)
        if not result:
            result = [np.empty((len(of_row),) + o.shape[1:], dtype=o.dtype) for o in out]
        for column, o in zip(result, out):
            column[rows] = o
    return tuple(result)


class _Samples:
    """The existence rule, keeping every point it was asked about, its state and its answer
    (the refinement's samples along chord normals, for :func:`_failed_cells`)."""

    def __init__(self, exists: _Rules) -> None:
        self.exists = exists
        self.points: list[np.ndarray] = []
        self.which: list[np.ndarray] = []
        self.values: list[np.ndarray] = []

    def __call__(self, points: np.ndarray, which: np.ndarray) -> np.ndarray:
        values = self.exists(points, which)
        self.record(np.asarray(points, dtype=float).reshape(-1, 2), np.asarray(which, dtype=int), values)
        return values

    def record(self, points: np.ndarray, which: np.ndarray, values: np.ndarray) -> None:
        """Keep points with the rule's answers known already (no evaluation)."""
        if len(points):
            self.points.append(points)
            self.which.append(which)
            self.values.append(values)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(points, states, answers) of every call so far."""
        if not self.points:
            return np.empty((0, 2)), np.empty(0, dtype=int), np.empty(0, dtype=bool)
        return np.concatenate(self.points), np.concatenate(self.which), np.concatenate(self.values)


def _refine_rings(rings: list[np.ndarray], owners: list[int], grid: _Grid, exists: _Rules,
                  ring_grids: tuple[list[_Grid], list[int]] | None = None, samples: _Samples | None = None) -> list[np.ndarray]:
    """Move contour vertices onto the true boundary and refine chords; returns the closed rings.

    Ring ``r`` bounds the region of state ``owners[r]`` of ``exists``, contoured on ``grid`` (or
    on ``ring_grids[0][ring_grids[1][r]]``). Every ring is refined on its own terms (the same
    rounds, the same tests), but the existence rules are evaluated for all rings, of all states,
    at once in each step. ``samples``, if given, keeps the points sampled along chord normals
    (it changes nothing in the rings).
    """
    if not rings:
        return []
    grids, of_ring = ring_grids if ring_grids is not None else ([grid], [0] * len(rings))
    sizes = [len(r) - 1 for r in rings]
    allp = np.concatenate([np.asarray(r[:-1], dtype=float) for r in rings])
    ring = np.repeat(np.arange(len(rings)), sizes)  # the ring of each vertex (rings one after another)
    tag = np.array(owners, dtype=int)
    ring_grid = np.array(of_ring, dtype=int)
    # 1. vertices on grid edges: bisection between the edge's two nodes
    point_owner, point_grid = tag[ring], ring_grid[ring]
    on_edge, node_a, node_b = _per_grid(grids, point_grid, "cell_edges", allp)
    idx = np.flatnonzero(on_edge)
    if len(idx):
        e = exists(np.concatenate([node_a[idx], node_b[idx]]), np.concatenate([point_owner[idx], point_owner[idx]]))
        ea, eb = e[:len(idx)], e[len(idx):]
        move = ea != eb
        idx, ea = idx[move], ea[move]
        inside = np.where(ea[:, None], node_a[idx], node_b[idx])
        outside = np.where(ea[:, None], node_b[idx], node_a[idx])
        if len(idx):
            a, b = _bisect(exists, point_owner[idx], inside, outside)
            allp[idx] = 0.5 * (a + b)
    # 2. chords: insert the true boundary point near each chord's midpoint while it is too far
    # (every ring on its own terms; the chords of all rings, in ring order, in one batch per round)
    borders = np.array([g.border for g in grids], dtype=float)
    check = np.ones(len(allp), dtype=bool)  # check[k]: the chord from vertex k to the next of its ring, to examine
    for _ in range(MAX_REFINEMENT_DEPTH):
        c = np.flatnonzero(check)
        if not len(c):
            break
        p, q = allp[c], allp[_next_vertex(ring, len(rings), c)]
        chord_owner = tag[ring[c]]
        d = q - p
        lengths = np.hypot(d[:, 0], d[:, 1])
        normals = np.stack([d[:, 1], -d[:, 0]], -1) / np.where(lengths > 0, lengths, 1.0)[:, None]
        mids = 0.5 * (p + q)
        usable = (lengths > 2 * BOUNDARY_TOLERANCE_DEG) & ~_on_border(borders[ring_grid[ring[c]]], p, q)
        found = np.full_like(mids, np.nan)
        rows = np.flatnonzero(usable)
        if len(rows):
            ins, outs, ok = _straddle(samples or exists, chord_owner[rows], mids[rows], normals[rows], 2 * lengths[rows] + 4 * BOUNDARY_TOLERANCE_DEG)
            rows = rows[ok]
        far = np.zeros(len(mids), dtype=bool)
        if len(rows):
            found[rows], far[rows] = _bisect_unless_near(exists, chord_owner[rows], ins[ok], outs[ok], mids[rows], BOUNDARY_TOLERANCE_DEG)
        k = c[far]
        allp = np.insert(allp, k + 1, found[far], axis=0)
        ring = np.insert(ring, k + 1, ring[k])
        check = np.insert(np.zeros(len(check), dtype=bool), k + 1, True)
        check[k + np.arange(len(k))] = True
    if samples is not None and CHORD_CHECK_DEG > 0:  # every chord: the rule either side of its middle, for the repair
        # a window's border too: where the map outside does not go on, a seam
        samples(*_chord_check_samples(allp, allp[_next_vertex(ring, len(rings), np.arange(len(allp)))], tag[ring]))
    starts = np.searchsorted(ring, np.arange(len(rings) + 1))
    return [np.vstack([allp[starts[r]:starts[r + 1]], allp[starts[r]:starts[r] + 1]]) for r in range(len(rings))]


def _chord_check_samples(p: np.ndarray, q: np.ndarray, owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The chord checks of chords ``p -> q`` (rows, degrees) of states ``owner``: the points
    ``CHORD_CHECK_DEG`` either side of each chord's middle along its unit normal n = (dy, -dx) / |d|
    (zero-length chords left out): every chord's middle - CHORD_CHECK_DEG n first, then every
    middle + CHORD_CHECK_DEG n; returns (points, states).

    >>> points, states = _chord_check_samples(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([[2.0, 0.0], [1.0, 1.0]]), np.array([3, 4]))
    >>> points.round(2).tolist(), states.tolist()
    ([[1.0, 0.03], [1.0, -0.03]], [3, 3])
    """
    d = q - p
    lengths = np.hypot(d[:, 0], d[:, 1])
    keep = np.flatnonzero(lengths > 0)
    normals = np.stack([d[keep, 1], -d[keep, 0]], -1) / lengths[keep, None]
    mids = 0.5 * (p[keep] + q[keep])
    return (np.concatenate([mids - CHORD_CHECK_DEG * normals, mids + CHORD_CHECK_DEG * normals]),
            np.concatenate([owner[keep], owner[keep]]))


#: The refined map's every chord is checked (for :func:`_repair`) by the rule this far (degrees)
#: either side of its middle: a chord where the rule does not change (a cut across a strip or wedge
#: the grid broke, a notch the contour made) then disagrees with the map on one side. 0: no check.
CHORD_CHECK_DEG = 0.03


def _next_vertex(ring: np.ndarray, rings: int, c: np.ndarray) -> np.ndarray:
    """The index of the vertex after each vertex ``c`` on its ring (``ring``: the ring of every
    vertex, rings one after another; the last of a ring is followed by its first)."""
    first = np.searchsorted(ring, np.arange(rings))  # each ring's first vertex
    nxt = c + 1
    wraps = (nxt == len(ring)) | (ring[np.minimum(nxt, len(ring) - 1)] != ring[c])
    nxt[wraps] = first[ring[c[wraps]]]
    return nxt


def _on_border(border: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Per chord p -> q, with its own border (rows of (l0, l1, r0, r1)): do both ends lie on one
    of the border's lines phi_L = l0, l1, phi_R = r0, r1?"""
    eps = 1e-9
    on = [(np.abs(p[:, 0] - border[:, 0]) < eps) & (np.abs(q[:, 0] - border[:, 0]) < eps),
          (np.abs(p[:, 0] - border[:, 1]) < eps) & (np.abs(q[:, 0] - border[:, 1]) < eps),
          (np.abs(p[:, 1] - border[:, 2]) < eps) & (np.abs(q[:, 1] - border[:, 2]) < eps),
          (np.abs(p[:, 1] - border[:, 3]) < eps) & (np.abs(q[:, 1] - border[:, 3]) < eps)]
    return on[0] | on[1] | on[2] | on[3]


def _contoured(grids: list[_Grid], z_all: list[np.ndarray], owners: list[int], exists: _Rules,
               samples: _Samples | None = None) -> list[BaseGeometry]:
    """Filled contours of node values ``z_all[m]`` (booleans, ``z[iy, ix]``) on ``grids[m]`` (one
    grid for all if a single one is given), their vertices moved onto the true boundary of state
    ``owners[m]`` of ``exists`` and their chords refined (all rings of all entries at once): one
    geometry per entry, not clipped to the domain."""
    rings_of: list[list[list[np.ndarray]]] = []
    for m, z in enumerate(z_all):
        if not z.any():
            rings_of.append([])
            continue
        grid = grids[m if len(grids) > 1 else 0]
        gen = contour_generator(x=grid.xs, y=grid.ys, z=np.where(z, 1.0, -1.0), fill_type=FillType.OuterOffset)
        points_list, offsets_list = gen.filled(0.0, 2.0)
        rings_of.append([[points[offsets[k]:offsets[k + 1]] for k in range(len(offsets) - 1)]
                         for points, offsets in zip(points_list, offsets_list)])
    flat = [(owners[m], m, r) for m, rings in enumerate(rings_of) for poly in rings for r in poly]
    ring_grids = None if len(grids) == 1 else (grids, [m for _, m, _ in flat])
    refined = iter(_refine_rings([r for _, _, r in flat], [o for o, _, _ in flat], grids[0], exists, ring_grids, samples))
    out: list[BaseGeometry] = []
    crossings: list[tuple[int, BaseGeometry, np.ndarray]] = []
    check = samples is not None and CHORD_CHECK_DEG > 0 and CROSSING_CHECKS
    for m, rings in enumerate(rings_of):
        if not rings:
            out.append(Polygon())
            continue
        polygons = []
        vertices = []
        crossed = False  # a ring over itself (made valid), or polygons overlapping: rings cross
        for poly_rings in rings:
            mine = [next(refined) for _ in poly_rings]
            vertices += mine
            poly = Polygon(mine[0], mine[1:])
            crossed |= not poly.is_valid
            polygons.append(poly if poly.is_valid else shapely.make_valid(poly))
        geometry = shapely.unary_union(polygons)
        if check and len(polygons) > 1 and not crossed:
            total = float(shapely.area(polygons).sum())
            crossed = total - geometry.area > _OVERLAP_REL * total
        if check and crossed:
            crossings.append((owners[m], geometry, np.concatenate(vertices)))
        out.append(geometry)
    if crossings:
        samples(*_crossing_checks(crossings))
    return out


#: Whether :func:`_contoured` also checks (for the repair) the chords of a joined map at the points
#: where its refined rings cross (:func:`_crossing_checks`); False: not (as before 2026-12-13).
CROSSING_CHECKS = True
#: Polygons of one contour whose areas add up to more than their union's by this fraction overlap
#: (their refined rings cross: :func:`_crossing_checks`); less is rounding.
_OVERLAP_REL = 1e-9


def _crossing_checks(crossings: list[tuple[int, BaseGeometry, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Chord checks (``CHORD_CHECK_DEG``, as :func:`_refine_rings` makes them) of the chords of each
    joined map at its vertices that are none of its refined rings' vertices: per entry (state,
    geometry, the refined rings' vertices), all entries at once. Returns (points, states).

    Such a vertex is where two refined rings cross (one polygon's chord over another's, or a ring
    over itself, which make_valid splits): no boundary point of the rule, and the chords from it are
    pieces of chords that were checked at their middles, which may lie inside the other ring. The
    30-gon's R:21-22 band, cut by the 1-degree contour into one quadrilateral per grid node, kept
    a triangle of existence between two of them outside the map (~0.19 degrees across at (31.2,
    56.3)) that no chord check saw; these samples window its cell (:func:`_repair`).
    """
    owner = np.array([m for m, _, _ in crossings])
    parts, of_entry = shapely.get_parts(np.array([_polygonal(g) for _, g, _ in crossings], dtype=object), return_index=True)
    rings, of_part = shapely.get_rings(parts, return_index=True)
    xy, ring_of = shapely.get_coordinates(rings, return_index=True)
    entry = of_entry[of_part[ring_of]]
    known = np.concatenate([np.column_stack([np.full(len(v), k, dtype=float), v]) for k, (_, _, v) in enumerate(crossings)])
    rows = np.dtype((np.void, 3 * 8))  # (entry, x, y): a vertex is new for its own entry's rings
    new = ~np.isin(np.column_stack([entry.astype(float), xy]).view(rows).ravel(), known.view(rows).ravel())
    last = np.r_[ring_of[1:] != ring_of[:-1], True]  # the closing repeat of each ring's first vertex
    chords = np.flatnonzero(~last[:-1] & (new[:-1] | new[1:]))  # chord k: xy[k] -> xy[k + 1]
    return _chord_check_samples(xy[chords], xy[chords + 1], owner[entry[chords]])


def _region_geometries(part: Part, device: Device, states: list[tuple[Palm, tuple[int, int]]], step: float,
                       exists: _Rules) -> list[BaseGeometry]:
    """The regions of several states (``exists`` holds their rules in the same order), computed
    together: each as it would be on its own, with the existence rules evaluated in shared batches."""
    grid = _Grid(device, step)
    gx, gy = np.meshgrid(grid.xs, grid.ys)  # z[iy, ix]
    nodes = np.stack([gx.ravel(), gy.ravel()], -1)
    z_all = exists(np.tile(nodes, (len(states), 1)), np.repeat(np.arange(len(states)), len(nodes))).reshape(len(states), *gx.shape)
    area = domain(device)
    samples = _Samples(exists)
    out = [g if g.is_empty else _polygonal(g.intersection(area)) for g in _contoured([grid], list(z_all), list(range(len(states))), exists, samples)]
    if SEED_STEP_DEG > 0:  # checked with the refinement's samples: the cells where they disagree are windowed
        samples(*_switch_seeds(device, exists, list(range(len(states)))))
    return _extend_tips(device, _repair(device, out, grid, exists, samples), exists)


#: Step in phi_L (degrees) of :func:`_switch_seeds`' samples along each line of constant
#: phi_L + phi_R; 0: no such samples. On by default: they find the strips along those openings that
#: no grid node and no chord lies in (0.1-degree lattice samples x states where map and rule
#: disagree farther than the tolerance, with the chord checks: the 20-gon 399 without them, 18 with
#: them, the 30-gon 1,868 and 78; benchmarks/regions_quality.py --scan 0.1 [--switch-seeds 0]).
SEED_STEP_DEG = 0.25
#: Offset (degrees of phi_L + phi_R) either side of an opening where the corner touching the other
#: palm changes, at which :func:`_switch_seeds` samples the rule.
SEED_OFFSET_DEG = 0.02


def _switch_seeds(device: Device, exists: _Rules, states: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Configurations of states ``states`` of ``exists`` just either side of every opening where the
    corner lowest on the other palm changes, and their states.

    There the wedged pose jumps, and the state's existence can change with it along a strip of
    nearly constant phi_L + phi_R, often thinner than a grid cell's diagonal and so between the
    grid's nodes (whose phi_L + phi_R are whole degrees): the 30-gon's and the 20-gon's strips
    found on a 0.1-degree lattice lie within ~1 degree of such an opening. Sampled on the lines
    phi_L + phi_R = s* -/+ ``SEED_OFFSET_DEG`` every ``SEED_STEP_DEG`` of phi_L. The corner changes
    where the direction -R(-theta) n_Q (:class:`_Rules`) is an edge's outward normal:
    s* = cone_k - (outward - outward_0) (P = L) or (outward - outward_0) - cone_k (P = R), mod 360.
    """
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    cone = np.degrees(exists.cone)
    points: list[np.ndarray] = []
    which: list[np.ndarray] = []
    for m in states:
        shift = math.degrees(float(exists.outward[m]) - exists.outward_first)
        turns = np.mod(cone - shift if exists.is_left[m] else shift - cone, 360.0)
        sums = np.concatenate([turns - SEED_OFFSET_DEG, turns + SEED_OFFSET_DEG])
        for s in np.sort(sums[(sums > max(0.0, l0 + r0)) & (sums < min(180.0, l1 + r1))]).tolist():
            lo, hi = max(l0, s - r1), min(l1, s - r0)
            xs = np.arange(lo, hi, SEED_STEP_DEG)
            points.append(np.stack([xs, s - xs], -1))
            which.append(np.full(len(xs), m))
    if not points:
        return np.empty((0, 2)), np.empty(0, dtype=int)
    return np.concatenate(points), np.concatenate(which)


#: A window of cells where the check failed (:func:`_repair`) is contoured again on a grid this
#: many times finer.
WINDOW_REFINEMENT = 8
#: Windows within windows: at most this many levels below the grid (1 degree / 8 / 8).
MAX_WINDOW_DEPTH = 2


def _failed_cells(geometries: list[BaseGeometry], grids: dict[int, list[tuple[_Grid, int]]], samples: _Samples
                  ) -> tuple[list[tuple[tuple[int, _Grid, int], set[tuple[int, int]]]], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The cells to window: every point of ``samples`` of state m where the map ``geometries[m]``
    and the rule disagree farther than ``BOUNDARY_TOLERANCE_DEG`` from the map's boundary, in the
    cell (ix, iy) of the finest of m's grids ``grids[m]`` (grid, depth) whose box holds it.
    Points whose finest grid is ``MAX_WINDOW_DEPTH`` deep are dropped (the resolution's limit).
    Returns ((m, grid, depth), cells) per grid with such points, and those points (points, states,
    the rule's answers), to be checked again once their cells are windowed."""
    points, which, values = samples.arrays()
    order = np.argsort(which, kind="stable")
    owners = which[order]
    failed: list[tuple[tuple[int, _Grid, int], set[tuple[int, int]]]] = []
    kept: list[tuple[np.ndarray, int, np.ndarray]] = []
    for m in sorted(grids):
        mine = order[np.searchsorted(owners, m, side="left"):np.searchsorted(owners, m, side="right")]
        if not len(mine):
            continue
        pts = points[mine]
        wrong = np.flatnonzero(values[mine] != shapely.contains_xy(geometries[m], pts[:, 0], pts[:, 1]))
        if len(wrong):
            boundary = geometries[m].boundary
            shapely.prepare(boundary)
            wrong = wrong[~shapely.dwithin(boundary, shapely.points(pts[wrong]), BOUNDARY_TOLERANCE_DEG)]
        pts, answers = pts[wrong], values[mine][wrong]
        for grid, depth in sorted(grids[m], key=lambda gd: -gd[1]):  # the finest first
            if not len(pts):
                break
            l0, l1, r0, r1 = grid.border
            held = (pts[:, 0] >= l0) & (pts[:, 0] <= l1) & (pts[:, 1] >= r0) & (pts[:, 1] <= r1)
            here, here_answers, pts, answers = pts[held], answers[held], pts[~held], answers[~held]
            if depth >= MAX_WINDOW_DEPTH or not len(here):
                continue
            ix = np.clip(np.searchsorted(grid.xs, here[:, 0], side="right") - 1, 0, len(grid.xs) - 2)
            iy = np.clip(np.searchsorted(grid.ys, here[:, 1], side="right") - 1, 0, len(grid.ys) - 2)
            failed.append(((m, grid, depth), {(int(i), int(j)) for i, j in zip(ix, iy)}))
            kept.append((here, m, here_answers))
    if not kept:
        return failed, (np.empty((0, 2)), np.empty(0, dtype=int), np.empty(0, dtype=bool))
    return failed, (np.concatenate([p for p, _, _ in kept]), np.concatenate([np.full(len(p), m) for p, m, _ in kept]),
                    np.concatenate([a for _, _, a in kept]))


def _windows(cells: set[tuple[int, int]]) -> list[tuple[int, int, int, int]]:
    """Disjoint boxes of cells (ix0, ix1, iy0, iy1, inclusive) covering ``cells``: overlapping or
    touching boxes are merged."""
    boxes = [(i, i, j, j) for i, j in sorted(cells)]
    merged = True
    while merged:
        merged = False
        out: list[tuple[int, int, int, int]] = []
        for b in boxes:
            for k, o in enumerate(out):
                if b[0] <= o[1] + 1 and o[0] <= b[1] + 1 and b[2] <= o[3] + 1 and o[2] <= b[3] + 1:
                    out[k] = (min(b[0], o[0]), max(b[1], o[1]), min(b[2], o[2]), max(b[3], o[3]))
                    merged = True
                    break
            else:
                out.append(b)
        boxes = out
    return boxes


def _repair(device: Device, geometries: list[BaseGeometry], grid: _Grid, exists: _Rules, samples: _Samples) -> list[BaseGeometry]:
    """The regions with what the grid got wrong below its resolution contoured again, finer.

    A feature thinner than a grid cell (a notch or strip of non-existence between two grid
    nodes, a wedge between them) can give the contour the wrong topology there: a hole where the
    notch is open, a bridge across a strip, a cut across a strip or wedge. Refining chords then
    leaves a piece of the map on the wrong side of the rule (the house's R:0-1 notch,
    tests/test_regions_slivers.py). The check reuses the points the refinement sampled along chord
    normals and adds two evaluations of the rule per chord of the refined map (either side of its
    middle, ``CHORD_CHECK_DEG``); these and the seeds are compared with the finished map
    (:func:`_failed_cells`).
    Each cell where they disagree farther than ``BOUNDARY_TOLERANCE_DEG`` from the map's boundary
    is contoured again on a grid ``WINDOW_REFINEMENT`` times finer (neighbouring cells together,
    as one window), refined the same way, and put in place of the map inside the window. The
    windows' own samples are checked the same way, round after round (``MAX_REPAIR_ROUNDS``): a
    disagreement inside a window windows its cell of the window's grid (down to
    ``MAX_WINDOW_DEPTH`` levels below the grid), one outside windows the cell of the finest grid
    holding it (a wedge or strip running on past the window's border is followed cell by cell). A
    region whose samples all agree is returned untouched (bit for bit). All windows of a round are
    contoured in one batch and spliced in with one shapely difference and union per region.
    """
    out = list(geometries)
    area = domain(device)
    repaired: set[int] = set()
    grids: dict[int, list[tuple[_Grid, int]]] = {m: [(grid, 0)] for m in range(len(out)) if not out[m].is_empty}
    done: dict[tuple[int, _Grid], set[tuple[int, int]]] = {}  # per (state, grid): its cells windowed
    for _ in range(MAX_REPAIR_ROUNDS):
        pending, again = _failed_cells(out, grids, samples)
        samples = _Samples(exists)  # the next round checks the windows' own samples, and these points again
        samples.record(*again)
        windows: list[_Window] = []
        for (m, g, depth), cells in pending:
            windowed = done.setdefault((m, g), set())
            cells = cells - windowed
            boxes = []
            for i0, i1, j0, j1 in _windows(cells) if cells else []:
                covered = {(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)}
                # a merged box over an earlier window would redo it coarser: then the new cells one by one
                boxes += [(i, i, j, j) for i, j in sorted(covered & cells)] if covered & windowed else [(i0, i1, j0, j1)]
            for i0, i1, j0, j1 in boxes:
                windowed |= {(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)}
                box = (float(g.xs[i0]), float(g.xs[i1 + 1]), float(g.ys[j0]), float(g.ys[j1 + 1]))
                fine = _Grid(device, float(g.xs[1] - g.xs[0]) / WINDOW_REFINEMENT, box)
                windows.append(_Window(m, fine, shapely.box(box[0], box[2], box[1], box[3])))
                grids[m].append((fine, depth + 1))
        if not windows:
            break
        _splice(out, windows, exists, samples, area)
        repaired |= {w.owner for w in windows}
    for m in repaired:
        out[m] = _without_seams(out[m])
    return out


#: Rounds of :func:`_repair`: each windows the cells where the last round's samples disagree with the map.
MAX_REPAIR_ROUNDS = 8


@dataclass(frozen=True)
class _Window:
    """A box of cells of a grid, contoured again on ``fine`` for the region of state ``owner``."""

    owner: int
    fine: _Grid
    box: Polygon


def _splice(out: list[BaseGeometry], windows: list[_Window], exists: _Rules, samples: _Samples, area: BaseGeometry) -> None:
    """Contour the windows (all in one batch) and put each in place of ``out[owner]`` inside its box."""
    nodes = [np.stack([a.ravel(), b.ravel()], -1) for a, b in (np.meshgrid(w.fine.xs, w.fine.ys) for w in windows)]
    z = np.split(exists(np.concatenate(nodes), np.concatenate([np.full(len(n), w.owner) for w, n in zip(windows, nodes)])),
                 np.cumsum([len(n) for n in nodes])[:-1])
    inner = _contoured([w.fine for w in windows], [zk.reshape(len(w.fine.ys), len(w.fine.xs)) for zk, w in zip(z, windows)],
                       [w.owner for w in windows], exists, samples)
    spliced: dict[int, tuple[list[Polygon], list[BaseGeometry]]] = {}
    for w, geometry in zip(windows, inner):
        boxes, pieces = spliced.setdefault(w.owner, ([], []))
        boxes.append(w.box)
        pieces.append(shapely.intersection(geometry, w.box if area.contains(w.box) else w.box.intersection(area)))
    for m, (boxes, pieces) in spliced.items():
        # the windows of one region in one batch are disjoint (merged where they touch)
        out[m] = _polygonal(shapely.union(shapely.difference(out[m], shapely.union_all(boxes)), shapely.union_all(pieces)))


#: Points closer than this (degrees) are one point where windows meet (:func:`_without_seams`): a
#: crossing bisected from a window's bracket and from the grid's lie ~1e-8 apart.
_SEAM_POINT_DEG = 1e-7


def _without_seams(geometry: BaseGeometry) -> BaseGeometry:
    """A repaired region without what the seams of its windows add: repeated points (zero-length
    chords, whose crossing has no direction) and holes or parts smaller than a square of side
    ``BOUNDARY_TOLERANCE_DEG`` (a window's border passing a refined chord of the map around it
    leaves a gap or overlap that narrow, below the tolerance)."""
    small = BOUNDARY_TOLERANCE_DEG ** 2
    kept = []
    for poly in getattr(geometry, "geoms", [geometry]):
        if poly.is_empty or poly.area < small:
            continue
        kept.append(Polygon(poly.exterior, [h for h in poly.interiors if Polygon(h).area >= small]))
    cleaned = shapely.remove_repeated_points(kept[0] if len(kept) == 1 else shapely.MultiPolygon(kept), _SEAM_POINT_DEG) if kept else Polygon()
    return _polygonal(cleaned if cleaned.is_valid else shapely.make_valid(cleaned))


def _polygonal(geometry: BaseGeometry) -> BaseGeometry:
    """The polygons of a geometry (an intersection may add stray lines and points)."""
    if isinstance(geometry, (Polygon, shapely.MultiPolygon)):
        return geometry
    parts = [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]
    return shapely.MultiPolygon(parts) if len(parts) > 1 else (parts[0] if parts else Polygon())


#: Thin tips (:func:`_extend_tips`): a chord of the repaired map at most this long (degrees)...
TIP_CHORD_DEG = 0.25
#: ... whose neighbours on the ring run back nearly antiparallel (the cosine of the angle between
#: the chord before it and the chord after it below this: the ring turns back across a thin
#: feature) is a possible cut across a wedge or notch whose tip the map stops short of.
TIP_SIDES_COS = -0.5
#: The rule is probed this far (degrees) from such a chord's middle, in the directions
#: ``_TIP_DIRECTIONS`` on the feature's side; 0 turns the tips' extension off.
TIP_PROBE_DEG = 0.02
#: Step (degrees) along a feature between the cross-sections where its two sides are bisected;
#: each step also looks at the fractions ``_TIP_AHEAD`` of it and takes the farthest cross-section
#: that meets the feature (the next step is as long); none: the tip lies before the nearest.
TIP_STEP_DEG = 0.05
_TIP_AHEAD = np.array([1.0, 0.5, 0.25])
#: Steps at most: a feature not ended (at its tip or inside the map) within them is left as it is.
TIP_MAX_STEPS = 40
#: Bisection steps per side or tip point: from brackets of at most ~0.1 degrees, ~4e-4 degrees
#: (a twenty-fifth of the tolerance).
TIP_BISECTION_STEPS = 8
#: Directions (radians from the chord's normal, on the feature's side) of the probes.
_TIP_DIRECTIONS = np.radians(np.arange(-80.0, 81.0, 20.0))
#: Cross-sections: the inside point is sought at these fractions of the last width across the
#: point ahead; the sides are bracketed at these multiples of (``_TIP_GROWTH`` x width +
#: ``_TIP_REACH_DEG``) either side.
_TIP_OFFSETS = np.array([0.0, 0.3, -0.3])
_TIP_REACH = np.array([1.0, 3.0, -1.0, -3.0])
#: A feature wider than ``_TIP_GROWTH`` times its last width plus ``_TIP_SLACK_DEG`` (after the
#: first cross-section) is not narrowing to a tip: its trace is dropped.
_TIP_GROWTH = 1.25
_TIP_SLACK_DEG = 0.002
_TIP_REACH_DEG = 0.005


class _Feature:
    """The rule of thin features beyond cuts (:func:`_extend_tips`): row r of a call asks whether
    its point lies in the device and the rule of state ``owner[which[r]]`` of ``exists`` there is
    ``value[which[r]]`` (True: a wedge of the region, False: a notch of non-existence in it)."""

    def __init__(self, exists: _Rules, device: Device, owner: np.ndarray, value: np.ndarray) -> None:
        self.exists, self.owner, self.value = exists, owner, value
        (self.l0, self.l1), (self.r0, self.r1) = device.left_limits_deg, device.right_limits_deg

    def __call__(self, points: np.ndarray, which: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        x, y = pts[:, 0], pts[:, 1]  # in the joint limits, opening in (0, 180) (the rule has no state at 180)
        inside = (x >= self.l0) & (x <= self.l1) & (y >= self.r0) & (y <= self.r1) & (x + y < 180.0)
        return inside & (self.exists(pts, self.owner[which]) == self.value[which])


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``v`` scaled to length 1 (zero rows stay zero), and their lengths."""
    length = np.hypot(v[:, 0], v[:, 1])
    return v / np.where(length > 0, length, 1.0)[:, None], length


def _tip_chords(geometries: list[BaseGeometry]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The cuts of the maps' rings (each oriented with its region on the left) that may cross a
    thin feature (``TIP_CHORD_DEG``, ``TIP_SIDES_COS``): one chord p -> q, or two (the vertex
    between them off the line; not where either is a cut of one chord). Returns (owner, p, q,
    along), ``along`` the direction the neighbours point to (the chord into p minus the chord out
    of q, unit)."""
    coords: list[np.ndarray] = []
    owners: list[int] = []
    for m, geometry in enumerate(geometries):
        if geometry.is_empty:
            continue
        rings = shapely.get_rings(shapely.get_parts(shapely.orient_polygons(geometry, exterior_cw=False)))
        xy, ring_of = shapely.get_coordinates(rings, return_index=True)
        bounds = np.searchsorted(ring_of, np.arange(len(rings) + 1))
        for r in range(len(rings)):
            if bounds[r + 1] - bounds[r] >= 5:  # closed: at least 4 distinct vertices
                coords.append(xy[bounds[r]:bounds[r + 1] - 1])
                owners.append(m)
    if not coords:
        return np.empty(0, dtype=int), np.empty((0, 2)), np.empty((0, 2)), np.empty((0, 2))
    sizes = np.array([len(c) for c in coords])
    v = np.concatenate(coords)
    start, size = np.repeat(np.cumsum(sizes) - sizes, sizes), np.repeat(sizes, sizes)
    k = np.arange(len(v)) - start
    owner = np.repeat(np.array(owners), sizes)
    into, into_length = _unit(v - v[start + (k - 1) % size])
    found: list[tuple[np.ndarray, ...]] = []
    single = np.zeros(len(v), dtype=bool)
    for span in (1, 2):  # a cut of one chord, or of two (the vertex between them off the line)
        q, nxt = v[start + (k + span) % size], v[start + (k + span + 1) % size]
        out_of, out_length = _unit(nxt - q)
        length = np.hypot(*(q - v).T)
        keep = ((length > 0) & (length <= TIP_CHORD_DEG) & (into_length > 0) & (out_length > 0)
                & ((into * out_of).sum(axis=1) < TIP_SIDES_COS) & (size > span + 2))
        if span == 1:
            single = keep
        else:  # not where either of its chords is a cut of one chord already
            keep &= ~single & ~single[start + (k + 1) % size]
        found.append((owner[keep], v[keep], q[keep], _unit(into - out_of)[0][keep]))
    return tuple(np.concatenate(column) for column in zip(*found))  # type: ignore[return-value]


def _trace_tips(feature: _Feature, geometries: list[BaseGeometry], which: np.ndarray, a: np.ndarray, b: np.ndarray,
                along: np.ndarray, known: np.ndarray) -> list[list[np.ndarray] | None]:
    """Follow thin features from their cuts a -> b (on the two sides; ``known`` a point of the
    feature beyond the cut, ``along`` the direction to it) until they end.

    Each step looks ``TIP_STEP_DEG`` ahead along the feature (and at the fractions ``_TIP_AHEAD``
    of it), finds a point of it across the farthest point ahead that meets it and bisects from
    there out to each side: two points of the true boundary, whose middle and the last one's give
    the next direction. Where no point across is the feature's, it ends before the nearest point
    ahead: its tip is bisected along the direction from the last point found in it.
    A feature that enters the map (the point found across lies on the map's side ``value``) ends
    there. Returns per feature the path from a to b through its sides (and tip), or None where it
    did not end within ``TIP_MAX_STEPS``, widened or could not be bracketed."""
    n = len(which)
    a, b, along, known = a.copy(), b.copy(), along.copy(), known.copy()
    sides_a: list[list[np.ndarray]] = [[] for _ in range(n)]
    sides_b: list[list[np.ndarray]] = [[] for _ in range(n)]
    tips: list[np.ndarray | None] = [None] * n
    status = np.zeros(n, dtype=int)  # 0 open, 1 ended at its tip, 2 entered the map, 3 dropped
    stride = np.full(n, TIP_STEP_DEG)
    live = np.arange(n)
    owner, value = feature.owner[which], feature.value[which]
    for _ in range(TIP_MAX_STEPS):
        if not len(live):
            break
        ends_a, ends_b, direction = a[live], b[live], along[live]
        width = np.hypot(*(ends_a - ends_b).T)
        centre = 0.5 * (ends_a + ends_b)
        across = np.stack([-direction[:, 1], direction[:, 0]], -1)
        across[((ends_a - ends_b) * across).sum(axis=1) < 0] *= -1.0  # towards side a
        # the cross-sections one stride ahead and at the fractions _TIP_AHEAD of it: the farthest that meets the feature
        ahead = centre[:, None, :] + (stride[live, None] * _TIP_AHEAD[None, :])[:, :, None] * direction[:, None, :]
        reach = (_TIP_GROWTH * width + _TIP_REACH_DEG)[:, None] * _TIP_REACH[None, :]
        offsets = np.concatenate([width[:, None] * _TIP_OFFSETS[None, :], reach], axis=1)
        pts = ahead[:, :, None, :] + offsets[:, None, :, None] * across[:, None, None, :]
        held = feature(pts.reshape(-1, 2), np.repeat(which[live], pts.shape[1] * pts.shape[2])).reshape(pts.shape[:3])
        meets = held[:, :, :len(_TIP_OFFSETS)].any(axis=2)
        found = meets.any(axis=1)
        r = np.arange(len(live))
        at = np.where(found, np.argmax(meets, axis=1), len(_TIP_AHEAD) - 1)
        pts, held, ahead = pts[r, at], held[r, at], ahead[r, at]
        k = len(_TIP_OFFSETS)
        j = (len(_TIP_REACH) // 2)  # the reach outward on side a, then on side b
        plus, minus = k + np.argmax(~held[:, k:k + j], axis=1), k + j + np.argmax(~held[:, k + j:], axis=1)
        clear = ~held[r, plus] & ~held[r, minus]
        status[live[found & ~clear]] = 3
        stride[live] *= _TIP_AHEAD[at]  # met nearer than a stride: the feature ends soon
        ends, goes = np.flatnonzero(~found), np.flatnonzero(found & clear)
        inner = pts[goes, np.argmax(held[goes, :k], axis=1)]
        if not len(ends) + len(goes):
            live = live[status[live] == 0]
            continue
        lo, hi = _bisect(feature, np.concatenate([which[live[ends]], which[live[goes]], which[live[goes]]]),
                         np.concatenate([known[live[ends]], inner, inner]),
                         np.concatenate([ahead[ends], pts[goes, plus[goes]], pts[goes, minus[goes]]]), TIP_BISECTION_STEPS)
        point = 0.5 * (lo + hi)
        for row, tip in zip(live[ends].tolist(), point[:len(ends)]):
            tips[row], status[row] = tip, 1
        new_a, new_b = point[len(ends):len(ends) + len(goes)], point[len(ends) + len(goes):]
        rows = live[goes]
        later = np.array([len(sides_a[row]) > 0 for row in rows.tolist()], dtype=bool)  # the first may be wider than an oblique cut
        status[rows[later & (np.hypot(*(new_a - new_b).T) > _TIP_GROWTH * width[goes] + _TIP_SLACK_DEG)]] = 3
        for row, pa, pb in zip(rows.tolist(), new_a, new_b):
            sides_a[row].append(pa)
            sides_b[row].append(pb)
        along[rows] = _unit(0.5 * (new_a + new_b) - centre[goes])[0]
        a[rows], b[rows], known[rows] = new_a, new_b, inner
        for m in np.unique(owner[rows]).tolist():
            mine = np.flatnonzero(owner[rows] == m)
            entered = rows[mine[shapely.contains_xy(geometries[m], inner[mine, 0], inner[mine, 1]) == value[rows[mine]]]]
            status[entered[status[entered] == 0]] = 2
        live = live[status[live] == 0]
    return [sides_a[k] + ([tips[k]] if status[k] == 1 else []) + sides_b[k][::-1] if status[k] in (1, 2) else None
            for k in range(n)]


def _extend_tips(device: Device, geometries: list[BaseGeometry], exists: _Rules) -> list[BaseGeometry]:
    """The maps with the tips of thin wedges and notches that they cut off traced and put back.

    A wedge (or notch) thinner than the finest window grid is cut where the contour loses it, and
    a cut oblique to the feature passes its chord checks (both samples land beside the feature).
    Every short chord whose neighbours on the ring turn back across it (:func:`_tip_chords`) is
    probed ``TIP_PROBE_DEG`` and half of it from its middle in the directions ``_TIP_DIRECTIONS``
    on the side the neighbours point to (outside the region for a wedge, inside for a notch);
    where the rule there is the feature's and the map's is not, the feature is followed to its end
    by :func:`_trace_tips` (the two boundary curves bisected across it, step after step, then the
    tip along it) and the traced polygon is added to the region (a wedge) or cut out of it (a
    notch). A region with no such chord is returned untouched (bit for bit).
    """
    owner, p, q, along = _tip_chords(geometries) if TIP_PROBE_DEG > 0 else (np.empty(0, dtype=int),) * 4
    if not len(owner):
        return geometries
    normal, _ = _unit(np.stack([(q - p)[:, 1], -(q - p)[:, 0]], -1))  # outward: the region is on the left
    value = (along * normal).sum(axis=1) > 0  # the neighbours point outward: a wedge, inward: a notch
    towards = np.where(value[:, None], normal, -normal)
    cos, sin = np.cos(_TIP_DIRECTIONS)[None, :], np.sin(_TIP_DIRECTIONS)[None, :]
    fan = np.stack([towards[:, :1] * cos - towards[:, 1:] * sin, towards[:, :1] * sin + towards[:, 1:] * cos], -1)
    directions = np.concatenate([fan, fan], axis=1)  # at TIP_PROBE_DEG, then at half of it (a short tip)
    reach = TIP_PROBE_DEG * np.repeat([1.0, 0.5], len(_TIP_DIRECTIONS))
    probes = 0.5 * (p + q)[:, None, :] + reach[None, :, None] * directions
    feature = _Feature(exists, device, owner, value)
    for m in np.unique(owner).tolist():
        shapely.prepare(geometries[m])  # in place (answers unchanged): the map is asked about many points
    count = 2 * len(_TIP_DIRECTIONS)
    held = feature(probes.reshape(-1, 2), np.repeat(np.arange(len(owner)), count)).reshape(len(owner), count)
    rows, cols = np.nonzero(held)
    for m in np.unique(owner[rows]).tolist():  # only where the map disagrees with the rule
        mine = np.flatnonzero(owner[rows] == m)
        pts = probes[rows[mine], cols[mine]]
        agree = shapely.contains_xy(geometries[m], pts[:, 0], pts[:, 1]) == value[rows[mine]]
        held[rows[mine[agree]], cols[mine[agree]]] = False
    # the probe nearest the neighbours' direction, a far one if any (its direction says more)
    score = np.where(held, 4.0 * (reach[None, :] < TIP_PROBE_DEG) - (directions * along[:, None, :]).sum(axis=2), np.inf)
    best = np.argmin(score, axis=1)
    cut = np.flatnonzero(np.isfinite(score[np.arange(len(owner)), best]))
    if not len(cut):
        return geometries
    paths = _trace_tips(feature, geometries, cut, p[cut], q[cut], directions[cut, best[cut]], probes[cut, best[cut]])
    traced = [(k, path) for k, path in zip(cut.tolist(), paths) if path is not None]
    if not traced:
        return geometries
    rings = [np.vstack([p[k], *path, q[k]]) for k, path in traced]
    polys = shapely.polygons(shapely.linearrings(np.concatenate(rings), indices=np.repeat(np.arange(len(rings)), [len(r) for r in rings])))
    bad = ~shapely.is_valid(polys)  # a first cross-section behind an oblique cut crosses it
    polys[bad] = [_polygonal(g) for g in shapely.make_valid(polys[bad])]
    mine, wedge = owner[[k for k, _ in traced]], value[[k for k, _ in traced]]
    out = list(geometries)
    for m in np.unique(mine).tolist():
        g = out[m]
        grown = shapely.union_all(polys[(mine == m) & wedge])
        if not grown.is_empty:
            g = shapely.union(g, grown if _prepared_domain(device).contains(grown) else shapely.intersection(grown, domain(device)))
        notches = polys[(mine == m) & ~wedge]
        if len(notches):
            g = shapely.difference(g, shapely.union_all(notches))
        out[m] = _without_slivers(_polygonal(g))
    return out


def _without_slivers(geometry: BaseGeometry) -> BaseGeometry:
    """A region without the parts and holes smaller than a square of side ``BOUNDARY_TOLERANCE_DEG``
    that joining traced polygons to it can leave where their sides and its chords cross."""
    small = BOUNDARY_TOLERANCE_DEG ** 2
    parts = shapely.get_parts(geometry)
    parts = parts[shapely.area(parts) >= small]
    kept = []
    for part, holes in zip(parts.tolist(), shapely.get_num_interior_rings(parts).tolist()):
        if holes:
            rings = shapely.get_interior_ring(np.full(holes, part, dtype=object), np.arange(holes))
            large = shapely.area(shapely.polygons(rings)) >= small
            if not large.all():
                part = shapely.polygons(shapely.get_exterior_ring(part), rings[large])
        kept.append(part)
    return shapely.MultiPolygon(kept) if len(kept) > 1 else (kept[0] if kept else Polygon())


_Directions = tuple[np.ndarray, list[tuple[Palm, tuple[int, int]]]]


def _edge_directions(part: Part) -> _Directions:
    """The angle of each hull edge's outward normal (as :class:`PotentialCurve` computes it), and
    the (palm, edge) of every breakpoint in the order ``PotentialCurve`` lists them before sorting."""
    pts = part.vertices
    outward, entries = [], []
    for i, j in part.hull_edges():
        d = pts[j] - pts[i]
        outward.append(math.atan2(-d[0], d[1]))  # (d_y, -d_x) for a counter-clockwise hull
        entries += [(palm, (i, j)) for palm in PALMS]
    return np.array(outward), entries


class _Curve(PotentialCurve):
    """:class:`PotentialCurve` with the part's edge directions computed once, not per configuration.

    The breakpoints are computed with the same operations in the same order as
    ``PotentialCurve._breakpoints`` (tests check that the two curves are identical).
    """

    def __init__(self, part: Part, config: Configuration, directions: _Directions) -> None:
        self._outward, self._entries = directions
        super().__init__(part, config)

    def _breakpoints(self) -> list[Breakpoint]:
        angles = []
        for palm in PALMS:
            into_palm = -self.config.palm_normal(palm)
            angles.append(math.atan2(into_palm[1], into_palm[0]))
        # wrap(angle - outward) for every edge (outer) and palm (inner), elementwise as wrap() does it
        theta = (np.asarray(angles)[None, :] - self._outward[:, None]).ravel()
        w = np.fmod(theta, TWO_PI)
        w = np.where(w < 0, w + TWO_PI, np.where(w >= TWO_PI, 0.0, w))
        order = np.argsort(w, kind="stable")  # list.sort is stable too
        thetas = w[order].tolist()
        raw = [(t, self._entries[k][0], self._entries[k][1]) for t, k in zip(thetas, order.tolist())]
        merged: list[tuple[float, tuple[tuple[Palm, tuple[int, int]], ...]]] = []
        for theta_k, palm, edge in raw:
            if merged:
                last_theta, last_edges = merged[-1]
                if abs(theta_k - last_theta) < COINCIDENT_BREAKPOINTS_RAD and all(p != palm for p, _ in last_edges):
                    merged[-1] = (last_theta, last_edges + ((palm, edge),))
                    continue
            merged.append((theta_k, ((palm, edge),)))
        if len(merged) > 1 and TWO_PI - merged[-1][0] + merged[0][0] < COINCIDENT_BREAKPOINTS_RAD:
            last, first = merged.pop(), merged[0]
            if all(p != last[1][0][0] for p, _ in first[1]):
                merged[0] = (first[0], first[1] + last[1])
            else:  # pragma: no cover - two edges of one palm cannot be flush at once
                merged.append(last)
        return [Breakpoint(t, e if len(e) == 1 else tuple(sorted(e))) for t, e in merged]


def _find(curve: PotentialCurve, device: Device, palm: Palm, edge: tuple[int, int], label: str) -> tuple[int, State | None]:
    """The breakpoint where ``edge`` is flush on ``palm``, and the state ``label`` there if U has it.

    The same answer as ``find_state(curve, device, {label})``: only that breakpoint carries the label.
    """
    for k, b in enumerate(curve.breakpoints):
        if b.edge_on(palm) == edge:
            state = kink_state(curve, device, k)
            return k, (state if state is not None and label in state.identities else None)
    raise AssertionError(f"no breakpoint of {label}")  # pragma: no cover - every hull edge has one per palm


@functools.lru_cache(maxsize=32)
def _prepared_domain(device: Device) -> BaseGeometry:
    area = shapely.from_wkb(shapely.to_wkb(domain(device)))  # a copy: the cached domain() stays unprepared
    shapely.prepare(area)
    return area


def _crossing_outcome(part: Part, device: Device, palm: Palm, edge: tuple[int, int], q_deg: np.ndarray,
                      outward: np.ndarray, directions: _Directions | None = None
                      ) -> tuple[PieceKind, str | None, str]:
    """What happens to state ``palm:edge`` just outside its region, near ``q_deg`` (degrees).

    Steps further out along ``outward`` (up to 0.01 degrees) while the state still holds there,
    so that a probe landing on the region's own boundary is not mistaken for a crossing.
    ``directions`` (from :func:`_edge_directions`) saves recomputing the part's edge directions.
    """
    label = f"{palm}:{edge[0]}-{edge[1]}"
    area = _prepared_domain(device)
    directions = directions if directions is not None else _edge_directions(part)
    for step in (0.0, 1e-5, 1e-3, 1e-2):
        q = q_deg + step * outward
        if not shapely.contains_xy(area, float(q[0]), float(q[1])):
            return "joint limit", None, "the crossing leaves the device's joint limits"
        config = device.configuration(float(q[0]), float(q[1]))
        curve = _Curve(part, config, directions)
        flush_k, same = _find(curve, device, palm, edge, label)
        if same is None or not same.on_palms:
            break
    else:
        return "uncertain", None, f"the state still holds 0.01 deg beyond its computed boundary near {q_deg.round(4).tolist()}"
    if same is not None and not same.on_palms:
        return "left the palms", None, f"a contact of {same.formation} passes a palm end"
    # the part's orientation: the edge stays flush on its palm up to the crossing
    breakpoint = curve.breakpoints[flush_k].theta
    for k, b in enumerate(curve.breakpoints):  # the same minimum, continued under another label?
        if abs(wrap(b.theta - breakpoint + math.pi) - math.pi) < SAME_MINIMUM_RAD:
            other = kink_state(curve, device, k)
            if other is not None and other.label != label and other.on_palms:
                return "formation change", other.label, ""
    target, kind, why = descend(curve, device, breakpoint)
    if target is None:
        return kind, None, why  # type: ignore[return-value]
    return "transition", target.label, ""


#: Relative margin of the batched crossing decisions (:class:`_Curves`): a slope, contact distance
#: or height closer than this fraction of its scale (a bound on the terms it is summed from) to a
#: threshold of the scalar rule is left to :func:`_crossing_outcome`. The two differ by a few
#: rounding errors (~1e-15 of the scale); the thresholds the margin must resolve are 1e-12 of the
#: part's diameter (kink slopes) and 1e-9 of it (contacts at the hinge).
DECISION_MARGIN = 1e-13
#: Rows per batch of :class:`_Curves` (bounds the (rows, breakpoints, hull) arrays).
_BATCH_ROWS = 256
#: :class:`_Curves` finds the supports from the breakpoints' order for parts whose shortest hull
#: edge is at least this fraction of the hull's radius, in rows whose pieces are all at least
#: ``_SHORTEST_PIECE_RAD`` long (otherwise by the argmin, as PotentialCurve does).
_SHORTEST_EDGE = 1e-3
_SHORTEST_PIECE_RAD = 1e-9


def _wrap(theta: np.ndarray) -> np.ndarray:
    """:func:`palmopt.potential.wrap` elementwise (the same operations, so bitwise the same angles)."""
    w = np.fmod(theta, TWO_PI)
    return np.where(w < 0, w + TWO_PI, np.where(w >= TWO_PI, 0.0, w))


class _Curves:
    """U(theta) of one part at many configurations at once: the batched form of :class:`_Curve`.

    The breakpoints are computed with the operations of :meth:`_Curve._breakpoints` (bitwise the
    same angles, so the same order and the same angular tests); slopes, contact distances and
    heights agree with the scalar curve to rounding, and every decision drawn from them comes with
    a flag that says whether it is clear of the scalar rule's threshold by ``DECISION_MARGIN``.
    Rows whose breakpoints lie within ``2 COINCIDENT_BREAKPOINTS_RAD`` of each other (a double
    flush, merged by the scalar curve) are marked unsafe.
    """

    def __init__(self, part: Part, directions: _Directions, q_deg: np.ndarray) -> None:
        outward, _ = directions
        self.part = part
        self.d = part.diameter
        hull = part.hull_points
        self.hx, self.hy = hull[:, 0], hull[:, 1]
        self.hull = np.asarray(part.hull)
        h = len(hull)
        self.edges = part.hull_edges()
        rad_l = [math.radians(float(x)) for x in q_deg[:, 0]]  # as Device.configuration does it
        rad_r = [math.radians(float(x)) for x in q_deg[:, 1]]
        sl = np.array([math.sin(x) for x in rad_l])
        cl = np.array([math.cos(x) for x in rad_l])
        sr = np.array([math.sin(x) for x in rad_r])
        cr = np.array([math.cos(x) for x in rad_r])
        self.nl0, self.nl1, self.nr0, self.nr1 = sl, cl, -sr, cr
        self.ul0, self.ul1, self.ur0, self.ur1 = -cl, sl, cr, sr
        # the palms' into-palm angles exactly as _Curve computes them (math.atan2 of -n)
        ang = np.array([[math.atan2(-c, -s) for s, c in zip(sl, cl)], [math.atan2(-c, s) for s, c in zip(sr, cr)]]).T
        theta = (ang[:, None, :] - outward[None, :, None]).reshape(len(q_deg), 2 * h)
        w = _wrap(theta)
        self.order = np.argsort(w, axis=1, kind="stable")
        self.theta = np.take_along_axis(w, self.order, axis=1)  # (n, B): sorted breakpoints
        gaps = np.diff(self.theta, axis=1)
        wrap_gap = TWO_PI - self.theta[:, -1] + self.theta[:, 0]
        self.safe = (gaps.min(axis=1) >= 2 * COINCIDENT_BREAKPOINTS_RAD) & (wrap_gap >= 2 * COINCIDENT_BREAKPOINTS_RAD)
        self.palm_of = self.order % 2           # 0: L, 1: R (entries are edge-major, palm-minor)
        self.edge_of = self.order // 2
        # pieces: the support vertex on each palm at each piece's middle (PotentialCurve._pieces)
        starts = self.theta
        lengths = (np.roll(starts, -1, axis=1) - starts) % TWO_PI
        mids = starts + 0.5 * lengths
        radius = float(np.hypot(self.hx, self.hy).max())
        edge_lengths = np.hypot(np.roll(self.hx, -1) - self.hx, np.roll(self.hy, -1) - self.hy)
        support = []
        if float(edge_lengths.min()) >= _SHORTEST_EDGE * radius:
            # On a piece the corner touching palm p is the first corner i of the edge (i, j) whose
            # breakpoint on p came last (the flush edge's j touches before its breakpoint, i after).
            # At a piece's middle every other corner lies higher by at least the shortest edge
            # times sin(half the piece), so PotentialCurve's argmin there finds the same corner.
            self.safe &= (gaps.min(axis=1) >= _SHORTEST_PIECE_RAD) & (wrap_gap >= _SHORTEST_PIECE_RAD)
            position = np.arange(2 * h)[None, :]
            for p in (0, 1):
                latest = np.maximum.accumulate(np.where(self.palm_of == p, position, -1), axis=1)
                latest = np.where(latest < 0, latest.max(axis=1, keepdims=True), latest)  # wraps
                support.append(np.take_along_axis(self.edge_of, latest, axis=1))  # edge m starts at hull corner m
        else:  # the support at each piece's middle, by PotentialCurve's argmin, with a margin
            cos_m, sin_m = np.cos(mids)[:, :, None], np.sin(mids)[:, :, None]
            for n0, n1 in ((self.nl0, self.nl1), (self.nr0, self.nr1)):
                a = self.hx[None, :] * n0[:, None] + self.hy[None, :] * n1[:, None]      # pts . n
                b = -self.hy[None, :] * n0[:, None] + self.hx[None, :] * n1[:, None]     # perp(pts) . n
                heights = cos_m * a[:, None, :] + sin_m * b[:, None, :]
                two = np.partition(heights, 1, axis=2)
                self.safe &= ((two[:, :, 1] - two[:, :, 0]) > DECISION_MARGIN * self.d).all(axis=1)
                support.append(np.argmin(heights, axis=2))
        self.sup_l, self.sup_r = support   # hull columns, (n, B)
        det = sl * cr + cl * sr             # det of [n_L; n_R]: small where the palms are nearly parallel
        # solving with [n_L; n_R] loses up to 1/|det| of the precision (the scalar curve's inverse and
        # solve too): every margin is scaled by it
        self.cond = 1.0 / np.abs(det)
        my0, my1 = (sr / det)[:, None], (sl / det)[:, None]
        cx, cy = float(part.center_of_mass[0]), float(part.center_of_mass[1])
        vax, vay = self.hx[self.sup_l], self.hy[self.sup_l]
        vbx, vby = self.hx[self.sup_r], self.hy[self.sup_r]
        nl0, nl1, nr0, nr1 = sl[:, None], cl[:, None], -sr[:, None], cr[:, None]
        self.alpha = cy - (my0 * (vax * nl0 + vay * nl1) + my1 * (vbx * nr0 + vby * nr1))
        self.beta = cx - (my0 * (-vay * nl0 + vax * nl1) + my1 * (-vby * nr0 + vbx * nr1))
        s_k, c_k = np.sin(self.theta), np.cos(self.theta)
        a_prev, b_prev = np.roll(self.alpha, 1, axis=1), np.roll(self.beta, 1, axis=1)
        self.before = -a_prev * s_k + b_prev * c_k
        self.after = -self.alpha * s_k + self.beta * c_k
        reach = float(np.hypot(self.hx, self.hy).max())
        scale = abs(cx) + abs(cy) + 2.0 * reach * (np.abs(my0) + np.abs(my1))  # bounds |alpha|, |beta| and their terms
        self.slope_margin = np.broadcast_to(DECISION_MARGIN * 2.0 * scale * self.cond[:, None], self.before.shape)
        tol = SLOPE_TOLERANCE * self.d
        self.tol = tol
        self.is_min = is_kink_minimum(self.before, self.after, self.d)
        m = self.slope_margin
        self.min_sure = ((np.abs(self.before - tol) > m) & (np.abs(self.before + tol) > m)
                         & (np.abs(self.after - tol) > m) & (np.abs(self.after + tol) > m))

    def position(self, entries: np.ndarray) -> np.ndarray:
        """Per row, the sorted index of breakpoint entry ``entries[r]`` (``2 * edge + palm``, the
        order of :func:`_edge_directions`)."""
        return np.argmax(self.order == entries[:, None], axis=1)

    def label(self, row: int, k: int) -> str:
        """The state label of (single-flush) breakpoint ``k`` in ``row``."""
        i, j = self.edges[int(self.edge_of[row, k])]
        return f"{PALMS[int(self.palm_of[row, k])]}:{i}-{j}"

    def formation(self, row: int, k: int) -> str:
        """The formation at (single-flush) breakpoint ``k`` in ``row``: the flush edge and the vertex
        of the piece after it on the other palm (as :func:`palmopt.states.kink_state` names it)."""
        i, j = self.edges[int(self.edge_of[row, k])]
        if self.palm_of[row, k] == 0:
            return f"L:{i}-{j}|R:{int(self.hull[self.sup_r[row, k]])}"
        return f"L:{int(self.hull[self.sup_l[row, k]])}|R:{i}-{j}"

    def _pose(self, rows: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Rotated hull (rows, ..., h) and translation of the wedged part at ``theta`` (rows, ...)."""
        shape = (len(rows),) + (1,) * (theta.ndim - 1)
        nl0, nl1 = self.nl0[rows].reshape(shape), self.nl1[rows].reshape(shape)
        nr0, nr1 = self.nr0[rows].reshape(shape), self.nr1[rows].reshape(shape)
        c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
        rx = c * self.hx - s * self.hy
        ry = s * self.hx + c * self.hy
        b_l = -(rx * nl0[..., None] + ry * nl1[..., None]).min(axis=-1)
        b_r = -(rx * nr0[..., None] + ry * nr1[..., None]).min(axis=-1)
        det = nl0 * nr1 - nl1 * nr0
        tx = (b_l * nr1 - nl1 * b_r) / det
        ty = (nl0 * b_r - nr0 * b_l) / det
        return rx, ry, tx, ty, (np.abs(tx) + np.abs(ty) + self.d) * self.cond[rows].reshape(shape)

    def on_palms(self, rows: np.ndarray, k: np.ndarray, palm_length: float) -> tuple[np.ndarray, np.ndarray]:
        """Whether the state at breakpoint ``k[r]`` of each row has every contact on the palms, and
        whether that is clear of the scalar rule's thresholds. Only meaningful where it is a minimum."""
        theta = self.theta[rows, k]
        rx, ry, tx, ty, size = self._pose(rows, theta)
        flush_palm = self.palm_of[rows, k]
        i_j = np.array(self.edges)[self.edge_of[rows, k]]
        hull_col = {int(v): m for m, v in enumerate(self.hull)}
        col_i = np.array([hull_col[int(v)] for v in i_j[:, 0]], dtype=int)
        col_j = np.array([hull_col[int(v)] for v in i_j[:, 1]], dtype=int)
        other = np.where(flush_palm == 0, self.sup_r[rows, k], self.sup_l[rows, k])  # the piece after k
        r = np.arange(len(rows))
        slack = 1e-9 * self.d
        margin = DECISION_MARGIN * size
        ok = np.ones(len(rows), dtype=bool)
        sure = np.ones(len(rows), dtype=bool)
        u_flush = (np.where(flush_palm == 0, self.ul0[rows], self.ur0[rows]), np.where(flush_palm == 0, self.ul1[rows], self.ur1[rows]))
        u_other = (np.where(flush_palm == 0, self.ur0[rows], self.ul0[rows]), np.where(flush_palm == 0, self.ur1[rows], self.ul1[rows]))
        for col, (u0, u1) in ((col_i, u_flush), (col_j, u_flush), (other, u_other)):
            dist = (tx + rx[r, col]) * u0 + (ty + ry[r, col]) * u1
            ok &= (dist >= -slack) & (dist <= palm_length + slack)
            sure &= (np.abs(dist + slack) > margin) & (np.abs(dist - palm_length - slack) > margin)
        return ok, sure

    def path_leaves(self, rows: np.ndarray, start: np.ndarray, direction: np.ndarray, distance: np.ndarray,
                    palm_length: float) -> tuple[np.ndarray, np.ndarray]:
        """descend()'s check along the way down: per row the first palm (0 L, 1 R) whose contact
        passes its end, -1 for none, and whether that is clear of the threshold."""
        result = np.full(len(rows), -1)
        sure = np.ones(len(rows), dtype=bool)
        # every corner of a wedged part lies within d / sin(opening) + d of the hinge (the corner
        # on one palm is within d of the other palm's line): most rows cannot reach a palm's end
        near = self.d * (1.0 + self.cond[rows]) < palm_length * (1.0 - 1e-9)
        far = np.flatnonzero(~near)
        if not len(far):
            return result, sure
        rows, start, direction, distance = rows[far], start[far], direction[far], distance[far]
        steps = np.linspace(0.0, 1.0, 65)
        theta = start[:, None] + direction[:, None] * (distance[:, None] * steps[None, :])
        rx, ry, tx, ty, size = self._pose(rows, theta)
        hx, hy = rx + tx[..., None], ry + ty[..., None]
        margin = (DECISION_MARGIN * size)[..., None]
        far_result = np.full(len(rows), -1)
        far_sure = np.ones(len(rows), dtype=bool)
        undecided = np.ones(len(rows), dtype=bool)
        for p, (n0, n1, u0, u1) in enumerate(((self.nl0, self.nl1, self.ul0, self.ul1), (self.nr0, self.nr1, self.ur0, self.ur1))):
            heights = hx * n0[rows, None, None] + hy * n1[rows, None, None]
            reach = hx * u0[rows, None, None] + hy * u1[rows, None, None]
            tied = heights <= heights.min(axis=-1, keepdims=True) + margin   # the support, or a near tie
            hi = np.where(tied, reach, -np.inf).max(axis=-1).max(axis=-1)
            lo = np.where(tied, reach, np.inf).min(axis=-1).max(axis=-1)
            m = margin[:, 0, 0]
            leaves = lo > palm_length + m
            stays = hi < palm_length - m
            far_sure &= ~undecided | leaves | stays
            far_result = np.where(undecided & leaves, p, far_result)
            undecided &= stays
        result[far], sure[far] = far_result, far_sure
        return result, sure


def _batched_outcomes(part: Part, device: Device, entries: np.ndarray, probes: np.ndarray,
                      normals: np.ndarray, directions: _Directions) -> list[tuple[PieceKind, str | None, str] | None]:
    """:func:`_crossing_outcome` for many probes at once, row r for the state whose flush edge is
    breakpoint entry ``entries[r]`` (``2 * edge + palm``); None where the batch is not sure (the
    caller asks the scalar rule there). Every answer given is the scalar rule's answer.

    Stepping out of the joint limits, and a probe deep inside the region of L:1-2 (the state still
    holds 0.01 degrees further out):

    >>> from palmopt.parts import default_part
    >>> part = default_part()
    >>> entry = 2 * part.hull_edges().index((1, 2))   # L:1-2
    >>> probes, normals = np.array([[30.0, 89.9999999], [39.0, 50.0]]), np.array([[0.0, 1.0], [1.0, 0.0]])
    >>> [o[0] for o in _batched_outcomes(part, Device(), np.array([entry, entry]), probes, normals, _edge_directions(part))]
    ['joint limit', 'uncertain']
    """
    results: list[tuple[PieceKind, str | None, str] | None] = [None] * len(probes)
    area = _prepared_domain(device)
    active = np.arange(len(probes))
    for step in (0.0, 1e-5, 1e-3, 1e-2):
        if not len(active):
            return results
        q = probes[active] + step * normals[active]
        inside = shapely.contains_xy(area, q[:, 0], q[:, 1])
        for r in active[~inside]:
            results[r] = ("joint limit", None, "the crossing leaves the device's joint limits")
        active, q = active[inside], q[inside]
        still = []
        for lo in range(0, len(active), _BATCH_ROWS):
            rows = active[lo:lo + _BATCH_ROWS]
            held = _decide_batch(device, entries[rows], _Curves(part, directions, q[lo:lo + _BATCH_ROWS]), rows, results)
            still.append(held)
        active = np.concatenate(still) if still else active
    for r in active:  # the state held at every step
        results[r] = ("uncertain", None, f"the state still holds 0.01 deg beyond its computed boundary near {probes[r].round(4).tolist()}")
    return results


def _decide_batch(device: Device, entries: np.ndarray, curves: _Curves, rows: np.ndarray, results: list) -> np.ndarray:
    """Decide the crossings of one batch at one step; returns the rows where the state still holds."""
    n = len(rows)
    r = np.arange(n)
    kf = curves.position(entries)
    is_min, sure = curves.is_min[r, kf], curves.min_sure[r, kf] & curves.safe
    on, on_sure = curves.on_palms(r, kf, device.palm_length)
    sure &= ~is_min | on_sure
    holds = sure & is_min & on
    for row in np.flatnonzero(sure & is_min & ~on).tolist():
        results[rows[row]] = ("left the palms", None, f"a contact of {curves.formation(row, int(kf[row]))} passes a palm end")
    go = sure & ~is_min  # the state is gone: formation change or descent (left the palms -> scalar)
    # a formation change: another minimum at the same orientation (within SAME_MINIMUM_RAD)
    flush_theta = curves.theta[r, kf]
    close = np.abs(_wrap(curves.theta - flush_theta[:, None] + math.pi) - math.pi) < SAME_MINIMUM_RAD
    close[r, kf] = False
    if close.any():
        cand_rows, cand_k = np.nonzero(close & go[:, None])
        if len(cand_rows):
            c_on, c_sure = curves.on_palms(cand_rows, cand_k, device.palm_length)
            decided: set[int] = set()
            for cr, ck, con, csure in zip(cand_rows.tolist(), cand_k.tolist(), c_on.tolist(), c_sure.tolist()):
                if cr in decided or not go[cr]:
                    continue
                if not curves.min_sure[cr, ck] or (curves.is_min[cr, ck] and not csure):
                    go[cr] = False  # unsure: leave it to the scalar rule
                elif curves.is_min[cr, ck] and con:
                    results[rows[cr]] = ("formation change", curves.label(cr, ck), "")
                    decided.add(cr)
                    go[cr] = False
    # descend from the flush breakpoint
    tol = curves.tol
    left, right, m = curves.before[r, kf], curves.after[r, kf], curves.slope_margin[r, kf]
    up = (left > tol) & (right > tol)
    down = (left < -tol) & (right < -tol)
    clear = (np.abs(left - tol) > m) & (np.abs(left + tol) > m) & (np.abs(right - tol) > m) & (np.abs(right + tol) > m)
    go &= clear & (up | down)
    idx = np.flatnonzero(go)
    if len(idx):
        direction = np.where(up[idx], -1.0, 1.0)
        ahead = _wrap(direction[:, None] * (curves.theta[idx] - flush_theta[idx, None]))
        eligible = ahead > SAME_MINIMUM_RAD
        key = np.where(eligible, ahead, np.inf)
        by_distance = np.argsort(key, axis=1, kind="stable")  # ties: the smaller k first, as min() of (d, k)
        stop = (curves.is_min[idx] | ~curves.min_sure[idx])
        stop_sorted = np.take_along_axis(stop & eligible, by_distance, axis=1)
        first = np.argmax(stop_sorted, axis=1)
        found = stop_sorted[np.arange(len(idx)), first]
        target = by_distance[np.arange(len(idx)), first]
        ok = found & curves.min_sure[idx, target] & curves.is_min[idx, target]
        idx, direction, target = idx[ok], direction[ok], target[ok]
        if len(idx):
            distance = ahead[np.flatnonzero(ok), target]
            leaves, leaves_sure = curves.path_leaves(idx, flush_theta[idx], direction, distance, device.palm_length)
            t_on, t_sure = curves.on_palms(idx, target, device.palm_length)
            for row, tk, lv, ls, ton, ts in zip(idx.tolist(), target.tolist(), leaves.tolist(), leaves_sure.tolist(),
                                                t_on.tolist(), t_sure.tolist()):
                if not ls:
                    continue
                if lv >= 0:
                    results[rows[row]] = ("left the palms", None, f"a contact passes the end of palm {PALMS[lv]} while the part descends")
                elif ts and ton:
                    results[rows[row]] = ("transition", curves.label(row, tk), "")
    return rows[holds]


#: Boundary outcomes are computed at least every this many degrees of boundary, and exactly at
#: every change between two such samples (binary search over the chords in between). 0: every
#: chord's own outcome. Sampling every 2 degrees missed short pieces on 7 of 9 example parts (the
#: house's R:4-0 lost a joint-limit and an L:2-3 stretch near (90, 0): regions_speed.md counts
#: them), at about the same cost as labelling every chord.
LABEL_SPACING_DEG = 0.0


def _probes(exists: _Rules, which: np.ndarray, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For chords p -> q of the regions of states ``which``: a point just outside the true boundary
    near each chord's midpoint, and the chord's outward normal. Each chord's answer depends on that
    chord alone."""
    d = q - p
    length = np.hypot(d[:, 0], d[:, 1])
    safe = np.where(length > 0, length, 1.0)
    out = np.stack([d[:, 1], -d[:, 0]], -1) / safe[:, None]
    m = 0.5 * (p + q)
    inside, outside, good = _straddle(exists, which, m, out, np.maximum(length, 4 * BOUNDARY_TOLERANCE_DEG))
    probe = m.copy()
    if good.any():
        _, b = _bisect(exists, which[good], inside[good], outside[good])
        probe[good] = b
    return probe + CROSSING_STEP_DEG * out, out


Outcome = tuple[PieceKind, str | None, str]


class _Ring:
    """One ring's labelling: its chords, which lie on a joint-limit border, the samples (at least
    every ``LABEL_SPACING_DEG`` and at every change of border) and the outcomes known so far."""

    def __init__(self, coords: np.ndarray, grid: _Grid, owner: int) -> None:
        self.coords, self.owner = coords, owner
        self.n = n = len(coords) - 1
        self.border = grid.chord_on_border(coords[:-1], coords[1:]).tolist()
        self.known: dict[int, Outcome] = {}
        lengths = np.hypot(*(coords[1:] - coords[:-1]).T).tolist()
        samples, run = [0], 0.0
        for k in range(1, n):
            run += lengths[k - 1]
            if run >= LABEL_SPACING_DEG or self.border[k] != self.border[k - 1]:
                samples.append(k)
                run = 0.0
        samples.append(n)  # wraps to chord 0
        self.pending = list(zip(samples[:-1], samples[1:]))  # (i, j): j == n stands for chord 0


def _ring_outcomes(part: Part, device: Device, rings: list[_Ring], exists: _Rules, directions: _Directions) -> list[list[Outcome]]:
    """The outcome of crossing each chord of each ring (of the region of state ``exists.states[ring.owner]``),
    by sampling and binary search.

    Between two samples with the same outcome every chord gets that outcome; where they differ the
    chord halfway between is computed, recursively. The search runs in rounds over every ring at
    once: each round computes the outcomes at the ends of all open intervals in one batch (probes,
    then :func:`_batched_outcomes`, then :func:`_crossing_outcome` for what the batch leaves
    open), so the chords computed, and their outcomes, are those of a chord-by-chord search.
    """
    edges = part.hull_edges()
    entries = np.array([2 * edges.index(edge) + PALMS.index(palm) for palm, edge in exists.states], dtype=int)
    while any(r.pending for r in rings):
        need = sorted({(m, k % r.n) for m, r in enumerate(rings) for i, j in r.pending for k in (i, j)} -
                      {(m, k) for m, r in enumerate(rings) for k in r.known})
        todo = []
        for m, k in need:
            if rings[m].border[k]:
                rings[m].known[k] = ("joint limit", None, "joint limit")
            else:
                todo.append((m, k))
        if todo:
            p = np.array([rings[m].coords[k] for m, k in todo])
            q = np.array([rings[m].coords[k + 1] for m, k in todo])
            which = np.array([rings[m].owner for m, _ in todo], dtype=int)
            probes, normals = _probes(exists, which, p, q)
            found = _batched_outcomes(part, device, entries[which], probes, normals, directions)
            for (m, k), probe, normal, outcome in zip(todo, probes, normals, found):
                if outcome is None:
                    palm, edge = exists.states[rings[m].owner]
                    outcome = _crossing_outcome(part, device, palm, edge, probe, normal, directions)
                rings[m].known[k] = outcome
        for r in rings:
            pending, r.pending = r.pending, []
            for i, j in pending:
                if j - i <= 1:
                    continue
                oi, oj = r.known[i], r.known[j % r.n]
                if oi[:2] == oj[:2]:
                    for k in range(i + 1, j):
                        r.known.setdefault(k, oi)
                    continue
                mid = (i + j) // 2
                r.pending += [(i, mid), (mid, j)]
    return [[r.known[k] for k in range(r.n)] for r in rings]


def _label_boundaries(part: Part, device: Device, geometries: list[BaseGeometry], grid: _Grid, exists: _Rules) -> list[list[BoundaryPiece]]:
    """The labelled boundary pieces of the regions of the states of ``exists`` (one geometry each)."""
    directions = _edge_directions(part)
    labelled = []
    for m, geometry in enumerate(geometries):
        polys = [geometry] if isinstance(geometry, Polygon) else [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon)]
        for poly in polys:
            if poly.is_empty:
                continue
            poly = orient(poly, sign=1.0)  # region on the left of every ring
            labelled += [_Ring(np.asarray(ring.coords), grid, m) for ring in [poly.exterior, *poly.interiors]]
    pieces: list[list[BoundaryPiece]] = [[] for _ in geometries]
    for ring, segs in zip(labelled, _ring_outcomes(part, device, labelled, exists, directions)):
        coords = ring.coords
        # group consecutive chords with the same outcome (the ring wraps around)
        n = len(segs)
        if n == 0:
            continue
        start = next((k for k in range(n) if segs[k][:2] != segs[k - 1][:2]), 0)
        k = 0
        while k < n:
            first = (start + k) % n
            run = [first]
            while k + 1 < n and segs[(start + k + 1) % n][:2] == segs[first][:2]:
                k += 1
                run.append((start + k) % n)
            line = LineString([coords[run[0]]] + [coords[r + 1] for r in run])
            kind, label, why = segs[first]
            pieces[ring.owner].append(BoundaryPiece(line, kind, label, "" if label is not None else why))
            k += 1
    return pieces


#: States computed together (their existence rules and crossing outcomes evaluated in shared
#: batches); each group is reported to ``regions``' progress hook as it is finished.
STATES_PER_BATCH = 12


def _compute(part: Part, device: Device, states: list[tuple[Palm, tuple[int, int]]], step_deg: float) -> list[Region]:
    """The regions of several states, computed together (each exactly as on its own)."""
    exists = _Rules(part, device, states)
    geometries = _region_geometries(part, device, states, step_deg, exists)
    nonempty = [m for m, g in enumerate(geometries) if not g.is_empty]
    labelled = _label_boundaries(part, device, [geometries[m] for m in nonempty], _Grid(device, step_deg),
                                 _Rules(part, device, [states[m] for m in nonempty])) if nonempty else []
    pieces: dict[int, list[BoundaryPiece]] = dict(zip(nonempty, labelled))
    return [Region(f"{palm}:{edge[0]}-{edge[1]}", palm, edge, geometries[m], pieces.get(m, []))
            for m, (palm, edge) in enumerate(states)]


def region(part: Part, device: Device, palm: Palm, edge: tuple[int, int], step_deg: float = GRID_STEP_DEG) -> Region:
    """The equivalence region of state ``palm:i-j`` with its labelled boundary pieces."""
    return _compute(part, device, [(palm, edge)], step_deg)[0]


def _group_task(args: tuple) -> list[Region]:
    return _compute(*args)


def regions(part: Part, device: Device, step_deg: float = GRID_STEP_DEG, workers: int = 1,
            progress: Callable[[Region], None] | None = None) -> dict[str, Region]:
    """Every non-empty equivalence region of the part, keyed by state label.

    The states are computed in groups of up to ``STATES_PER_BATCH`` (their existence rules and
    crossing outcomes evaluated in shared batches; each region is as it would be on its own).
    ``workers`` > 1 computes the groups in that many forked processes; a count that is not a
    whole number >= 1 is refused (:class:`palmopt.errors.PlanningError`, naming it).
    ``progress``, if given, is called in the calling process with each region as it is finished,
    empty ones included: ``2 * len(part.hull_edges())`` calls in all, one per palm and hull edge (a
    progress bar's ``callback`` fits; see :mod:`palmopt.progress`). It changes nothing in the result.

    Examples
    --------
    A region map takes seconds, so this is not a doctest (tests/test_regions_cli.py runs it)::

        from palmopt.progress import progress
        part = default_part()
        with progress(total=2 * len(part.hull_edges()), desc="regions", unit="state") as bar:
            region_map = regions(part, Device(), progress=bar.callback)
    """
    checked_workers(workers)
    states = [(palm, edge) for palm in PALMS for edge in part.hull_edges()]
    per_group = STATES_PER_BATCH if workers <= 1 else max(1, min(STATES_PER_BATCH, math.ceil(len(states) / (2 * workers))))
    if workers > 1:  # as many groups for each process (60 states, 2 workers: 6 of 10, not 5 of 12)
        per_group = math.ceil(len(states) / (workers * math.ceil(math.ceil(len(states) / per_group) / workers)))
    groups = [(part, device, states[k:k + per_group], step_deg) for k in range(0, len(states), per_group)]
    found: list[Region] = []
    if workers > 1 and len(groups) > 1:
        with forked_pool(workers) as pool:  # Ctrl-C: one line, the workers ended at once
            done = pool.map(_group_task, groups)  # in order, each group as soon as it and those before are done
            for group in done:
                for r in group:
                    found.append(r)
                    if progress is not None:
                        progress(r)
    else:
        for g in groups:
            for r in _compute(*g):
                found.append(r)
                if progress is not None:
                    progress(r)
    return {r.label: r for r in found if not r.is_empty}
