r"""(d) Contact-mode consistency from rest, and mode enumeration (stick / slide / pivot / lift-off).

From rest (zero velocity) the body acceleration (a, alpha) obeys Newton-Euler,
``m a = sum_i f_i + m g + f_ext`` and ``I alpha = sum_i (p_i - c) x f_i + tau_ext``, and contact i's
acceleration is ``a_i = a + alpha x (p_i - c)`` (no centripetal term at rest), taken relative to the
environment's ``a_env_i`` (default 0). A mode gives each contact one of

* ``"stick"``:    a_i = 0 (both components),            f_i in the friction cone;
* ``"slide+"``:   a_i . n_i = 0, a_i . t_i > 0,           f_i = fn_i (n_i - mu t_i), fn_i > 0;
* ``"slide-"``:   a_i . n_i = 0, a_i . t_i < 0,           f_i = fn_i (n_i + mu t_i), fn_i > 0;
* ``"separate"``: a_i . n_i > 0,                           f_i = 0.

For a fixed mu this is an LP with the strict inequalities replaced by a common margin eps:
maximise eps with every strict quantity >= eps (accelerations in units of W/m, forces in weights;
sticking forces satisfy ``f_i - eps n_i in K_i``), eps <= 1, normal forces <= 1e3 W. The mode is
consistent (``feasible``) iff eps* > band (1e-6) and the witness passes :func:`check_mode_witness`;
``infeasible`` iff the LP is infeasible or eps* < -band; else ``uncertain``.

For *some* mu in an interval [lo, hi] the problem is bilinear in mu fn. The relaxation lets every
sliding contact pick its own mu_i in [lo, hi] (its force ranges over cone{n -+ lo t, n -+ hi t})
and every sticking contact use the cone at hi. It contains every common-mu solution, so it is sound
for *exclusion*: "impossible" is claimed only when the relaxation is infeasible on every piece of an
adaptive subdivision (depth 5) of [lo, hi] -- never falsely. "Possible" is claimed only with an exact
fixed-mu witness (tried at the piece ends, middle and the relaxation's implied mus); otherwise the
answer is ``uncertain``. For *all* mu, a mode without sliding contacts is decided exactly at mu = lo
(cones only grow with mu); with sliding contacts an exact failure at a sample mu proves
``infeasible``, otherwise the answer is ``uncertain``.

>>> from formulations.formation import ContactFormation
>>> box = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.5, (0, 0.5), 1.0, inertia=1/6,
...                        external_wrench=(2.0, 0, 0))            # pushed gently: it sticks
>>> analysis = enumerate_modes(box)
>>> analysis.possible, analysis.outcome
((('stick', 'stick'),), 'stick')
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from formulations.certificates import FORCE_CAP
from formulations.closed_form import DEFAULT_BAND
from formulations.dense_lp import DenseLP, solve_dense_lp
from formulations.errors import FormulationError
from formulations.formation import ContactFormation, perpendicular
from formulations.results import Certificate, Result

CONTACT_MODES = ("stick", "slide+", "slide-", "separate")
_ALIASES = {"s": "stick", "+": "slide+", "-": "slide-", "0": "separate"}
SUBDIVISION_DEPTH = 5
WITNESS_TOLERANCE = 1e-7


def normalise_mode(formation: ContactFormation, mode) -> tuple[str, ...]:
    """Validate a mode (a sequence of k contact modes; aliases s, +, -, 0) and return it.

    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(0, 0), (1, 0)], [(0, 1), (0, 1)], 0.2, (0.5, 1), 1.0, inertia=1.0)
    >>> normalise_mode(f, "s0")
    ('stick', 'separate')
    """
    mode = tuple(_ALIASES.get(m, m) for m in mode)
    if len(mode) != formation.k or any(m not in CONTACT_MODES for m in mode):
        raise FormulationError(f"mode must give one of {CONTACT_MODES} for each of the "
                               f"{formation.k} contacts, got {mode!r}")
    return mode


def classify_mode(mode: tuple[str, ...]) -> str:
    """``"stick"`` (all stick), ``"pivot"`` (some stick, some not), ``"lift-off"`` (none sticks,
    some separate) or ``"slide"``.

    >>> classify_mode(("stick", "separate")), classify_mode(("slide+", "separate"))
    ('pivot', 'lift-off')
    """
    if all(m == "stick" for m in mode):
        return "stick"
    if any(m == "stick" for m in mode):
        return "pivot"
    if any(m == "separate" for m in mode):
        return "lift-off"
    return "slide"


def _directions(formation, mode, mu_lo, mu_hi):
    """Force variables: (contact, direction (2,), kind) per column."""
    columns = []
    for i, m in enumerate(mode):
        n, t = formation.normals[i], formation.tangents[i]
        if m == "stick":
            columns += [(i, n, "fn"), (i, t, "ft")]
        elif m in ("slide+", "slide-"):
            sign = -1.0 if m == "slide+" else 1.0
            columns.append((i, n + sign * mu_lo * t, "slide"))
            if mu_hi != mu_lo:
                columns.append((i, n + sign * mu_hi * t, "slide"))
    return columns


def _mode_lp(formation, mode, mu_lo, mu_hi, env, context: _Context | None = None):
    """The mode's LP (maximise eps) and its force columns; ``context`` the formation's and
    environment's :class:`_Context` if the caller has it."""
    if formation.inertia is None:
        raise FormulationError("inertia is required for mode analysis, got None")
    context = _Context(formation, env) if context is None else context
    columns = _directions(formation, mode, mu_lo, mu_hi)
    nv = len(columns) + 1
    e = nv - 1
    dirs = np.array([c[1] for c in columns]).reshape(-1, 2)
    arms = formation.arms[[c[0] for c in columns]] if columns else np.zeros((0, 2))
    torque = arms[:, 0] * dirs[:, 1] - arms[:, 1] * dirs[:, 0]
    rotation, turned, along = context.accelerations
    # relative acceleration of contact i, in units of W/m: J_i x + r0_i (r0 along n and t: along[i])
    J = np.zeros((formation.k, 2, nv))
    J[:, :, :e] = dirs.T[None] + rotation * turned[:, :, None] * torque[None, None]
    owned: list[list[int]] = [[] for _ in mode]             # each contact's force columns
    for col, (i, _, _) in enumerate(columns):
        owned[i].append(col)
    # rows in order: per contact its equalities (stick: n and t; slide: n), its strict inequality
    # (separate: n; slide: t), then per contact its force bounds (stick: two cone sides, fn >= eps,
    # fn <= cap; slide: its columns' sum >= eps and <= cap, each column >= 0), then eps <= 1; ineq: <=
    eq_count = sum(2 if m == "stick" else 0 if m == "separate" else 1 for m in mode)
    in_count = sum(4 if m == "stick" else 1 if m == "separate" else 3 + len(owned[i]) for i, m in enumerate(mode)) + 1
    A_eq, b_eq = np.zeros((eq_count, nv)), np.zeros(eq_count)
    A_in, h_in = np.zeros((in_count, nv)), np.zeros(in_count)
    q, r_in = 0, 0
    for i, m in enumerate(mode):
        n, t = formation.normals[i], formation.tangents[i]
        Jn, Jt = n @ J[i], t @ J[i]
        r0n, r0t = along[i]
        if m == "stick":
            A_eq[q], b_eq[q], A_eq[q + 1], b_eq[q + 1] = Jn, -r0n, Jt, -r0t
            q += 2
        elif m == "separate":
            row = -Jn; row[e] += 1.0
            A_in[r_in], h_in[r_in] = row, r0n
            r_in += 1
        else:
            A_eq[q], b_eq[q] = Jn, -r0n
            q += 1
            sign = 1.0 if m == "slide+" else -1.0
            row = -sign * Jt; row[e] += 1.0
            A_in[r_in], h_in[r_in] = row, sign * r0t
            r_in += 1
    for m, idx in zip(mode, owned):
        if m == "stick":
            fn, ft = idx
            mu = mu_hi
            for sign in (1.0, -1.0):                         # mu (fn - eps) +- ft >= 0
                A_in[r_in, fn], A_in[r_in, ft], A_in[r_in, e] = -mu, -sign, mu
                r_in += 1
            A_in[r_in, fn], A_in[r_in, e] = -1.0, 1.0
            A_in[r_in + 1, fn], h_in[r_in + 1] = 1.0, FORCE_CAP
            r_in += 2
        elif m in ("slide+", "slide-"):
            A_in[r_in, idx], A_in[r_in, e] = -1.0, 1.0
            A_in[r_in + 1, idx], h_in[r_in + 1] = 1.0, FORCE_CAP
            r_in += 2
            for col in idx:
                A_in[r_in, col] = -1.0
                r_in += 1
    A_in[r_in, e], h_in[r_in] = 1.0, 1.0
    assert q == eq_count and r_in + 1 == in_count, (mode, q, r_in)
    objective = np.zeros(nv); objective[e] = 1.0
    return DenseLP(objective, A_eq, b_eq, A_in, h_in), columns


def _forces(formation, columns, x):
    forces = np.zeros((formation.k, 2))
    for value, (i, direction, _) in zip(x, columns):
        forces[i] += value * direction
    return forces * formation.force_unit


def check_mode_witness(formation: ContactFormation, mode, mu: float, forces: np.ndarray,
                       env: np.ndarray | None = None) -> bool:
    """Do ``forces`` (k, 2, N) realise ``mode`` with friction mu, by Newton-Euler from rest?

    Strict conditions must hold by more than 1e-7 (in weights or W/m); equalities within it.

    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(0, 0)], [(0, 1)], 0.2, (0, 1), 1.0, inertia=1.0)
    >>> check_mode_witness(f, ("separate",), 0.2, np.zeros((1, 2)))     # free fall: it separates?
    False
    """
    mode = normalise_mode(formation, mode)
    env = np.zeros((formation.k, 2)) if env is None else env
    tol = WITNESS_TOLERANCE
    W, m = formation.force_unit, formation.mass
    total = forces.sum(axis=0) + formation.mass * formation.gravity + formation.external_wrench[:2]
    arms = formation.points - formation.center_of_mass
    torque = float(np.sum(arms[:, 0] * forces[:, 1] - arms[:, 1] * forces[:, 0])) + \
        formation.external_wrench[2]
    a, alpha = total / m, torque / formation.inertia
    unit = W / m
    for i, mi in enumerate(mode):
        n, t = formation.normals[i], formation.tangents[i]
        rel = (a + alpha * perpendicular(arms[i]) - env[i]) / unit
        fn, ft = forces[i] @ n / W, forces[i] @ t / W
        if mi == "stick":
            ok = abs(rel @ n) <= tol and abs(rel @ t) <= tol and fn > tol and abs(ft) <= mu * fn + tol
        elif mi == "separate":
            ok = rel @ n > tol and abs(fn) <= tol and abs(ft) <= tol
        else:
            sign = 1.0 if mi == "slide+" else -1.0
            ok = abs(rel @ n) <= tol and sign * (rel @ t) > tol and fn > tol and \
                abs(ft + sign * mu * fn) <= tol
        if not ok:
            return False
    return True


def kinematically_blocked(formation: ContactFormation, mode, env: np.ndarray | None = None) -> bool:
    """True when the mode's kinematics alone rule it out, exactly (no forces involved).

    The equalities (sticking contacts fixed, sliding contacts on their surface) leave an affine set
    of body accelerations (a, alpha L); a strict condition (slip or separation) that is constant
    and not positive on that set can never hold -- e.g. one vertex of a flush edge sticking while
    the other slides along the edge. The LP margin would be exactly 0 there (``uncertain``).

    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(0, 0), (1, 0)], [(0, 1), (0, 1)], 0.2, (0.5, 1), 1.0, inertia=1.0)
    >>> kinematically_blocked(f, ("stick", "slide+")), kinematically_blocked(f, ("stick", "separate"))
    (True, False)
    """
    mode = normalise_mode(formation, mode)
    env = np.zeros((formation.k, 2)) if env is None else env
    return _Context(formation, env).blocked(mode)


class _Context:
    """What the modes of one formation and environment share, each computed once, exactly as a
    call of its own computes it: for :func:`kinematically_blocked` each contact's acceleration
    rows along n and t, and the affine set the equalities leave per set of equalities (the
    contacts that stick, slide or separate: slide+ and slide- share it); for :func:`_mode_lp`
    the terms of the contact accelerations that do not depend on the mode."""

    def __init__(self, formation: ContactFormation, env: np.ndarray) -> None:
        self.formation, self.env = formation, env
        self.scale = 1.0 + float(np.abs(env).max()) * formation.mass / formation.force_unit
        self._solved: dict[tuple[str, ...], tuple[bool, np.ndarray, np.ndarray]] = {}

    @cached_property
    def contacts(self) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
        """Per contact: its acceleration rows along n and t, (n, n . arm) and (t, t . arm), and
        the environment's acceleration along them."""
        f, env = self.formation, self.env
        contacts = []
        for i in range(f.k):
            n, t = f.normals[i], f.tangents[i]
            arm = perpendicular(f.arms[i])
            contacts.append((np.concatenate([n, [n @ arm]]), np.concatenate([t, [t @ arm]]), n @ env[i], t @ env[i]))
        return contacts

    @cached_property
    def accelerations(self) -> tuple[float, np.ndarray, list[tuple[float, float]]]:
        """(m L^2 / I, the arms turned by 90 degrees (k, 2), per contact the acceleration the load
        and the environment give it from rest along n and t, in W/m)."""
        f = self.formation
        rotation = f.mass * f.length_scale ** 2 / f.inertia
        turned = perpendicular(f.arms)                        # (k, 2), the arms in units of L
        load = -f.load_scaled
        r0 = load[:2][None] + rotation * load[2] * turned - self.env * f.mass / f.force_unit
        return rotation, turned, [(f.normals[i] @ r0[i], f.tangents[i] @ r0[i]) for i in range(f.k)]

    def _affine(self, kinds: tuple[str, ...], rows: list, rhs: list) -> tuple[bool, np.ndarray, np.ndarray]:
        """(whether the equalities contradict, a particular solution q0, a basis of their null space)."""
        if kinds not in self._solved:
            if rows:
                K, k = np.array(rows), np.array(rhs)
                q0, *_ = np.linalg.lstsq(K, k, rcond=None)
                if np.abs(K @ q0 - k).max() > 1e-9 * self.scale:
                    self._solved[kinds] = (True, q0, np.zeros((3, 0)))
                else:
                    _, sv, vt = np.linalg.svd(K)
                    rank = int(np.sum(sv > 1e-10 * max(sv[0], 1e-300)))
                    self._solved[kinds] = (False, q0, vt[rank:].T)
            else:
                self._solved[kinds] = (False, np.zeros(3), np.eye(3))
        return self._solved[kinds]

    def blocked(self, mode: tuple[str, ...]) -> bool:
        """:func:`kinematically_blocked` of a normalised ``mode``."""
        rows, rhs, strict, strict_rhs = [], [], [], []
        for (Jn, Jt, en, et), m in zip(self.contacts, mode):
            if m == "stick":
                rows += [Jn, Jt]; rhs += [en, et]
            elif m == "separate":
                strict.append(Jn); strict_rhs.append(en)
            else:
                sign = 1.0 if m == "slide+" else -1.0
                rows.append(Jn); rhs.append(en)
                strict.append(sign * Jt); strict_rhs.append(sign * et)
        if not strict:
            return False
        kinds = tuple("slide" if m.startswith("slide") else m for m in mode)
        contradict, q0, free = self._affine(kinds, rows, rhs)
        if contradict:
            return True                                      # the equalities contradict
        for row, value in zip(strict, strict_rhs):
            if free.shape[1] == 0 or np.abs(row @ free).max() <= 1e-10:
                if row @ q0 - value <= 1e-9 * self.scale:
                    return True
        return False


def _exact(formation, mode, mu, env, backend, band, blocked, context):
    if blocked:
        return "infeasible", -np.inf, None
    lp, columns = _mode_lp(formation, mode, mu, mu, env, context)
    raw, x = solve_dense_lp(lp, backend, "mode")
    if raw.outcome == "primal_infeasible":
        return "infeasible", -np.inf, None
    if x is None:
        return "uncertain", np.nan, None
    eps = float(x[-1])
    if eps < -band:
        return "infeasible", eps, None
    forces = _forces(formation, columns, x[:-1])
    if eps > band and check_mode_witness(formation, mode, mu, forces, env):
        return "feasible", eps, Certificate("mode", forces=forces, data={"mu": mu})
    return "uncertain", eps, None


def _relaxed_possible(formation, mode, lo, hi, env, backend, band, blocked, context):
    if blocked:
        return False, []
    lp, columns = _mode_lp(formation, mode, lo, hi, env, context)
    raw, x = solve_dense_lp(lp, backend, "mode-relaxed")
    if raw.outcome == "primal_infeasible" or (x is not None and x[-1] < -band):
        return False, []
    if x is None:
        return True, []
    implied = []
    for i in {c[0] for c in columns if c[2] == "slide"}:
        idx = [c for c, col in enumerate(columns) if col[0] == i]
        if len(idx) == 2 and x[idx].sum() > 0:
            implied.append(lo + (hi - lo) * x[idx[1]] / x[idx].sum())
    return True, implied


def _some(formation, mode, lo, hi, env, backend, band, memo, depth=0):
    """Consistent for some mu in [lo, hi]: the relaxation, exact witnesses at the ends, the middle
    and the relaxation's implied mu, then the halves. ``memo`` holds, within one call tree, whether
    the mode is kinematically blocked (``"blocked"``, given by the caller), the formation's
    :class:`_Context` (``"context"``, given) and each exact answer per mu (the halves share their
    ends)."""
    possible, implied = _relaxed_possible(formation, mode, lo, hi, env, backend, band, memo["blocked"], memo["context"])
    if not possible:
        return "infeasible", None, None
    for mu in [lo, hi, 0.5 * (lo + hi)] + implied:
        key = float(mu)
        if key not in memo:
            memo[key] = _exact(formation, mode, key, env, backend, band, memo["blocked"], memo["context"])
        status, eps, certificate = memo[key]
        if status == "feasible":
            return status, eps, certificate
    if depth >= SUBDIVISION_DEPTH or hi - lo <= 1e-9:
        return "uncertain", None, None
    mid = 0.5 * (lo + hi)
    halves = [_some(formation, mode, a, b, env, backend, band, memo, depth + 1) for a, b in ((lo, mid), (mid, hi))]
    for half in halves:
        if half[0] == "feasible":
            return half
    return ("infeasible" if all(h[0] == "infeasible" for h in halves) else "uncertain"), None, None


def mode_consistency(formation: ContactFormation, mode, mu: float | tuple[float, float] | None = None,
                     quantifier: str = "some", env_acceleration: np.ndarray | None = None,
                     backend: str = "clarabel", band: float = DEFAULT_BAND) -> Result:
    """Can the body, from rest, move in ``mode``?

    Parameters
    ----------
    formation : ContactFormation
        Needs ``inertia``. Mode analysis uses one common mu (``formation.mu[0]`` by default).
    mode : sequence of str
        One of ``"stick", "slide+", "slide-", "separate"`` (or ``s + - 0``) per contact.
    mu : float or (lo, hi), optional
    quantifier : {"some", "all"}
        With an interval: consistent for some mu in it, or for every mu in it.
    env_acceleration : (k, 2) array, optional
        Accelerations of the environment at the contacts (moving palms); default 0.
    backend : {"clarabel", "cvxpy", "cvxpy:SOLVER"}

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> box = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.5, (0, 0.5), 1.0,
    ...                        inertia=1/6, external_wrench=(2.0, 0, 0))
    >>> mode_consistency(box, "--", mu=(0.0, 0.1)).status    # slides along +x (t = -x) if mu <= 0.1
    'feasible'
    >>> mode_consistency(box, "--", mu=(0.3, 1.0)).status    # never with mu >= 0.3
    'infeasible'
    """
    return _mode_consistency(formation, mode, mu, quantifier, env_acceleration, backend, band)


def _checked_env(formation: ContactFormation, env_acceleration) -> np.ndarray:
    """``env_acceleration`` (default zeros) as the finite (k, 2) float array mode analysis needs."""
    env = np.zeros((formation.k, 2)) if env_acceleration is None else np.asarray(env_acceleration, float)
    if env.shape != (formation.k, 2) or not np.all(np.isfinite(env)):
        raise FormulationError(f"env_acceleration must be a finite ({formation.k}, 2) array, got shape {env.shape}")
    return env


def _mode_consistency(formation: ContactFormation, mode, mu, quantifier: str, env_acceleration, backend: str, band: float,
                      context: _Context | None = None) -> Result:
    """:func:`mode_consistency` with ``context`` (the formation's and checked environment's
    :class:`_Context`, shared by the modes of :func:`enumerate_modes`) if given, whose ``env``
    is used in place of ``env_acceleration``."""
    start = time.perf_counter()
    mode = normalise_mode(formation, mode)
    if quantifier not in ("some", "all"):
        raise FormulationError(f"quantifier must be 'some' or 'all', got {quantifier!r}")
    env = _checked_env(formation, env_acceleration) if context is None else context.env
    mu = float(formation.mu[0]) if mu is None else mu
    lo, hi = (float(mu), float(mu)) if np.ndim(mu) == 0 else (float(mu[0]), float(mu[1]))
    if not (0 <= lo <= hi) or not np.isfinite(hi):
        raise FormulationError(f"mu must be >= 0 (an interval lo <= hi), got {mu!r}")
    sliding = any(m in ("slide+", "slide-") for m in mode)
    message = ""
    context = _Context(formation, env) if context is None else context
    blocked = context.blocked(mode)
    if lo == hi:
        status, eps, certificate = _exact(formation, mode, lo, env, backend, band, blocked, context)
    elif not sliding:
        status, eps, certificate = _exact(formation, mode, hi if quantifier == "some" else lo, env,
                                          backend, band, blocked, context)
    elif quantifier == "some":
        status, eps, certificate = _some(formation, mode, lo, hi, env, backend, band,
                                         memo={"blocked": blocked, "context": context})
        message = "relaxation (per-contact mu) + exact witnesses"
    else:
        status, eps, certificate = "uncertain", None, None
        for sample in np.linspace(lo, hi, 9):
            s, e, _ = _exact(formation, mode, float(sample), env, backend, band, blocked, context)
            if s == "infeasible":
                status, eps, message = "infeasible", e, f"fails at mu = {sample:.6g}"
                break
        else:
            message = "no counter-example at 9 samples; 'for all' is not proven"
    value = np.nan if eps is None else float(eps)
    return Result("mode", status, value, backend, 0.0, time.perf_counter() - start,
                  certificate=certificate, certificate_ok=certificate is not None, message=message)


@dataclass(frozen=True)
class ModeAnalysis:
    """Modes found possible (with a witness), doubtful (uncertain), and the outcome class.

    ``outcome`` is the common :func:`classify_mode` class of every possible and doubtful mode, or
    ``"ambiguous"`` when they differ, or ``"none"`` when no mode is possible.
    """

    possible: tuple[tuple[str, ...], ...]
    doubtful: tuple[tuple[str, ...], ...]
    classes: frozenset[str]
    outcome: str


def enumerate_modes(formation: ContactFormation, mu: float | tuple[float, float] | None = None,
                    env_acceleration: np.ndarray | None = None, backend: str = "clarabel",
                    band: float = DEFAULT_BAND) -> ModeAnalysis:
    """Every mode consistent for some mu (or the interval); decides stick, slide, pivot, lift-off.

    Modes with sticking contacts at two distinct points fix the body, so they are consistent only
    if every contact sticks; those are skipped without an LP.

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> tall = ContactFormation([(-0.1, 0), (0.1, 0)], [(0, 1), (0, 1)], 0.9, (0, 1.0), 1.0,
    ...                         inertia=0.35, external_wrench=(3.0, 0, 0))   # pushed high: tips
    >>> enumerate_modes(tall).outcome
    'pivot'
    """
    possible, doubtful = [], []
    # the modes share the formation's kinematic tests and load terms: the answers of one mode_consistency each
    context = _Context(formation, _checked_env(formation, env_acceleration))
    for mode in itertools.product(CONTACT_MODES, repeat=formation.k):
        sticking = {tuple(formation.points[i]) for i, m in enumerate(mode) if m == "stick"}
        if len(sticking) >= 2 and any(m != "stick" for m in mode):
            continue
        status = _mode_consistency(formation, mode, mu, "some", context.env, backend, band, context).status
        if status == "feasible":
            possible.append(mode)
        elif status == "uncertain":
            doubtful.append(mode)
    classes = frozenset(classify_mode(m) for m in possible + doubtful)
    outcome = "none" if not classes else next(iter(classes)) if len(classes) == 1 else "ambiguous"
    return ModeAnalysis(tuple(possible), tuple(doubtful), classes, outcome)
