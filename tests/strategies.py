"""Hypothesis strategies for random parts and palm configurations."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from palmopt.device import Device
from palmopt.errors import PartError
from palmopt.part import Part


@st.composite
def convex_parts(draw: st.DrawFn) -> Part:
    """A random convex polygon of 3-9 corners, 1-6 cm across, centre of mass anywhere well inside."""
    n = draw(st.integers(3, 9))
    angles = sorted(draw(st.lists(st.floats(0, 2 * math.pi, allow_nan=False), min_size=n, max_size=n, unique=True)))
    radius = draw(st.floats(0.01, 0.03))
    squash = draw(st.floats(0.4, 1.0))
    pts = np.array([[radius * math.cos(a), radius * squash * math.sin(a)] for a in angles])
    return _part(draw, pts)


@st.composite
def star_parts(draw: st.DrawFn) -> Part:
    """A random star-shaped (often non-convex) polygon of 4-10 vertices."""
    n = draw(st.integers(4, 10))
    base = np.linspace(0, 2 * math.pi, n, endpoint=False)
    jitter = draw(st.lists(st.floats(-0.25, 0.25), min_size=n, max_size=n))
    radii = draw(st.lists(st.floats(0.006, 0.03), min_size=n, max_size=n))
    pts = np.array([[r * math.cos(a + j * 2 * math.pi / n), r * math.sin(a + j * 2 * math.pi / n)] for a, j, r in zip(base, jitter, radii)])
    return _part(draw, pts)


def _part(draw: st.DrawFn, pts: np.ndarray) -> Part:
    try:
        part = Part.from_vertices(pts)
    except PartError:
        from hypothesis import assume

        assume(False)
        raise
    hull = part.hull_points
    weights = np.array(draw(st.lists(st.floats(0.05, 1.0), min_size=len(hull), max_size=len(hull))))
    com = 0.5 * part.center_of_mass + 0.5 * (weights / weights.sum()) @ hull
    return Part.from_vertices(pts, center_of_mass=com)


@st.composite
def configurations(draw: st.DrawFn, device: Device = Device()):
    """A palm configuration within the default limits, away from the degenerate flat V."""
    phi_left = draw(st.floats(1.0, 89.0))
    phi_right = draw(st.floats(1.0, 89.0))
    return device.configuration(phi_left, phi_right)
