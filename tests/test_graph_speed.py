"""The fast paths of the transition graph's labelling against the constructions they replace:
the flush formation built directly against the one read off the whole potential curve, the
vectorised closed-form formations against the single ones, the closed-form bisection (with
clarabel's final word) against the all-clarabel bisection, and the screened release-point scan
against the all-clarabel scan."""

from __future__ import annotations

import math

import numpy as np
import pytest

import formulations as fm
import palmopt.certify as certify
from palmopt.certify import formation_held, held_margins, release_fraction
from palmopt.device import Configuration, Device
from palmopt.errors import MechanicsError
from palmopt.formation import _near_other_breakpoint, flush_formation, flush_formation_arrays
from palmopt.graph import _release_point
from palmopt.part import Part
from palmopt.parts import default_part
from palmopt.geometry import rotation
from palmopt.potential import PotentialCurve, wedged_position

DEVICE = Device()
HOUSE = default_part()


def _thirty_gon() -> Part:
    """benchmarks/pipeline.py's polygon_30(): 30 jittered points on an ellipse, off-centre mass."""
    rng = np.random.default_rng(30)
    angles = np.linspace(0, 2 * math.pi, 30, endpoint=False) + rng.uniform(-0.04, 0.04, 30)
    return Part.from_vertices(np.stack([0.02 * np.cos(angles), 0.014 * np.sin(angles)], 1),
                              center_of_mass=[0.002, -0.001], name="30-gon")


THIRTY = _thirty_gon()
SQUARE = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]], name="square")


def _from_curve(part: Part, config, palm: str, edge: tuple[int, int]):
    """The flush formation read off the whole potential curve (the construction flush_formation replaced)."""
    curve = PotentialCurve(part, config)
    theta = next(b.theta for b in curve.breakpoints if b.edge_on(palm) == edge)
    other = "R" if palm == "L" else "L"
    contacts = sorted([(palm, edge[0]), (palm, edge[1]), (other, curve.support_vertex(other, theta))])
    t = wedged_position(part, config, theta)
    points = np.array([t + rotation(theta) @ part.vertices[k] for _, k in contacts])
    normals = np.array([config.palm_normal(p) for p, _ in contacts])
    return theta, tuple(f"{p}:{k}" for p, k in contacts), points, normals, t + rotation(theta) @ part.center_of_mass


@pytest.mark.parametrize("part", [HOUSE, THIRTY], ids=["house", "30-gon"])
@pytest.mark.parametrize("q", [(45.0, 45.0), (30.0, 50.0), (72.5, 12.25), (5.0, 88.0)])
def test_the_direct_flush_formation_is_the_curve_built_one(part, q):
    config = DEVICE.configuration(*q)
    for palm in "LR":
        for edge in part.hull_edges():
            f = flush_formation(part, config, palm, edge)
            theta, labels, points, normals, com = _from_curve(part, config, palm, edge)
            assert f.labels == labels
            assert abs(f.theta - theta) <= 1e-12
            assert np.abs(f.points - points).max() <= 1e-12 and np.abs(f.com - com).max() <= 1e-12
            assert np.abs(f.normals - normals).max() <= 1e-15


def test_at_a_double_flush_the_curves_merged_orientation_is_used():
    # the square in a 90-degree V: an edge flush on each palm at once (one merged breakpoint)
    config = DEVICE.configuration(45.0, 45.0)
    for palm in "LR":
        for edge in SQUARE.hull_edges():
            f = flush_formation(SQUARE, config, palm, edge)
            theta, labels, points, _, com = _from_curve(SQUARE, config, palm, edge)
            assert f.theta == theta and f.labels == labels
            assert np.abs(f.points - points).max() <= 1e-15 and np.abs(f.com - com).max() <= 1e-15
    # it is a double flush (the guard sends it through the curve), and the vertex on the right palm is an
    # end of the edge flush there (1-2: a tie, resolved as on the curve)
    f = flush_formation(SQUARE, config, "L", (0, 1))
    assert _near_other_breakpoint(SQUARE, config, "L", f.theta)
    tilted = DEVICE.configuration(40.0, 45.0)
    assert not _near_other_breakpoint(SQUARE, tilted, "L", flush_formation(SQUARE, tilted, "L", (0, 1)).theta)
    assert f.labels[:2] == ("L:0", "L:1") and f.labels[2] in ("R:1", "R:2")


@pytest.mark.parametrize("q", [(30.0, 50.0), (80.0, 35.0), (20.0, 20.0)])
def test_the_flush_formation_touches_both_palms_with_the_part_inside_the_v(q):
    config = DEVICE.configuration(*q)
    for palm in "LR":
        for edge in THIRTY.hull_edges():
            f = flush_formation(THIRTY, config, palm, edge)
            world = (THIRTY.hull_points - THIRTY.center_of_mass) @ rotation(f.theta).T + f.com
            for p in "LR":
                heights = world @ config.palm_normal(p)      # palms pass through the hinge
                assert heights.min() == pytest.approx(0.0, abs=1e-15)
                assert heights.min() >= -1e-15
            for label, point, normal in zip(f.labels, f.points, f.normals):
                assert point @ normal == pytest.approx(0.0, abs=1e-15)                      # on its palm
                assert np.allclose(normal, config.palm_normal(label[0]), atol=0)
            # the flush edge is parallel to its palm: both ends at height 0 above it
            on_palm = [pt for lab, pt in zip(f.labels, f.points) if lab[0] == palm]
            assert len(on_palm) == 2 and np.hypot(*(on_palm[0] - on_palm[1])) == pytest.approx(
                np.hypot(*(THIRTY.vertices[edge[0]] - THIRTY.vertices[edge[1]])), rel=1e-12)


def test_a_bad_edge_or_opening_is_refused_with_the_value():
    with pytest.raises(MechanicsError, match=r"L:2-1 is not a hull edge of house"):
        flush_formation(HOUSE, DEVICE.configuration(30, 50), "L", (2, 1))
    with pytest.raises(MechanicsError, match=r"L:0-2 is not a hull edge"):
        flush_formation_arrays(HOUSE, np.array([[30.0, 50.0]]), "L", (0, 2))
    closed = Configuration(math.radians(90.0), math.radians(90.0))  # not built by Device: an opening of 0
    with pytest.raises(MechanicsError, match=r"opening must be in \(0, 180\) deg, got 0"):
        flush_formation(HOUSE, closed, "L", (0, 1))


def test_the_vectorised_formations_are_the_single_ones():
    rng = np.random.default_rng(4)
    # random configurations, and right angles where the house and the square rest with a tie on the other palm
    qs = np.vstack([rng.uniform(1.0, 89.0, (40, 2)), [[20.0, 70.0], [45.0, 45.0], [70.0, 20.0], [30.0, 60.0]]])
    for part, edges in ((THIRTY, THIRTY.hull_edges()[::7]), (HOUSE, HOUSE.hull_edges()), (SQUARE, SQUARE.hull_edges())):
        for palm in "LR":
            for edge in edges:
                points, normals, com = flush_formation_arrays(part, qs, palm, edge)
                for n, q in enumerate(qs):
                    f = flush_formation(part, DEVICE.configuration(*q), palm, edge)
                    other = next(i for i, lab in enumerate(f.labels) if lab[0] != palm)
                    order = [f.labels.index(f"{palm}:{edge[0]}"), f.labels.index(f"{palm}:{edge[1]}"), other]
                    assert np.abs(points[n] - f.points[order]).max() <= 1e-14, (part.name, palm, edge, q)
                    assert np.abs(normals[n] - f.normals[order]).max() <= 1e-15
                    assert np.abs(com[n] - f.com).max() <= 1e-14


def test_the_closed_form_margins_are_clarabels():
    qs = np.array([[30.0, 50.0], [60.0, 40.0], [70.0, 40.0], [80.0, 40.0], [45.0, 45.0], [20.0, 70.0]])
    for label in ("L:1-2", "R:3-4", "L:0-1"):
        status, margin = held_margins(HOUSE, label, qs, 0.3)
        for q, s, m in zip(qs, status, margin):
            palm, edge = label[0], tuple(int(v) for v in label[2:].split("-"))
            formation = flush_formation(HOUSE, DEVICE.configuration(*q), palm, edge).contact_formation(HOUSE, 0.3)
            solved = fm.equilibrium_margin(formation)
            assert m == pytest.approx(solved.value, abs=1e-7), (label, q)
            assert s == formation_held(HOUSE, DEVICE, label, q, 0.3).status
    assert {"feasible", "infeasible"} <= set(held_margins(HOUSE, "L:1-2", qs, 0.3)[0])


def _clarabel_bisection(part, label, x, b, mu):
    lo, hi = 0.0, 1.0
    for _ in range(certify.BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if formation_held(part, DEVICE, label, x + mid * (b - x), mu).status == "feasible":
            lo = mid
        else:
            hi = mid
    return hi


# crossings of the graph's probes (x) and the ends beyond them (b), from the house's and the 30-gon's graphs
CASES = [(HOUSE, "L:1-2", (64.586, 44.625), (76.826, 51.42), 0.3), (HOUSE, "L:0-1", (72.766, 72.138), (50.258, 36.678), 0.3),
         (HOUSE, "L:2-3", (50.411, 40.91), (47.957, 37.752), 0.3), (THIRTY, "L:15-16", (62.864, 54.225), (42.019, 24.874), 0.3),
         (THIRTY, "L:15-16", (44.831, 77.896), (22.09, 35.625), 0.2)]


@pytest.mark.parametrize("part,label,x,b,mu", CASES)
def test_the_release_fraction_is_the_clarabel_bisections(part, label, x, b, mu):
    x, b = np.array(x), np.array(b)
    assert formation_held(part, DEVICE, label, b, mu).status == "infeasible"
    h = release_fraction(part, DEVICE, label, x, b, mu)
    assert 0.0 < h < 1.0
    # clarabel's word at the bracket: not held at h, held one bisection step before it
    assert formation_held(part, DEVICE, label, x + h * (b - x), mu).status != "feasible"
    assert formation_held(part, DEVICE, label, x + (h - 2.0 ** -certify.BISECTION_STEPS) * (b - x), mu).status == "feasible"
    assert abs(h - _clarabel_bisection(part, label, x, b, mu)) <= 1e-7
    # the least friction that holds the formation (min_friction, another program) says the same: above mu
    # at h (or no friction at all: the support vertex may change there), at most mu just before it
    palm, edge = label[0], tuple(int(v) for v in label[2:].split("-"))
    results = [fm.min_friction(flush_formation(part, DEVICE.configuration(*(x + t * (b - x))), palm, edge)
                               .contact_formation(part, mu)) for t in (h, h - 2.0 ** -certify.BISECTION_STEPS)]
    least = [r.value for r in results]
    assert least[0] >= mu - 1e-5, (results[0].status, least[0])
    assert least[1] <= mu + 1e-5, (results[1].status, least[1])  # the decision band: 1e-6 weights


def test_when_the_closed_form_is_wrong_clarabel_redoes_the_bisection(monkeypatch):
    x, b = np.array([60.0, 40.0]), np.array([80.0, 40.0])
    expected = _clarabel_bisection(HOUSE, "L:1-2", x, b, 0.3)

    def lying(part, label, qs, mu):  # says "not held" everywhere
        n = len(np.asarray(qs).reshape(-1, 2))
        return np.full(n, "infeasible"), np.full(n, -1.0)

    monkeypatch.setattr(certify, "held_margins", lying)
    assert abs(release_fraction(HOUSE, DEVICE, "L:1-2", x, b, 0.3) - expected) <= 1e-7


def _clarabel_scan(part, mu, label, at, normal, step):
    for k in range(1, int(60 / step) + 1):
        q = np.asarray(at) + k * step * normal
        if not DEVICE.contains(float(q[0]), float(q[1])):
            return None
        if formation_held(part, DEVICE, label, q, mu).status == "infeasible":
            q = q + step * normal
            return (float(q[0]), float(q[1])) if DEVICE.contains(float(q[0]), float(q[1])) else None
    return None


@pytest.mark.parametrize("label,at,direction", [("L:1-2", (60.0, 40.0), (1.0, 0.0)), ("R:3-4", (40.0, 50.0), (-0.2, 1.0)),
                                                ("L:0-1", (45.0, 45.0), (1.0, 1.0)), ("R:0-1", (30.0, 60.0), (-1.0, 0.0))])
@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_the_screened_release_point_is_the_clarabel_scans(label, at, direction, mu):
    normal = np.asarray(direction) / np.hypot(*direction)
    assert _release_point(HOUSE, DEVICE, mu, label, at, normal, 2.0) == _clarabel_scan(HOUSE, mu, label, at, normal, 2.0)
