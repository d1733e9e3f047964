"""The graph's batched and memoised paths give what one call at a time gives, to the bit.

transition_graph prepares each state's transitions together (palmopt.graph._prepare: the end
formations and their minimum friction's closed-form parts, the release bisections or the impact
descents side by side, handed to each certification as its certify.Prepared) and the
certifications reuse what they share (curves, descents, walks); min_friction's root search
brackets the solver's root around the closed form's first. Each of these must leave every number
as it was: checked here against the same computations done one by one, with the memos off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import formulations as fm
import formulations.friction as friction
import formulations.impact as formulations_impact
import palmopt.certify as certify
import palmopt.graph as graph
import palmopt.impact as impact
from formulations.closed_form import candidate_mus
from formulations.equilibrium import equilibrium_margin, margin_value
from palmopt.device import Device
from palmopt.formation import flush_formation
from palmopt.parts import default_part
from palmopt.regions import regions

HOUSE = default_part()
DEVICE = Device()
MEMOS = [impact._RELEASES, certify._WALKS, certify._END_FORMATIONS, friction._PREPARED]


@pytest.fixture(scope="module")
def house_map():
    return regions(HOUSE, DEVICE)


def _clear_memos() -> None:
    for table in (impact._RELEASES, certify._WALKS, certify._END_FORMATIONS, friction._PREPARED, impact._CACHE):
        table.clear()


def _graph_dump(g) -> dict:
    return {(u, v): (d["usable"], d["reason"], d.get("certificate")) for u, v, d in g.edges(data=True)}


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_the_prepared_memoised_graph_is_the_one_at_a_time_graph(house_map, monkeypatch, mu):
    _clear_memos()
    prepared = _graph_dump(graph.transition_graph(HOUSE, DEVICE, mu, house_map, calibration_deg=1.0))
    for memo in MEMOS:                        # nothing kept: every call computes its own answer
        monkeypatch.setattr(memo, "size", 0)
    monkeypatch.setattr(graph, "_prepare", lambda part, device, mu, label, motions: [certify.Prepared()] * len(motions))
    _clear_memos()
    alone = _graph_dump(graph.transition_graph(HOUSE, DEVICE, mu, house_map, calibration_deg=1.0))
    assert prepared == alone                  # == on floats: bit for bit
    assert sum(usable for usable, _, _ in alone.values()) > 0
    assert any(cert and cert["friction_margin"] is not None for _, _, cert in alone.values())


def _house_motions(house_map, mu: float) -> dict[str, list]:
    """(crossing, end) per label: the graph's probes and release ends."""
    out: dict[str, list] = {}
    for label, region in house_map.items():
        probes = []
        for piece in region.pieces:
            if piece.kind == "transition":
                probe = graph._probe(region, piece, 2.0)
                if probe is not None:
                    probes.append(probe)
        ends = graph._release_points(HOUSE, DEVICE, mu, label, probes, 2.0)
        out[label] = [(np.asarray(p[0]), np.asarray(e)) for p, e in zip(probes, ends) if e is not None]
    return out


def test_release_points_side_by_side_are_each_bisection_of_its_own(house_map):
    checked = 0
    for label, motions in _house_motions(house_map, 0.0).items():
        pairs = [((float(x[0]), float(x[1])), (float(b[0]), float(b[1]))) for x, b in motions]
        together = impact.release_points(HOUSE, DEVICE, label, pairs)
        alone = [impact.release_point(HOUSE, DEVICE, label, *p) for p in pairs]
        assert together == alone, label
        checked += sum(q is not None for q in alone)
    assert checked > 10


def test_release_brackets_side_by_side_are_each_bisection_of_its_own(house_map):
    checked = 0
    for label, motions in _house_motions(house_map, 0.3).items():
        if not motions:
            continue
        together = certify.release_brackets(HOUSE, label, motions, 0.3)
        for (x, b), brackets in zip(motions, together):
            assert brackets == certify.release_brackets(HOUSE, label, [(x, b)], 0.3)[0]
            assert len(brackets) == certify.BISECTION_STEPS + 1
            lo, hi = brackets[-1]
            assert hi - lo == 2.0 ** -certify.BISECTION_STEPS   # a real bisection, 30 halvings
            checked += 1
    assert checked > 10


@pytest.fixture(scope="module")
def formations(house_map) -> list:
    """The house's end formations of the graph's transitions (beyond their release: mu_min > 0
    mostly) and formations at random configurations (held without friction, or not at all)."""
    out = []
    for mu in (0.0, 0.3):
        for label, motions in _house_motions(house_map, mu).items():
            palm, edge = certify._palm_edge(label)
            out += [flush_formation(HOUSE, DEVICE.configuration(*b), palm, edge).contact_formation(HOUSE, mu) for _, b in motions]
    rng = np.random.default_rng(3)
    for _ in range(30):
        i = int(rng.integers(len(HOUSE.hull_edges())))
        q = rng.uniform(5.0, 85.0, 2)
        if q.sum() < 175.0:
            out.append(flush_formation(HOUSE, DEVICE.configuration(*q), "L" if rng.random() < 0.5 else "R",
                                       HOUSE.hull_edges()[i]).contact_formation(HOUSE, 0.3))
    return out


def test_prepared_min_friction_is_the_unprepared_one_and_its_roots_are_each_formations(formations, monkeypatch):
    friction._PREPARED.clear()
    batch = friction._closed_form_parts(formations)
    for f, (roots, _) in zip(formations, batch):
        single = candidate_mus(f.normals[None], f.arms[None], f.load_scaled[None])
        assert np.array_equal(roots, single)          # row by row: the same roots as alone
    monkeypatch.setattr(friction._PREPARED, "size", 0)
    alone = [fm.min_friction(f) for f in formations]
    monkeypatch.setattr(friction._PREPARED, "size", 256)
    friction.prepare_min_friction(formations)
    prepared = [fm.min_friction(f) for f in formations]
    assert [(r.status, r.value, r.message) for r in prepared] == [(r.status, r.value, r.message) for r in alone]
    assert sum(r.status == "feasible" and r.value > 0 for r in alone) > 20


def test_the_narrow_bracket_finds_the_root_the_wide_search_finds(formations, monkeypatch):
    friction._PREPARED.clear()
    narrow = [fm.min_friction(f) for f in formations]
    monkeypatch.setattr(friction, "_narrow_bracket", lambda guess, margin: None)   # [0, 1], tenfold
    wide = [fm.min_friction(f) for f in formations]
    same = [(a.status, a.value, a.message) == (b.status, b.value, b.message) for a, b in zip(narrow, wide)]
    assert all(same), [(a.value, b.value) for a, b, s in zip(narrow, wide, same) if not s]
    polished = [r for r in narrow if r.message == "polished onto the facet root"]
    assert len(polished) > 20
    for r in polished:                                # the root: held just above, not just below
        assert r.certificate_ok and r.certificate.mu_low < r.value < r.certificate.mu_high


def test_margin_value_is_the_margin_of_the_full_solve(formations):
    for f in formations[::3]:
        for mu in (0.0, 0.1, 0.3, 1.0, 10.0):
            full = equilibrium_margin(f, mu=mu).value
            value = margin_value(f, mu=mu)
            assert value == full or (math.isnan(value) and math.isnan(full))


def test_the_frictionless_impact_fast_path_is_the_general_one():
    rng = np.random.default_rng(2)
    mass = fm.planar_mass_matrix(0.05, 2e-6)
    impacts = 0
    for _ in range(40):
        rows = rng.normal(size=(3, 3))
        v = -rows[0] * rng.uniform(0.1, 2.0) + 0.05 * rng.normal(size=3)
        fast = fm.inelastic_impact(mass, rows, v)
        general = fm.inelastic_impact(mass.tolist(), rows.tolist(), v.tolist(), mu=np.zeros(3))
        assert fast.status == general.status and fast.message == general.message
        for a, b in ((fast.velocity, general.velocity), (fast.normal_impulses, general.normal_impulses),
                     (fast.normal_velocities, general.normal_velocities)):
            assert np.array_equal(a, b)
        assert (fast.kinetic_energy_before, fast.kinetic_energy_after) == (general.kinetic_energy_before, general.kinetic_energy_after)
        assert fm.check_impact(mass, rows, v, fast).ok == fast.certificate_ok
        impacts += fast.iterations > 0
    assert impacts > 20


def test_impacts_side_by_side_are_each_impact_of_its_own():
    rng = np.random.default_rng(4)
    mass = fm.planar_mass_matrix(0.05, 2e-6)
    rows, velocities = [], []
    for n in range(60):
        k = 1 + n % 4                                  # one to four contacts, mixed in one batch
        r = rng.normal(size=(k, 3))
        rows.append(r)
        # mostly approaching the first contact; every seventh leaves it (no impact)
        velocities.append(-r[0] * rng.uniform(0.1, 2.0) + 0.05 * rng.normal(size=3) if n % 7 else 2.0 * r[0])
    together = formulations_impact.inelastic_impacts(mass, rows, velocities)
    alone = [fm.inelastic_impact(mass, r, v) for r, v in zip(rows, velocities)]
    for a, b in zip(together, alone):
        assert (a.status, a.message, a.certificate_ok, a.iterations) == (b.status, b.message, b.certificate_ok, b.iterations)
        assert (a.kinetic_energy_before, a.kinetic_energy_after) == (b.kinetic_energy_before, b.kinetic_energy_after)
        for x, y in ((a.velocity, b.velocity), (a.normal_impulses, b.normal_impulses), (a.normal_velocities, b.normal_velocities)):
            assert np.array_equal(x, y)
    assert sum(r.iterations > 0 for r in alone) > 30 and any(r.iterations == 0 for r in alone)   # impacts, and none
    assert all(r.kinetic_energy_after <= r.kinetic_energy_before * (1 + 1e-12) for r in alone)


def test_descents_side_by_side_are_each_descent_of_its_own(house_map):
    releases = []
    for label, motions in _house_motions(house_map, 0.0).items():
        for x, b in motions:
            q = impact.release_point(HOUSE, DEVICE, label, (float(x[0]), float(x[1])), (float(b[0]), float(b[1])))
            if q is not None:
                releases.append((DEVICE.configuration(*q), label))
    impact._CACHE.clear()
    alone = [impact._descent(HOUSE, DEVICE, *r) for r in releases]
    impact._CACHE.clear()
    together = impact.impact_descents(HOUSE, DEVICE, releases)
    assert together == alone                                     # every event, energy and label
    assert sum(d is not None and len(d.events) >= 2 for d in alone) > 10
    assert all(d is None or d.kinetic_energy_j <= d.released_energy_j * (1 + 1e-12) for d in alone)  # impacts dissipate


def test_a_probes_steps_are_those_device_contains_accepts_one_by_one():
    # _release_points takes a probe's steps up to the first outside the device (_probe_steps, from
    # Device.accepts on all of them at once): the same points, to the bit, as stepping with Device.contains
    rng = np.random.default_rng(9)
    device, step = Device(left_limits_deg=(5.0, 85.0)), 2.0
    for _ in range(300):
        at, normal = tuple(rng.uniform(0.0, 90.0, 2)), rng.normal(size=2)
        normal /= np.hypot(*normal)
        one_by_one = []
        for k in range(1, int(60 / step) + 1):
            q = np.asarray(at) + k * step * normal
            if not device.contains(float(q[0]), float(q[1])):
                break
            one_by_one.append(q)
        together = graph._probe_steps(device, at, normal, step)
        assert len(together) == len(one_by_one) and all(a.tobytes() == b.tobytes() for a, b in zip(together, one_by_one))
