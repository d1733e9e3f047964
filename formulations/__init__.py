"""formulations: the convex programs of contact statics, with certificates and a closed-form oracle.

A planar rigid body touched at k point contacts (points, inward unit normals, Coulomb friction),
with a centre of mass, mass, optional inertia and a load (gravity and/or an external wrench).
Nothing here knows palms, parts or plans; palmopt depends on this package, never the reverse.

Problem and result
------------------
``ContactFormation(points (k,2), normals (k,2), mu (scalar or (k,)), center_of_mass (2,), mass,
inertia=None, gravity=(0,-9.81), external_wrench=(0,0,0), length_scale=None)`` -- validated on
construction (``FormulationError`` naming the bad input). Every function returns a ``Result``:
``status`` in {"feasible", "infeasible", "uncertain"}, ``value``, ``build_time``, ``solve_time``,
``solver_time`` (the solver's own, where reported), ``backend``, ``certificate``,
``certificate_ok`` (checked here against the original data, independently of the solver) and a
``message``.

Functions (backend: "clarabel" | "cvxpy" | "cvxpy:ECOS" | "cvxpy:SCS" | "cvxpy:HIGHS" |
"cvxpy-fresh[:SOLVER]" | "closed_form")
----------------------------------------------------------------------------------------------
* ``equilibrium(formation, backend="clarabel", form="lp"|"socp", band=1e-6, mu=None)`` -- (a),
  decided by the margin of (b); forces or Farkas wrench as certificate.
* ``equilibrium_margin(...)`` -- (b), value = margin m* in weights.
* ``min_friction(formation, backend="clarabel", form="lp")`` -- (c), exact mu_min with a bracket
  certificate.
* ``mode_consistency(formation, mode, mu=None | float | (lo, hi), quantifier="some"|"all",
  env_acceleration=None, backend="clarabel")`` and ``enumerate_modes(formation, mu, ...)`` -- (d).
* ``robust_margin(formation, torque=True, backend="clarabel")`` -- (e), SOCP with affine recourse.
* ``equilibrium_batch(points (N,k,2), normals, mu (N,)|(N,k), center_of_mass (N,2), mass, gravity,
  ...) -> (status (N,), margin (N,))`` and ``min_friction_batch(points, normals, center_of_mass,
  ...) -> mu_min (N,)`` -- vectorised closed forms.
* ``check_forces``, ``check_farkas``, ``check_certificate``, ``check_robust``,
  ``check_mode_witness`` -- the public certificate checkers.

>>> import formulations as fm
>>> block = fm.ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.3, (0, 0.5), 1.0)
>>> r = fm.equilibrium(block)
>>> r.status, fm.check_certificate(block, r.certificate).ok
('feasible', True)
"""

from formulations.certificates import check_certificate, check_farkas, check_forces
from formulations.closed_form import equilibrium_batch, min_friction_batch
from formulations.equilibrium import equilibrium, equilibrium_margin
from formulations.errors import FormulationError
from formulations.formation import ContactFormation
from formulations.friction import min_friction
from formulations.impact import (ImpactResult, check_impact, inelastic_impact, planar_mass_matrix,
                                 planar_rows)
from formulations.modes import (ModeAnalysis, check_mode_witness, classify_mode, enumerate_modes,
                                mode_consistency)
from formulations.results import Certificate, Result
from formulations.robust import check_robust, robust_margin

__all__ = [
    "Certificate", "ContactFormation", "FormulationError", "ImpactResult", "ModeAnalysis", "Result",
    "check_certificate", "check_farkas", "check_forces", "check_impact", "check_mode_witness", "check_robust",
    "classify_mode", "enumerate_modes", "equilibrium", "equilibrium_batch", "equilibrium_margin",
    "inelastic_impact", "min_friction", "min_friction_batch", "mode_consistency", "planar_mass_matrix",
    "planar_rows", "robust_margin",
]
