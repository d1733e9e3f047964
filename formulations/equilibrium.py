r"""(a) Static equilibrium and (b) its always-feasible margin form, on every backend.

Math. Contact i at p_i with inward unit normal n_i, tangent t_i = R(90) n_i and friction mu_i
exerts ``f_i = fn_i n_i + ft_i t_i``. In scaled wrench coordinates (forces / W, torques / (W L),
W the weight, L the length scale) let ``w(f)`` be the wrench of f at p_i about the centre of mass
c and b the wrench the contacts must supply (minus the load). Equilibrium (a) asks for

    sum_i w(f_i) = b,   fn_i >= 0,   |ft_i| <= mu_i fn_i.

As an LP, each cone has two edges e_i+- = n_i +- mu_i t_i, f_i = lam_i+ e_i+ + lam_i- e_i-,
lam >= 0; as a second-order-cone program ``(mu_i fn_i, ft_i) in SOC_2``.

The margin form (b) shifts every cone along its normal by a margin m (in weights):

    maximise m   s.t.  sum_i w(f_i) + N z = b,   f_i - m n_i in K_i,   |z|_inf <= -m  (if N),
                       fn_i <= FORCE_CAP,   m <= MARGIN_CAP = 1,

with N an orthonormal basis of the wrenches no contact force produces (rank-deficient formations:
a single point, or two frictionless contacts). It is always feasible (m -> -inf, negative normal
forces allowed, z absorbs what lies outside the span), and ``m* >= 0`` iff (a) holds. m* is the
normal force (in weights) every contact can lose and still hold; rank-deficient formations have
``m* <= 0``: their equilibria are never robust. In LP form ``f_i - m n_i in K_i`` reads
``sum_i w(f_i) = m d + G lam`` with d = sum_i w(n_i).

Decision, identical on every backend (closed form included): ``feasible`` iff m* > band and the
forces certificate checks, ``infeasible`` iff m* < -band and a Farkas certificate checks,
``uncertain`` otherwise (band = 1e-6 weights by default), or when the backend's status is not a
clean answer, or a force reaches 0.99 FORCE_CAP while m* <= band. The Farkas wrench is the dual of
the three wrench rows (polished onto the active facet when the raw dual fails the check).

>>> from formulations.formation import ContactFormation
>>> block = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
>>> r = equilibrium(block)
>>> r.status, round(r.value, 6), r.certificate_ok
('feasible', 0.5, True)
>>> equilibrium(block, backend="closed_form").status
'feasible'
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy.optimize import nnls

from formulations import clarabel_backend
from formulations.backends import Backend, parse_backend, require_conic
from formulations.certificates import FORCE_CAP, Check, check_farkas, check_forces, vector_norm
from formulations.closed_form import DEFAULT_BAND, MARGIN_CAP, margin_batch
from formulations.cone_program import ConeProgram, RawSolution
from formulations.cvxpy_backend import solve_model
from formulations.errors import FormulationError
from formulations.formation import ContactFormation
from formulations.results import Certificate, Result

FORMS = ("lp", "socp")
CAP_ACTIVE = 0.99 * FORCE_CAP


# --- standard-form programs for Clarabel ------------------------------------------------------
def _index_blocks(k: int, null: int, form: str, frictionless: tuple[bool, ...]):
    """Constant rows/cols/values for the parts of A that do not depend on the data."""
    rows, cols, vals = [], [], []
    # variables: lp: lam (2k), z (null), m ; socp: fn (k), ft (k), z (null), m
    n = 2 * k + null + 1
    m_col = n - 1
    eq = 3 + (sum(frictionless) if form == "socp" else 0)
    row = eq
    if form == "lp":
        for j in range(2 * k):                       # -lam_j <= 0
            rows.append(row); cols.append(j); vals.append(-1.0); row += 1
        for i in range(k):                           # lam_i+ + lam_i- + m <= cap
            rows += [row, row, row]; cols += [2 * i, 2 * i + 1, m_col]; vals += [1.0, 1.0, 1.0]
            row += 1
    else:
        for i in range(k):                           # -fn_i + m <= 0
            rows += [row, row]; cols += [i, m_col]; vals += [-1.0, 1.0]; row += 1
        for i in range(k):                           # fn_i <= cap
            rows.append(row); cols.append(i); vals.append(1.0); row += 1
    rows.append(row); cols.append(m_col); vals.append(1.0); row += 1   # m <= MARGIN_CAP
    for l in range(null):                            # +-z_l + m <= 0
        for sign in (1.0, -1.0):
            rows += [row, row]; cols += [2 * k + l, m_col]; vals += [sign, 1.0]; row += 1
    nonneg = row - eq
    return n, eq, nonneg, np.array(rows), np.array(cols), np.array(vals)


_STRUCTURE: dict[tuple, Any] = {}


def _structure(k: int, null: int, form: str, frictionless: tuple[bool, ...]):
    key = (k, null, form, frictionless if form == "socp" else ())
    if key not in _STRUCTURE:
        n, eq, nonneg, rows, cols, vals = _index_blocks(k, null, form, key[3])
        h = np.zeros(eq + nonneg)
        if form == "lp":
            h[3 + 2 * k: 3 + 3 * k] = FORCE_CAP
            h[3 + 3 * k] = MARGIN_CAP
        else:
            h[eq + k: eq + 2 * k] = FORCE_CAP
            h[eq + 2 * k] = MARGIN_CAP
        q = np.zeros(n)
        q[-1] = -1.0
        width = 2 * k + null + (1 if form == "lp" else 0)       # dense columns of the wrench rows
        eq_rows = np.repeat(np.arange(3), width)
        eq_cols = np.tile(np.r_[np.arange(2 * k + null), [n - 1] if form == "lp" else []], 3)
        extra_rows, extra_cols = [], []
        if form == "socp":
            free = [i for i in range(k) if frictionless[i]]
            extra_rows = list(range(3, 3 + len(free)))
            extra_cols = [k + i for i in free]
        socp_rows, socp_cols = [], []
        cones = [("zero", eq), ("nonneg", nonneg)]
        if form == "socp":
            row = eq + nonneg
            for i in range(k):
                if not frictionless[i]:
                    socp_rows += [row, row, row + 1]; socp_cols += [i, n - 1, k + i]; row += 2
                    cones.append(("soc", 2))
            h = np.r_[h, np.zeros(row - eq - nonneg)]
        # entry order: the data-dependent ones (wrench rows, cone rows) first, then the constants
        all_rows = np.r_[eq_rows, socp_rows, extra_rows, rows].astype(np.int64)
        all_cols = np.r_[eq_cols, socp_cols, extra_cols, cols].astype(np.int64)
        _STRUCTURE[key] = (key, n, eq, q, h, all_rows, all_cols, np.r_[np.ones(len(extra_rows)), vals],
                           tuple(cones))
    return _STRUCTURE[key]


def _margin_values(formation: ContactFormation, form: str, mu: list[float]):
    """Structure key, data-dependent entries of A (in :func:`margin_program`'s order) and null basis."""
    plain = formation.plain
    generators = formation.plain_generators(mu)
    null = formation.plain_null_basis(mu, generators)
    null_columns = list(zip(*null.tolist()))
    if form == "lp":
        d = tuple(sum(row) for row in zip(*plain.normal_wrenches))
        columns = generators + null_columns + [d]
        frictionless = ()
    else:
        columns = plain.normal_wrenches + plain.tangent_wrenches + null_columns
        frictionless = tuple(m == 0.0 for m in mu)
    values = [v for row in zip(*columns) for v in row]             # the dense block, row-major
    if form == "socp":
        for m in mu:
            if m != 0.0:
                values += [-m, m, -1.0]
    return (formation.k, null.shape[1], form, frictionless), values, null


def margin_program(formation: ContactFormation, form: str = "lp",
                   mu: float | np.ndarray | None = None) -> ConeProgram:
    """The margin problem (b) of ``formation`` in Clarabel standard form.

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
    >>> p = margin_program(f)
    >>> p.n, p.m, p.cones
    (5, 10, (('zero', 3), ('nonneg', 7)))
    """
    if form not in FORMS:
        raise FormulationError(f"form must be 'lp' or 'socp', got {form!r}")
    mu = formation.mu if mu is None else np.broadcast_to(np.asarray(mu, float), (formation.k,))
    program, _ = _margin_program(formation, form, mu)
    return program


def _margin_program(formation: ContactFormation, form: str, mu: np.ndarray):
    """:func:`margin_program` and the number of its data-dependent entries."""
    key, values, null = _margin_values(formation, form, mu.tolist())
    key, n, eq, q, h, rows, cols, const_vals, cones = _structure(*key)
    h = h.copy()
    h[:3] = formation.plain.load
    return ConeProgram(("margin",) + key, q, rows, cols, np.r_[values, const_vals], h, cones,
                       {"form": form, "null": null, "mu": mu}), len(values)


def _forces_from_x(formation: ContactFormation, form: str, mu: list[float],
                   x: list[float]) -> list[tuple[float, float]]:
    """Scaled forces (k pairs) from a primal solution of :func:`margin_program`."""
    k = formation.k
    if form == "lp":
        m = x[-1]
        pairs = [(m + x[2 * i] + x[2 * i + 1], mu[i] * (x[2 * i] - x[2 * i + 1])) for i in range(k)]
    else:
        pairs = zip(x[:k], x[k: 2 * k])
    return [(fn * nx + ft * -ny, fn * ny + ft * nx)
            for (fn, ft), (nx, ny) in zip(pairs, formation.plain.normals)]


# --- the decision shared by all backends --------------------------------------------------------
def polish_farkas(formation: ContactFormation, y: np.ndarray, mu: np.ndarray) -> tuple[np.ndarray, Check]:
    """A Farkas wrench that passes :func:`check_farkas` (and its check), from a raw dual ``y``.

    Tries y, -y, then the planes through pairs of the generators most nearly active for y, then
    y's component outside the span of the generators; returns y and its failed check otherwise.
    """
    first = None
    for candidate in (y, -y):
        check = check_farkas(formation, candidate, mu)
        first = first or check
        if check.ok:
            return candidate / vector_norm(candidate), check
    candidates = []
    generators = formation.generators(mu)
    unit = generators / np.maximum(np.linalg.norm(generators, axis=0), 1e-300)
    if np.linalg.norm(y) > 0:
        active = np.argsort(np.abs(y @ unit / np.linalg.norm(y)))[:4]
        for a in range(len(active)):
            for b in range(a + 1, len(active)):
                plane = np.cross(unit[:, active[a]], unit[:, active[b]])
                candidates += [plane, -plane]
        null = formation.null_basis(mu)
        if null.size:
            candidates += [null @ (null.T @ y)]
    for candidate in candidates:
        check = check_farkas(formation, candidate, mu)
        if check.ok:
            return candidate / vector_norm(candidate), check
    return y, first


def decide(formation: ContactFormation, problem: str, backend: str, margin: float,
           forces_scaled: np.ndarray | list | None, farkas: np.ndarray | None, raw: RawSolution,
           build_time: float, solve_time: float, band: float, mu: np.ndarray) -> Result:
    """Turn a backend's margin, forces (k, 2) scaled and dual into a checked :class:`Result`."""
    common = dict(problem=problem, backend=backend, build_time=build_time, solve_time=solve_time,
                  solver_time=raw.solver_time, iterations=raw.iterations)
    margin = float(margin)
    if raw.outcome != "solved" or not math.isfinite(margin):
        return Result(status="uncertain", value=margin, message=f"backend status "
                      f"{raw.raw_status}", **common)
    certificate, ok, why = None, False, ""
    if isinstance(forces_scaled, np.ndarray):
        forces_scaled = forces_scaled.tolist()
    if margin >= -band and forces_scaled is not None:
        unit = formation.force_unit
        certificate = Certificate("forces", forces=np.array([(fx * unit, fy * unit)
                                                             for fx, fy in forces_scaled]))
        check = check_forces(formation, certificate.forces, mu)
        ok, why = check.ok, check.detail
    if margin < 0 and not ok and farkas is not None:
        y, check = polish_farkas(formation, np.asarray(farkas, dtype=float), mu)
        certificate = Certificate("farkas", wrench=y)
        ok, why = check.ok, check.detail
    capped = forces_scaled is not None and max(
        fx * nx + fy * ny for (fx, fy), (nx, ny) in zip(forces_scaled,
                                                        formation.plain.normals)) >= CAP_ACTIVE
    if abs(margin) <= band:
        status, message = "uncertain", f"margin {margin:.3g} within band {band:g}"
    elif capped and margin <= band:
        status, message = "uncertain", "force cap active"
    elif not ok:
        status, message = "uncertain", f"certificate rejected: {why}"
    else:
        status, message = ("feasible" if margin > 0 else "infeasible"), why
    return Result(status=status, value=margin, certificate=certificate, certificate_ok=ok,
                  message=message, **common)


# --- backends -------------------------------------------------------------------------------
def _clarabel(formation, form, mu, band, problem, spec: Backend, name: str):
    raw, mu_list, start, built = _clarabel_raw(formation, form, mu, spec)
    solved = time.perf_counter()
    margin = raw.x[-1] if raw.outcome == "solved" else np.nan
    forces = _forces_from_x(formation, form, mu_list, raw.x) if margin >= -band else None
    return decide(formation, problem, name, float(margin), forces, raw.z[:3], raw,
                  built - start, solved - built, band, mu)


def margin_value(formation: ContactFormation, backend: str = "clarabel", form: str = "lp",
                 mu: float | np.ndarray | None = None) -> float:
    """``equilibrium_margin(formation, backend, form, mu=mu).value`` (m* in weights; nan when the
    backend's answer is not clean), without building and checking a certificate: for the clarabel
    backends the very same solve, so the very same number.

    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
    >>> margin_value(f) == equilibrium_margin(f).value
    True
    """
    spec = parse_backend(backend)
    if spec.family != "clarabel" or form not in FORMS:
        return equilibrium_margin(formation, backend, form, mu=mu).value
    raw = _clarabel_raw(formation, form, _mus(formation, mu), spec)[0]
    return float(raw.x[-1]) if raw.outcome == "solved" else math.nan


def _mus(formation: ContactFormation, mu: float | np.ndarray | None) -> np.ndarray:
    """The friction coefficients of a solve: the formation's own, or ``mu`` per contact (>= 0)."""
    if mu is None:
        return formation.mu
    mu = np.broadcast_to(np.asarray(mu, float), (formation.k,))
    if np.any(~(mu >= 0)):
        raise FormulationError(f"mu must be >= 0, got {np.asarray(mu).tolist()}")
    return mu


def _clarabel_raw(formation: ContactFormation, form: str, mu: np.ndarray, spec: Backend):
    """Clarabel's raw answer to the margin program, the mu list it was built with and the build time."""
    start = time.perf_counter()
    mu_list = formation.plain.mu if mu is formation.mu else mu.tolist()
    key, values, _ = _margin_values(formation, form, mu_list)
    pattern = clarabel_backend.cached(("margin",) + key)
    if pattern is None:                                   # first of its structure: set up the cache
        program, variable = _margin_program(formation, form, mu)
        pattern = clarabel_backend.template(program, variable)
    built = time.perf_counter()
    raw = clarabel_backend.solve_values(pattern, values, formation.plain.load, reuse=not spec.fresh)
    return raw, mu_list, start, built


def _cvxpy_margin_model(form: str, null: int):
    def build(p: dict) -> tuple:
        import cvxpy as cp

        k = p["b"].shape[0] and p["normals_w"].shape[1]
        z = cp.Variable(null) if null else None
        m = cp.Variable()
        outside = (p["null"] @ z) if null else 0
        if form == "lp":
            lam = cp.Variable(2 * k, nonneg=True)
            wrench = p["generators"] @ lam + p["d"] * m
            constraints = [lam[0::2] + lam[1::2] + m <= FORCE_CAP]
            variables = {"lam": lam}
        else:
            fn, ft = cp.Variable(k), cp.Variable(k)
            wrench = p["normals_w"] @ fn + p["tangents_w"] @ ft
            constraints = [fn - m >= 0, fn <= FORCE_CAP,
                           cp.SOC(cp.multiply(p["mu"], fn - m), cp.reshape(ft, (1, k), order="C"),
                                  axis=0)]
            variables = {"fn": fn, "ft": ft}
        balance = wrench + outside == p["b"]
        constraints += [balance, m <= MARGIN_CAP]
        if null:
            constraints += [cp.abs(z) <= -m]
        return cp.Problem(cp.Maximize(m), constraints), {"m": m, "balance": balance, **variables}
    return build


def _cvxpy(formation, form, mu, band, problem, spec: Backend, name: str):
    null = formation.null_basis(mu)
    data = {"b": formation.load_scaled, "d": formation.normal_wrench_sum,
            "normals_w": formation.normal_wrenches}
    if form == "lp":
        data["generators"] = formation.generators(mu)
    else:
        data["tangents_w"] = formation.tangent_wrenches
        data["mu"] = np.asarray(mu, float)
    if null.shape[1]:
        data["null"] = null
    if form == "socp":
        data.pop("d")
    key = ("margin", form, formation.k, null.shape[1], spec.solver)
    raw, handles, build_time, solve_time = solve_model(key, _cvxpy_margin_model(form, null.shape[1]),
                                                       data, spec.solver, spec.fresh)
    forces = farkas = None
    margin = np.nan
    if raw.outcome == "solved" and handles["m"].value is not None:
        margin = float(handles["m"].value)
        if form == "lp":
            lam = handles["lam"].value.reshape(-1, 2)
            fn, ft = margin + lam.sum(axis=1), mu * (lam[:, 0] - lam[:, 1])
        else:
            fn, ft = handles["fn"].value, handles["ft"].value
        forces = fn[:, None] * formation.normals + ft[:, None] * formation.tangents
        dual = handles["balance"].dual_value
        farkas = None if dual is None else np.asarray(dual, float).reshape(3)
    return decide(formation, problem, name, margin, forces, farkas, raw, build_time, solve_time,
                  band, mu)


def _closed_form(formation, mu, band, problem):
    start = time.perf_counter()
    generators = formation.generators(mu)
    margin, y = margin_batch(generators.T[None], formation.normal_wrench_sum[None],
                             formation.load_scaled[None])
    solved = time.perf_counter()
    margin = float(margin[0])
    forces = None
    if margin >= -band:
        lam, _ = nnls(generators, formation.load_scaled)
        lam = lam.reshape(-1, 2)
        forces = lam.sum(axis=1)[:, None] * formation.normals + \
            (mu * (lam[:, 0] - lam[:, 1]))[:, None] * formation.tangents
    raw = RawSolution("solved", "closed_form", None, None, margin, None, None)
    return decide(formation, problem, "closed_form", margin, forces, y[0], raw, 0.0,
                  solved - start, band, mu)


def equilibrium_margin(formation: ContactFormation, backend: str = "clarabel", form: str = "lp",
                       band: float = DEFAULT_BAND, mu: float | np.ndarray | None = None,
                       problem: str = "margin") -> Result:
    """Solve the margin form (b); ``value`` is m* in weights, the status as in the module docstring.

    Parameters
    ----------
    formation : ContactFormation
    backend : str
        See :mod:`formulations.backends`.
    form : {"lp", "socp"}
        Cone-edge LP or 2-D second-order cones (ignored by the closed form).
    band : float
        Half-width of the uncertain band around m* = 0, in weights.
    mu : float or array, optional
        Override the formation's friction coefficients.

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> tipped = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0.8, 0.5), 1.0)
    >>> r = equilibrium_margin(tipped, backend="cvxpy", form="socp")
    >>> r.status, r.certificate.kind, r.certificate_ok
    ('infeasible', 'farkas', True)
    """
    if form not in FORMS:
        raise FormulationError(f"form must be 'lp' or 'socp', got {form!r}")
    if not band >= 0:
        raise FormulationError(f"band must be >= 0, got {band}")
    mu = _mus(formation, mu)
    spec = parse_backend(backend)
    if spec.family == "clarabel":
        return _clarabel(formation, form, mu, band, problem, spec, backend)
    if spec.family == "closed_form":
        return _closed_form(formation, mu, band, problem)
    require_conic(spec, form, problem)
    return _cvxpy(formation, form, mu, band, problem, spec, backend)


def equilibrium(formation: ContactFormation, backend: str = "clarabel", form: str = "lp",
                band: float = DEFAULT_BAND, mu: float | np.ndarray | None = None) -> Result:
    """Is the formation in static equilibrium (a)? Decided through the margin form (b).

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
    >>> [equilibrium(f, backend=b).status for b in ("clarabel", "cvxpy:ECOS", "closed_form")]
    ['feasible', 'feasible', 'feasible']
    >>> equilibrium(f, mu=0.0).status      # frictionless on a flat floor: neutral, never robust
    'uncertain'

    """
    return equilibrium_margin(formation, backend, form, band, mu, problem="equilibrium")
