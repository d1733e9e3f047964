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
  status is ``uncertain``).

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
from formulations.closed_form import MU_LIMIT, candidate_mus, min_friction_arrays
from formulations.equilibrium import equilibrium_margin
from formulations.formation import ContactFormation
from formulations.results import Certificate, Result

BRACKET_WIDTHS = (1e-6, 1e-5, 1e-4)
POLISH_TOLERANCE = 1e-6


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
    def margin(mu: float) -> float:
        return equilibrium_margin(formation, backend, form, mu=mu).value

    if margin(0.0) >= 0:
        return 0.0, "feasible without friction"
    high = 1.0
    while margin(high) < 0:
        high *= 10
        if high > MU_LIMIT:
            return np.inf, f"infeasible for mu <= {MU_LIMIT:g}"
    try:
        estimate = brentq(margin, 0.0, high, xtol=1e-15, rtol=1e-12)
    except ValueError:                               # a margin solve was not a clean answer
        return np.nan, "a margin solve failed during the root search"
    roots = candidate_mus(*_arrays(formation))[0]
    nearest = roots[np.argmin(np.abs(roots - estimate))]
    if abs(nearest - estimate) <= POLISH_TOLERANCE * max(estimate, 1e-9):
        return float(nearest), "polished onto the facet root"
    return float(estimate), "unpolished solver estimate"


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
