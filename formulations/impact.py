r"""Perfectly inelastic impacts (Moreau's impact law) as convex programs on clarabel.

A mechanical system with generalised velocity v (n,), symmetric positive definite mass matrix M
and k unilateral contacts whose normal velocities are ``J v`` (rows of J: k x n) arrives with
velocity v-. Frictionless, Moreau's perfectly inelastic impact law gives the post-impact velocity
as the M-closest admissible velocity (a convex QP):

    v+ = argmin 1/2 (v - v-)^T M (v - v-)   s.t.  J v >= 0,

with impulses lam >= 0, M (v+ - v-) = J^T lam and lam_i (J v+)_i = 0 (the KKT conditions, which
:func:`check_impact` verifies independently of the solver). Kinetic energy never increases; the
contacts that stay closed have zero normal velocity after, the others separate.

With Coulomb friction (``mu > 0``, tangent velocity rows T) the impulse form of the same law is
used, with impulses in the friction cones (an SOCP, the maximum-dissipation / cone-complementarity
model of Anitescu and Tasora):

    (lam, lam_t) = argmin  1/2 v+^T M v+,   v+ = v- + M^-1 (J^T lam + T^T lam_t),
                   s.t.  |lam_t,i| <= mu_i lam_i   (lam_i >= 0).

For mu = 0 it is exactly the dual of the QP above. Its optimality conditions say every contact
ends with ``(J v+)_i >= mu_i |(T v+)_i|``: a sliding contact also separates slightly (the known
artefact of this convex model), a sticking one has zero velocity. Because the admissible impulses
grow with mu, **the kinetic energy after a frictionless impact is the largest of every mu**: the
frictionless impact dissipates least (for this model; tests check it).

Both problems go through :class:`~formulations.cone_program.ConeProgram` and the cached clarabel
helper as second-order-cone programs (``min s  s.t.  ||L^T (v - v-)|| <= s`` has the same argmin
as the QP, M = L L^T), in coordinates where M is the identity and |v-|_M = 1, with unit rows; the
``"kkt"`` backend (frictionless only) solves the QP exactly by enumerating active sets of the KKT
system, a second, independent solver.

>>> import numpy as np
>>> # a unit point mass moving at (1, -1) hits the floor y = 0 (normal velocity row (0, 1))
>>> r = inelastic_impact(np.eye(2), [[0.0, 1.0]], [1.0, -1.0])
>>> r.status, r.velocity.round(9).tolist(), round(float(r.normal_impulses[0]), 9)
('feasible', [1.0, 0.0], 1.0)
>>> round(r.kinetic_energy_before, 9), round(r.kinetic_energy_after, 9), r.certificate_ok
(1.0, 0.5, True)
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from formulations import clarabel_backend
from formulations.certificates import Check
from formulations.cone_program import ConeProgram
from formulations.errors import FormulationError
from formulations.formation import _array
from formulations.memo import MISSING, Memo

IMPACT_BACKENDS = ("clarabel", "kkt")
#: Tolerance of the KKT check, relative to |v-|_M (velocities) and |v-|_M^2 (complementarity);
#: clarabel's default 1e-8 gap leaves friction solutions accurate to a few 1e-6 (frictionless ones are
#: polished to rounding).
IMPACT_TOLERANCE = 1e-5
#: A normal velocity above -this (relative to |v-|_M, per unit row) is no impact.
APPROACH_TOLERANCE = 1e-12
#: Slack (relative to |v-|_M) of the exact active-set solutions (the "kkt" backend and the polish).
KKT_SLACK = 1e-10
#: After clarabel, contacts with a normal velocity below this (relative) count as closed for the
#: frictionless polish (the exact projection on them, kept if it satisfies the KKT conditions).
POLISH_CLOSED = 1e-6
#: Most contacts the "kkt" backend enumerates (2^k active sets).
KKT_MAX_CONTACTS = 12


@dataclass(frozen=True)
class ImpactResult:
    """What an impact did.

    Attributes
    ----------
    status : str
        ``"feasible"`` (a clean solve whose KKT conditions check) or ``"uncertain"``.
    velocity : (n,) array
        v+, the velocity after the impact.
    normal_impulses, tangent_impulses : (k,) arrays
        Impulses per contact (N s for a planar body in SI units); the tangent ones are zero
        without friction.
    kinetic_energy_before, kinetic_energy_after : float
        1/2 v^T M v before and after (J).
    normal_velocities : (k,) array
        J v+ (>= 0 up to the tolerance: zero for a contact that stays closed).
    backend : str
    build_time, solve_time : float
        Seconds building the data and in the solver.
    iterations : int, optional
    certificate_ok : bool
        The KKT check (:func:`check_impact`) passed.
    message : str
    """

    status: str
    velocity: np.ndarray
    normal_impulses: np.ndarray
    tangent_impulses: np.ndarray
    kinetic_energy_before: float
    kinetic_energy_after: float
    normal_velocities: np.ndarray
    backend: str
    build_time: float
    solve_time: float
    iterations: int | None = None
    certificate_ok: bool = False
    message: str = ""

    @property
    def dissipated(self) -> float:
        """Kinetic energy the impact removed (J, >= 0)."""
        return self.kinetic_energy_before - self.kinetic_energy_after

    @property
    def ratio(self) -> float:
        """Kinetic energy after / before (1.0 when nothing moved)."""
        return self.kinetic_energy_after / self.kinetic_energy_before if self.kinetic_energy_before > 0 else 1.0


def _matrix(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == len(shape) and all(
            s is None or s == a for s, a in zip(shape, value.shape)) and np.isfinite(value).all():
        return value  # what _array returns for it, without its generic conversion
    return _array(name, value, shape, free="?")


class _Data:
    """The validated problem in M-identity coordinates u = L^T v, scaled so that |u-| = 1.

    M, J, T (or None), v_minus, mu: the data; L: M = L L^T (lower triangular), Linv = L^-1;
    scale = |v-|_M; R: unit rows J L^-T / |J L^-T|_row, row_norm = |J L^-T| per row; Tn = T L^-T /
    row_norm (the normal row's scaling, so cones are preserved) or None; w_minus = L^T v- / scale.
    """

    __slots__ = ("M", "J", "T", "v_minus", "mu", "L", "scale", "R", "row_norm", "Tn", "w_minus", "Linv")

    def __init__(self, M, J, T, v_minus, mu, L, scale, R, row_norm, Tn, w_minus, Linv) -> None:
        self.M, self.J, self.T, self.v_minus, self.mu, self.L = M, J, T, v_minus, mu, L
        self.scale, self.R, self.row_norm, self.Tn, self.w_minus, self.Linv = scale, R, row_norm, Tn, w_minus, Linv


def _norm(x: np.ndarray) -> float:
    """``float(np.linalg.norm(x))`` of a real vector (numpy computes it as sqrt(x . x))."""
    return math.sqrt(float(x.dot(x)))


def _row_norms(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` of a real matrix or stack of them (numpy's own expression for it)."""
    return np.sqrt(np.add.reduce(x * x, axis=-1))


_ZEROS: dict[int, np.ndarray] = {}


def _zeros(k: int) -> np.ndarray:
    """A read-only zero vector of length k (shared)."""
    z = _ZEROS.get(k)
    if z is None:
        z = _ZEROS[k] = np.zeros(k)
        z.flags.writeable = False
    return z


#: (L, L^-1) per mass matrix (its bytes): an impact sequence of one body factors its mass matrix
#: once. LAPACK's factorisation is deterministic, so a cached factor is the one a new call gives.
#: Looked up without refreshing, so the oldest entry is dropped first (first in, first out).
_FACTORS_SIZE = 256
_FACTORS = Memo(_FACTORS_SIZE)


def _factor(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(L, L^-1) with M = L L^T, after checking that M is symmetric positive definite."""
    key = M.tobytes() + bytes(str(M.shape), "ascii")
    cached = _FACTORS.get(key, refresh=False)
    if cached is not MISSING:
        return cached
    # np.allclose(M, M.T, rtol=1e-12, atol=...) for finite M, without its generic machinery
    atol = 1e-15 * float(np.abs(M).max())
    if not bool((np.abs(M - M.T) <= atol + 1e-12 * np.abs(M.T)).all()):
        raise FormulationError(f"mass_matrix must be symmetric, got {M.tolist()}")
    try:
        L = np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise FormulationError(f"mass_matrix must be positive definite, got {M.tolist()}") from None
    L.flags.writeable = False
    Linv = np.linalg.inv(L)
    Linv.flags.writeable = False
    _FACTORS.put(key, (L, Linv))
    return L, Linv


def _validate(mass_matrix: object, normal_rows: object, velocity: object, tangent_rows: object,
              mu: object) -> _Data:
    M = _matrix("mass_matrix", mass_matrix, (None, None))
    n = M.shape[0]
    if M.shape != (n, n) or n == 0:
        raise FormulationError(f"mass_matrix must be square, got shape {M.shape}")
    L, Linv = _factor(M)
    J = _matrix("normal_rows", normal_rows, (None, n))
    k = J.shape[0]
    if k == 0:
        raise FormulationError("an impact needs at least one contact (normal_rows has no rows)")
    v = _matrix("velocity", velocity, (n,))
    if type(mu) is float and mu == 0.0 and math.copysign(1.0, mu) > 0:
        mus = _zeros(k)                              # frictionless: nothing to check
    elif isinstance(mu, (float, int)) and not isinstance(mu, bool):
        mus = _matrix("mu", np.full(k, float(mu)), (k,))
    else:
        mus = _matrix("mu", np.broadcast_to(np.asarray(mu, dtype=float), (k,)) if np.ndim(mu) == 0 else mu, (k,))
    if mus is not _ZEROS.get(k) and (mus < 0).any():
        raise FormulationError(f"mu must be >= 0, got {mus.tolist()}")
    T = None
    if tangent_rows is not None:
        T = _matrix("tangent_rows", tangent_rows, (k, n))
    elif mus is not _ZEROS.get(k) and (mus > 0).any():
        raise FormulationError(f"friction (mu = {mus.tolist()}) needs tangent_rows")
    Linv_T = Linv.T                                  # L^-T
    Jh = J @ Linv_T
    row_norm = _row_norms(Jh)
    if (row_norm <= 1e-14 * max(1.0, float(row_norm.max()))).any():
        bad = int(np.argmin(row_norm))
        raise FormulationError(f"normal_rows[{bad}] is zero: {J[bad].tolist()}")
    u = L.T @ v
    scale = _norm(u)
    R = Jh / row_norm[:, None]
    Tn = (T @ Linv_T) / row_norm[:, None] if T is not None else None
    w = u / scale if scale > 0 else u
    return _Data(M, J, T, v, mus, L, scale, R, row_norm, Tn, w, Linv)


def _kinetic(M: np.ndarray, v: np.ndarray) -> float:
    return 0.5 * float(v @ M @ v)


def check_impact(mass_matrix: object, normal_rows: object, velocity: object, result: ImpactResult,
                 tangent_rows: object = None, mu: object = 0.0, tolerance: float = IMPACT_TOLERANCE) -> Check:
    """Check an impact's answer against the original data (the optimality conditions).

    Momentum: ``M (v+ - v-) = J^T lam + T^T lam_t``; impulses in their cones (``lam >= 0``,
    ``|lam_t| <= mu lam``); velocities in the dual cones (``J v+ >= mu |T v+|``); complementarity
    ``lam . J v+ + lam_t . T v+ = 0``. Residuals are relative to |v-|_M (and its square), so the
    check does not depend on units.

    >>> import numpy as np
    >>> r = inelastic_impact(np.eye(2), [[0.0, 1.0]], [1.0, -1.0])
    >>> check_impact(np.eye(2), [[0.0, 1.0]], [1.0, -1.0], r).ok
    True
    >>> from dataclasses import replace
    >>> check_impact(np.eye(2), [[0.0, 1.0]], [1.0, -1.0], replace(r, velocity=np.array([1.0, -0.5]))).ok
    False
    """
    return _check(_validate(mass_matrix, normal_rows, velocity, tangent_rows, mu), result.velocity,
                  result.normal_impulses, result.tangent_impulses, tolerance)


def _residuals(d: _Data, velocity: np.ndarray, normal_impulses: np.ndarray, tangent_impulses: np.ndarray
               ) -> tuple[float, float, float, float, float]:
    """(momentum, impulse cone, velocity cone, complementarity, energy gain) residuals of an answer
    on validated data with |v-|_M > 0 (see :func:`check_impact`)."""
    s = d.scale
    v_plus, lam = np.asarray(velocity, float), np.asarray(normal_impulses, float)
    lam_t = np.asarray(tangent_impulses, float)
    # in u-coordinates (u = L^T v), impulses contribute L^-1 J^T lam
    momentum = d.L.T @ (v_plus - d.v_minus) - d.Linv @ (d.J.T @ lam + (d.T.T @ lam_t if d.T is not None else 0.0))
    residual = _norm(momentum) / s
    vn = d.J @ v_plus / d.row_norm / s                        # normal velocities per unit row, in |v-|_M
    vt = (d.T @ v_plus / d.row_norm / s) if d.T is not None else np.zeros_like(vn)
    pn = lam * d.row_norm / s                                  # impulses in the same units
    pt = lam_t * d.row_norm / s
    # distances to the cones (a cone edge's violation divided by its norm)
    edge = np.sqrt(1.0 + d.mu * d.mu)
    cone = max(0.0, float((-pn).max()), float(((np.abs(pt) - d.mu * pn) / edge).max()))
    dual = max(0.0, float(((d.mu * np.abs(vt) - vn) / edge).max()))
    complementarity = abs(float(pn @ vn + pt @ vt))
    energy = max(0.0, (_kinetic(d.M, v_plus) - _kinetic(d.M, d.v_minus)) / (s * s))
    return residual, cone, dual, complementarity, energy


def _detail(residuals: tuple[float, float, float, float, float]) -> str:
    residual, cone, dual, complementarity, energy = residuals
    return (f"momentum {residual:.3g}, impulse cone {cone:.3g}, velocity cone {dual:.3g}, "
            f"complementarity {complementarity:.3g}, energy gain {energy:.3g}")


def _kkt_verdict(d: _Data, velocity: np.ndarray, normal_impulses: np.ndarray, tangent_impulses: np.ndarray
                 ) -> tuple[bool, str]:
    """(whether :func:`check_impact` passes at IMPACT_TOLERANCE, "" or why not) of an answer on
    validated data with |v-|_M > 0: the verdict an impact's result carries."""
    residuals = _residuals(d, velocity, normal_impulses, tangent_impulses)
    ok = bool(max(residuals) <= IMPACT_TOLERANCE)
    return ok, "" if ok else f"KKT check failed: {_detail(residuals)}"


def _check(d: _Data, velocity: np.ndarray, normal_impulses: np.ndarray, tangent_impulses: np.ndarray,
           tolerance: float) -> Check:
    """:func:`check_impact` on validated data."""
    if d.scale == 0.0:
        worst = float(np.abs(velocity).max()) if velocity.size else 0.0
        return Check(worst <= tolerance, worst, "at rest before the impact")
    residuals = _residuals(d, velocity, normal_impulses, tangent_impulses)
    worst = max(residuals)
    return Check(bool(worst <= tolerance), worst, _detail(residuals))


# --- the programs ----------------------------------------------------------------------------
def moreau_program(R: np.ndarray, w_minus: np.ndarray) -> ConeProgram:
    """Frictionless Moreau QP as an SOCP: variables (w (n), s); minimise s subject to
    ``(s, w - w-) in SOC`` and ``R w >= 0`` (R: unit rows in M-identity coordinates).

    >>> import numpy as np
    >>> moreau_program(np.array([[0.0, 1.0]]), np.array([0.6, -0.8])).cones
    (('nonneg', 1), ('soc', 4))
    """
    k, n = R.shape
    rows, cols, tail, q, cones = _moreau_structure(k, n)
    # slack R_i w >= 0 -> A = -R (row-major), then |w - w-|^2 <= s as (s + 1, s - 1, 2 (w - w-)) in SOC_{n+2}
    values = np.concatenate([-R.ravel(), tail])
    h = np.concatenate([np.zeros(k), [1.0, -1.0], -2.0 * w_minus])
    return ConeProgram(("impact-moreau", n, k), q, rows, cols, values, h, cones, {"n": n, "k": k})


_MOREAU: dict[tuple[int, int], tuple] = {}


def _moreau_structure(k: int, n: int) -> tuple:
    """The entries of :func:`moreau_program` that depend only on (k, n): rows, cols, the constant
    values after -R, q and the cones (read-only arrays, shared by every program of that size)."""
    cached = _MOREAU.get((k, n))
    if cached is None:
        rows = [i for i in range(k) for _ in range(n)] + [k, k + 1] + [k + 2 + j for j in range(n)]
        cols = [j for _ in range(k) for j in range(n)] + [n, n] + list(range(n))
        q = np.zeros(n + 1)
        q[n] = 1.0
        arrays = [np.array(rows), np.array(cols), np.array([-1.0, -1.0] + [-2.0] * n), q]
        for a in arrays:
            a.flags.writeable = False
        cached = _MOREAU[(k, n)] = (*arrays, (("nonneg", k), ("soc", n + 2)))
    return cached


def friction_program(R: np.ndarray, Tn: np.ndarray, mu: np.ndarray, w_minus: np.ndarray) -> ConeProgram:
    """Impulse form with friction cones: variables (w (n), pn (k), pt (f), s), f the contacts with
    mu > 0; ``w = w- + R^T pn + Tn_f^T pt``, ``pn >= 0``, ``(mu_i pn_i, pt_i) in SOC_2``,
    ``(s, w) in SOC``; minimise s (the kinetic energy after).

    >>> import numpy as np
    >>> p = friction_program(np.array([[0.0, 1.0]]), np.array([[-1.0, 0.0]]), np.array([0.5]), np.array([0.6, -0.8]))
    >>> p.cones
    (('zero', 2), ('nonneg', 1), ('soc', 2), ('soc', 4))
    """
    k, n = R.shape
    fr = [i for i in range(k) if mu[i] > 0]
    f = len(fr)
    W, PN, PT, S = 0, n, n + k, n + k + f
    rows, cols, vals = [], [], []

    def put(r: int, c: int, v: float) -> None:
        rows.append(r); cols.append(c); vals.append(v)

    for j in range(n):                        # zero: w - R^T pn - Tn^T pt = w-
        put(j, W + j, 1.0)
        for i in range(k):
            put(j, PN + i, -R[i, j])
        for a, i in enumerate(fr):
            put(j, PT + a, -Tn[i, j])
    row = n
    for i in range(k):                        # pn >= 0
        put(row, PN + i, -1.0); row += 1
    for a, i in enumerate(fr):                # (mu pn_i, pt_i) in SOC_2
        put(row, PN + i, -float(mu[i])); put(row + 1, PT + a, -1.0); row += 2
    head = row                                # |w|^2 <= s  as  (s + 1, s - 1, 2 w) in SOC_{n+2}
    put(row, S, -1.0); put(row + 1, S, -1.0)
    for j in range(n):
        put(row + 2 + j, W + j, -2.0)
    row += n + 2
    h = np.zeros(row); h[:n] = w_minus; h[head], h[head + 1] = 1.0, -1.0
    q = np.zeros(S + 1); q[S] = 1.0
    cones = (("zero", n), ("nonneg", k)) + (("soc", 2),) * f + (("soc", n + 2),)
    return ConeProgram(("impact-friction", n, k, tuple(fr)), q, np.array(rows), np.array(cols),
                       np.array(vals, dtype=float), h, cones, {"n": n, "k": k, "friction": fr})


def _solve_clarabel(d: _Data) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, int | None, str]:
    """(w+, pn, pt) in scaled coordinates, outcome, iterations, raw status."""
    k, n = d.R.shape
    if not (d.mu > 0).any():
        raw, w, pn, closed = _moreau_solve(d)
        return _moreau_finish(d, raw, w, pn, _polish(d, closed) if raw.outcome == "solved" else None)
    assert d.Tn is not None
    program = friction_program(d.R, d.Tn, d.mu, d.w_minus)
    raw = clarabel_backend.solve(program)
    if raw.outcome != "solved":
        return d.w_minus, np.zeros(k), np.zeros(k), "unclear", raw.iterations, raw.raw_status
    x = np.asarray(raw.x)
    pt = np.zeros(k)
    fr = program.meta["friction"]
    pt[fr] = x[n + k: n + k + len(fr)]
    w, pn = x[:n], np.maximum(x[n:n + k], 0.0)
    polished = _polish_friction(d, w, pn, pt)
    if polished is not None:
        return (*polished, "solved", raw.iterations, raw.raw_status)
    return w, pn, pt, "solved", raw.iterations, raw.raw_status


def _moreau_solve(d: _Data):
    """Clarabel on the frictionless program: (raw answer, w, impulses, the contacts it leaves closed
    for the polish); w, impulses and contacts None without a clean answer."""
    k, n = d.R.shape
    raw = clarabel_backend.solve(moreau_program(d.R, d.w_minus))
    if raw.outcome != "solved":
        return raw, None, None, None
    x, z = np.asarray(raw.x), np.asarray(raw.z)
    # stationarity: the SOC dual's head is 1 (q_s = 1) and R^T z_n = 2 (w - w-) ... scaled by 2
    # through the cone's factor 2, so the impulses are lam = z_n / 2 (see docs/formulations.md)
    pn = np.maximum(0.5 * z[:k], 0.0)
    w = x[:n]
    return raw, w, pn, np.flatnonzero((d.R @ w < POLISH_CLOSED) | (pn > POLISH_CLOSED))


def _moreau_finish(d: _Data, raw, w, pn, polished) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, int | None, str]:
    """:func:`_solve_clarabel`'s frictionless answer from :func:`_moreau_solve`'s and the polish on
    the contacts it left closed (``polished``; another polish on the contacts with no normal
    velocity if that one fails, the solver's own answer if both do)."""
    k = d.R.shape[0]
    if raw.outcome != "solved":
        return d.w_minus, np.zeros(k), np.zeros(k), "unclear", raw.iterations, raw.raw_status
    if polished is None:
        polished = _polish(d, np.flatnonzero(d.R @ w < POLISH_CLOSED))
    if polished is not None:
        w, pn = polished
    return w, pn, np.zeros(k), "solved", raw.iterations, raw.raw_status


def _polish_friction(d: _Data, w: np.ndarray, pn: np.ndarray, pt: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The exact solution of the contact modes the solver's answer shows (separate: no impulse;
    stick: zero contact velocity; slide: impulse on the cone's edge against the slip and velocity
    on the dual cone's edge), kept if it satisfies the optimality conditions, else None."""
    k, n = d.R.shape
    assert d.Tn is not None
    size = n + 2 * k
    A, b = np.zeros((size, size)), np.zeros(size)
    A[:n, :n] = np.eye(n)
    A[:n, n:n + k] = -d.R.T
    A[:n, n + k:] = -d.Tn.T
    b[:n] = d.w_minus
    row = n
    for i in range(k):
        PN, PT = n + i, n + k + i
        if pn[i] < POLISH_CLOSED:                               # separates: no impulse
            A[row, PN] = 1.0; A[row + 1, PT] = 1.0
        elif d.mu[i] == 0.0:                                    # frictionless, closed
            A[row, :n] = d.R[i]; A[row + 1, PT] = 1.0
        elif abs(pt[i]) < d.mu[i] * pn[i] * (1.0 - POLISH_CLOSED):   # sticks
            A[row, :n] = d.R[i]; A[row + 1, :n] = d.Tn[i]
        else:                                                   # slides against the slip
            sigma = -math.copysign(1.0, pt[i])                  # the sign of the slip velocity
            A[row, PT] = 1.0; A[row, PN] = sigma * d.mu[i]
            A[row + 1, :n] = d.R[i] - sigma * d.mu[i] * d.Tn[i]
        row += 2
    try:
        x = np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return None
    w2, pn2, pt2 = x[:n], x[n:n + k], x[n + k:]
    vn, vt = d.R @ w2, d.Tn @ w2
    if (np.any(pn2 < -KKT_SLACK) or np.any(np.abs(pt2) - d.mu * pn2 > KKT_SLACK)
            or np.any(d.mu * np.abs(vt) - vn > KKT_SLACK) or abs(float(pn2 @ vn + pt2 @ vt)) > KKT_SLACK):
        return None
    return w2, np.maximum(pn2, 0.0), pt2


def _projection(d: _Data, active: list[int] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The exact projection of w- onto {R_A w = 0}: (w, p) with w = w- + R^T p, p zero off A."""
    k = d.R.shape[0]
    p = np.zeros(k)
    if len(active):
        index = active if isinstance(active, np.ndarray) else list(active)
        RA = d.R[index]
        sol, *_ = np.linalg.lstsq(RA @ RA.T, -RA @ d.w_minus, rcond=None)
        p[index] = sol
    return d.w_minus + d.R.T @ p, p


def _polish(d: _Data, closed: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The exact frictionless optimum on the contacts the solver left closed, if it satisfies the
    KKT conditions (impulses >= 0, no contact approaching), else None."""
    w, p = _projection(d, closed)
    if (d.R @ w < -KKT_SLACK).any():
        return None
    if (p < -KKT_SLACK).any() and len(closed):
        # more closed contacts than degrees of freedom: the impulses are not unique, w is; look for
        # non-negative ones that produce the same change of velocity
        q, residual = nnls(d.R[closed].T, w - d.w_minus)
        if residual > KKT_SLACK:
            return None
        p = np.zeros_like(p)
        p[closed] = q
    if (p < -KKT_SLACK).any():
        return None
    return w, np.maximum(p, 0.0)


try:  # the gufunc behind np.linalg.lstsq, which solves stacks of systems (the wrapper takes one)
    from numpy.linalg import _umath_linalg as _LINALG
    _STACKED_LSTSQ = _LINALG.lstsq
except (ImportError, AttributeError):  # pragma: no cover - another numpy
    _STACKED_LSTSQ = None


def _polish_many(data: list[_Data], closed: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray] | None]:
    """:func:`_polish` of each (data, closed contacts), the projections of the same number of
    closed contacts solved as one stack (np.linalg.lstsq's own LAPACK routine, item by item, on
    stacked matrix products that compute each item as :func:`_projection` does); the same results.
    An item the stacked path does not cover (no closed contact, or one needing non-negative
    impulses by nnls) is polished on its own."""
    out: list = [None] * len(data)
    groups: dict[tuple[int, int, int], list[int]] = {}
    for i, (d, c) in enumerate(zip(data, closed)):
        if _STACKED_LSTSQ is None or not len(c):
            out[i] = _polish(d, c)
        else:
            groups.setdefault((d.R.shape[0], d.R.shape[1], len(c)), []).append(i)
    for (k, n, a), items in groups.items():
        RA = np.stack([data[i].R[closed[i]] for i in items])                    # (N, a, n)
        w_minus = np.stack([data[i].w_minus for i in items])
        R = np.stack([data[i].R for i in items])
        with np.errstate(call=_lstsq_failed, invalid="call", over="ignore", divide="ignore", under="ignore"):
            sol = _STACKED_LSTSQ(RA @ np.swapaxes(RA, 1, 2), (-RA @ w_minus[:, :, None]), np.finfo(float).eps * a,
                                 signature="ddd->ddid")[0][..., 0]
        P = np.zeros((len(items), k))
        for m, i in enumerate(items):
            P[m, closed[i]] = sol[m]
        W = w_minus + (np.swapaxes(R, 1, 2) @ P[:, :, None])[..., 0]
        approaching = ((R @ W[:, :, None])[..., 0] < -KKT_SLACK).any(axis=1)
        pulling = (P < -KKT_SLACK).any(axis=1)
        for m, i in enumerate(items):
            if approaching[m]:
                out[i] = None
            elif pulling[m]:             # the nnls branch (or a refusal): exactly as alone
                out[i] = _polish(data[i], closed[i])
            else:
                out[i] = (W[m], np.maximum(P[m], 0.0))
    return out


def _lstsq_failed(err, flag):  # pragma: no cover - LAPACK's SVD did not converge
    raise np.linalg.LinAlgError("SVD did not converge in Linear Least Squares")


def _solve_kkt(d: _Data) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, int | None, str]:
    """Exact frictionless solve: the active set A with w = w- + R_A^T p, R_A w = 0, p >= 0 and
    R w >= 0 (every such set gives the unique optimum; the smallest correction is kept)."""
    k, n = d.R.shape
    if k > KKT_MAX_CONTACTS:
        raise FormulationError(f"backend 'kkt' enumerates at most {KKT_MAX_CONTACTS} contacts, got {k}")
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    tried = 0
    for size in range(0, min(k, n) + 1):
        for active in itertools.combinations(range(k), size):
            tried += 1
            w, p = _projection(d, active)
            if np.any(p < -KKT_SLACK) or np.any(d.R @ w < -KKT_SLACK):
                continue
            p = np.maximum(p, 0.0)
            change = float(np.linalg.norm(w - d.w_minus))
            if best is None or change < best[0] - 1e-14:
                best = (change, w, p)
        if best is not None:
            break  # a smallest active set suffices: the optimum is unique
    if best is None:
        return d.w_minus, np.zeros(k), np.zeros(k), "unclear", tried, "no active set satisfies the KKT conditions"
    return best[1], best[2], np.zeros(k), "solved", tried, "Solved"


def inelastic_impact(mass_matrix: object, normal_rows: object, velocity: object, tangent_rows: object = None,
                     mu: object = 0.0, backend: str = "clarabel") -> ImpactResult:
    """The perfectly inelastic impact (Moreau) of a system arriving with ``velocity`` at contacts
    whose normal velocities are ``normal_rows @ v`` (see the module docstring).

    Parameters
    ----------
    mass_matrix : (n, n) array
        Symmetric positive definite (a planar rigid body: ``diag(m, m, I_com)`` for v = (v_com, omega)).
    normal_rows : (k, n) array
        Row i maps v to contact i's normal velocity (positive: separating).
    velocity : (n,) array
        v-, the velocity just before the impact.
    tangent_rows : (k, n) array, optional
        Row i maps v to contact i's tangential velocity; needed when some mu > 0.
    mu : float or (k,) array
        Coulomb friction per contact (0: frictionless, Moreau's QP).
    backend : {"clarabel", "kkt"}
        ``"kkt"`` (frictionless only) enumerates the active sets of the KKT system exactly.

    Returns
    -------
    ImpactResult
        ``status`` is ``"feasible"`` when the solve is clean and :func:`check_impact` passes.

    Examples
    --------
    >>> import numpy as np
    >>> # a point mass hitting a 45-degree wall (normal (-1, 1)/sqrt2) head-on along -normal: it stops
    >>> s = 2 ** -0.5
    >>> r = inelastic_impact(np.eye(2), [[-s, s]], [s, -s], backend="kkt")
    >>> r.velocity.round(12).tolist(), round(r.kinetic_energy_after, 12)
    ([0.0, 0.0], 0.0)
    """
    if backend not in IMPACT_BACKENDS:
        raise FormulationError(f"impact backend must be one of {IMPACT_BACKENDS}, got {backend!r}")
    start = time.perf_counter()
    d = _validate(mass_matrix, normal_rows, velocity, tangent_rows, mu)
    k = d.R.shape[0]
    before = _kinetic(d.M, d.v_minus)
    built = time.perf_counter()
    if d.scale == 0.0 or float((d.R @ d.w_minus).min()) >= -APPROACH_TOLERANCE:
        # no contact approaches: nothing happens
        vn = d.J @ d.v_minus
        return ImpactResult("feasible", d.v_minus.copy(), np.zeros(k), np.zeros(k), before, before, vn, backend,
                            built - start, 0.0, 0, True, "no contact approaches: no impact")
    if backend == "kkt" and np.any(d.mu > 0):
        raise FormulationError(f"backend 'kkt' is frictionless only, got mu = {d.mu.tolist()}")
    solver = _solve_kkt if backend == "kkt" else _solve_clarabel
    w, pn, pt, outcome, iterations, raw_status = solver(d)
    solved = time.perf_counter()
    v_plus = np.linalg.solve(d.L.T, w) * d.scale
    lam = pn * d.scale / d.row_norm
    lam_t = pt * d.scale / d.row_norm
    after, normal_velocities = _kinetic(d.M, v_plus), d.J @ v_plus
    if outcome != "solved":
        return ImpactResult("uncertain", v_plus, lam, lam_t, before, after, normal_velocities, backend,
                            built - start, solved - built, iterations, False, f"solver status {raw_status}")
    ok, message = _kkt_verdict(d, v_plus, lam, lam_t)       # check_impact on the data validated above
    return ImpactResult("feasible" if ok else "uncertain", v_plus, lam, lam_t, before, after, normal_velocities,
                        backend, built - start, solved - built, iterations, ok, message)


def inelastic_impacts(mass_matrix: object, normal_rows: list, velocities: list, backend: str = "clarabel") -> list[ImpactResult]:
    """:func:`inelastic_impact` (frictionless) of one body at many contacts and velocities:
    ``inelastic_impact(mass_matrix, normal_rows[i], velocities[i], backend=backend)`` for each i,
    the same results to the bit. The solver runs once per impact, in order; the work around it
    (validation, scaling, the velocity after, the optimality check) is done for all impacts of a
    contact count at once, with stacked numpy operations that compute each impact as its own call
    does (the check recomputes an impact singly where its residual is not far below the tolerance).

    Parameters
    ----------
    mass_matrix : (n, n) array
    normal_rows : list of (k_i, n) arrays
    velocities : list of (n,) arrays
    backend : {"clarabel", "kkt"}

    Examples
    --------
    >>> import numpy as np
    >>> rows, vs = [np.array([[0.0, 1.0]]), np.array([[0.0, 1.0]])], [np.array([1.0, -1.0]), np.array([1.0, 2.0])]
    >>> [r.velocity.round(9).tolist() for r in inelastic_impacts(np.eye(2), rows, vs)]   # an impact, and none
    [[1.0, 0.0], [1.0, 2.0]]
    """
    if len(normal_rows) != len(velocities):
        raise FormulationError(f"normal_rows and velocities must be as many, got {len(normal_rows)} and {len(velocities)}")
    out: list[ImpactResult | None] = [None] * len(normal_rows)
    M = _matrix("mass_matrix", mass_matrix, (None, None))
    n = M.shape[0]
    by_count: dict[int, list[int]] = {}
    plain = backend == "clarabel" and M.shape == (n, n) and n > 0
    for i, (J, v) in enumerate(zip(normal_rows, velocities)):
        if plain and all(type(a) is np.ndarray and a.dtype == np.float64 for a in (J, v)) and J.ndim == 2 \
                and J.shape[0] > 0 and J.shape[1] == n and v.shape == (n,):
            by_count.setdefault(J.shape[0], []).append(i)
        else:
            plain = False
    if not plain:  # anything unusual: one call each (which also raises what a call raises, in order)
        return [inelastic_impact(M, J, v, backend=backend) for J, v in zip(normal_rows, velocities)]
    for indices in by_count.values():
        results = _impacts_frictionless(M, np.stack([normal_rows[i] for i in indices]), np.stack([velocities[i] for i in indices]))
        if results is None:
            return [inelastic_impact(M, J, v, backend=backend) for J, v in zip(normal_rows, velocities)]
        for i, r in zip(indices, results):
            out[i] = r
    return out  # type: ignore[return-value]


def _impacts_frictionless(M: np.ndarray, J: np.ndarray, V: np.ndarray) -> list[ImpactResult] | None:
    """:func:`inelastic_impacts` for N impacts with k contacts each (J (N, k, n), V (N, n)); None
    if some input is one a single call refuses (the caller then makes the calls, which raise)."""
    start = time.perf_counter()
    if not (np.isfinite(J).all() and np.isfinite(V).all() and np.isfinite(M).all()):
        return None
    L, Linv = _factor(M)
    count, k, n = J.shape
    Jh = J @ Linv.T                                            # each as _validate: J L^-T, |rows|, L^T v, |L^T v|
    row_norm = _row_norms(Jh)
    if (row_norm <= 1e-14 * np.maximum(1.0, row_norm.max(axis=1))[:, None]).any():
        return None
    U = (L.T @ V[:, :, None])[..., 0]
    scale = np.sqrt((U[:, None, :] @ U[:, :, None])[:, 0, 0])
    R = Jh / row_norm[..., None]
    W = np.where(scale[:, None] > 0, U / np.where(scale > 0, scale, 1.0)[:, None], U)
    before = 0.5 * ((V[:, None, :] @ M) @ V[:, :, None])[:, 0, 0]
    approach = (R @ W[:, :, None])[..., 0].min(axis=1)
    built = time.perf_counter()
    zeros = _zeros(k)
    data = [_Data(M, J[i], None, V[i], zeros, L, float(scale[i]), R[i], row_norm[i], None, W[i], Linv) for i in range(count)]
    out: list[ImpactResult | None] = [None] * count
    hit, answers = [], []
    for i, d in enumerate(data):
        if d.scale == 0.0 or float(approach[i]) >= -APPROACH_TOLERANCE:  # no contact approaches: nothing happens
            out[i] = ImpactResult("feasible", d.v_minus.copy(), np.zeros(k), np.zeros(k), float(before[i]), float(before[i]),
                                  d.J @ d.v_minus, "clarabel", built - start, 0.0, 0, True, "no contact approaches: no impact")
            continue
        hit.append(i)
        answers.append(_moreau_solve(d))        # the solver, impact by impact, in order
    if not hit:
        return out  # type: ignore[return-value]
    clean = [m for m, answer in enumerate(answers) if answer[0].outcome == "solved"]
    polished = dict(zip(clean, _polish_many([data[hit[m]] for m in clean], [answers[m][3] for m in clean])))
    solved_w, solved_p, info = [], [], []
    for m, (raw, w, pn, _) in enumerate(answers):
        w, pn, _, outcome, iterations, raw_status = _moreau_finish(data[hit[m]], raw, w, pn, polished.get(m))
        solved_w.append(w)
        solved_p.append(pn)
        info.append((outcome, iterations, raw_status))
    solved = time.perf_counter()
    rows = np.array(hit)
    scales = scale[rows]
    V_plus = np.linalg.solve(np.broadcast_to(L.T, (len(hit), n, n)), np.stack(solved_w)[:, :, None])[..., 0] * scales[:, None]
    lam = np.stack(solved_p) * scales[:, None] / row_norm[rows]
    lam_t = np.zeros((len(hit), k)) * scales[:, None] / row_norm[rows]
    after = 0.5 * ((V_plus[:, None, :] @ M) @ V_plus[:, :, None])[:, 0, 0]
    velocities = (J[rows] @ V_plus[:, :, None])[..., 0]
    worst = _worst_residuals(M, L, Linv, J[rows], V[rows], V_plus, lam, row_norm[rows], scales, before[rows], after)
    per_impact = (built - start) / len(hit)
    for m, i in enumerate(hit):
        outcome, iterations, raw_status = info[m]
        v_plus, after_m = V_plus[m], float(after[m])
        if outcome != "solved":
            out[i] = ImpactResult("uncertain", v_plus, lam[m], lam_t[m], float(before[i]), after_m, velocities[m], "clarabel",
                                  per_impact, solved - built, iterations, False, f"solver status {raw_status}")
            continue
        if worst[m] <= 0.5 * IMPACT_TOLERANCE:   # far below it: a single call's check passes too
            ok, message = True, ""
        else:                                      # near or above: the single call's check itself
            ok, message = _kkt_verdict(data[i], v_plus, lam[m], lam_t[m])
        out[i] = ImpactResult("feasible" if ok else "uncertain", v_plus, lam[m], lam_t[m], float(before[i]), after_m,
                              velocities[m], "clarabel", per_impact, solved - built, iterations, ok, message)
    return out  # type: ignore[return-value]


def _worst_residuals(M, L, Linv, J, V, V_plus, lam, row_norm, scale, before, after) -> np.ndarray:
    """:func:`_residuals`' largest (frictionless), for N impacts at once, to rounding (the decision
    near the tolerance is the single check's: see :func:`_impacts_frictionless`)."""
    momentum = (L.T @ (V_plus - V)[:, :, None])[..., 0] - (Linv @ (np.swapaxes(J, 1, 2) @ lam[:, :, None]))[..., 0]
    residual = np.sqrt((momentum * momentum).sum(axis=1)) / scale
    vn = (J @ V_plus[:, :, None])[..., 0] / row_norm / scale[:, None]
    pn = lam * row_norm / scale[:, None]
    cone = np.maximum(0.0, (-pn).max(axis=1))
    dual = np.maximum(0.0, (-vn).max(axis=1))
    complementarity = np.abs((pn * vn).sum(axis=1))
    energy = np.maximum(0.0, (after - before) / (scale * scale))
    return np.maximum.reduce([residual, cone, dual, complementarity, energy])


def planar_rows(points: object, normals: object, center_of_mass: object) -> tuple[np.ndarray, np.ndarray]:
    """Normal and tangential velocity rows of point contacts on a planar rigid body, for the
    generalised velocity v = (v_com_x, v_com_y, omega): the velocity of a body point p is
    ``v_com + omega J (p - c)``, so row_i = (n_i, (p_i - c) x n_i), and likewise with the tangent
    ``t_i = (-n_iy, n_ix)``.

    >>> n_rows, t_rows = planar_rows([(1.0, 0.0)], [(0.0, 1.0)], (0.0, 0.0))
    >>> n_rows.tolist(), t_rows.tolist()
    ([[0.0, 1.0, 1.0]], [[-1.0, 0.0, 0.0]])
    """
    p = _matrix("points", points, (None, 2))
    nrm = _matrix("normals", normals, (p.shape[0], 2))
    c = _matrix("center_of_mass", center_of_mass, (2,))
    r = p - c
    t = np.stack([-nrm[:, 1], nrm[:, 0]], axis=1)
    cross_n = r[:, 0] * nrm[:, 1] - r[:, 1] * nrm[:, 0]
    cross_t = r[:, 0] * t[:, 1] - r[:, 1] * t[:, 0]
    return np.column_stack([nrm, cross_n]), np.column_stack([t, cross_t])


def planar_mass_matrix(mass: float, inertia: float) -> np.ndarray:
    """``diag(m, m, I_com)`` for v = (v_com_x, v_com_y, omega).

    >>> planar_mass_matrix(2.0, 0.5).tolist()
    [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.5]]
    """
    for name, value in (("mass", mass), ("inertia", inertia)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
            raise FormulationError(f"{name} must be a positive number, got {value!r}")
    return np.diag([float(mass), float(mass), float(inertia)])
