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


class FlushRule:
    """The existence rule of one state ``palm:i-j``, with its per-part constants computed once.

    Calling it on arrays of configurations (degrees) gives :class:`FlushMargins`; :meth:`exists`
    the boolean rule. Repeated evaluations (bisections, refinements) skip the set-up.
    """

    def __init__(self, part: Part, palm: Palm, edge: tuple[int, int]) -> None:
        self.part, self.palm, self.edge = part, palm, edge
        i, j = edge
        v = part.vertices
        d = v[j] - v[i]
        self.outward = math.atan2(-d[0], d[1])
        hull_index = {int(k): m for m, k in enumerate(part.hull)}
        self.col_i, self.col_j = hull_index[i], hull_index[j]
        self.hx, self.hy = part.hull_points[:, 0].copy(), part.hull_points[:, 1].copy()
        self.cx, self.cy = float(part.center_of_mass[0]), float(part.center_of_mass[1])
        self.slack = 1e-9 * part.diameter

    def __call__(self, phi_left_deg: FloatArray, phi_right_deg: FloatArray) -> FlushMargins:
        phi_l = np.radians(np.asarray(phi_left_deg, dtype=float))
        phi_r = np.radians(np.asarray(phi_right_deg, dtype=float))
        shape = np.broadcast(phi_l, phi_r).shape
        phi_l, phi_r = np.broadcast_to(phi_l, shape).ravel(), np.broadcast_to(phi_r, shape).ravel()
        cl, sl, cr, sr = np.cos(phi_l), np.sin(phi_l), np.cos(phi_r), np.sin(phi_r)
        # palm frames: L direction (-cos, sin), normal (sin, cos); R direction (cos, sin), normal (-sin, cos)
        nl0, nl1, nr0, nr1 = sl, cl, -sr, cr
        if self.palm == "L":
            n0, n1, no0, no1, u0, u1, uo0, uo1 = nl0, nl1, nr0, nr1, -cl, sl, cr, sr
        else:
            n0, n1, no0, no1, u0, u1, uo0, uo1 = nr0, nr1, nl0, nl1, cr, sr, -cl, sl
        # the edge's outward normal turned onto -n_P: angle(-n_L) = -pi/2 - phi_L, angle(-n_R) = phi_R - pi/2
        theta = (-0.5 * math.pi - phi_l if self.palm == "L" else phi_r - 0.5 * math.pi) - self.outward
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        rx = c * self.hx[None, :] - s * self.hy[None, :]
        ry = s * self.hx[None, :] + c * self.hy[None, :]
        heights_l = rx * nl0[:, None] + ry * nl1[:, None]
        heights_r = rx * nr0[:, None] + ry * nr1[:, None]
        b_l, b_r = -heights_l.min(axis=1), -heights_r.min(axis=1)
        # t solves [n_L; n_R] t = [b_L, b_R]
        tx, ty, valid, cross_palms = wedged_translation((nl0, nl1, nr0, nr1), (n0, n1, no0, no1), b_l, b_r)
        rows = np.arange(len(tx))
        w_col = np.argmin(heights_r if self.palm == "L" else heights_l, axis=1)
        pix, piy = tx + rx[:, self.col_i], ty + ry[:, self.col_i]
        pjx, pjy = tx + rx[:, self.col_j], ty + ry[:, self.col_j]
        pwx, pwy = tx + rx[rows, w_col], ty + ry[rows, w_col]
        comx = tx + (c[:, 0] * self.cx - s[:, 0] * self.cy)

        before, after, near, far, dist_w = kink_terms(pix, piy, pjx, pjy, pwx, pwy, comx, (n0, no0, no1), cross_palms,
                                                      (u0, u1, uo0, uo1))
        opening = math.pi - phi_l - phi_r
        valid &= (opening > 0) & (opening < math.pi)
        r = lambda a: a.reshape(shape)  # noqa: E731
        return FlushMargins(r(before), r(after), r(near), r(far), r(dist_w), r(valid), r(theta))

    def exists(self, device: Device, phi_left_deg: FloatArray, phi_right_deg: FloatArray) -> np.ndarray:
        """Boolean array: does the state exist (on the palms) at each configuration?"""
        m = self(phi_left_deg, phi_right_deg)
        slack = self.slack
        return (m.valid & is_kink_minimum(m.slope_before, m.slope_after, self.part.diameter) & (m.flush_near >= -slack)
                & (m.flush_far <= device.palm_length) & (m.other >= -slack) & (m.other <= device.palm_length))


def flush_margins(part: Part, palm: Palm, edge: tuple[int, int], phi_left_deg: FloatArray, phi_right_deg: FloatArray) -> FlushMargins:
    """Evaluate the existence conditions of state ``palm:i-j`` at arrays of configurations (degrees)."""
    return FlushRule(part, palm, edge)(phi_left_deg, phi_right_deg)


def flush_state_exists(part: Part, device: Device, palm: Palm, edge: tuple[int, int],
                       phi_left_deg: FloatArray, phi_right_deg: FloatArray) -> np.ndarray:
    """Boolean array: does frictionless state ``palm:i-j`` exist (on the palms) at each configuration?"""
    return FlushRule(part, palm, edge).exists(device, phi_left_deg, phi_right_deg)


def kink_terms(pix: FloatArray, piy: FloatArray, pjx: FloatArray, pjy: FloatArray, pwx: FloatArray, pwy: FloatArray,
               comx: FloatArray, normals: tuple, cross_palms: FloatArray, directions: tuple
               ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The terms of a flush formation's existence rule, from its wedged pose (world points of the
    flush edge's ends p_i, p_j and the support vertex p_w, the centre of mass's x): the centre of
    mass's x relative to the meeting point of the normal lines at p_j and at p_i (``before``,
    ``after``: a kink minimum needs them on either side), and the contacts' distances along their
    palms (``near``, ``far`` of the edge's ends, ``dist_w`` of the support vertex).

    ``normals`` is (n0, no0, no1): the x of the own palm's normal, the other palm's normal;
    ``directions`` (u0, u1, uo0, uo1): the own and the other palm's directions. Elementwise on arrays.

    >>> b, a, near, far, w = kink_terms(*[np.array([v]) for v in (-1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.2)],
    ...                                 (0.0, 0.0, 1.0), np.array([-1.0]), (1.0, 0.0, 0.0, 1.0))
    >>> float(b[0]), float(a[0]), float(near[0]), float(far[0]), float(w[0])
    (-0.8, 1.2, -1.0, 1.0, 1.0)
    """
    n0, no0, no1 = normals
    u0, u1, uo0, uo1 = directions

    def centre_x(pax: FloatArray, pay: FloatArray) -> FloatArray:
        """x of the meeting point of P's normal line through p_a and Q's normal line through p_w."""
        s_a = ((pwx - pax) * no1 - (pwy - pay) * no0) / cross_palms
        return pax + s_a * n0

    before = comx - centre_x(pjx, pjy)
    after = comx - centre_x(pix, piy)
    dist_i = pix * u0 + piy * u1
    dist_j = pjx * u0 + pjy * u1
    dist_w = pwx * uo0 + pwy * uo1
    return before, after, np.minimum(dist_i, dist_j), np.maximum(dist_i, dist_j), dist_w


def wedged_translation(palms: tuple, own_other: tuple, b_l: FloatArray, b_r: FloatArray
                       ) -> tuple[FloatArray, FloatArray, np.ndarray, FloatArray]:
    """The wedged part's translation t solving [n_L; n_R] t = [b_L, b_R] (Cramer's rule), elementwise:
    (t_x, t_y, valid, cross_palms) with ``valid`` false where the palms are parallel (their
    determinant within 1e-12; there t is computed with a unit determinant and must not be used) and
    ``cross_palms`` the cross product of the own palm's normal with the other's (1 where not valid).

    ``palms`` is (nl0, nl1, nr0, nr1), the two inward normals; ``own_other`` (n0, n1, no0, no1) the
    flush palm's normal and the other palm's.

    >>> one = lambda v: np.array([v])
    >>> normals = (one(0.0), one(1.0), one(-1.0), one(0.0))
    >>> tx, ty, ok, cross = wedged_translation(normals, normals, one(2.0), one(3.0))
    >>> float(tx[0]), float(ty[0]), bool(ok[0]), float(cross[0])
    (-3.0, 2.0, True, 1.0)
    """
    nl0, nl1, nr0, nr1 = palms
    n0, n1, no0, no1 = own_other
    det = nl0 * nr1 - nl1 * nr0
    valid = np.abs(det) > 1e-12
    det = np.where(valid, det, 1.0)
    cross_palms = np.where(valid, n0 * no1 - n1 * no0, 1.0)
    tx = (b_l * nr1 - b_r * nl1) / det
    ty = (nl0 * b_r - nr0 * b_l) / det
    return tx, ty, valid, cross_palms
