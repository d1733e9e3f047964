"""Small property tests: backends never contradict each other, and certificates always check."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations as fm

coordinate = st.floats(-0.05, 0.05, allow_nan=False)
angle = st.floats(0, 2 * np.pi, allow_nan=False)


@st.composite
def formations(draw):
    k = draw(st.integers(1, 4))
    points = [(draw(coordinate), draw(coordinate)) for _ in range(k)]
    angles = [draw(angle) for _ in range(k)]
    mu = draw(st.sampled_from([0.0, 0.1, 0.4, 1.0]))
    com = (draw(coordinate), draw(coordinate))
    if max(np.hypot(px - com[0], py - com[1]) for px, py in points) < 1e-3:
        com = (com[0] + 0.01, com[1])
    return fm.ContactFormation(points, np.c_[np.cos(angles), np.sin(angles)], mu, com, 0.1)


@settings(max_examples=40, deadline=None)
@given(formations())
def test_clarabel_and_closed_form_never_contradict_and_certificates_check(formation):
    closed = fm.equilibrium(formation, "closed_form")
    solver = fm.equilibrium(formation, "clarabel")
    assert {closed.status, solver.status} != {"feasible", "infeasible"}
    for r in (closed, solver):
        if r.status != "uncertain":
            assert r.certificate_ok and fm.check_certificate(formation, r.certificate).ok


@settings(max_examples=25, deadline=None)
@given(formations())
def test_equilibrium_holds_exactly_above_the_minimum_friction(formation):
    mu_min = fm.min_friction(formation, "closed_form")
    if mu_min.status == "feasible" and 1e-3 < mu_min.value < 100:
        above = fm.equilibrium(formation, "closed_form", mu=mu_min.value * 1.01)
        below = fm.equilibrium(formation, "closed_form", mu=mu_min.value * 0.99)
        assert above.status != "infeasible" and below.status != "feasible"
