"""The contact formation of a flush state at any configuration, for the convex programs.

Beyond its region a state's kink is no longer a minimum, but the formation (the flush edge's two
end vertices on palm P, the support vertex on the other palm, in the wedged pose) still has a
pose; friction may hold it there. This module turns that pose into the plain arrays
:mod:`formulations` works on (points, inward normals, centre of mass), in metres.

The pose is built directly: the orientation at which the edge lies flush on its palm is the
potential curve's breakpoint formula for that one edge (the same floating-point expression as
:class:`palmopt.potential.PotentialCurve`), the vertex on the other palm and the wedged position
follow from the part's hull. The whole curve is built only when another edge lies flush on the
other palm within the curve's merging tolerance (a double flush), where the curve's merged
breakpoint orientation is the one to use.

>>> from palmopt.parts import default_part
>>> from palmopt.device import Device
>>> f = flush_formation(default_part(), Device().configuration(30, 50), "L", (1, 2))
>>> f.points.shape, [c for c in f.labels]
((3, 2), ['L:1', 'L:2', 'R:3'])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import formulations

from .device import Configuration, Palm
from .errors import MechanicsError
from .geometry import FloatArray, rotation
from .part import Part
from .potential import (COINCIDENT_BREAKPOINTS_RAD, TWO_PI, PotentialCurve, entry_theta, part_geometry, support_vertex,
                        wedged_position)

#: Breakpoints of the other palm this close (radians) to the flush edge's send the construction
#: through the whole potential curve, which merges breakpoints closer than
#: ``COINCIDENT_BREAKPOINTS_RAD`` (twice that: the two computations differ by a few 1e-16 rad).
MERGE_GUARD_RAD = 2.0 * COINCIDENT_BREAKPOINTS_RAD
#: Two hull vertices whose heights above a palm differ by at most this fraction of the part's
#: diameter tie for the contact in :func:`flush_formation_arrays` (rounding moves the heights by
#: about 1e-16 of it: ten thousand times less).
TIE_FRACTION = 1e-12


@dataclass(frozen=True)
class FlushFormation:
    """Contacts of an edge-flush formation: world points, inward normals, labels, pose."""

    points: FloatArray
    normals: FloatArray
    labels: tuple[str, ...]
    theta: float
    com: FloatArray

    def contact_formation(self, part: Part, mu: float) -> formulations.ContactFormation:
        """The :class:`formulations.ContactFormation` of these contacts with friction ``mu``."""
        return formulations.ContactFormation(self.points, self.normals, mu, self.com, part.mass, inertia=part.inertia,
                                             length_scale=part.diameter)


def _flush_theta(part: Part, config: Configuration, palm: Palm, edge: tuple[int, int]) -> float:
    """Orientation at which hull edge ``edge`` lies flush on ``palm``: its breakpoint entry's theta
    (:func:`palmopt.potential.entry_theta`, PotentialCurve's expression)."""
    geo = part_geometry(part)
    entry = 2 * geo.edges.index(tuple(edge)) + (palm == "R")
    return entry_theta(geo, entry, config.phi_left, config.phi_right)


def _near_other_breakpoint(part: Part, config: Configuration, palm: Palm, theta: float) -> bool:
    """Whether a hull edge lies flush on the other palm within MERGE_GUARD_RAD of ``theta`` (its
    entries' thetas: :func:`palmopt.potential.entry_theta`)."""
    geo = part_geometry(part)
    other = 1 if palm == "L" else 0  # entry 2e + 1 is edge e on the right palm, 2e on the left one
    for e in range(len(geo.edges)):
        gap = (entry_theta(geo, 2 * e + other, config.phi_left, config.phi_right) - theta + math.pi) % TWO_PI - math.pi
        if abs(gap) < MERGE_GUARD_RAD:
            return True
    return False


def flush_theta(part: Part, config: Configuration, palm: Palm, edge: tuple[int, int]) -> float:
    """The orientation (radians, in [0, 2 pi)) of the wedged part with hull edge ``edge`` flush on
    ``palm`` at ``config``: the theta of that edge's breakpoint of :class:`PotentialCurve`.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> round(math.degrees(flush_theta(default_part(), Device().configuration(30, 50), "L", (1, 2))), 9)
    240.0
    """
    if tuple(edge) not in part.hull_edges():
        raise MechanicsError(f"{palm}:{edge[0]}-{edge[1]} is not a hull edge of {part.name} "
                             f"(hull edges, counter-clockwise: {', '.join(f'{i}-{j}' for i, j in part.hull_edges())})")
    opening = config.opening_deg
    if not 0.0 < opening < 180.0:
        raise MechanicsError(f"no wedged pose: the opening must be in (0, 180) deg, got {opening:g}")
    theta = _flush_theta(part, config, palm, edge)
    if _near_other_breakpoint(part, config, palm, theta):  # a double flush: the curve's merged breakpoint
        curve = PotentialCurve(part, config)
        theta = next(b.theta for b in curve.breakpoints if b.edge_on(palm) == tuple(edge))
    return theta


def flush_formation(part: Part, config: Configuration, palm: Palm, edge: tuple[int, int]) -> FlushFormation:
    """The formation with hull edge ``edge`` flush on ``palm`` at ``config`` (a state or not).

    Raises :class:`~palmopt.errors.MechanicsError` when ``edge`` is not a hull edge (i -> j
    counter-clockwise) or the opening is not in (0, 180) degrees.
    """
    theta = flush_theta(part, config, palm, edge)
    other: Palm = "R" if palm == "L" else "L"
    return _posed(part, config, palm, edge, theta, support_vertex(part, config, other, theta))


def _posed(part: Part, config: Configuration, palm: Palm, edge: tuple[int, int], theta: float, w: int) -> FlushFormation:
    """The formation of ``edge`` flush on ``palm`` at orientation ``theta``, vertex ``w`` on the other palm."""
    other: Palm = "R" if palm == "L" else "L"
    t = wedged_position(part, config, theta)
    rot = rotation(theta)
    vertices = [(palm, edge[0]), (palm, edge[1]), (other, w)]
    vertices.sort(key=lambda pv: (pv[0], pv[1]))
    points = np.array([t + rot @ part.vertices[k] for _, k in vertices])
    normals = np.array([config.palm_normal(p) for p, _ in vertices])
    labels = tuple(f"{p}:{k}" for p, k in vertices)
    return FlushFormation(points, normals, labels, theta, t + rot @ part.center_of_mass)


def curve_flush_formation(part: Part, config: Configuration, palm: Palm, edge: tuple[int, int]) -> FlushFormation:
    """The same formation built through the whole :class:`PotentialCurve` (the original
    construction, kept as the reference :func:`flush_formation` is checked against)."""
    curve = PotentialCurve(part, config)
    theta = next(b.theta for b in curve.breakpoints if b.edge_on(palm) == tuple(edge))
    other: Palm = "R" if palm == "L" else "L"
    return _posed(part, config, palm, edge, theta, curve.support_vertex(other, theta))


def flush_formation_arrays(part: Part, phis_deg: FloatArray, palm: Palm, edge: tuple[int, int]
                           ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The formations of :func:`flush_formation` at many configurations at once, for the
    vectorised closed form: (points (N, 3, 2), normals (N, 3, 2), com (N, 2)), contacts in the
    order edge[0], edge[1] (on ``palm``), then the support vertex on the other palm.

    ``phis_deg`` is (N, 2): (phi_left, phi_right) in degrees, each a valid configuration (the
    caller checks them with :meth:`Device.contains`). Where two hull vertices tie (to
    TIE_FRACTION of the part's diameter) for the contact with the other palm, as at a double
    flush, the choice is left to :func:`flush_formation` itself (computed singly for those rows),
    so that the arrays agree with :func:`flush_formation` to rounding everywhere.

    >>> from palmopt.parts import default_part
    >>> p, n, c = flush_formation_arrays(default_part(), np.array([[30.0, 50.0]]), "L", (1, 2))
    >>> p.shape, n[0, 0].round(6).tolist()
    ((1, 3, 2), [0.5, 0.866025])
    """
    if tuple(edge) not in part.hull_edges():
        raise MechanicsError(f"{palm}:{edge[0]}-{edge[1]} is not a hull edge of {part.name}")
    phi = np.radians(np.asarray(phis_deg, dtype=float).reshape(-1, 2))
    s_l, c_l, s_r, c_r = np.sin(phi[:, 0]), np.cos(phi[:, 0]), np.sin(phi[:, 1]), np.cos(phi[:, 1])
    n_left, n_right = np.stack([s_l, c_l], 1), np.stack([-s_r, c_r], 1)  # (N, 2) inward normals
    n_own, n_other = (n_left, n_right) if palm == "L" else (n_right, n_left)
    d = part.vertices[edge[1]] - part.vertices[edge[0]]
    theta = (np.arctan2(-n_own[:, 1], -n_own[:, 0]) - math.atan2(-d[0], d[1])) % TWO_PI
    c, s = np.cos(theta), np.sin(theta)
    hull = part.hull_points
    rotated = np.stack([c[:, None] * hull[None, :, 0] - s[:, None] * hull[None, :, 1],
                        s[:, None] * hull[None, :, 0] + c[:, None] * hull[None, :, 1]], -1)  # (N, h, 2)
    h_left = np.einsum("nhk,nk->nh", rotated, n_left)
    h_right = np.einsum("nhk,nk->nh", rotated, n_right)
    # the wedged position: n_L . t = -min h_L, n_R . t = -min h_R (Cramer's rule)
    b_l, b_r = -h_left.min(axis=1), -h_right.min(axis=1)
    det = n_left[:, 0] * n_right[:, 1] - n_left[:, 1] * n_right[:, 0]
    t = np.stack([(b_l * n_right[:, 1] - b_r * n_left[:, 1]) / det, (n_left[:, 0] * b_r - n_right[:, 0] * b_l) / det], 1)
    h_other = h_right if palm == "L" else h_left
    w = part.hull[np.argmin(h_other, axis=1)]
    lowest_two = np.partition(h_other, 1, axis=1)[:, :2] if h_other.shape[1] > 1 else np.hstack([h_other, h_other + 1.0])
    ties = np.flatnonzero(lowest_two[:, 1] - lowest_two[:, 0] <= TIE_FRACTION * part.diameter)
    local = np.stack([np.broadcast_to(part.vertices[edge[0]], w.shape + (2,)),
                      np.broadcast_to(part.vertices[edge[1]], w.shape + (2,)), part.vertices[w]], 1)  # (N, 3, 2)
    points = np.stack([c[:, None] * local[..., 0] - s[:, None] * local[..., 1],
                       s[:, None] * local[..., 0] + c[:, None] * local[..., 1]], -1) + t[:, None, :]
    normals = np.stack([n_own, n_own, n_other], 1)
    com_local = part.center_of_mass
    com = np.stack([c * com_local[0] - s * com_local[1], s * com_local[0] + c * com_local[1]], 1) + t
    for n in ties:  # a tie on the other palm: its contact is decided as in flush_formation
        f = flush_formation(part, Configuration(float(phi[n, 0]), float(phi[n, 1])), palm, edge)
        other = next(i for i, lab in enumerate(f.labels) if not lab.startswith(palm))
        order = [f.labels.index(f"{palm}:{edge[0]}"), f.labels.index(f"{palm}:{edge[1]}"), other]
        points[n], normals[n], com[n] = f.points[order], f.normals[order], f.com
    return points, normals, com
