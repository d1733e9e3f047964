"""Plane geometry of polygons: rotation, convex hull with the caller's vertex indices, area, centroid,
second moment, simplicity.

Everything here is pure geometry on numpy arrays, independent of palms and gravity.

>>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
>>> float(signed_area(square)), centroid(square).tolist()
(1.0, [0.5, 0.5])
>>> convex_hull_indices(square).tolist()
[0, 1, 2, 3]
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def rotation(theta: float) -> FloatArray:
    """Counter-clockwise rotation matrix by ``theta`` radians.

    >>> np.round(rotation(np.pi / 2) @ [1.0, 0.0], 12).tolist()
    [0.0, 1.0]
    """
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def perp(v: ArrayLike) -> FloatArray:
    """``v`` turned a quarter turn counter-clockwise: ``(x, y) -> (-y, x)`` (works row-wise).

    >>> perp([1.0, 2.0]).tolist()
    [-2.0, 1.0]
    """
    a = np.asarray(v, dtype=float)
    return np.stack([-a[..., 1], a[..., 0]], axis=-1)


def cross2(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Scalar cross product ``a_x b_y - a_y b_x`` (row-wise).

    >>> float(cross2([1.0, 0.0], [0.0, 1.0]))
    1.0
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def signed_area(vertices: ArrayLike) -> float:
    """Shoelace area, positive for a counter-clockwise outline.

    >>> signed_area([[0, 0], [0, 1], [1, 0]])
    -0.5
    """
    v = np.asarray(vertices, dtype=float)
    return float(0.5 * np.sum(cross2(v, np.roll(v, -1, axis=0))))


def centroid(vertices: ArrayLike) -> FloatArray:
    """Area centroid of a simple polygon (either orientation).

    >>> centroid([[0, 0], [2, 0], [0, 2]]).round(12).tolist()
    [0.666666666667, 0.666666666667]
    """
    v = np.asarray(vertices, dtype=float)
    w = np.roll(v, -1, axis=0)
    c = cross2(v, w)
    area = 0.5 * np.sum(c)
    return np.array([np.sum((v[:, 0] + w[:, 0]) * c), np.sum((v[:, 1] + w[:, 1]) * c)]) / (6.0 * area)


def polar_moment_about_centroid(vertices: ArrayLike) -> float:
    """Polar second moment of area (m^4) of a simple polygon about its centroid.

    Multiply by the areal density to get a moment of inertia.

    >>> round(polar_moment_about_centroid([[0, 0], [1, 0], [1, 1], [0, 1]]), 12)  # a^4 / 6
    0.166666666667
    """
    v = np.asarray(vertices, dtype=float)
    v = v - centroid(v)
    w = np.roll(v, -1, axis=0)
    c = cross2(v, w)
    j = np.sum(c * (v[:, 0] ** 2 + v[:, 0] * w[:, 0] + w[:, 0] ** 2 + v[:, 1] ** 2 + v[:, 1] * w[:, 1] + w[:, 1] ** 2))
    return float(abs(j) / 12.0)


def convex_hull_indices(points: ArrayLike, tolerance: float = 1e-12) -> NDArray[np.int64]:
    """Indices of the strict convex hull's vertices, counter-clockwise (Andrew's monotone chain).

    Points on a hull edge but not at a corner are left out; ``tolerance`` is relative to the
    squared diameter. The indices are those of ``points``, so labels keep the caller's numbering.

    >>> convex_hull_indices([[0, 0], [1, 1], [2, 0], [1, 0.5], [1, 2]]).tolist()
    [0, 2, 4]
    """
    p = np.asarray(points, dtype=float)
    scale = max(float(np.ptp(p, axis=0).max()), 1e-300) ** 2
    order = sorted(range(len(p)), key=lambda i: (p[i, 0], p[i, 1]))

    def turn(o: int, a: int, b: int) -> float:
        return float(cross2(p[a] - p[o], p[b] - p[o]))

    def chain(indices: list[int]) -> list[int]:
        out: list[int] = []
        for i in indices:
            while len(out) >= 2 and turn(out[-2], out[-1], i) <= tolerance * scale:
                out.pop()
            out.append(i)
        return out

    lower = chain(order)
    upper = chain(order[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=np.int64)


def point_in_convex_polygon(point: ArrayLike, polygon_ccw: ArrayLike) -> float:
    """Signed distance-like margin of ``point`` inside a counter-clockwise convex polygon.

    Positive inside (the smallest distance to an edge line), negative outside.

    >>> point_in_convex_polygon([0.5, 0.25], [[0, 0], [1, 0], [1, 1], [0, 1]])
    0.25
    """
    q = np.asarray(point, dtype=float)
    v = np.asarray(polygon_ccw, dtype=float)
    e = np.roll(v, -1, axis=0) - v
    d = cross2(e, q - v) / np.linalg.norm(e, axis=1)
    return float(d.min())
