"""The fast paths of follow() and descend() against the direct computations they replace.

* :func:`palmopt.states.probe_held` (plain-float decisions with rounding bounds) against
  ``find_state`` on the exact curve, including double flushes, degenerate curves and short palms;
* :func:`palmopt.states.probe_held_with` (a curve structure reused along a segment where
  :func:`palmopt.states.same_structure_between` proves it unchanged) against fresh probes and fresh
  structures at points in between;
* follow() against the direct algorithm it had before the speed work (written out below: a curve
  and ``find_state`` at every probe, every minimum built), bit for bit, cold and with the per-part
  memo warm, its results sharing no array;
* descend()'s shortcut (no contact can pass a palm end when ``diameter / sin(opening)`` is well
  below the palm length) against the full check along the way down.

benchmarks/follow_speed.py compares with the code before the change itself (a git worktree) on
thousands of the planner's calls and random ones.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from palmopt.continuation import BISECTION_TOLERANCE, SAME_MINIMUM_RAD, Continuation, Event, descend, follow
from palmopt.device import Configuration, Device
from palmopt.flush import flush_state_exists
from palmopt.part import Part
from palmopt.part_io import load_part
from palmopt.potential import TWO_PI, PotentialCurve, breakpoint_entries, part_geometry, wedged_hulls, wrap
from palmopt.states import (UNDECIDED, CurveStructure, find_state, is_kink_minimum, kink_state, minima, probe_held,
                            probe_held_with, same_structure_between, stable_states)

continuation = sys.modules["palmopt.continuation"]
DEVICE = Device()
SHORT = Device(palm_length=0.05)
SQUARE = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]], name="square")
HOUSE = load_part("examples/parts/house.json")
KITE = load_part("examples/parts/kite.json")
L_BRACKET = load_part("examples/parts/l-bracket.json")
PSEUDO = load_part("examples/parts/pseudotriangle.json")


def _labels(part: Part) -> list[str]:
    return [f"{p}:{i}-{j}" for i, j in part.hull_edges() for p in "LR"]


def _exact(part: Part, device: Device, config: Configuration, identities: frozenset[str]) -> frozenset[str] | None:
    m = find_state(PotentialCurve(part, config), device, identities)
    return m.identities if m is not None and m.on_palms else None


# probes ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("part", [HOUSE, KITE, L_BRACKET, SQUARE], ids=lambda p: p.name)
def test_probe_decides_what_find_state_finds(part):
    rng = np.random.default_rng(3)
    labels = _labels(part)
    configs = [tuple(rng.uniform(0.0, 90.0, 2)) for _ in range(300)]
    configs += [(45.0, 45.0), (45.0 + 1e-6, 45.0), (45.0, 45.0 - 1e-9), (30.0, 60.0), (60.0 + 1e-7, 30.0)]  # double flushes, short pieces
    decided = total = 0
    for a, b in configs:
        if a + b <= 0.0:
            continue
        config = Configuration(math.radians(a), math.radians(b))
        for device in (DEVICE, SHORT):
            for size in (1, 2):
                identities = frozenset(rng.choice(labels, size=size, replace=False).tolist())
                got = probe_held(part, device, config, identities)
                total += 1
                if got is not UNDECIDED:
                    decided += 1
                    assert got == _exact(part, device, config, identities), (part.name, a, b, identities)
    assert decided >= 0.95 * total


def test_probe_on_a_double_flush_gives_both_identities():
    config = DEVICE.configuration(45.0, 45.0)  # the square's four states are double flushes
    state = stable_states(SQUARE, DEVICE, config)[0]
    assert len(state.identities) == 2
    for label in state.identities:
        assert probe_held(SQUARE, DEVICE, config, frozenset({label})) == state.identities


def _at(a: Configuration, b: Configuration, s: float) -> Configuration:
    return Configuration(a.phi_left + s * (b.phi_left - a.phi_left), a.phi_right + s * (b.phi_right - a.phi_right))


def _vanishing_points(part: Part, paths) -> list[tuple[str, Configuration, Configuration, float]]:
    """(label, a, b, s*) where a state that follow() tracks from ``a`` first vanishes (a transition), s*
    found again by bisection on the exact curve."""
    out = []
    for a, b in paths:
        qa, qb = DEVICE.configuration(*a), DEVICE.configuration(*b)
        for state in stable_states(part, DEVICE, qa):
            run = follow(part, DEVICE, state.label, [qa, qb])
            if not run.events or run.events[0].kind != "transition":
                continue
            ids = run.events[0].before.identities
            lo, hi = 0.0, 1.0
            if _exact(part, DEVICE, qa, ids) is None or _exact(part, DEVICE, qb, ids) is not None:
                continue
            while hi - lo > 1e-13:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if _exact(part, DEVICE, _at(qa, qb, mid), ids) is not None else (lo, mid)
            out.append((state.label, qa, qb, hi))
    return out


def test_probe_near_a_vanishing_point_is_right_or_undecided():
    """Within 1e-13 of where a state vanishes the margins are rounding-sized: every decided answer
    still matches, and the undecided ones are confined to a few 1e-12 of the point."""
    checked = undecided = 0
    for part, paths in [(HOUSE, [((10.0, 30.0), (70.0, 30.0)), ((60.0, 60.0), (30.0, 40.0))]),
                        (KITE, [((10.0, 30.0), (70.0, 30.0)), ((30.0, 10.0), (60.0, 60.0))])]:
        for label, qa, qb, s_star in _vanishing_points(part, paths):
            for offset in np.concatenate([-np.logspace(-15, -3, 40), np.logspace(-15, -3, 40)]):
                config = _at(qa, qb, min(1.0, max(0.0, s_star + offset)))
                got = probe_held(part, DEVICE, config, frozenset({label}))
                if got is UNDECIDED:
                    undecided += 1
                    assert abs(offset) < 1e-9
                else:
                    assert got == _exact(part, DEVICE, config, frozenset({label}))
                checked += 1
    assert checked >= 400 and undecided < 0.2 * checked


def test_breakpoint_entries_are_the_curves_breakpoints():
    rng = np.random.default_rng(5)
    for part in (HOUSE, L_BRACKET, SQUARE):
        geo = part_geometry(part)
        for a, b in [(45.0, 45.0), (0.0, 30.0)] + [tuple(rng.uniform(0.0, 90.0, 2)) for _ in range(50)]:
            config = DEVICE.configuration(a, b)
            thetas, groups = breakpoint_entries(geo, config.phi_left, config.phi_right)
            curve = PotentialCurve(part, config)
            assert thetas == [bp.theta for bp in curve.breakpoints]
            assert [tuple(sorted(geo.entries[e][0] for e in g)) for g in groups] == [tuple(sorted(bp.edges)) for bp in curve.breakpoints]
            structure = CurveStructure(geo, config.phi_left, config.phi_right)
            if not structure.degenerate:
                assert structure.supports == [p.support for p in curve.pieces]


@pytest.mark.parametrize("part", [HOUSE, KITE, L_BRACKET], ids=lambda p: p.name)
def test_a_structure_proved_the_same_along_a_segment_is_the_structure_there(part):
    """Where same_structure_between accepts two ends of a short segment, every point between has
    the same breakpoint order and supports, and probe_held_with answers exactly as probe_held."""
    rng = np.random.default_rng(11)
    geo = part_geometry(part)
    labels = _labels(part)
    accepted = rejected = 0
    for _ in range(150):
        a = rng.uniform(1.0, 89.0, 2)
        b = np.clip(a + rng.normal(0.0, float(rng.choice([0.05, 0.3, 5.0])), 2), 0.0, 90.0)  # a step or more
        qa, qb = DEVICE.configuration(*a), DEVICE.configuration(*b)
        ends = [CurveStructure(geo, q.phi_left, q.phi_right) for q in (qa, qb)]
        if not same_structure_between(ends[0], ends[1], geo):
            rejected += 1
            continue
        accepted += 1
        for s in rng.uniform(0.0, 1.0, 8):
            config = Configuration(qa.phi_left + s * (qb.phi_left - qa.phi_left), qa.phi_right + s * (qb.phi_right - qa.phi_right))
            here = CurveStructure(geo, config.phi_left, config.phi_right)
            assert here.groups == ends[0].groups and here.supports == ends[0].supports and not here.degenerate
            identities = frozenset(rng.choice(labels, size=int(rng.integers(1, 3)), replace=False).tolist())
            assert probe_held_with(ends[0], part, DEVICE, config, identities) == probe_held(part, DEVICE, config, identities)
    assert accepted >= 50 and rejected >= 1


def test_a_breakpoint_crossing_between_the_ends_is_not_accepted():
    """Two ends either side of an exact double flush (the square at opening 90 deg): the order of
    the breakpoints differs, so the structure is not reused across."""
    geo = part_geometry(SQUARE)
    a, b = DEVICE.configuration(44.9, 45.0), DEVICE.configuration(45.1, 45.0)
    ends = [CurveStructure(geo, q.phi_left, q.phi_right) for q in (a, b)]
    assert ends[0].groups != ends[1].groups
    assert not same_structure_between(ends[0], ends[1], geo)


# follow against the direct algorithm -------------------------------------------------------------
def _direct_descend(curve, device, theta):
    tol = 1e-12 * curve.part.diameter
    left, right = curve.piece_at(theta, -1).slope(theta), curve.piece_at(theta, +1).slope(theta)
    if left > tol and right > tol:
        direction = -1
    elif left < -tol and right < -tol:
        direction = +1
    else:
        return None, "uncertain", f"no downhill direction at theta {math.degrees(theta):.6f} deg (slopes {left:.3g}, {right:.3g})"
    kinks = [k for k in range(len(curve.breakpoints)) if is_kink_minimum(*curve.slopes_at_breakpoint(k), curve.part.diameter)]
    if not kinks:
        return None, "uncertain", "no minimum of U to descend to"
    ahead = [(d, k) for d, k in ((wrap(direction * (curve.breakpoints[k].theta - theta)), k) for k in kinks) if d > SAME_MINIMUM_RAD]
    if not ahead:
        return None, "uncertain", "no minimum of U ahead in the downhill direction"
    distance, nearest = min(ahead)
    target = kink_state(curve, device, nearest)
    hulls = wedged_hulls(curve.part, curve.config, theta + direction * np.linspace(0.0, distance, 65))
    for palm in ("L", "R"):
        n, u = curve.config.palm_normal(palm), curve.config.palm_direction(palm)
        reach = (hulls @ u)[np.arange(len(hulls)), np.argmin(hulls @ n, axis=1)]
        if float(reach.max()) > device.palm_length:
            return None, "left the palms", f"a contact passes the end of palm {palm} while the part descends"
    if not target.on_palms:
        return None, "left the palms", f"the part would come to rest in {target.formation} with a contact beyond a palm end"
    return target, "transition", ""


def _direct_follow(part, device, start, path, step_deg=0.1):
    """follow() as it was before the speed work: a curve and find_state at every probe, the pose
    tracked by one identity (at a double flush: the start's label, else not the one that just
    ceased, the first in sorted order)."""
    first = [s for s in minima(PotentialCurve(part, path[0]), device) if s.on_palms]
    tracked = next(s for s in first if start in s.identities or start == s.formation)
    own = lambda ids, named=None, ceased=frozenset(): (  # noqa: E731
        ids if len(ids) == 1 else frozenset({named}) if named in ids else frozenset({min(ids - ceased or ids)}))
    identity = own(tracked.identities, start)
    result = Continuation(start=tracked)
    for a, b in zip(path[:-1], path[1:]):
        at = lambda s: Configuration(a.phi_left + s * (b.phi_left - a.phi_left), a.phi_right + s * (b.phi_right - a.phi_right))  # noqa: E731,B023
        holds = lambda s, t: (lambda m: m if m is not None and m.on_palms else None)(find_state(PotentialCurve(part, at(s)), device, t))  # noqa: E731,B023
        steps = max(1, math.ceil(max(abs(b.phi_left_deg - a.phi_left_deg), abs(b.phi_right_deg - a.phi_right_deg)) / step_deg))
        s_prev, k = 0.0, 1
        while k <= steps:
            if k < steps:
                ks = np.arange(k, steps + 1)
                phi_l = np.degrees(a.phi_left + ks / steps * (b.phi_left - a.phi_left))
                phi_r = np.degrees(a.phi_right + ks / steps * (b.phi_right - a.phi_right))
                ok = np.zeros(len(ks), dtype=bool)
                for one in identity:
                    palm, edge = one.split(":")
                    ok |= flush_state_exists(part, device, palm, tuple(int(x) for x in edge.split("-")), phi_l, phi_r)
                bad = np.flatnonzero(~ok)
                skip_to = int(ks[bad[0]]) if len(bad) else steps
                if skip_to > k:
                    k, s_prev = skip_to, (skip_to - 1) / steps
            s = k / steps
            nxt = holds(s, identity)
            if nxt is not None:
                tracked, s_prev, k = nxt, s, k + 1
                continue
            lo, hi = s_prev, s
            while hi - lo > BISECTION_TOLERANCE:
                mid = 0.5 * (lo + hi)
                held = holds(mid, identity)
                if held is not None:
                    tracked, lo = held, mid
                else:
                    hi = mid
            here = minima(PotentialCurve(part, at(hi)), device)
            same = next((m for m in here if m.identities & tracked.identities), None)
            near = [m for m in here if abs(wrap(m.theta - tracked.theta + math.pi) - math.pi) < SAME_MINIMUM_RAD and m.on_palms]
            if same is not None and not same.on_palms:
                event = Event("left the palms", at(hi), tracked, None, reason=f"a contact of {same.formation} passes a palm end")
            elif near:
                event = Event("formation change", at(hi), tracked, near[0])
            else:
                target, kind, why = _direct_descend(PotentialCurve(part, at(min(1.0, hi + 1e-9))), device, tracked.theta)
                event = (Event(kind, at(hi), tracked, None, reason=why) if target is None
                         else Event("transition", at(hi), tracked, target, tracked.potential - target.potential))
            result.events.append(event)
            if event.kind in ("left the palms", "uncertain"):
                result.outcome, result.final = event.kind, None
                return result
            tracked, s_prev = event.after, hi
            identity = own(tracked.identities, None, identity)
    result.final = tracked
    return result


def _bits(x):
    """Every float of a result by its bits, arrays and states spelled out."""
    if isinstance(x, float):
        return x.hex()
    if isinstance(x, np.ndarray):
        return [_bits(v) for v in x.tolist()]
    if hasattr(x, "__dataclass_fields__"):
        return (type(x).__name__, {k: _bits(v) for k, v in vars(x).items()})
    if isinstance(x, frozenset):
        return sorted(x)
    if isinstance(x, (list, tuple)):
        return [_bits(v) for v in x]
    return x


def _paths(part: Part, device: Device, count: int, seed: int):
    """(label, path) for every stable state at the first waypoint of ``count`` random two-waypoint paths."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        a = rng.uniform(2.0, 88.0, 2)
        b = np.clip(a + rng.uniform(-40.0, 40.0, 2), 0.0, 90.0)
        path = [device.configuration(*a), device.configuration(*b)]
        out += [(state.label, path) for state in stable_states(part, device, path[0])]
    return out


@pytest.mark.parametrize("part, device", [(HOUSE, DEVICE), (KITE, DEVICE), (PSEUDO, SHORT), (SQUARE, DEVICE)],
                         ids=["house", "kite", "pseudotriangle-short", "square"])
def test_follow_is_the_direct_algorithm_bit_for_bit(part, device):
    continuation._MEMO.clear()
    events = 0
    for label, path in _paths(part, device, 7, 17):
        fast, direct = follow(part, device, label, path), _direct_follow(part, device, label, path)
        events += len(direct.events)
        assert _bits(fast) == _bits(direct), (part.name, label, [q.as_deg() for q in path])
    assert events >= 3


def test_follow_through_symmetric_double_flushes_is_the_direct_algorithm():
    """The square's states become double flushes at opening 90 deg and the planner's shifted paths
    run along such lines: formation changes at breakpoint crossings, degenerate curves."""
    continuation._MEMO.clear()
    for a, b in [((30.0, 60.0), (60.0, 30.0)), ((40.0, 40.0), (50.0, 50.0)), ((44.0, 45.0), (46.0, 45.0))]:
        path = [DEVICE.configuration(*a), DEVICE.configuration(*b)]
        for state in stable_states(SQUARE, DEVICE, path[0]):
            assert _bits(follow(SQUARE, DEVICE, state.label, path)) == _bits(_direct_follow(SQUARE, DEVICE, state.label, path))


def test_the_memo_returns_fresh_equal_results():
    continuation._MEMO.clear()
    path, label = [DEVICE.configuration(30.0, 10.0), DEVICE.configuration(60.0, 60.0)], "L:1-2"
    cold = follow(HOUSE, DEVICE, label, path)
    assert [e.kind for e in cold.events] == ["formation change", "transition"]
    assert continuation._memo(HOUSE).events  # something was kept
    reference = _bits(cold)
    for event in cold.events:  # vandalise the first result's arrays: later results must not see it
        if event.after is not None:
            event.after.position[:] = np.nan
            event.after.contacts[0].point[:] = np.nan
    warm = follow(HOUSE, DEVICE, label, path)
    assert _bits(warm) == reference
    assert _bits(warm) == _bits(_direct_follow(HOUSE, DEVICE, label, path))
    for state in [warm.final] + [e.after for e in warm.events if e.after is not None]:
        normals = {}
        for contact in state.contacts:  # one normal array per palm, as kink_state builds them
            assert normals.setdefault(contact.palm, contact.normal) is contact.normal


# descend -----------------------------------------------------------------------------------------
def test_the_descend_shortcut_never_skips_a_failing_check(monkeypatch):
    rng = np.random.default_rng(29)
    shortcut_taken = full = left = 0
    for part in (HOUSE, KITE, L_BRACKET):
        for _ in range(150):
            config = Configuration(*np.radians(rng.uniform(0.5, 90.0, 2)))
            curve = PotentialCurve(part, config)
            theta = float(rng.uniform(0.0, 2 * math.pi))
            for palm_length in (0.3, 0.08, 0.03):
                device = Device(palm_length)
                fast = descend(curve, device, theta)
                assert _bits(fast) == _bits(_direct_descend(curve, device, theta))
                if continuation._within_palms(part, config, device):
                    shortcut_taken += 1
                    # the bound itself: every contact along any orientation is well inside the palm
                    hulls = wedged_hulls(part, config, np.linspace(0.0, 2 * math.pi, 73))
                    for palm in "LR":
                        n, u = config.palm_normal(palm), config.palm_direction(palm)
                        reach = (hulls @ u)[np.arange(len(hulls)), np.argmin(hulls @ n, axis=1)]
                        assert float(reach.max()) < 0.95 * palm_length
                else:
                    full += 1
                    left += fast[1] == "left the palms"
    assert shortcut_taken > 300 and full > 100 and left > 10


def test_the_memo_goes_with_its_part():
    import gc

    part = Part.from_vertices([[0, 0], [0.03, 0], [0.035, 0.02], [0.01, 0.025]], name="quad")
    path = [DEVICE.configuration(20.0, 30.0), DEVICE.configuration(60.0, 10.0)]
    for state in stable_states(part, DEVICE, path[0]):
        follow(part, DEVICE, state.label, path)
    assert part in continuation._MEMO and continuation._memo(part).held
    count = len(continuation._MEMO)
    del part, state
    gc.collect()
    assert len(continuation._MEMO) == count - 1  # nothing kept refers to the part


def test_a_scan_kept_from_an_earlier_step_answers_as_a_fresh_scan():
    """first_failure keeps a segment's existence scan from the lowest step asked: a step's verdict
    must not depend on the other steps in its array (elementwise numpy, row-wise reductions)."""
    rng = np.random.default_rng(31)
    for part in (HOUSE, KITE, L_BRACKET):
        labels = _labels(part)
        for _ in range(8):
            a, b = rng.uniform(0.0, 90.0, 2), rng.uniform(0.0, 90.0, 2)
            qa, qb = DEVICE.configuration(*a), DEVICE.configuration(*b)
            steps = int(rng.integers(20, 400))
            palm, edge = rng.choice(labels).split(":")
            edge = tuple(int(x) for x in edge.split("-"))
            verdicts = {}
            for k in (1, int(rng.integers(2, steps)), steps - 1):
                ks = np.arange(k, steps + 1)
                phi_l = np.degrees(qa.phi_left + ks / steps * (qb.phi_left - qa.phi_left))
                phi_r = np.degrees(qa.phi_right + ks / steps * (qb.phi_right - qa.phi_right))
                ok = flush_state_exists(part, DEVICE, palm, edge, phi_l, phi_r)
                for step, verdict in zip(ks.tolist(), ok.tolist()):
                    assert verdicts.setdefault(step, verdict) == verdict


def test_a_structure_is_not_reused_across_a_wrap_through_zero():
    """Long steps (a large step_deg) can carry an entry's theta through 0: refused where an entry is
    within the palms' move of 0 or 2 pi; where accepted, every point between has the structure."""
    geo = part_geometry(HOUSE)
    refused = accepted = 0
    for a_deg in np.arange(0.0, 50.0, 0.5):
        qa, qb = DEVICE.configuration(a_deg, 30.0), DEVICE.configuration(a_deg + 40.0, 30.0)
        a, b = (CurveStructure(geo, q.phi_left, q.phi_right) for q in (qa, qb))
        if a.plain and not a.degenerate and (a.thetas[0] <= 0.7 or TWO_PI - a.thetas[-1] <= 0.7):  # 40 deg = 0.698 rad
            assert not same_structure_between(a, b, geo)
            refused += 1
        if same_structure_between(a, b, geo):
            accepted += 1
            for s in np.linspace(0.0, 1.0, 41):
                q = _at(qa, qb, float(s))
                here = CurveStructure(geo, q.phi_left, q.phi_right)
                assert here.groups == a.groups and here.supports == a.supports
    assert refused > 0
