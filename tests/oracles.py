"""Independent checks used by the tests: dense sampling of U and closed-form geometry.

Nothing here uses palmopt's pieces, breakpoints or minima; only the direct wedged-pose solve.
"""

from __future__ import annotations

import math

import numpy as np

from palmopt.device import Configuration
from palmopt.part import Part


def wedged_heights(part: Part, config: Configuration, thetas: np.ndarray) -> np.ndarray:
    """Centre-of-mass height of the wedged part at many orientations, vectorised, from scratch."""
    n = np.array([[math.sin(config.phi_left), math.cos(config.phi_left)],
                  [-math.sin(config.phi_right), math.cos(config.phi_right)]])
    c, s = np.cos(thetas), np.sin(thetas)
    v = part.vertices  # every vertex: the hull's support is the same as the outline's
    rx = c[:, None] * v[None, :, 0] - s[:, None] * v[None, :, 1]
    ry = s[:, None] * v[None, :, 0] + c[:, None] * v[None, :, 1]
    b = -np.stack([np.min(n[0, 0] * rx + n[0, 1] * ry, axis=1), np.min(n[1, 0] * rx + n[1, 1] * ry, axis=1)], axis=1)
    t = np.linalg.solve(n, b.T).T
    com = part.center_of_mass
    return t[:, 1] + s * com[0] + c * com[1]


def sampled_minima(part: Part, config: Configuration, count: int = 36000) -> tuple[np.ndarray, float]:
    """Orientations (rad, in [0, 2 pi)) of the discrete local minima of sampled U, and the grid step."""
    thetas = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
    y = wedged_heights(part, config, thetas)
    is_min = (y < np.roll(y, 1)) & (y <= np.roll(y, -1))
    return thetas[is_min], 2 * math.pi / count


def angular_gap(a: float, b: float) -> float:
    """|a - b| on the circle, radians."""
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def line_intersection(p: np.ndarray, d: np.ndarray, q: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Intersection of the lines p + s d and q + r e."""
    s, _ = np.linalg.solve(np.column_stack([d, -e]), q - p)
    return p + s * d


def mirror_label(label: str) -> str:
    """The label of the mirror-image state: palms swapped, edges reversed."""
    sides = dict(side.split(":") for side in label.split("|"))
    out = []
    for palm, other in (("L", "R"), ("R", "L")):
        if other in sides:
            item = sides[other]
            if "-" in item:
                i, j = item.split("-")
                item = f"{j}-{i}"
            out.append(f"{palm}:{item}")
    return "|".join(out)


def max_contact_distance(part: Part, config: Configuration, theta: float) -> float:
    """Largest distance from the hinge, along its palm, of a vertex touching a palm (direct solve)."""
    n = np.array([[math.sin(config.phi_left), math.cos(config.phi_left)],
                  [-math.sin(config.phi_right), math.cos(config.phi_right)]])
    u = np.array([[-math.cos(config.phi_left), math.sin(config.phi_left)],
                  [math.cos(config.phi_right), math.sin(config.phi_right)]])
    c, s = math.cos(theta), math.sin(theta)
    pts = part.vertices @ np.array([[c, s], [-s, c]])
    b = -np.min(pts @ n.T, axis=0)
    pts = pts + np.linalg.solve(n, b)
    heights = pts @ n.T
    touching = heights <= heights.min(axis=0) + 1e-9 * part.diameter
    return float(max((pts[touching[:, k]] @ u[k]).max() for k in range(2)))
