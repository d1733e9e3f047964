"""The contact formation of a flush state at any configuration, for the convex programs.

Beyond its region a state's kink is no longer a minimum, but the formation (the flush edge's two
end vertices on palm P, the support vertex on the other palm, in the wedged pose) still has a
pose; friction may hold it there. This module turns that pose into the plain arrays
:mod:`formulations` works on (points, inward normals, centre of mass), in metres.

>>> from palmopt.parts import default_part
>>> from palmopt.device import Device
>>> f = flush_formation(default_part(), Device().configuration(30, 50), "L", (1, 2))
>>> f.points.shape, [c for c in f.labels]
((3, 2), ['L:1', 'L:2', 'R:3'])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import formulations

from .device import Configuration, Palm
from .geometry import FloatArray, rotation
from .part import Part
from .potential import PotentialCurve, wedged_position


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


def flush_formation(part: Part, config: Configuration, palm: Palm, edge: tuple[int, int]) -> FlushFormation:
    """The formation with hull edge ``edge`` flush on ``palm`` at ``config`` (a state or not)."""
    curve = PotentialCurve(part, config)
    theta = next(b.theta for b in curve.breakpoints if b.edge_on(palm) == edge)
    other: Palm = "R" if palm == "L" else "L"
    w = curve.support_vertex(other, theta)
    t = wedged_position(part, config, theta)
    rot = rotation(theta)
    vertices = [(palm, edge[0]), (palm, edge[1]), (other, w)]
    vertices.sort(key=lambda pv: (pv[0], pv[1]))
    points = np.array([t + rot @ part.vertices[k] for _, k in vertices])
    normals = np.array([config.palm_normal(p) for p, _ in vertices])
    labels = tuple(f"{p}:{k}" for p, k in vertices)
    return FlushFormation(points, normals, labels, theta, t + rot @ part.center_of_mass)
