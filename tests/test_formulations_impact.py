"""Moreau's inelastic impact (formulations.impact) against closed forms and an independent solver."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import minimize

import formulations as fm


def rocking_block(b: float, h: float, omega: float = 2.0, m: float = 0.1):
    """A 2b x 2h uniform block rocking on corner A = (b, 0) whose other corner B = (-b, 0) lands on
    the floor y = 0: mass matrix, normal and tangent rows of (A, B) and the pre-impact velocity."""
    inertia = m * (b * b + h * h) / 3.0
    mass = fm.planar_mass_matrix(m, inertia)
    normal, tangent = fm.planar_rows([(b, 0.0), (-b, 0.0)], [(0.0, 1.0), (0.0, 1.0)], (0.0, h))
    v_minus = np.array([-h * omega, -b * omega, omega])   # rotation about A: v_com = omega x (c - A)
    return mass, normal, tangent, v_minus, inertia


@pytest.mark.parametrize("angle_deg", [-60.0, -30.0, 0.0, 15.0, 45.0])
@pytest.mark.parametrize("backend", ["clarabel", "kkt"])
def test_a_particle_hitting_a_wall_loses_its_normal_velocity(angle_deg, backend):
    n = np.array([math.sin(math.radians(35.0)), math.cos(math.radians(35.0))])   # the wall's inward normal
    t = np.array([-n[1], n[0]])
    a = math.radians(angle_deg)
    v_minus = 1.7 * (math.cos(a) * t) - 0.9 * n + 0.3 * math.sin(a) * t
    r = fm.inelastic_impact(2.5 * np.eye(2), [n], v_minus, backend=backend)
    expected = v_minus - (n @ v_minus) * n
    assert r.status == "feasible" and r.certificate_ok
    assert np.allclose(r.velocity, expected, atol=1e-12)
    assert r.normal_impulses[0] == pytest.approx(2.5 * 0.9, rel=1e-10)
    assert r.kinetic_energy_after == pytest.approx(0.5 * 2.5 * float(expected @ expected), rel=1e-10)
    assert r.dissipated == pytest.approx(0.5 * 2.5 * 0.81, rel=1e-10)


@pytest.mark.parametrize("h_over_b", [1.5, 2.0, 3.0, 5.0])
def test_rocking_block_landing_on_its_corner_follows_housner(h_over_b):
    # Housner (1963): with the landing corner sticking, omega+/omega- = 1 - 3/2 sin^2(alpha)
    b = 0.01
    h = h_over_b * b
    mass, normal, tangent, v_minus, _ = rocking_block(b, h)
    r = fm.inelastic_impact(mass, normal, v_minus, tangent, mu=5.0)
    alpha = math.atan(b / h)
    ratio = 1.0 - 1.5 * math.sin(alpha) ** 2
    assert r.status == "feasible" and r.certificate_ok
    assert r.velocity[2] / v_minus[2] == pytest.approx(ratio, rel=1e-8)
    # it now rotates about B: B at rest, A lifts off
    assert np.allclose(normal[1] @ r.velocity, 0.0, atol=1e-10) and np.allclose(tangent[1] @ r.velocity, 0.0, atol=1e-10)
    assert normal[0] @ r.velocity > 0 and r.normal_impulses[0] == pytest.approx(0.0, abs=1e-12)
    # kinetic energy ratio: (omega+/omega-)^2 for rotations about a corner with the same inertia
    assert r.ratio == pytest.approx(ratio ** 2, rel=1e-8)


@pytest.mark.parametrize("backend", ["clarabel", "kkt"])
def test_frictionless_rocking_block_matches_the_closed_form(backend):
    # no friction: horizontal momentum is kept and the vertical impulse P at B stops B's descent
    b, h, omega, m = 0.01, 0.03, 2.0, 0.1
    mass, normal, _, v_minus, inertia = rocking_block(b, h, omega, m)
    impulse = 2.0 * b * omega / (1.0 / m + b * b / inertia)
    expected = np.array([-h * omega, -b * omega + impulse / m, omega - b * impulse / inertia])
    r = fm.inelastic_impact(mass, normal, v_minus, backend=backend)
    assert r.status == "feasible" and r.certificate_ok
    assert np.allclose(r.velocity, expected, rtol=1e-10, atol=1e-14)
    assert r.normal_impulses.tolist() == pytest.approx([0.0, impulse], abs=1e-14)


def random_instances(count: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        a = rng.normal(size=(3, 3))
        mass = a @ a.T + 0.2 * np.eye(3)
        k = int(rng.integers(1, 5))
        rows = rng.normal(size=(k, 3))
        v = rng.normal(size=3)
        yield mass, rows, v


def test_clarabel_agrees_with_the_exact_kkt_solution_and_with_scipy():
    for mass, rows, v in random_instances(40):
        a = fm.inelastic_impact(mass, rows, v)
        b = fm.inelastic_impact(mass, rows, v, backend="kkt")
        assert a.status == b.status == "feasible"
        scale = math.sqrt(float(v @ mass @ v))
        assert np.linalg.norm(a.velocity - b.velocity) <= 1e-7 * scale
        assert a.kinetic_energy_after == pytest.approx(b.kinetic_energy_after, rel=1e-7, abs=1e-12 * scale ** 2)
    for mass, rows, v in list(random_instances(8, seed=11)):
        ref = minimize(lambda x: 0.5 * (x - v) @ mass @ (x - v), v, jac=lambda x: mass @ (x - v), method="SLSQP",
                       constraints=[{"type": "ineq", "fun": lambda x: rows @ x, "jac": lambda x: rows}],
                       options={"ftol": 1e-14, "maxiter": 500})
        r = fm.inelastic_impact(mass, rows, v)
        assert np.allclose(r.velocity, ref.x, atol=1e-5 * math.sqrt(float(v @ mass @ v)))


def test_friction_only_takes_more_energy_away():
    mass, normal, tangent, v_minus, _ = rocking_block(0.01, 0.03)
    kept = [fm.inelastic_impact(mass, normal, v_minus, tangent, mu=mu).kinetic_energy_after for mu in (0.0, 0.05, 0.1, 0.2, 0.4, 1.0)]
    assert all(later <= earlier + 1e-12 * kept[0] for earlier, later in zip(kept, kept[1:]))
    assert kept[-1] < kept[0]
    for mass, rows, v in random_instances(10, seed=5):
        tangents = np.random.default_rng(1).normal(size=rows.shape)
        free = fm.inelastic_impact(mass, rows, v)
        rough = fm.inelastic_impact(mass, rows, v, tangents, mu=0.5)
        assert rough.status == "feasible" and rough.certificate_ok
        assert rough.kinetic_energy_after <= free.kinetic_energy_after * (1 + 1e-6) + 1e-12


def test_the_law_is_positively_homogeneous_and_no_approach_is_no_impact():
    mass, normal, tangent, v_minus, _ = rocking_block(0.01, 0.02)
    r1 = fm.inelastic_impact(mass, normal, v_minus)
    r3 = fm.inelastic_impact(mass, normal, 3.0 * v_minus)
    assert np.allclose(r3.velocity, 3.0 * r1.velocity, rtol=1e-9, atol=1e-15) and r3.ratio == pytest.approx(r1.ratio, rel=1e-9)
    leaving = fm.inelastic_impact(mass, normal, -v_minus)          # B rises: nothing happens
    assert np.array_equal(leaving.velocity, -v_minus) and not leaving.normal_impulses.any()
    assert leaving.kinetic_energy_after == leaving.kinetic_energy_before and "no impact" in leaving.message


def test_the_certificate_check_rejects_tampered_answers():
    mass, normal, _, v_minus, _ = rocking_block(0.01, 0.03)
    r = fm.inelastic_impact(mass, normal, v_minus)
    assert fm.check_impact(mass, normal, v_minus, r).ok
    assert not fm.check_impact(mass, normal, v_minus, replace(r, velocity=r.velocity * 1.01)).ok     # momentum
    assert not fm.check_impact(mass, normal, v_minus, replace(r, velocity=v_minus)).ok               # B still approaching
    pulled = replace(r, normal_impulses=np.array([-1e-3, r.normal_impulses[1]]))
    assert not fm.check_impact(mass, normal, v_minus, pulled).ok                                     # a pulling impulse


def test_bad_input_is_refused_with_a_message_naming_it():
    eye = np.eye(2)
    with pytest.raises(fm.FormulationError, match="positive definite"):
        fm.inelastic_impact([[1.0, 0.0], [0.0, -1.0]], [[0.0, 1.0]], [0.0, -1.0])
    with pytest.raises(fm.FormulationError, match="symmetric"):
        fm.inelastic_impact([[1.0, 0.5], [0.0, 1.0]], [[0.0, 1.0]], [0.0, -1.0])
    with pytest.raises(fm.FormulationError, match=r"normal_rows must have shape \(\?, 2\)"):
        fm.inelastic_impact(eye, [[0.0, 1.0, 0.0]], [0.0, -1.0])
    with pytest.raises(fm.FormulationError, match="at least one contact"):
        fm.inelastic_impact(eye, np.zeros((0, 2)), [0.0, -1.0])
    with pytest.raises(fm.FormulationError, match=r"normal_rows\[0\] is zero"):
        fm.inelastic_impact(eye, [[0.0, 0.0]], [0.0, -1.0])
    with pytest.raises(fm.FormulationError, match="mu must be >= 0"):
        fm.inelastic_impact(eye, [[0.0, 1.0]], [0.0, -1.0], [[1.0, 0.0]], mu=-0.1)
    with pytest.raises(fm.FormulationError, match="needs tangent_rows"):
        fm.inelastic_impact(eye, [[0.0, 1.0]], [0.0, -1.0], mu=0.3)
    with pytest.raises(fm.FormulationError, match="frictionless only"):
        fm.inelastic_impact(eye, [[0.0, 1.0]], [0.0, -1.0], [[1.0, 0.0]], mu=0.3, backend="kkt")
    with pytest.raises(fm.FormulationError, match="impact backend must be one of"):
        fm.inelastic_impact(eye, [[0.0, 1.0]], [0.0, -1.0], backend="gurobi")
    with pytest.raises(fm.FormulationError, match="velocity must be finite"):
        fm.inelastic_impact(eye, [[0.0, 1.0]], [0.0, math.nan])
    with pytest.raises(fm.FormulationError, match="inertia must be a positive number"):
        fm.planar_mass_matrix(0.1, 0.0)
