"""Independent checks of certificates against the original formation data.

No solver output is trusted: a *forces* certificate must balance the load with every force inside
its friction cone, and a *Farkas* certificate y (scaled wrench coordinates) must separate the load
from every admissible contact wrench. Tolerances (relative to the weight W):

* forces: equilibrium residual and cone violation at most ``FORCE_TOLERANCE`` (1e-7) each;
  the tolerance grows by 1e-13 times the largest force (in W) to allow for rounding;
* Farkas: with ``delta = min_j y . g_j`` over the cone-edge generators g_j = w(n_i +- mu t_i) and
  |y| = 1, accept iff ``y . b < -1e-9`` and ``delta >= -FARKAS_RELATIVE_SLACK |y . b|`` (1e-10).
  Then any admissible forces would satisfy ``y . b = sum_j lam_j y . g_j >= delta sum_j lam_j``,
  so the certificate proves that no equilibrium with total normal force below 1e10 weights exists
  (exactly none when delta >= 0). Duals that only separate within a force cap are rejected.

>>> from formulations.formation import ContactFormation
>>> block = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
>>> check_forces(block, [(0, 4.905), (0, 4.905)]).ok
True
>>> check_forces(block, [(1.0, 4.905), (0, 4.905)]).ok        # tampered: unbalanced
False
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from formulations.errors import FormulationError
from formulations.formation import ContactFormation
from formulations.results import Certificate

FORCE_TOLERANCE = 1e-7
FORCE_CAP = 1e3
FARKAS_RELATIVE_SLACK = 1e-10


class Check(NamedTuple):
    """Outcome of a certificate check: ``ok`` and the worst residual (in weights)."""

    ok: bool
    residual: float
    detail: str


def _mu(formation: ContactFormation, mu: float | np.ndarray | None) -> np.ndarray:
    if mu is None or mu is formation.mu:
        return formation.mu
    return np.broadcast_to(np.asarray(mu, float), (formation.k,))


def vector_norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a 1-D float array, to the bit (it is sqrt(v . v)), minus its overhead."""
    return math.sqrt(float(v.dot(v)))


def _largest(values, floor: float) -> float:
    """max(floor, *values), but NaN as soon as a value is NaN (as numpy's max)."""
    out = floor
    for value in values:
        if value != value:
            return value
        if value > out:
            out = value
    return out


def check_forces(formation: ContactFormation, forces: np.ndarray | list,
                 mu: float | np.ndarray | None = None,
                 tolerance: float = FORCE_TOLERANCE) -> Check:
    """Do ``forces`` (k, 2) in N hold the formation in equilibrium with friction ``mu``?

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(0, 0)], [(0, 1)], 0.0, (0, 1), 1.0)
    >>> check_forces(f, [(0.0, 9.81)]).ok, check_forces(f, [(0.1, 9.81)]).ok
    (True, False)
    """
    forces = np.asarray(forces, dtype=float)
    if forces.shape != (formation.k, 2):
        raise FormulationError(f"forces must have shape ({formation.k}, 2), got {forces.shape}")
    # plain floats: k is tiny, numpy's per-call overhead would dominate
    plain = formation.plain
    unit = plain.force_unit
    values = forces.tolist()
    mus = plain.mu if mu is None or mu is formation.mu else _mu(formation, mu).tolist()
    b0, b1, b2 = plain.load
    balance0, balance1, balance2 = -b0, -b1, -b2
    worst_cone, largest, probe = 0.0, 0.0, 0.0
    for (fx, fy), (nx, ny), (n0, n1, n2), (t0, t1, t2), m in zip(
            values, plain.normals, plain.normal_wrenches, plain.tangent_wrenches, mus):
        probe += (fx - fx) + (fy - fy)                  # NaN iff some force is not finite
        sx, sy = fx / unit, fy / unit
        fn = sx * nx + sy * ny
        ft = sx * -ny + sy * nx
        balance0 += n0 * fn + t0 * ft
        balance1 += n1 * fn + t1 * ft
        balance2 += n2 * fn + t2 * ft
        cone = abs(ft) - m * fn
        if cone < -fn:
            cone = -fn
        if (cone > worst_cone or cone != cone) and worst_cone == worst_cone:
            worst_cone = cone                           # a NaN sticks, as in numpy's max
        if abs(sx) > largest:
            largest = abs(sx)
        if abs(sy) > largest:
            largest = abs(sy)
    if probe != 0.0:
        return Check(False, float("inf"), "forces are not finite")
    worst_balance = _largest((abs(balance0), abs(balance1), abs(balance2)), 0.0)
    tolerance = tolerance + 1e-13 * largest
    ok = worst_balance <= tolerance and worst_cone <= tolerance
    return Check(ok, max(worst_balance, worst_cone),
                 f"balance residual {worst_balance:.3g} W, cone violation {worst_cone:.3g} W")


def check_farkas(formation: ContactFormation, wrench: np.ndarray | list,
                 mu: float | np.ndarray | None = None) -> Check:
    """Does the scaled wrench direction ``wrench`` (3,) prove that no equilibrium exists?

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(0, 0)], [(0, 1)], 0.0, (0.2, 1), 1.0)   # com not above the contact
    >>> check_farkas(f, [0, -0.1, -1]).ok, check_farkas(f, [0, -0.1, 1]).ok
    (True, False)
    """
    y = np.asarray(wrench, dtype=float)
    if y.shape != (3,):
        raise FormulationError(f"Farkas wrench must have shape (3,), got {y.shape}")
    # numpy on purpose: polished wrenches lie exactly on a generator's plane (y.g = 0 in exact
    # arithmetic), so the verdict is decided by rounding and must not depend on the code path
    norm = vector_norm(y)
    if not math.isfinite(norm) or norm == 0.0:
        return Check(False, float("inf"), "Farkas wrench is zero or not finite")
    y = y / norm
    delta = float(np.minimum.reduce(y @ formation.generators(_mu(formation, mu))))   # = .min()
    separation = float(y @ formation.load_scaled)
    ok = separation < -1e-9 and delta >= -FARKAS_RELATIVE_SLACK * abs(separation)
    return Check(ok, max(delta * -1.0, 0.0),
                 f"y.b = {separation:.3g}, min y.g = {delta:.3g}")


def check_certificate(formation: ContactFormation, certificate: Certificate | None,
                      mu: float | np.ndarray | None = None) -> Check:
    """Check a ``forces``, ``farkas`` or ``bracket`` certificate; other kinds have own checkers.

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(0, 0)], [(0, 1)], 0.0, (0, 1), 1.0)
    >>> check_certificate(f, Certificate("forces", forces=np.array([[0.0, 9.81]]))).ok
    True
    """
    if certificate is None:
        return Check(False, float("inf"), "no certificate")
    if certificate.kind == "forces":
        return check_forces(formation, certificate.forces, mu)
    if certificate.kind == "farkas":
        return check_farkas(formation, certificate.wrench, mu)
    if certificate.kind == "bracket":
        high = check_forces(formation, certificate.forces, certificate.mu_high)
        if certificate.wrench is None:           # mu_min = 0: nothing below to refute
            return high
        low = check_farkas(formation, certificate.wrench, certificate.mu_low)
        return Check(high.ok and low.ok, max(high.residual, low.residual),
                     f"high: {high.detail}; low: {low.detail}")
    raise FormulationError(f"check_certificate: unknown certificate kind {certificate.kind!r}")
