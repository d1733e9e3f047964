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
from functools import cached_property, lru_cache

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


class _Layout:
    """The structure of one mode's LP, fixed by the mode and whether mu is an interval (shared by
    every formation): the columns (per sticking contact fn and ft, per sliding contact one column
    per end of the mu interval), the rows (per contact its equalities -- stick: n and t, slide: n
    -- and its strict inequality -- separate: n, slide: t -- then per contact its force bounds --
    stick: two cone sides, fn >= eps, fn <= cap; slide: its columns' sum >= eps and <= cap, each
    column >= 0 -- then eps <= 1; inequalities are <=), the constant entries and the objective.
    :meth:`_Bound.lp` fills in a formation's entries by the very floating-point operations a row-by-row
    build does, so the LP is the same bit for bit. Contact i's normal and tangent are rows i and
    k + i of ``_Context.directions``."""

    def __init__(self, mode: tuple[str, ...], relaxed: bool) -> None:
        k = len(mode)
        columns: list[tuple[int, str]] = []             # (contact, kind)
        sticks: list[tuple[int, int]] = []               # (column, row of the contact directions)
        slides: list[tuple[int, int, float, bool]] = []  # (column, contact, sign, at mu_hi)
        owned: list[list[int]] = [[] for _ in mode]     # each contact's force columns
        for i, m in enumerate(mode):
            if m == "stick":
                sticks += [(len(columns), i), (len(columns) + 1, k + i)]
                owned[i] += [len(columns), len(columns) + 1]
                columns += [(i, "fn"), (i, "ft")]
            elif m in ("slide+", "slide-"):
                sign = -1.0 if m == "slide+" else 1.0
                for at_hi in ((False, True) if relaxed else (False,)):
                    slides.append((len(columns), i, sign, at_hi))
                    owned[i].append(len(columns))
                    columns.append((i, "slide"))
        self.columns = columns
        self.e = e = len(columns)
        nv = e + 1
        index = lambda values: np.array(values, dtype=np.int64)  # noqa: E731
        self.contacts = index([c[0] for c in columns])
        self.stick_cols, self.stick_rows = index([s[0] for s in sticks]), index([s[1] for s in sticks])
        self.slide_cols, self.slide_contacts = index([s[0] for s in slides]), index([s[1] for s in slides])
        self.slide_sign = np.array([s[2] for s in slides])
        self.slide_hi = np.array([s[3] for s in slides], dtype=bool)
        eq, strict, rhs_rows, rhs_scale = [], [], [], []   # rhs: -r0 on equalities, the strict ones' own sign
        for i, m in enumerate(mode):
            if m == "stick":
                eq += [(i, i), (i, k + i)]
                rhs_rows += [i, k + i]; rhs_scale += [-1.0, -1.0]
            elif m != "separate":
                eq.append((i, i))
                rhs_rows.append(i); rhs_scale.append(-1.0)
        for i, m in enumerate(mode):
            if m == "separate":
                strict.append((i, i, None))
                rhs_rows.append(i); rhs_scale.append(1.0)
            elif m != "stick":
                sign = 1.0 if m == "slide+" else -1.0
                strict.append((i, k + i, -sign))
                rhs_rows.append(k + i); rhs_scale.append(sign)
        self.eq_count = len(eq)
        # every equality and strict row is a contact's direction (n or t) times its acceleration
        # rows J_i, then scaled by +-1 (negated on the strict rows, whose eps column then gets +1)
        self.row_contacts = index([r[0] for r in eq + strict])
        self.row_directions = index([r[1] for r in eq + strict])
        self.row_scale = np.array([1.0] * len(eq) + [-1.0 if r[2] is None else r[2] for r in strict])[:, None]
        self.rhs_rows, self.rhs_scale = index(rhs_rows), np.array(rhs_scale)
        top = len(eq) + len(strict)
        bounds = sum(4 if m == "stick" else 0 if m == "separate" else 2 + len(owned[i]) for i, m in enumerate(mode)) + 1
        template = np.zeros((top + bounds, nv))
        h_bounds = np.zeros(bounds)
        mu_rows, mu_cols, mu_signs = [], [], []
        r = top
        for m, idx in zip(mode, owned):
            if m == "stick":
                fn, ft = idx
                for sign in (1.0, -1.0):                     # mu (fn - eps) +- ft >= 0
                    template[r, ft] = -sign
                    mu_rows += [r, r]; mu_cols += [fn, e]; mu_signs += [-1.0, 1.0]
                    r += 1
                template[r, fn], template[r, e] = -1.0, 1.0
                template[r + 1, fn], h_bounds[r + 1 - top] = 1.0, FORCE_CAP
                r += 2
            elif m in ("slide+", "slide-"):
                template[r, idx], template[r, e] = -1.0, 1.0
                template[r + 1, idx], h_bounds[r + 1 - top] = 1.0, FORCE_CAP
                r += 2
                for col in idx:
                    template[r, col] = -1.0
                    r += 1
        template[r, e], h_bounds[r - top] = 1.0, 1.0
        assert r + 1 == top + bounds, (mode, r, top, bounds)
        self.template, self.h_bounds = template, h_bounds
        self.mu_rows, self.mu_cols, self.mu_signs = index(mu_rows), index(mu_cols), np.array(mu_signs)
        self.objective, self.q = _objective(nv)
        for a in (self.template, self.h_bounds):
            a.flags.writeable = False
        pairs = [(i, [c for c, col in enumerate(columns) if col[0] == i]) for i in {c[0] for c in columns if c[1] == "slide"}]
        #: per sliding contact with two columns (the interval's ends), its columns: the relaxation's implied mu
        self.implied = [(idx, idx[1]) for _, idx in pairs if len(idx) == 2]

    def column_list(self, dirs: np.ndarray) -> list[tuple[int, np.ndarray, str]]:
        """The force columns as (contact, direction (2,), kind)."""
        return [(i, dirs[c], kind) for c, (i, kind) in enumerate(self.columns)]


@lru_cache(maxsize=None)
def _objective(nv: int) -> tuple[np.ndarray, np.ndarray]:
    """Maximise eps, the last of ``nv`` variables: the objective and its negation (Clarabel's q),
    read-only and one pair per size, so that a reused solver can tell q by identity."""
    objective = np.zeros(nv)
    objective[-1] = 1.0
    q = -objective
    objective.flags.writeable = q.flags.writeable = False
    return objective, q


class _Bound:
    """A :class:`_Layout` with one formation's data gathered: the right-hand side, the sliding
    contacts' n and t and arms, the rows' directions and turned arms, and what does not depend on
    mu -- the sticking columns' shares of the contact accelerations, and for a mode without
    sliding contacts every row of the LP but the cone sides. :meth:`lp` builds the LP at any mu
    with a few array operations, each entry by the same floating-point operations as a row-by-row
    build (a column's share of the accelerations is computed column by column, elementwise)."""

    def __init__(self, layout: _Layout, context: "_Context") -> None:
        f = context.formation
        self.layout = layout
        self.rhs = np.concatenate([context.along[layout.rhs_rows] * layout.rhs_scale, layout.h_bounds])
        self.rhs.flags.writeable = False
        self.stick_dirs = context.directions[layout.stick_rows]
        c = layout.slide_contacts
        self.slide_n, self.slide_t = f.normals[c], f.tangents[c]
        self.slide_arms0, self.slide_arms1 = f.arms[c, 0], f.arms[c, 1]
        self.row_turned = context.turned_rotation[layout.row_contacts]       # (rows, 2, 1)
        self.row_dirs = context.directions[layout.row_directions][:, None, :]  # (rows, 1, 2)
        top = layout.row_scale.shape[0]
        stick_arms = f.arms[layout.contacts[layout.stick_cols]] if layout.stick_cols.size else np.zeros((0, 2))
        torque = stick_arms[:, 0] * self.stick_dirs[:, 1] - stick_arms[:, 1] * self.stick_dirs[:, 0]
        # relative accelerations of the contacts the rows use, in units of W/m: J_i x + r0_i; eps's column is 0
        self.J = np.zeros((top, 2, layout.e + 1))
        self.J[:, :, layout.stick_cols] = self.stick_dirs.T[None] + self.row_turned * torque[None, None]
        self.fixed = None if layout.slide_cols.size else self._matrix(self.J)

    def directions(self, mu_lo: float, mu_hi: float) -> np.ndarray:
        """The force columns' directions (nc, 2): n and t per sticking contact, n -+ mu t per sliding one."""
        layout = self.layout
        dirs = np.empty((layout.e, 2))
        dirs[layout.stick_cols] = self.stick_dirs
        if layout.slide_cols.size:
            dirs[layout.slide_cols] = self._slide_directions(mu_lo, mu_hi)
        return dirs

    def _slide_directions(self, mu_lo: float, mu_hi: float) -> np.ndarray:
        layout = self.layout
        mus = np.where(layout.slide_hi, mu_hi, mu_lo) if mu_lo != mu_hi else mu_lo
        return self.slide_n + (layout.slide_sign * mus)[:, None] * self.slide_t

    def _matrix(self, J: np.ndarray) -> np.ndarray:
        """The LP's matrix, the cone sides' mu entries left as in the layout's template."""
        layout = self.layout
        M = layout.template.copy()
        top = layout.row_scale.shape[0]
        # one matrix-vector product per row, as a row's own n @ J_i (numpy's stacked matmul runs
        # the same product per row: the same bits, which the tests check against a row-by-row build)
        M[:top] = (self.row_dirs @ J)[:, 0] * layout.row_scale
        M[layout.eq_count:top, layout.e] += 1.0
        return M

    def lp(self, mu_lo: float, mu_hi: float) -> DenseLP:
        """The LP at [mu_lo, mu_hi]."""
        layout = self.layout
        if self.fixed is not None:
            M = self.fixed.copy()
        else:
            dirs = self._slide_directions(mu_lo, mu_hi)
            torque = self.slide_arms0 * dirs[:, 1] - self.slide_arms1 * dirs[:, 0]
            J = self.J.copy()
            J[:, :, layout.slide_cols] = dirs.T[None] + self.row_turned * torque[None, None]
            M = self._matrix(J)
        if layout.mu_rows.size:
            M[layout.mu_rows, layout.mu_cols] = layout.mu_signs * mu_hi
        q, rhs = layout.eq_count, self.rhs
        return DenseLP(layout.objective, M[:q], rhs[:q], M[q:], rhs[q:], M, rhs, layout.q)


@lru_cache(maxsize=4096)
def _layout(mode: tuple[str, ...], relaxed: bool) -> _Layout:
    return _Layout(mode, relaxed)


def _mode_lp(formation, mode, mu_lo, mu_hi, env, context: _Context | None = None):
    """The mode's LP (maximise eps) and its force columns (contact, direction, kind); ``context``
    the formation's and environment's :class:`_Context` if the caller has it."""
    context = _Context(formation, env) if context is None else context
    bound = _bound(formation, tuple(mode), mu_lo, mu_hi, context)
    return bound.lp(mu_lo, mu_hi), bound.layout.column_list(bound.directions(mu_lo, mu_hi))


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
    contacts that stick, slide or separate: slide+ and slide- share it) with each strict
    condition's test on it; for :func:`_mode_lp` the terms of the contact accelerations that do
    not depend on the mode, and each mode's :class:`_Layout` bound to the formation (what its LPs
    at every mu share)."""

    def __init__(self, formation: ContactFormation, env: np.ndarray) -> None:
        self.formation, self.env = formation, env
        self.scale = 1.0 + float(np.abs(env).max()) * formation.mass / formation.force_unit
        self._solved: dict[tuple[str, ...], tuple[bool, np.ndarray, np.ndarray]] = {}
        self._strict: dict[tuple[tuple[str, ...], int, str], bool] = {}
        self._layouts: dict[tuple[tuple[str, ...], bool], _Bound] = {}

    def layout(self, mode: tuple[str, ...], relaxed: bool) -> _Bound:
        """The :class:`_Layout` of a normalised ``mode``'s LP (``relaxed``: mu an interval), bound
        to this formation."""
        key = (mode, relaxed)
        found = self._layouts.get(key)
        if found is None:
            found = self._layouts[key] = _Bound(_layout(mode, relaxed), self)
        return found

    @cached_property
    def directions(self) -> np.ndarray:
        """The contacts' normals over their tangents, (2k, 2)."""
        return np.concatenate([self.formation.normals, self.formation.tangents])

    @cached_property
    def along(self) -> np.ndarray:
        """The load's and environment's accelerations of the contacts along their normals over
        those along their tangents, (2k,), in W/m (:attr:`accelerations`)."""
        along = self.accelerations[2]
        return np.array([a[0] for a in along] + [a[1] for a in along])

    @cached_property
    def turned_rotation(self) -> np.ndarray:
        """(m L^2 / I) times the arms turned by 90 degrees, (k, 2, 1): a force column's torque
        times this is its share of the contact accelerations."""
        rotation, turned, _ = self.accelerations
        return rotation * turned[:, :, None]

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

    def _affine(self, kinds: tuple[str, ...], mode: tuple[str, ...]) -> tuple[bool, np.ndarray, np.ndarray]:
        """(whether the equalities of ``mode`` -- whose kinds are ``kinds`` -- contradict, a
        particular solution q0, a basis of their null space), once per ``kinds``."""
        found = self._solved.get(kinds)
        if found is None:
            rows, rhs = [], []
            for (Jn, Jt, en, et), m in zip(self.contacts, mode):
                if m == "stick":
                    rows += [Jn, Jt]; rhs += [en, et]
                elif m != "separate":
                    rows.append(Jn); rhs.append(en)
            if rows:
                K, k = np.array(rows), np.array(rhs)
                q0, *_ = np.linalg.lstsq(K, k, rcond=None)
                if np.abs(K @ q0 - k).max() > 1e-9 * self.scale:
                    found = (True, q0, np.zeros((3, 0)))
                else:
                    _, sv, vt = np.linalg.svd(K)
                    rank = int(np.sum(sv > 1e-10 * max(sv[0], 1e-300)))
                    found = (False, q0, vt[rank:].T)
            else:
                found = (False, np.zeros(3), np.eye(3))
            self._solved[kinds] = found
        return found

    def _never(self, kinds: tuple[str, ...], i: int, m: str) -> bool:
        """Whether contact i's strict condition in mode ``m`` (separate or slide+-) is constant and
        not positive on the affine set of ``kinds`` (whose equalities do not contradict), once per
        (kinds, i, m): the modes of one ``kinds`` share it."""
        key = (kinds, i, m)
        found = self._strict.get(key)
        if found is None:
            Jn, Jt, en, et = self.contacts[i]
            if m == "separate":
                row, value = Jn, en
            else:
                sign = 1.0 if m == "slide+" else -1.0
                row, value = sign * Jt, sign * et
            _, q0, free = self._solved[kinds]
            found = bool((free.shape[1] == 0 or np.abs(row @ free).max() <= 1e-10)
                         and row @ q0 - value <= 1e-9 * self.scale)
            self._strict[key] = found
        return found

    def blocked(self, mode: tuple[str, ...]) -> bool:
        """:func:`kinematically_blocked` of a normalised ``mode``."""
        if all(m == "stick" for m in mode):
            return False                                     # no strict condition
        kinds = tuple("slide" if m.startswith("slide") else m for m in mode)
        if self._affine(kinds, mode)[0]:
            return True                                      # the equalities contradict
        return any(self._never(kinds, i, m) for i, m in enumerate(mode) if m != "stick")


def _bound(formation, mode, mu_lo, mu_hi, context) -> _Bound:
    """The layout of ``mode``'s LP at [mu_lo, mu_hi], bound to ``context``."""
    if formation.inertia is None:
        raise FormulationError("inertia is required for mode analysis, got None")
    return context.layout(mode, mu_lo != mu_hi)


def _exact(formation, mode, mu, env, backend, band, blocked, context):
    if blocked:
        return "infeasible", -np.inf, None
    bound = _bound(formation, mode, mu, mu, context)
    raw, x = solve_dense_lp(bound.lp(mu, mu), backend, "mode")
    if raw.outcome == "primal_infeasible":
        return "infeasible", -np.inf, None
    if x is None:
        return "uncertain", np.nan, None
    eps = float(x[-1])
    if eps < -band:
        return "infeasible", eps, None
    if not eps > band:                                     # (a NaN margin is uncertain too)
        return "uncertain", eps, None
    forces = _forces(formation, bound.layout.column_list(bound.directions(mu, mu)), x[:-1])
    if check_mode_witness(formation, mode, mu, forces, env):
        return "feasible", eps, Certificate("mode", forces=forces, data={"mu": mu})
    return "uncertain", eps, None


def _relaxed_possible(formation, mode, lo, hi, env, backend, band, blocked, context):
    if blocked:
        return False, []
    bound = _bound(formation, mode, lo, hi, context)
    raw, x = solve_dense_lp(bound.lp(lo, hi), backend, "mode-relaxed")
    if raw.outcome == "primal_infeasible" or (x is not None and x[-1] < -band):
        return False, []
    if x is None:
        return True, []
    implied = []
    for idx, second in bound.layout.implied:
        if x[idx].sum() > 0:
            implied.append(lo + (hi - lo) * x[second] / x[idx].sum())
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


def _interval(formation: ContactFormation, mu) -> tuple[float, float]:
    """``mu`` (None: ``formation.mu[0]``; a float or (lo, hi)) as a checked interval (lo, hi)."""
    mu = float(formation.mu[0]) if mu is None else mu
    lo, hi = (float(mu), float(mu)) if np.ndim(mu) == 0 else (float(mu[0]), float(mu[1]))
    if not (0 <= lo <= hi) or not np.isfinite(hi):
        raise FormulationError(f"mu must be >= 0 (an interval lo <= hi), got {mu!r}")
    return lo, hi


def _mode_consistency(formation: ContactFormation, mode, mu, quantifier: str, env_acceleration, backend: str, band: float,
                      context: _Context | None = None) -> Result:
    """:func:`mode_consistency` with ``context`` (the formation's and checked environment's
    :class:`_Context`) if given, whose ``env`` is used in place of ``env_acceleration``."""
    start = time.perf_counter()
    mode = normalise_mode(formation, mode)
    if quantifier not in ("some", "all"):
        raise FormulationError(f"quantifier must be 'some' or 'all', got {quantifier!r}")
    env = _checked_env(formation, env_acceleration) if context is None else context.env
    lo, hi = _interval(formation, mu)
    context = _Context(formation, env) if context is None else context
    status, eps, certificate, message = _decide(formation, mode, lo, hi, quantifier, backend, band, context)
    value = np.nan if eps is None else float(eps)
    return Result("mode", status, value, backend, 0.0, time.perf_counter() - start,
                  certificate=certificate, certificate_ok=certificate is not None, message=message)


def _decide(formation: ContactFormation, mode: tuple[str, ...], lo: float, hi: float, quantifier: str, backend: str,
            band: float, context: _Context) -> tuple[str, float | None, Certificate | None, str]:
    """(status, eps, certificate, message) of a normalised ``mode`` for the checked interval
    [lo, hi]: the decision of :func:`mode_consistency`, shared by :func:`enumerate_modes`."""
    env = context.env
    sliding = any(m in ("slide+", "slide-") for m in mode)
    message = ""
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
    return status, eps, certificate, message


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
    lo, hi = _interval(formation, mu)
    points = [tuple(p) for p in formation.points]
    for mode in itertools.product(CONTACT_MODES, repeat=formation.k):
        sticking = {points[i] for i, m in enumerate(mode) if m == "stick"}
        if len(sticking) >= 2 and any(m != "stick" for m in mode):
            continue
        status = _decide(formation, mode, lo, hi, "some", backend, band, context)[0]
        if status == "feasible":
            possible.append(mode)
        elif status == "uncertain":
            doubtful.append(mode)
    classes = frozenset(classify_mode(m) for m in possible + doubtful)
    outcome = "none" if not classes else next(iter(classes)) if len(classes) == 1 else "ambiguous"
    return ModeAnalysis(tuple(possible), tuple(doubtful), classes, outcome)
