"""The part wedged in the V and its potential energy U(theta), as exact sinusoidal pieces.

For an orientation ``theta`` the part touching both palms has a unique position ``t`` (a 2x2
solve, MECHANICS.md section 2). Its centre-of-mass height is ``alpha cos(theta) + beta sin(theta)``
on every interval of ``theta`` over which the support vertex on each palm stays the same (a
*piece*). Pieces end at *breakpoints*, the orientations where a hull edge lies flush on a palm;
they are computed in closed form, never by sampling.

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

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .device import PALMS, Configuration, Palm
from .errors import MechanicsError
from .geometry import FloatArray, perp, rotation
from .part import Part

GRAVITY = 9.81
TWO_PI = 2.0 * math.pi
#: Breakpoints of the two palms closer than this (radians) are one double-flush breakpoint.
COINCIDENT_BREAKPOINTS_RAD = 1e-10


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
    n = _normal_matrix(config)
    pts = part.hull_points @ rotation(theta).T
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
    """

    def __init__(self, part: Part, config: Configuration) -> None:
        opening = config.opening_deg
        if not 0.0 < opening < 180.0:
            raise MechanicsError(f"no wedged pose: the opening must be in (0, 180) deg, got {opening:g}")
        self.part = part
        self.config = config
        self._n = _normal_matrix(config)
        self._m_inv = np.linalg.inv(self._n)
        self.breakpoints = self._breakpoints()
        self.pieces = self._pieces()

    # construction -----------------------------------------------------------------------------
    def _breakpoints(self) -> list[Breakpoint]:
        part, config = self.part, self.config
        raw: list[tuple[float, Palm, tuple[int, int]]] = []
        pts = part.vertices
        for i, j in part.hull_edges():
            d = pts[j] - pts[i]
            outward = math.atan2(-d[0], d[1])  # (d_y, -d_x) for a counter-clockwise hull
            for palm in PALMS:
                into_palm = -config.palm_normal(palm)
                raw.append((wrap(math.atan2(into_palm[1], into_palm[0]) - outward), palm, (i, j)))
        raw.sort(key=lambda r: r[0])
        merged: list[Breakpoint] = []
        for theta, palm, edge in raw:
            if merged:
                last = merged[-1]
                close = abs(theta - last.theta) < COINCIDENT_BREAKPOINTS_RAD
                if close and last.edge_on(palm) is None:
                    merged[-1] = Breakpoint(last.theta, last.edges + ((palm, edge),))
                    continue
            merged.append(Breakpoint(theta, ((palm, edge),)))
        if len(merged) > 1 and TWO_PI - merged[-1].theta + merged[0].theta < COINCIDENT_BREAKPOINTS_RAD:
            last, first = merged.pop(), merged[0]
            if first.edge_on(last.edges[0][0]) is None:
                merged[0] = Breakpoint(first.theta, first.edges + last.edges)
            else:  # pragma: no cover - two edges of one palm cannot be flush at once
                merged.append(last)
        return [Breakpoint(b.theta, tuple(sorted(b.edges))) for b in merged]

    def support_vertex(self, palm: Palm, theta: float) -> int:
        """Hull vertex (file index) touching ``palm`` at ``theta`` (lowest index on a tie)."""
        n = self.config.palm_normal(palm)
        heights = self.part.hull_points @ (rotation(theta).T @ n)
        return int(self.part.hull[int(np.argmin(heights))])

    def _pieces(self) -> list[Piece]:
        bps = self.breakpoints
        starts = np.array([b.theta for b in bps])
        lengths = (np.roll(starts, -1) - starts) % TWO_PI
        lengths[lengths == 0.0] = TWO_PI  # a single breakpoint (cannot happen for a polygon)
        mids = starts + 0.5 * lengths
        hull, pts = self.part.hull, self.part.hull_points
        cos_m, sin_m = np.cos(mids), np.sin(mids)
        support = []
        for row in self._n:  # n . R(theta) v = cos (n . v) + sin (n . J v), per piece and vertex
            heights = np.outer(cos_m, pts @ row) + np.outer(sin_m, perp(pts) @ row)
            support.append(hull[np.argmin(heights, axis=1)])
        va, vb = self.part.vertices[support[0]], self.part.vertices[support[1]]
        n_l, n_r = self._n
        c = self.part.center_of_mass
        m_y = self._m_inv[1]  # only the height of t is needed
        alpha = c[1] - (m_y[0] * (va @ n_l) + m_y[1] * (vb @ n_r))
        beta = c[0] - (m_y[0] * (perp(va) @ n_l) + m_y[1] * (perp(vb) @ n_r))
        return [Piece(float(starts[k]), float(lengths[k]), (int(support[0][k]), int(support[1][k])), float(alpha[k]), float(beta[k]))
                for k in range(len(bps))]

    # evaluation -------------------------------------------------------------------------------
    def piece_at(self, theta: float, side: int = +1) -> Piece:
        """The piece containing ``theta``; at a breakpoint, the one after (side=+1) or before (-1)."""
        th = wrap(theta)
        for k, b in enumerate(self.breakpoints):
            if abs(wrap(th - b.theta + math.pi) - math.pi) < 1e-15:
                return self.pieces[k] if side > 0 else self.pieces[k - 1]
        for p in self.pieces:
            if p.contains(th):
                return p
        return self.pieces[-1]  # pragma: no cover - rounding at 2 pi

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

    def pose(self, theta: float) -> tuple[FloatArray, FloatArray]:
        """(t, com) of the wedged part at ``theta``: translation and world centre of mass."""
        t = wedged_position(self.part, self.config, theta)
        return t, t + rotation(theta) @ self.part.center_of_mass

    def sample(self, count: int) -> Iterator[tuple[float, float]]:
        """(theta, height) on an even grid of ``count`` orientations, from the direct pose solve."""
        for theta in np.linspace(0.0, TWO_PI, count, endpoint=False):
            yield float(theta), float(com_world(self.part, self.config, float(theta))[1])
