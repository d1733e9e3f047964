"""Equilibrium (a) and margin (b): analytic cases, backend agreement, certificates."""

import numpy as np
import pytest

import formulations as fm
from formulations.backends import installed_cvxpy_solvers

SOLVER_BACKENDS = [("clarabel", "lp"), ("clarabel", "socp"), ("cvxpy", "lp"), ("cvxpy", "socp"),
                   ("cvxpy:ECOS", "socp"), ("cvxpy:HIGHS", "lp"), ("cvxpy:SCS", "lp")]
ALL_BACKENDS = [("closed_form", "lp")] + [
    b for b in SOLVER_BACKENDS if b[0] in ("clarabel", "cvxpy")
    or b[0].split(":")[1] in installed_cvxpy_solvers()]


def incline(slope_deg: float, mu: float, height: float = 0.3) -> fm.ContactFormation:
    """A block (half-width 0.5) on an incline, in the incline's frame: gravity is rotated."""
    slope = np.radians(slope_deg)
    gravity = 9.81 * np.array([np.sin(slope), -np.cos(slope)])
    return fm.ContactFormation([(-0.5, 0), (0.5, 0)], [(0, 1), (0, 1)], mu, (0, height), 0.2,
                               gravity=gravity)


def random_formation(rng: np.random.Generator) -> fm.ContactFormation:
    k = int(rng.integers(2, 5))
    angles = rng.uniform(0, 2 * np.pi, k)
    return fm.ContactFormation(rng.normal(size=(k, 2)) * 0.05, np.c_[np.cos(angles), np.sin(angles)],
                               float(rng.choice([0.0, 0.2, 0.5, 1.0])), rng.normal(size=2) * 0.02, 0.1)


@pytest.mark.parametrize("backend,form", ALL_BACKENDS)
@pytest.mark.parametrize("factor,expected", [(1.01, "feasible"), (0.99, "infeasible")])
def test_block_on_incline_holds_iff_tan_slope_at_most_mu(backend, form, factor, expected):
    slope = 25.0
    r = fm.equilibrium(incline(slope, factor * np.tan(np.radians(slope))), backend, form)
    assert r.status == expected
    assert r.certificate_ok


def test_incline_margin_is_the_friction_slack_in_weights():
    # margin m: f_i - m n_i in K_i; tangential load W sin, normal load W cos, two contacts:
    # tan-slack: mu (N - 2m) = W sin  ->  m = (cos - sin / mu) / 2 (in weights), capped by tipping
    slope, mu = np.radians(10), 0.5
    r = fm.equilibrium_margin(incline(10, mu, height=0.1))
    assert r.value == pytest.approx((np.cos(slope) - np.sin(slope) / mu) / 2, abs=1e-7)
    closed = fm.equilibrium_margin(incline(10, mu, height=0.1), backend="closed_form")
    assert closed.value == pytest.approx(r.value, abs=1e-9)


def two_palm_vertex_contacts(com_shift: float) -> fm.ContactFormation:
    """Frictionless part touching palm L (phi 40 deg) and palm R (phi 55 deg) at one vertex each."""
    phi_l, phi_r = np.radians(40), np.radians(55)
    u_l, u_r = np.array([-np.cos(phi_l), np.sin(phi_l)]), np.array([np.cos(phi_r), np.sin(phi_r)])
    n_l, n_r = np.array([np.sin(phi_l), np.cos(phi_l)]), np.array([-np.sin(phi_r), np.cos(phi_r)])
    p_l, p_r = 0.03 * u_l, 0.04 * u_r
    # the normal lines meet at x: p_l + s n_l = p_r + t n_r
    s, _ = np.linalg.solve(np.c_[n_l, -n_r], p_r - p_l)
    meet = p_l + s * n_l
    com = np.array([meet[0] + com_shift, meet[1] - 0.01])     # on the vertical through x
    return fm.ContactFormation([p_l, p_r], [n_l, n_r], 0.0, com, 0.1)


@pytest.mark.parametrize("backend,form", ALL_BACKENDS)
def test_frictionless_two_palms_hold_iff_normals_and_vertical_concurrent(backend, form):
    concurrent = fm.equilibrium(two_palm_vertex_contacts(0.0), backend, form)
    # two frictionless contacts span only 2 of 3 wrench dimensions: the equilibrium exists but is
    # never robust, so the honest status is "uncertain" with checked forces, never "infeasible"
    assert concurrent.status == "uncertain"
    assert concurrent.value == pytest.approx(0.0, abs=1e-7)
    assert fm.check_forces(two_palm_vertex_contacts(0.0),
                           np.asarray(concurrent.certificate.forces)).ok
    for shift in (1e-3, -1e-3):
        off = fm.equilibrium(two_palm_vertex_contacts(shift), backend, form)
        assert off.status == "infeasible" and off.certificate.kind == "farkas" and off.certificate_ok


FIXED = [random_formation(np.random.default_rng(seed)) for seed in range(24)]


def test_backends_agree_on_a_fixed_instance_set():
    decided = 0
    for formation in FIXED:
        results = {b: fm.equilibrium(formation, *b) for b in ALL_BACKENDS}
        labels = {r.status for r in results.values()} - {"uncertain"}
        assert len(labels) <= 1, {b: r.status for b, r in results.items()}
        margins = [r.value for b, r in results.items() if b[0] != "cvxpy:SCS"]
        assert max(margins) - min(margins) < 1e-6
        decided += all(r.status != "uncertain" for r in results.values())
        assert all(r.certificate_ok for r in results.values() if r.status != "uncertain")
    assert decided >= 18


def test_batch_closed_form_matches_single_instances():
    formations = [f for f in FIXED if f.k == 3]
    points = np.array([f.points for f in formations])
    normals = np.array([f.normals for f in formations])
    status, margin = fm.equilibrium_batch(points, normals, np.array([f.mu[0] for f in formations]),
                                          np.array([f.center_of_mass for f in formations]), 0.1)
    single = [fm.equilibrium(f) for f in formations]
    assert status.tolist() == [r.status for r in single]
    assert np.allclose(margin, [r.value for r in single], atol=1e-7)


def test_certificates_are_checked_and_tampering_is_rejected():
    held, fallen = incline(20, 0.5), incline(20, 0.3)
    ok = fm.equilibrium(held)
    forces = np.asarray(ok.certificate.forces)
    assert fm.check_forces(held, forces).ok
    tampered = forces.copy()
    tampered[0, 0] += 0.01 * held.force_unit                 # unbalances the x-force by 1 % W
    assert not fm.check_forces(held, tampered).ok
    squeeze = np.array([[1.0, 0.0], [-1.0, 0.0]]) * forces[:, 1].max()   # internal, balanced
    assert fm.check_forces(held, forces + 1e-3 * squeeze).ok
    assert not fm.check_forces(held, forces + squeeze).ok   # ... but leaves a friction cone
    proof = fm.equilibrium(fallen)
    y = proof.certificate.wrench
    assert fm.check_farkas(fallen, y).ok and not fm.check_farkas(fallen, -y).ok
    assert not fm.check_farkas(held, y).ok                   # a feasible instance has no proof
    forged = fm.Certificate("forces", forces=forces)
    assert not fm.check_certificate(fallen, forged).ok       # mu = 0.3 cannot carry these forces


def test_force_closure_saturates_the_margin_at_one_weight():
    # two contacts squeezing along the line joining them, well inside both cones
    f = fm.ContactFormation([(-0.5, 0), (0.5, 0)], [(1, 0), (-1, 0)], 0.8, (0, 0), 1.0)
    for backend in ("clarabel", "closed_form"):
        r = fm.equilibrium_margin(f, backend)
        assert r.status == "feasible" and r.value == pytest.approx(1.0, abs=1e-6)


def test_reused_clarabel_solver_answers_like_a_fresh_one():
    for formation in FIXED:
        reused, fresh = fm.equilibrium(formation, "clarabel"), fm.equilibrium(formation, "clarabel-fresh")
        assert reused.status == fresh.status
        assert reused.value == fresh.value  # bit for bit: a refilled solver keeps nothing of earlier data
        assert fresh.solver_time is not None and reused.solver_time is None


def test_margin_batch_short_axis_helpers_are_numpys_reductions_bit_for_bit():
    from formulations.closed_form import _cross, _extremes, _pair_normals, _pairs, _squares
    rng = np.random.default_rng(11)
    v = rng.normal(size=(500, 28, 3)) * 10.0 ** rng.integers(-8, 8, size=(500, 28, 1))
    assert _squares(v).tobytes() == (v * v).sum(axis=2).tobytes()
    pool = v[:, :8]
    ia, ib = _pairs(8)
    ys, norms = _pair_normals(pool, ia, ib)
    crossed = _cross(pool[:, ia], pool[:, ib])
    assert ys.flags.c_contiguous and ys.tobytes() == crossed.tobytes()
    assert norms.tobytes() == np.sqrt((crossed * crossed).sum(axis=2)).tobytes()
    products = rng.normal(size=(500, 28, 6))
    products[0, 0, 3] = np.nan
    low, high = _extremes(products)
    assert np.array_equal(low, products.min(axis=2), equal_nan=True)
    assert np.array_equal(high, products.max(axis=2), equal_nan=True)
