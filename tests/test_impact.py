"""palmopt.impact: the descent with inelastic impacts, and the certificate's impact energy margin."""

import math

import numpy as np
import pytest

import formulations as fm
from palmopt import certify
from palmopt.certify import certify_transition
from palmopt.continuation import descend
from palmopt.device import Device
from palmopt.errors import MechanicsError
from palmopt.impact import _tangent, _touching, impact_descent, release_point, transition_impact
from palmopt.parts import default_part
from palmopt.potential import GRAVITY, PotentialCurve
from palmopt.states import find_state

HOUSE = default_part()
DEVICE = Device()
# house transitions re-enacted in benchmarks/results/mech_vs_sim.csv (crossing, end of the motion)
SWITCH = ("L:2-3", (15.944, 20.925), (14.591, 17.16))        # one contact switch, then the landing
OVERSHOOTS = ("L:1-2", (64.586, 44.625), (68.083, 46.566))   # the simulator saw it overshoot at mu = 0
MIRRORED = (("L:0-1", (38.29, 25.834), (42.29, 25.834)), ("R:0-1", (25.834, 38.29), (25.834, 42.29)))


def test_the_tangent_keeps_both_support_vertices_on_their_palms_and_is_the_pose_derivative():
    curve = PotentialCurve(HOUSE, DEVICE.configuration(30.0, 50.0))
    for piece in curve.pieces:
        theta = piece.start + 0.37 * piece.length
        tangent = _tangent(HOUSE, curve.config, piece, theta)
        eps = 1e-7
        (_, ahead), (_, behind) = curve.pose(theta + eps), curve.pose(theta - eps)
        assert np.allclose(tangent[:2], (ahead - behind) / (2 * eps), atol=1e-7)
        # the support vertices' normal velocities along the tangent vanish
        t, com = curve.pose(theta)
        c, s = math.cos(theta), math.sin(theta)
        points = [t + np.array([[c, -s], [s, c]]) @ HOUSE.vertices[v] for v in piece.support]
        normals = [curve.config.palm_normal("L"), curve.config.palm_normal("R")]
        rows, _ = fm.planar_rows(points, normals, com)
        assert np.allclose(rows @ tangent, 0.0, atol=1e-12)


def test_the_descent_carries_the_released_energy_and_every_impact_takes_some_away():
    label, x, b = SWITCH
    d = transition_impact(HOUSE, DEVICE, label, x, b)
    q = release_point(HOUSE, DEVICE, label, x, b)
    curve = PotentialCurve(HOUSE, DEVICE.configuration(*q))
    target, _, _ = descend(curve, DEVICE, next(bp.theta for bp in curve.breakpoints if bp.edge_on("L") == (2, 3)))
    assert d.landing == target.label == "L:1-2"
    down = [e for e in d.events if e.kind != "climb"]
    assert [e.kind for e in down] == ["switch", "landing"]
    weight = HOUSE.mass * GRAVITY
    # energy bookkeeping: what reaches the first impact is U(release) - U(there); then it adds up
    theta0 = next(bp.theta for bp in curve.breakpoints if bp.edge_on("L") == (2, 3))
    first = math.radians(down[0].theta_deg)
    assert down[0].kinetic_energy_before_j == pytest.approx(weight * (curve.height(theta0) - curve.height(first)), rel=1e-9)
    gained = weight * (curve.height(first) - curve.height(target.theta))
    assert down[1].kinetic_energy_before_j == pytest.approx(down[0].kinetic_energy_after_j + gained, rel=1e-9)
    assert d.released_energy_j == pytest.approx(weight * curve.height(theta0) - target.potential, rel=1e-12)
    for e in down:
        assert 0.0 < e.kinetic_energy_after_j < e.kinetic_energy_before_j
    assert d.kinetic_energy_j == down[-1].kinetic_energy_after_j
    # the impact margin is never below the dissipation-free one, and counting the climb only helps
    assert d.impact_energy_margin_j > d.barrier_j - d.released_energy_j
    assert d.climb_energy_margin_j >= d.impact_energy_margin_j
    assert d.impact_energy_margin_j == pytest.approx(d.barrier_j - d.kinetic_energy_j)


def test_a_transition_the_simulator_saw_overshoot_has_a_negative_margin_and_names_the_state_beyond():
    d = transition_impact(HOUSE, DEVICE, *OVERSHOOTS)
    assert d.landing == "R:3-4" and d.impact_energy_margin_j < 0 and d.beyond == "L:2-3"
    assert d.beyond != d.landing


def test_mirror_image_transitions_of_the_symmetric_house_have_equal_margins():
    a, b = (transition_impact(HOUSE, DEVICE, *m) for m in MIRRORED)
    assert (a.landing, b.landing) == ("R:1-2", "L:4-0")
    assert a.impact_energy_margin_j == pytest.approx(b.impact_energy_margin_j, rel=1e-6)
    assert a.kinetic_energy_j == pytest.approx(b.kinetic_energy_j, rel=1e-6)


def test_release_point_bisects_when_the_state_still_exists_just_past_the_crossing():
    label, x, b = SWITCH
    q = release_point(HOUSE, DEVICE, label, x, b)
    # move the crossing back 0.01 deg (the region map's tolerance): still there 1e-6 deg past it
    back = tuple(np.asarray(x) - 0.01 * (np.asarray(b) - np.asarray(x)) / np.hypot(*(np.asarray(b) - np.asarray(x))))
    early = release_point(HOUSE, DEVICE, label, back, b)
    assert np.allclose(early, q, atol=1e-5)

    def holds(p):
        return find_state(PotentialCurve(HOUSE, DEVICE.configuration(*p)), DEVICE, frozenset({label})) is not None
    assert not holds(early)
    before = np.asarray(early) - 3e-6 * (np.asarray(b) - np.asarray(x)) / np.hypot(*(np.asarray(b) - np.asarray(x)))
    assert holds(before)
    assert release_point(HOUSE, DEVICE, label, back, back) is None


def test_descents_are_cached_and_bad_labels_refused():
    q = DEVICE.configuration(*release_point(HOUSE, DEVICE, *SWITCH))
    assert impact_descent(HOUSE, DEVICE, q, "L:2-3") is impact_descent(HOUSE, DEVICE, q, "L:2-3")
    with pytest.raises(MechanicsError, match="'L:2-4' names no hull edge"):
        impact_descent(HOUSE, DEVICE, q, "L:2-4")


def test_touching_lists_every_vertex_on_a_palm_at_a_breakpoint():
    curve = PotentialCurve(HOUSE, DEVICE.configuration(30.0, 50.0))
    for k, bp in enumerate(curve.breakpoints):
        points, normals, formation = _touching(curve, k)
        assert len(points) == 2 + len(bp.edges)
        for p, n in zip(points, normals):
            assert abs(float(n @ p)) < 1e-12          # on the palm line through the hinge
        assert all(f"{palm}:{e[0]}-{e[1]}" in formation for palm, e in bp.edges)


def test_the_certificate_carries_the_impact_margin_and_flags_with_the_threshold(monkeypatch):
    assert certify.ENFORCE_OVERSHOOT  # the planner refuses flagged transitions; here the flag is read with the rule off
    monkeypatch.setattr(certify, "ENFORCE_OVERSHOOT", False)
    cert = certify_transition(HOUSE, DEVICE, 0.0, *OVERSHOOTS[:1], "R:3-4", OVERSHOOTS[1], OVERSHOOTS[2])
    d = cert.to_dict()
    assert cert.certified and d["impact_energy_margin_j"] < 0 and d["overshoot_risk"]
    barrier = d["impact_energy_margin_j"] + d["impact_kinetic_energy_j"]
    assert d["overshoot_beyond"] == "L:2-3" and d["impact_kinetic_energy_j"] > barrier > 0
    safe = certify_transition(HOUSE, DEVICE, 0.0, SWITCH[0], "L:1-2", SWITCH[1], SWITCH[2])
    scale = HOUSE.mass * GRAVITY * HOUSE.diameter
    assert safe.impact_energy_margin_j > certify.OVERSHOOT_MARGIN_FRACTION * scale and not safe.overshoot_risk
    assert safe.energy_margin_j < 0                 # the old margin would have flagged it
    monkeypatch.setattr(certify, "ENFORCE_OVERSHOOT", True)
    refused = certify_transition(HOUSE, DEVICE, 0.0, *OVERSHOOTS[:1], "R:3-4", OVERSHOOTS[1], OVERSHOOTS[2])
    assert not refused.certified
    assert "may overshoot its landing state R:3-4" in refused.reason and "reaches L:2-3" in refused.reason
    assert certify_transition(HOUSE, DEVICE, 0.0, SWITCH[0], "L:1-2", SWITCH[1], SWITCH[2]).certified
