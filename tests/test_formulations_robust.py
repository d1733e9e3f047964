"""Robust margin (e): analytic frictionless case, backend agreement, certificate checks."""

import numpy as np
import pytest

import formulations as fm


def v_box(com_x: float = -0.1) -> fm.ContactFormation:
    """Frictionless: two contacts with normal (1, 1)/sqrt2 (an edge) and one with (-1, 1)/sqrt2."""
    s = 2 ** -0.5
    return fm.ContactFormation([(-0.5, 0.5), (-0.5, 1.5), (0.5, 0.5)], [(s, s), (s, s), (-s, s)],
                               0.0, (com_x, 1.0), 0.1)


def test_frictionless_robust_margin_matches_the_closed_form_of_unique_forces():
    formation = v_box()
    # three frictionless contacts, rank 3: forces are unique, lam = Gn^-1 (b - rho D u), so the
    # largest rho is min_i fn_i / || row_i(Gn^-1)[:, :2] ||
    Gn = formation.normal_wrenches
    fn = np.linalg.solve(Gn, formation.load_scaled)
    rows = np.linalg.inv(Gn)[:, :2]
    expected = np.min(fn / np.linalg.norm(rows, axis=1))
    r = fm.robust_margin(formation, torque=False)
    assert r.status == "feasible" and r.certificate_ok
    assert r.value == pytest.approx(min(expected, 1.0), abs=1e-6)
    with_torque = fm.robust_margin(formation)
    assert with_torque.value < r.value                        # more disturbances, less margin


@pytest.mark.parametrize("backend", ["cvxpy", "cvxpy:ECOS"])
def test_backends_agree(backend):
    block = fm.ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.4, (0, 0.6), 1.0)
    a, b = fm.robust_margin(block), fm.robust_margin(block, backend=backend)
    assert a.value == pytest.approx(b.value, abs=1e-6) and a.status == b.status == "feasible"


def test_robust_margin_is_a_lower_bound_verified_by_sampled_disturbances():
    block = fm.ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.4, (0, 0.6), 1.0)
    r = fm.robust_margin(block, torque=False)
    # exact fully-adaptive margin of a block: friction |w_x| <= mu (W - w_y) and tipping
    # |w_x| y_c <= h (W - w_y): distance from the origin to the tighter line
    slope = min(0.4, 0.5 / 0.6)
    assert r.value <= slope / np.hypot(1, slope) + 1e-7
    data = r.certificate.data
    for angle in np.linspace(0, 2 * np.pi, 33):
        u = np.array([np.cos(angle), np.sin(angle)])
        lam = data["lam0"] + data["U"] @ u
        assert lam.min() >= -1e-7


def test_tampered_robust_certificate_and_infeasible_nominal():
    block = fm.ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.4, (0, 0.6), 1.0)
    r = fm.robust_margin(block)
    data = dict(r.certificate.data)
    data["U"] = data["U"] * 0.5
    assert not fm.check_robust(block, fm.Certificate("robust", data=data)).ok
    fallen = fm.ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], 0.4, (0.9, 0.6), 1.0)
    bad = fm.robust_margin(fallen)
    assert bad.status == "infeasible" and bad.certificate.kind == "farkas" and bad.certificate_ok
