"""Naming a resting pose by the simulator's own geometry: which hull edge is flush on which palm,
or which vertex touches which palm.

Labels follow palmopt's format (docs/conventions.md): ``"L:2-3"`` hull edge 2-3 (counter-clockwise
hull order) flush on the left palm, whatever touches the right one; ``"R:4-0"``; a double flush
``"L:2-3|R:3-4"``; vertex-vertex ``"L:3|R:0"``. Vertex indices are the part file's. The
*formation* says exactly what touches (``"L:2-3|R:0"``, ``"-"`` for a palm that touches nothing).

An edge is flush on a palm when it is parallel to it within ``angle_tol_deg``, both its ends are
within ``distance_tol_m`` of the palm line and both lie along the palm (between the hinge and the
palm's end, within the same tolerance). A vertex touches a palm when it is within
``distance_tol_m`` of the palm line and lies along the palm.

>>> from palmopt.part import Part
>>> box = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.02], [0, 0.02]])
>>> phi = math.radians(30)  # box lying on its long edge on the right palm, vertex 0 in the hinge
>>> com = [math.cos(phi) * 0.02 - math.sin(phi) * 0.01, math.sin(phi) * 0.02 + math.cos(phi) * 0.01]
>>> c = classify_pose(box, 0.3, math.radians(45), phi, phi, com)
>>> c.label, c.formation
('R:0-1', 'L:0|R:0-1')
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..part import Part

PALM_NAMES = ("L", "R")


@dataclass(frozen=True)
class Classification:
    """What touches what in one pose.

    Attributes
    ----------
    label : str or None
        palmopt's state label; None when no palm is touched.
    formation : str
        Exactly what touches, e.g. ``"L:2-3|R:0"``; ``"-"`` for an untouched palm.
    flush : dict
        Palm -> flush hull edge (i, j) or None.
    touching : dict
        Palm -> tuple of touching hull vertices, nearest the palm line first.
    gaps : dict
        Palm -> the smallest signed distance (m) of a hull vertex from the palm line (negative:
        penetration).
    """

    label: str | None
    formation: str
    flush: dict[str, tuple[int, int] | None]
    touching: dict[str, tuple[int, ...]]
    gaps: dict[str, float]


def palm_frame(palm: str, phi_left: float, phi_right: float) -> tuple[np.ndarray, np.ndarray]:
    """(direction u, inward normal n) of a palm for angles in radians (MECHANICS section 1).

    >>> [v.round(6).tolist() for v in palm_frame("L", math.radians(90), 0.0)]
    [[-0.0, 1.0], [1.0, 0.0]]
    """
    if palm == "L":
        return (np.array([-math.cos(phi_left), math.sin(phi_left)]), np.array([math.sin(phi_left), math.cos(phi_left)]))
    return (np.array([math.cos(phi_right), math.sin(phi_right)]), np.array([-math.sin(phi_right), math.cos(phi_right)]))


def world_vertices(part: Part, theta: float, com: Sequence[float]) -> np.ndarray:
    """World positions of every part vertex for a pose given by theta (rad) and the centre of mass."""
    c, s = math.cos(theta), math.sin(theta)
    return np.asarray(com, dtype=float) + (part.vertices - part.center_of_mass) @ np.array([[c, s], [-s, c]])


def _side(palm: str, edge: tuple[int, int] | None, touching: tuple[int, ...]) -> str:
    if edge is not None:
        return f"{palm}:{edge[0]}-{edge[1]}"
    return f"{palm}:{touching[0]}" if touching else f"{palm}:-"


def classify_pose(part: Part, palm_length: float, phi_left: float, phi_right: float, theta: float,
                  com: Sequence[float], angle_tol_deg: float = 1.0, distance_tol_m: float = 5e-4) -> Classification:
    """Classify the pose (theta radians, centre of mass ``com`` metres) at palm angles in radians.

    Parameters
    ----------
    part
        The part; only its convex hull can touch a flat palm.
    palm_length
        Metres, the extent of each palm from the hinge.
    phi_left, phi_right
        The palms' actual angles, radians.
    theta, com
        The part's pose.
    angle_tol_deg, distance_tol_m
        Flush and touch tolerances.
    """
    points = world_vertices(part, theta, com)
    hull = [int(k) for k in part.hull]
    edges = part.hull_edges()
    sin_tol = math.sin(math.radians(angle_tol_deg))
    flush: dict[str, tuple[int, int] | None] = {}
    touching: dict[str, tuple[int, ...]] = {}
    gaps: dict[str, float] = {}
    for palm in PALM_NAMES:
        u, n = palm_frame(palm, phi_left, phi_right)
        dist = points @ n
        along = points @ u
        on_palm = (along >= -distance_tol_m) & (along <= palm_length + distance_tol_m)
        gaps[palm] = float(min(dist[k] for k in hull))
        near = sorted((k for k in hull if abs(dist[k]) <= distance_tol_m and on_palm[k]), key=lambda k: abs(dist[k]))
        touching[palm] = tuple(near)
        best: tuple[float, tuple[int, int]] | None = None
        for i, j in edges:
            if i not in near or j not in near:
                continue
            d = points[j] - points[i]
            if abs(float(d @ n)) <= sin_tol * float(np.hypot(*d)):
                score = max(abs(dist[i]), abs(dist[j]))
                if best is None or score < best[0]:
                    best = (score, (i, j))
        flush[palm] = None if best is None else best[1]
    formation = "|".join(_side(p, flush[p], touching[p]) for p in PALM_NAMES)
    flushed = [p for p in PALM_NAMES if flush[p] is not None]
    if len(flushed) == 1:
        label: str | None = _side(flushed[0], flush[flushed[0]], ())
    elif not touching["L"] and not touching["R"]:
        label = None
    else:
        label = formation
    return Classification(label, formation, flush, touching, gaps)
