r"""(c) The minimum friction coefficient that makes equilibrium (a) feasible, exactly.

With one coefficient mu for all contacts the wrench cone C(mu) = cone{w(n_i +- mu t_i)} grows with
mu, so the feasible set is [mu_min, inf). At mu_min the required wrench b enters C(mu): it lies on
a facet plane through two cone edges, ``det[b, g_a(mu), g_b(mu)] = 0`` -- a quadratic in mu -- or
on one edge ray. Backends:

* ``closed_form``: every non-negative root of every such quadratic (and 0) is a candidate; mu_min is
  the smallest candidate whose exact closed-form margin is >= -1e-9 (vectorised, no iteration);
  candidates also include the roots of the cubics ``det[g_a, g_b, g_c] = 0`` where the cone turns
  into the whole wrench space (force closure) -- there m*(mu) jumps and b never touches a facet.
* solver backends (parametric): Brent's root of the margin function m*(mu) of (b), each evaluation
  one margin solve, to 1e-12 relative; then polished onto the nearest facet-quadratic root when that
  root lies within 1e-6 relative (the facet the solver found; otherwise the estimate is kept and the
  status is ``uncertain``). The root is bracketed by the solver's margin signs: first on a narrow
  bracket around the closed form's mu_min (``NARROW_BRACKET``; m* is non-decreasing in mu, so its
  one sign change lies inside it), else by growing [0, 1] tenfold.

Either way the answer carries a *bracket* certificate: forces at ``mu_high = mu_min (1 + w)`` and
a Farkas wrench at ``mu_low = mu_min (1 - w)`` (none when mu_min = 0), w = 1e-6 widened to 1e-5
and 1e-4 if a check fails, both checked by :func:`formulations.certificates.check_certificate`.
Status ``feasible`` (a finite mu_min, bracket checked), ``infeasible`` (no mu <= 1e6 suffices;
Farkas wrench at mu = 1e6), else ``uncertain``. The formation's own mu is ignored.

>>> import numpy as np
>>> from formulations.formation import ContactFormation
>>> slope = np.radians(25)
>>> incline = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.0, (0, 0.3), 1.0,
...                            gravity=9.81 * np.array([np.sin(slope), -np.cos(slope)]))
>>> r = min_friction(incline)
>>> r.status, bool(abs(r.value - np.tan(slope)) < 1e-12), r.certificate_ok
('feasible', True, True)
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import brentq

from formulations.certificates import check_certificate
from formulations.closed_form import MU_LIMIT, candidate_mus, least_feasible_mus, min_friction_arrays
from formulations.equilibrium import equilibrium_margin, margin_value
from formulations.formation import ContactFormation
from formulations.memo import MISSING, Memo
from formulations.results import Certificate, Result

BRACKET_WIDTHS = (1e-6, 1e-5, 1e-4)
POLISH_TOLERANCE = 1e-6
#: The root search first tries the bracket ``mu_c (1 -+ NARROW_BRACKET)`` around the closed form's
#: mu_min mu_c (exact to ~1e-9): when the solver's margin changes sign on it, Brent's method needs a
#: few solves there instead of bisecting down from [0, 1] (about 14); otherwise it brackets as before.
NARROW_BRACKET = 1e-7


def _arrays(formation: ContactFormation):
    return formation.normals[None], formation.arms[None], formation.load_scaled[None]


def _bracket(formation: ContactFormation, mu_min: float, backend: str, form: str):
    """A checked bracket certificate around mu_min, or (None, False)."""
    for width in BRACKET_WIDTHS:
        high = equilibrium_margin(formation, backend, form, mu=mu_min * (1 + width) + 1e-15)
        forces = high.certificate.forces if high.certificate and high.certificate.kind == "forces" \
            else None
        if forces is None:
            continue
        wrench, low_mu = None, None
        if mu_min > 0:
            low_mu = mu_min * (1 - width)
            low = equilibrium_margin(formation, backend, form, mu=low_mu)
            if not (low.certificate and low.certificate.kind == "farkas"):
                continue
            wrench = low.certificate.wrench
        certificate = Certificate("bracket", forces=forces, wrench=wrench, mu_low=low_mu,
                                  mu_high=mu_min * (1 + width) + 1e-15)
        if check_certificate(formation, certificate).ok:
            return certificate, True
    return None, False


def _solver_estimate(formation: ContactFormation, backend: str, form: str) -> tuple[float, str]:
    seen: dict[float, float] = {}

    def margin(mu: float) -> float:
        """m*(mu), each mu solved once (Brent's method asks again for its bracket's ends)."""
        if mu not in seen:
            seen[mu] = margin_value(formation, backend, form, mu=mu)
        return seen[mu]

    if margin(0.0) >= 0:
        return 0.0, "feasible without friction"
    roots, guess = _closed_form_parts([formation])[0]
    bracket = _narrow_bracket(guess, margin)
    if bracket is None:
        high = 1.0
        while margin(high) < 0:
            high *= 10
            if high > MU_LIMIT:
                return np.inf, f"infeasible for mu <= {MU_LIMIT:g}"
        bracket = (0.0, high)
    try:
        estimate = brentq(margin, *bracket, xtol=1e-15, rtol=1e-12)
    except ValueError:                               # a margin solve was not a clean answer
        return np.nan, "a margin solve failed during the root search"
    roots = roots[0]
    nearest = roots[np.argmin(np.abs(roots - estimate))]  # the first of the nearest, as one array of them
    if abs(nearest - estimate) <= POLISH_TOLERANCE * max(estimate, 1e-9):
        return float(nearest), "polished onto the facet root"
    return float(estimate), "unpolished solver estimate"


#: Closed-form parts kept per formation (object): :func:`prepare_min_friction` computes them for many
#: formations at once, :func:`min_friction` finds them there.
PREPARED_KEPT = 256
_PREPARED = Memo(PREPARED_KEPT)
#: The closed form's guess first tries this many of the smallest distinct candidates (mu_min is
#: among them for most formations), then the rest.
GUESS_FIRST = 4


def prepare_min_friction(formations: list[ContactFormation]) -> None:
    """Compute the closed-form parts of :func:`min_friction`'s root search (the candidate roots,
    with which it polishes, and its first bracket's guess) for many formations of ``k`` contacts
    each in one vectorised batch, and keep them for the calls that follow (each the same as the
    formation's own: the closed form works instance by instance).

    >>> from formulations.formation import ContactFormation
    >>> pushed = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.0, (0.2, 0.5), 1.0, gravity=(1.0, -9.81))
    >>> prepare_min_friction([pushed]); r = min_friction(pushed)   # sideways 1/9.81 of its weight
    >>> r.status, round(r.value, 12) == round(1 / 9.81, 12)
    ('feasible', True)
    """
    by_size: dict[int, list[ContactFormation]] = {}
    for f in formations:
        by_size.setdefault(f.k, []).append(f)
    for group in by_size.values():
        for f, parts in zip(group, _closed_form_parts(group)):
            _PREPARED.put(id(f), parts, f)


def _closed_form_parts(formations: list[ContactFormation]) -> list[tuple[np.ndarray, float]]:
    """Per formation (all of one contact count): its :func:`candidate_mus` row (1, C) and the
    closed form's mu_min among its distinct candidates (the smallest whose closed-form margin
    holds, inf if none; only a guess for the bracket, which the solver checks)."""
    found: list[tuple[np.ndarray, float] | None] = []
    missing = []
    for f in formations:
        kept = _PREPARED.get(id(f), f)
        if kept is not MISSING:
            found.append(kept)
        else:
            found.append(None)
            missing.append(f)
    if missing:
        normals = np.stack([f.normals for f in missing])
        arms = np.stack([f.arms for f in missing])
        loads = np.stack([f.load_scaled for f in missing])
        roots = candidate_mus(normals, arms, loads)
        distinct = [np.unique(r[np.isfinite(r)]) for r in roots]
        guesses = np.full(len(missing), np.inf)
        for first in (True, False):  # the few smallest candidates of every formation, then the rest where needed
            rows = [n for n in range(len(missing)) if not np.isfinite(guesses[n]) and distinct[n].size > (0 if first else GUESS_FIRST)]
            if not rows:
                continue
            chosen = [distinct[n][:GUESS_FIRST] if first else distinct[n][GUESS_FIRST:] for n in rows]
            width = max(len(c) for c in chosen)
            table = np.full((len(rows), width), np.inf)
            for m, c in enumerate(chosen):
                table[m, :len(c)] = c
            guesses[rows] = least_feasible_mus(normals[rows], arms[rows], loads[rows], table)
        computed = iter(zip(roots, guesses.tolist()))
        for n, kept in enumerate(found):
            if kept is None:
                row, guess = next(computed)
                found[n] = (row[None], guess)
    return found  # type: ignore[return-value]


def _narrow_bracket(guess: float, margin) -> tuple[float, float] | None:
    """``guess (1 -+ NARROW_BRACKET)`` if the solver's margin is negative at the first and not at
    the second (so its root lies between them), else None (the search brackets from [0, 1])."""
    if not (0.0 < guess < MU_LIMIT):
        return None
    lo, hi = guess * (1.0 - NARROW_BRACKET), guess * (1.0 + NARROW_BRACKET)
    return (lo, hi) if margin(lo) < 0 and margin(hi) >= 0 else None


def min_friction(formation: ContactFormation, backend: str = "clarabel", form: str = "lp") -> Result:
    """The smallest common friction coefficient for which the formation can be in equilibrium.

    Parameters
    ----------
    formation : ContactFormation
        Its own mu is ignored.
    backend : str
        ``"closed_form"`` or any solver backend of :func:`formulations.equilibrium.equilibrium`.
    form : {"lp", "socp"}

    Examples
    --------
    >>> from formulations.formation import ContactFormation
    >>> f = ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.0, (2.0, 0.5), 1.0)
    >>> r = min_friction(f, backend="closed_form")    # com far beyond the base: no mu helps
    >>> r.status, r.value
    ('infeasible', inf)
    """
    start = time.perf_counter()
    if backend == "closed_form":
        value = float(min_friction_arrays(*_arrays(formation))[0])
        note = "closed form"
    else:
        value, note = _solver_estimate(formation, backend, form)
    solved = time.perf_counter()
    if np.isnan(value):
        return Result("min_friction", "uncertain", np.nan, backend, 0.0, solved - start,
                      message=note)
    if not np.isfinite(value):
        top = equilibrium_margin(formation, backend, form, mu=MU_LIMIT)
        ok = top.status == "infeasible" and top.certificate_ok
        return Result("min_friction", "infeasible" if ok else "uncertain", np.inf, backend, 0.0,
                      solved - start, certificate=top.certificate, certificate_ok=ok,
                      message=f"no mu <= {MU_LIMIT:g} suffices ({note})")
    certificate, ok = _bracket(formation, value, backend, form)
    status = "feasible" if ok and note != "unpolished solver estimate" else "uncertain"
    return Result("min_friction", status, value, backend, 0.0, solved - start,
                  certificate=certificate, certificate_ok=ok, message=note)
