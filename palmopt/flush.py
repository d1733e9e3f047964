"""Vectorised existence test of one edge-flush state over many palm configurations.

A frictionless state with hull edge (i, j) flush on palm P exists where the kink of U at that edge's
breakpoint is a minimum and every contact lies on the palms. With the other palm Q touching vertex
w, the one-sided slopes of the centre-of-mass height are

    dy/dtheta = x_com - x_X

with X the instantaneous centre of the motion that keeps the support vertices on their palms: the
meeting point of the palms' normal lines through them (P's support is j just before the
breakpoint and i just after). The state exists iff the slope before is negative and the slope
after positive: the vertical through the centre of mass passes between the two centres (the rule
of MECHANICS.md section 2). This module evaluates that rule for arrays of configurations at once;
:func:`palmopt.states.minima` remains the reference, and the tests compare the two.

>>> from palmopt.parts import default_part
>>> from palmopt.device import Device
>>> ok = flush_state_exists(default_part(), Device(), "L", (1, 2), np.array([20.0, 30.0]), np.array([40.0, 50.0]))
>>> ok.tolist()
[True, True]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .device import Device, Palm
from .geometry import FloatArray
from .part import Part
from .states import is_kink_minimum


@dataclass(frozen=True)
class FlushMargins:
    """Per configuration: the kink slopes (m/rad) and the contacts' distances along the palms (m)."""

    slope_before: FloatArray
    slope_after: FloatArray
    flush_near: FloatArray   # distance of the hinge-side end of the edge along palm P
    flush_far: FloatArray    # distance of the far end
    other: FloatArray        # distance of the vertex touching the other palm Q
    valid: np.ndarray        # opening in (0, 180)
    theta: FloatArray        # the part's orientation, radians


def _frames(phi: FloatArray, palm: Palm) -> tuple[FloatArray, FloatArray]:
    """(direction, inward normal) of a palm for angles ``phi`` (radians), each of shape (N, 2)."""
    c, s = np.cos(phi), np.sin(phi)
    if palm == "L":
        return np.stack([-c, s], -1), np.stack([s, c], -1)
    return np.stack([c, s], -1), np.stack([-s, c], -1)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def flush_margins(part: Part, palm: Palm, edge: tuple[int, int], phi_left_deg: FloatArray, phi_right_deg: FloatArray) -> FlushMargins:
    """Evaluate the existence conditions of state ``palm:i-j`` at arrays of configurations (degrees)."""
    phi_l = np.radians(np.asarray(phi_left_deg, dtype=float))
    phi_r = np.radians(np.asarray(phi_right_deg, dtype=float))
    shape = np.broadcast(phi_l, phi_r).shape
    phi_l, phi_r = np.broadcast_to(phi_l, shape).ravel(), np.broadcast_to(phi_r, shape).ravel()
    other: Palm = "R" if palm == "L" else "L"
    (u_l, n_l), (u_r, n_r) = _frames(phi_l, "L"), _frames(phi_r, "R")
    u, n = {"L": u_l, "R": u_r}, {"L": n_l, "R": n_r}
    i, j = edge
    v = part.vertices
    d = v[j] - v[i]
    outward = math.atan2(-d[0], d[1])
    # the edge's outward normal turned onto -n_P: angle(-n_L) = -pi/2 - phi_L, angle(-n_R) = phi_R - pi/2
    theta = (-0.5 * math.pi - phi_l if palm == "L" else phi_r - 0.5 * math.pi) - outward
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    hull_index = {int(k): m for m, k in enumerate(part.hull)}
    body = np.vstack([part.hull_points, part.center_of_mass[None, :]])  # hull corners, then the com
    rx = c * body[None, :, 0] - s * body[None, :, 1]
    ry = s * body[None, :, 0] + c * body[None, :, 1]
    h = len(part.hull)
    heights_l = rx[:, :h] * n_l[:, :1] + ry[:, :h] * n_l[:, 1:]
    heights_r = rx[:, :h] * n_r[:, :1] + ry[:, :h] * n_r[:, 1:]
    b_l, b_r = -heights_l.min(axis=1), -heights_r.min(axis=1)
    # t solves [n_L; n_R] t = [b_L, b_R]
    det = _cross(n_l, n_r)
    valid = np.abs(det) > 1e-12
    det = np.where(valid, det, 1.0)
    cross_palms = np.where(valid, _cross(n[palm], n[other]), 1.0)
    tx = (b_l * n_r[:, 1] - b_r * n_l[:, 1]) / det
    ty = (n_l[:, 0] * b_r - n_r[:, 0] * b_l) / det
    rows = np.arange(len(tx))
    w_col = np.argmin(heights_r if other == "R" else heights_l, axis=1)

    def at(col) -> FloatArray:
        return np.stack([tx + rx[rows, col], ty + ry[rows, col]], -1)

    p_i, p_j, p_w, com = at(hull_index[i]), at(hull_index[j]), at(w_col), at(h)

    def centre_x(p_a: FloatArray) -> FloatArray:
        """x of the meeting point of P's normal line through p_a and Q's normal line through p_w."""
        s_a = _cross(p_w - p_a, n[other]) / cross_palms
        return p_a[:, 0] + s_a * n[palm][:, 0]

    before = com[:, 0] - centre_x(p_j)
    after = com[:, 0] - centre_x(p_i)
    dist_i = np.einsum("nd,nd->n", p_i, u[palm])
    dist_j = np.einsum("nd,nd->n", p_j, u[palm])
    dist_w = np.einsum("nd,nd->n", p_w, u[other])
    near, far = np.minimum(dist_i, dist_j), np.maximum(dist_i, dist_j)
    opening = math.pi - phi_l - phi_r
    valid &= (opening > 0) & (opening < math.pi)
    r = lambda a: a.reshape(shape)  # noqa: E731
    return FlushMargins(r(before), r(after), r(near), r(far), r(dist_w), r(valid), r(theta))


def flush_state_exists(part: Part, device: Device, palm: Palm, edge: tuple[int, int],
                       phi_left_deg: FloatArray, phi_right_deg: FloatArray) -> np.ndarray:
    """Boolean array: does frictionless state ``palm:i-j`` exist (on the palms) at each configuration?"""
    m = flush_margins(part, palm, edge, phi_left_deg, phi_right_deg)
    slack = 1e-9 * part.diameter
    return (m.valid & is_kink_minimum(m.slope_before, m.slope_after, part.diameter) & (m.flush_near >= -slack)
            & (m.flush_far <= device.palm_length) & (m.other >= -slack) & (m.other <= device.palm_length))
