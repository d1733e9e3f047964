r"""(e) Robust margin: the largest disturbance the equilibrium survives, as a true SOCP.

Disturbances: a force ``w = rho W u`` at the centre of mass with |u| <= 1 (it also covers a
gravity-direction error of up to ``2 asin(rho / 2)``) and, with ``torque=True``, a torque
``rho W L v`` with |v| <= 1 (a centre-of-mass displacement of up to rho L). Contact forces follow
with affine recourse, in cone-edge multipliers: ``lam(u, v) = lam0 + U u + V v``. Equilibrium for
every disturbance and non-negative multipliers for every disturbance read (after substituting
U' = rho U, V' = rho V, so the objective rho is linear):

    maximise rho   s.t.  G lam0 = b,   G U = -rho [e_x e_y],   G V = -rho e_tau,
                         || U_j ||_2 + |V_j| <= lam0_j   (one 3-D second-order cone per edge j),
                         lam0_i+ + lam0_i- <= FORCE_CAP,  0 <= rho <= 1.

Affine recourse makes rho* a lower bound on the fully adaptive robust margin (sound for claiming
robustness). ``feasible`` iff rho* > band with a checked certificate (:func:`check_robust`);
``infeasible`` iff the nominal equilibrium is infeasible (Farkas wrench checked); else
``uncertain`` (e.g. rank-deficient formations, rho* = 0).

>>> from formulations.formation import ContactFormation
>>> # frictionless box on two palms at +-45 degrees: forces unique, affine recourse is exact
>>> s = 2 ** -0.5
>>> v = ContactFormation([(-0.5, 0.5), (-0.5, 1.5), (0.5, 0.5)], [(s, s), (s, s), (-s, s)], 0.0,
...                      (0.0, 1.0), 1.0)
>>> r = robust_margin(v, torque=False)
>>> r.status, round(r.value, 4), r.certificate_ok
('feasible', 0.7071, True)
"""

from __future__ import annotations

import time

import numpy as np

from formulations import clarabel_backend
from formulations.backends import parse_backend, require_conic
from formulations.certificates import FORCE_CAP, FORCE_TOLERANCE, Check
from formulations.closed_form import DEFAULT_BAND
from formulations.cone_program import ConeProgram
from formulations.cvxpy_backend import solve_model
from formulations.equilibrium import polish_farkas
from formulations.errors import FormulationError
from formulations.formation import ContactFormation
from formulations.results import Certificate, Result

_D = np.eye(3)


def robust_program(formation: ContactFormation, torque: bool = True) -> ConeProgram:
    """The robust-margin SOCP in Clarabel standard form (variables lam0, U1, U2, [V, sigma], rho).

    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
    >>> robust_program(f).cones[:2]
    (('zero', 12), ('nonneg', 12))
    """
    k, M = formation.k, 2 * formation.k
    G = formation.generators()
    blocks = 5 if torque else 3              # lam0, U1, U2, (V, sigma)
    n = blocks * M + 1
    lam0, U1, U2, V, S = (np.arange(M) + j * M for j in range(5))
    rho = n - 1
    rows, cols, vals, h = [], [], [], []
    row = 0

    def put(r, c, v):
        rows.append(r); cols.append(c); vals.append(v)

    targets = [(lam0, None), (U1, 0), (U2, 1)] + ([(V, 2)] if torque else [])
    for block, axis in targets:                              # G x + rho e_axis = b or 0
        for i in range(3):
            for j in range(M):
                put(row, block[j], G[i, j])
            if axis is not None:
                put(row, rho, _D[i, axis])
            h.append(formation.load_scaled[i] if axis is None else 0.0)
            row += 1
    eq = row
    if torque:
        for j in range(M):                                   # +-V_j - sigma_j <= 0
            for sign in (1.0, -1.0):
                put(row, V[j], sign); put(row, S[j], -1.0); h.append(0.0); row += 1
    for i in range(k):                                       # lam0 pair <= cap
        put(row, lam0[2 * i], 1.0); put(row, lam0[2 * i + 1], 1.0); h.append(FORCE_CAP); row += 1
    put(row, rho, 1.0); h.append(1.0); row += 1
    put(row, rho, -1.0); h.append(0.0); row += 1
    nonneg = row - eq
    for j in range(M):                                       # (lam0 - sigma, U1, U2) in SOC3
        put(row, lam0[j], -1.0)
        if torque:
            put(row, S[j], 1.0)
        put(row + 1, U1[j], -1.0); put(row + 2, U2[j], -1.0)
        h += [0.0, 0.0, 0.0]; row += 3
    q = np.zeros(n); q[rho] = -1.0
    cones = (("zero", eq), ("nonneg", nonneg)) + (("soc", 3),) * M
    return ConeProgram(("robust", k, torque), q, np.array(rows), np.array(cols), np.array(vals),
                       np.array(h), cones, {"M": M})


def check_robust(formation: ContactFormation, certificate: Certificate,
                 tolerance: float = FORCE_TOLERANCE) -> Check:
    """Check an affine-recourse certificate (``data``: lam0, U (M, 2), V (M,), rho).

    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
    >>> r = robust_margin(f)
    >>> check_robust(f, r.certificate).ok
    True
    >>> bad = Certificate("robust", data={**r.certificate.data, "rho": 2 * r.value})
    >>> check_robust(f, bad).ok
    False
    """
    d = certificate.data
    G = formation.generators()
    lam0, U, V, rho = d["lam0"], d["U"], d["V"], float(d["rho"])
    residual = max(np.abs(G @ lam0 - formation.load_scaled).max(),
                   np.abs(G @ U + rho * _D[:, :2]).max(),
                   np.abs(G @ V + rho * _D[:, 2]).max() if d["torque"] else 0.0)
    slack = lam0 - np.linalg.norm(U, axis=1) - np.abs(V)
    worst = max(residual, max(0.0, -float(slack.min())))
    return Check(bool(worst <= tolerance), worst, f"residual {residual:.3g}, cone slack {slack.min():.3g}")


def _cvxpy_model(torque: bool):
    def build(p):
        import cvxpy as cp

        M = p["G"].shape[1]
        lam0, U, rho = cp.Variable(M), cp.Variable((M, 2)), cp.Variable()
        V, sigma = (cp.Variable(M), cp.Variable(M)) if torque else (None, 0)
        nominal = p["G"] @ lam0 == p["b"]
        constraints = [nominal, p["G"] @ U + rho * _D[:, :2] == 0,
                       cp.SOC(lam0 - sigma, U, axis=1),
                       lam0[0::2] + lam0[1::2] <= FORCE_CAP, rho >= 0, rho <= 1]
        if torque:
            constraints += [p["G"] @ V + rho * _D[:, 2] == 0, cp.abs(V) <= sigma]
        handles = {"lam0": lam0, "U": U, "V": V, "rho": rho, "nominal": nominal}
        return cp.Problem(cp.Maximize(rho), constraints), handles
    return build


def robust_margin(formation: ContactFormation, torque: bool = True, backend: str = "clarabel",
                  band: float = DEFAULT_BAND) -> Result:
    """The robust margin rho* (in weights; com displacement in units of L) with affine recourse.

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
    >>> a, b = robust_margin(f), robust_margin(f, backend="cvxpy")
    >>> a.status, bool(abs(a.value - b.value) < 1e-6)
    ('feasible', True)
    """
    spec = parse_backend(backend)
    if spec.family == "closed_form":
        raise FormulationError("robust_margin: no closed form; use 'clarabel' or a cvxpy backend")
    require_conic(spec, "socp", "robust_margin")
    M = 2 * formation.k
    start = time.perf_counter()
    if spec.family == "clarabel":
        program = robust_program(formation, torque)
        pattern = clarabel_backend.fill(program)
        built = time.perf_counter()
        raw = clarabel_backend.solve_filled(program, pattern, reuse=not spec.fresh)
        solved = time.perf_counter()
        x = raw.x
        parts = {"lam0": x[:M], "U": np.c_[x[M:2 * M], x[2 * M:3 * M]],
                 "V": x[3 * M:4 * M] if torque else np.zeros(M), "rho": x[-1]}
        farkas = raw.z[:3]
        build_time, solve_time = built - start, solved - built
    else:
        data = {"G": formation.generators(), "b": formation.load_scaled}
        raw, handles, build_time, solve_time = solve_model(("robust", formation.k, torque, spec.solver),
                                                           _cvxpy_model(torque), data, spec.solver,
                                                           spec.fresh)
        value = handles["rho"].value
        parts = None if value is None else {
            "lam0": handles["lam0"].value, "U": handles["U"].value,
            "V": handles["V"].value if torque else np.zeros(M), "rho": float(value)}
        dual = handles["nominal"].dual_value
        farkas = None if dual is None else np.asarray(dual, float)
    common = dict(backend=backend, build_time=build_time, solve_time=solve_time,
                  solver_time=raw.solver_time, iterations=raw.iterations)
    if raw.outcome == "primal_infeasible" and farkas is not None:
        y, check = polish_farkas(formation, farkas, formation.mu)
        return Result("robust_margin", "infeasible" if check.ok else "uncertain", -np.inf,
                      certificate=Certificate("farkas", wrench=y), certificate_ok=check.ok,
                      message="nominal equilibrium infeasible", **common)
    if raw.outcome != "solved" or parts is None:
        return Result("robust_margin", "uncertain", np.nan, message=f"backend status {raw.raw_status}",
                      **common)
    certificate = Certificate("robust", data={**parts, "torque": torque})
    check = check_robust(formation, certificate)
    rho = float(parts["rho"])
    status = "feasible" if rho > band and check.ok else "uncertain"
    return Result("robust_margin", status, rho, certificate=certificate, certificate_ok=check.ok,
                  message=check.detail, **common)
