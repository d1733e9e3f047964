"""The part's true outline as convex pieces, in the simulator's millimetre body frame.

Chipmunk collides convex polygons only. A convex outline is one piece; a non-convex one is cut
into triangles (shapely's constrained Delaunay triangulation, which uses only the outline's own
vertices) and neighbouring triangles are merged back while their union stays convex
(Hertel-Mehlhorn), so that as few internal seams as possible meet a palm.

>>> pieces = convex_pieces([[0, 0], [4, 0], [4, 4], [2, 1], [0, 4]])  # a notched, non-convex outline
>>> len(pieces), round(sum(abs(_area(p)) for p in pieces), 9)
(3, 10.0)
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely

from ..errors import SimulationError

Point = tuple[float, float]


def _area(points: Sequence[Point]) -> float:
    p = np.asarray(points, dtype=float)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - p[:, 1] * np.roll(p[:, 0], -1)))


def _is_convex(points: Sequence[Point]) -> bool:
    """Whether a counter-clockwise polygon is convex (collinear corners allowed)."""
    p = np.asarray(points, dtype=float)
    d = np.roll(p, -1, axis=0) - p
    turn = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool(np.all(turn >= -1e-12 * float(np.max(np.abs(p))) ** 2))


def _ccw(points: Sequence[Point]) -> list[Point]:
    pts = [(float(x), float(y)) for x, y in points]
    return pts if _area(pts) > 0 else pts[::-1]


def _merge(a: list[Point], b: list[Point]) -> list[Point] | None:
    """The union of two CCW polygons sharing exactly one edge, if it is convex."""
    na, nb = len(a), len(b)
    for i in range(na):
        p, q = a[i], a[(i + 1) % na]
        for j in range(nb):
            if b[j] == q and b[(j + 1) % nb] == p:
                # walk a from q round to p, then b from p round to q (skipping the shared edge)
                ring = [a[(i + 1 + k) % na] for k in range(na)]  # q ... p
                ring += [b[(j + 2 + k) % nb] for k in range(nb - 2)]  # after p ... before q
                return ring if _is_convex(ring) else None
    return None


def convex_pieces(outline: Sequence[Sequence[float]]) -> list[list[Point]]:
    """Convex counter-clockwise pieces whose union is the simple polygon ``outline``.

    Parameters
    ----------
    outline
        The polygon's vertices, either orientation, convex or not.

    Returns
    -------
    list of list of (x, y)
        Each piece counter-clockwise, its corners taken from the outline.
    """
    ring = _ccw([tuple(v) for v in outline])  # type: ignore[arg-type]
    if _is_convex(ring):
        return [ring]
    polygon = shapely.Polygon(ring)
    if not polygon.is_valid:
        raise SimulationError(f"the part outline is not a simple polygon: {shapely.validation.explain_validity(polygon)}")
    triangles = shapely.constrained_delaunay_triangles(polygon)
    known = {(round(x, 12), round(y, 12)): (x, y) for x, y in ring}
    pieces: list[list[Point]] = []
    for tri in shapely.get_parts(triangles):
        corners = [known[(round(x, 12), round(y, 12))] for x, y in list(tri.exterior.coords)[:-1]]
        pieces.append(_ccw(corners))
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                union = _merge(pieces[i], pieces[j])
                if union is not None:
                    pieces[i] = union
                    del pieces[j]
                    merged = True
                    break
            if merged:
                break
    total = sum(_area(p) for p in pieces)
    if not np.isclose(total, _area(ring), rtol=1e-9):
        raise SimulationError(f"convex decomposition lost area: {total:.6g} of {_area(ring):.6g}")
    return pieces
