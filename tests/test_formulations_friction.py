"""Minimum friction (c): exact closed forms, solver agreement, bracket certificates."""

import numpy as np
import pytest

import formulations as fm
from test_formulations_equilibrium import FIXED, incline


@pytest.mark.parametrize("backend", ["closed_form", "clarabel", "cvxpy:ECOS"])
def test_incline_mu_min_is_tan_slope(backend):
    r = fm.min_friction(incline(25, 0.0), backend)
    assert r.status == "feasible" and r.certificate_ok
    assert r.value == pytest.approx(np.tan(np.radians(25)), rel=1e-12)
    assert r.certificate.mu_low < r.value < r.certificate.mu_high


def pinch(beta_deg: float, mu: float = 0.0) -> fm.ContactFormation:
    """A symmetric wedge: two contacts pinch the part, normals tilted beta below the horizontal."""
    beta = np.radians(beta_deg)
    return fm.ContactFormation([(-0.5, 0), (0.5, 0)],
                               [(np.cos(beta), -np.sin(beta)), (-np.cos(beta), -np.sin(beta))],
                               mu, (0, 0.2), 0.1)


@pytest.mark.parametrize("beta", [5.0, 20.0, 35.0])
def test_symmetric_wedge_needs_mu_above_tan_beta(beta):
    # the part is held only by squeezing; that needs the segment between the contacts inside both
    # cones: mu > tan(beta) (infimum, force closure; no force cap in the closed form)
    r = fm.min_friction(pinch(beta), "closed_form")
    assert r.value == pytest.approx(np.tan(np.radians(beta)), rel=1e-9)
    assert r.status == "feasible" and r.certificate_ok
    for backend in ("closed_form", "clarabel", "cvxpy"):
        assert fm.equilibrium(pinch(beta, 1.2 * np.tan(np.radians(beta))), backend).status == "feasible"
        assert fm.equilibrium(pinch(beta, 0.8 * np.tan(np.radians(beta))), backend).status == "infeasible"


def test_min_friction_batch_matches_single_and_solvers():
    formations = [f for f in FIXED if f.k == 2]
    batch = fm.min_friction_batch(np.array([f.points for f in formations]),
                                  np.array([f.normals for f in formations]),
                                  np.array([f.center_of_mass for f in formations]), 0.1)
    for formation, value in zip(formations, batch):
        closed = fm.min_friction(formation, "closed_form")
        assert closed.value == value or (np.isinf(value) and np.isinf(closed.value))
        solver = fm.min_friction(formation, "clarabel")
        if solver.status == "feasible" and closed.status == "feasible":
            assert solver.value == pytest.approx(value, rel=1e-9, abs=1e-12)
        assert not {solver.status, closed.status} >= {"feasible", "infeasible"}


def test_tampered_bracket_is_rejected():
    f = incline(25, 0.0)
    good = fm.min_friction(f, "closed_form").certificate
    assert fm.check_certificate(f, good).ok
    lower = fm.Certificate("bracket", forces=good.forces, wrench=good.wrench,
                           mu_low=good.mu_low, mu_high=0.9 * good.mu_high)
    assert not fm.check_certificate(f, lower).ok        # the forces need more friction
