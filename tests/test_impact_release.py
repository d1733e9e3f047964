"""release_point's batched bisection against the scalar one (one find_state per midpoint).

The crossings (x, end) come from the transition graphs of the default house, the 30-gon
(benchmarks/pipeline.py's polygon_30) and the 20-gon at mu 0, recorded from release_point's calls at
b2dba8d; the two at double flushes are where the state vanishes as the other palm's support vertex
changes, so the bisection's last midpoints lie within 1e-10 rad of a double flush.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from palmopt.device import Device
from palmopt.errors import DeviceError
from palmopt.impact import _ExistenceJudge, release_point
from palmopt.part_io import load_part
from palmopt.parts import default_part
from palmopt.potential import PotentialCurve
from palmopt.states import find_state, is_kink_minimum

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from pipeline import polygon_30  # noqa: E402

DEVICE = Device()
HOUSE = default_part()
THIRTY = polygon_30()
TWENTY = load_part(ROOT / "examples" / "parts" / "20-gon.json")

CASES = [
    # the house: the switch of tests/test_impact.py from farther back, and a graph crossing (no bisection)
    (HOUSE, "L:2-3", (17.297, 24.69), (14.591, 17.16)),
    (HOUSE, "L:0-1", (18.786752706236744, 6.640057806238704), (18.383233144422416, 2.660463359158301)),
    # the 30-gon: graph crossings where the state still exists 1e-6 deg past the crossing
    (THIRTY, "L:15-16", (64.12067683795165, 30.338764812870853), (66.73031536842159, 33.37023091696746)),
    (THIRTY, "L:15-16", (45.30065621370142, 59.848058353497024), (47.773055570969554, 62.99245677261953)),
    (THIRTY, "L:15-16", (28.708651354845735, 71.10009027786698), (30.495403718357558, 74.67884927946027)),
    # released at a double flush
    (THIRTY, "R:4-5", (69.56321819337464, 70.67477683396086), (61.30866308676494, 61.96487901642342)),
    (TWENTY, "R:13-14", (85.08100783219226, 62.788695669125595), (81.4112233899824, 58.04183542811212)),
]
IDS = ["house-switch", "house-graph", "30gon-a", "30gon-b", "30gon-c", "30gon-double", "20gon-double"]


def holds(part, label, q) -> bool:
    """find_state's answer at palm angles q (degrees): the state exists and lies on the palms."""
    state = find_state(PotentialCurve(part, DEVICE.configuration(float(q[0]), float(q[1]))), DEVICE, frozenset({label}))
    return state is not None and state.on_palms


def scalar_release_point(part, label, crossing, end):
    """release_point as it was at b2dba8d: one PotentialCurve and find_state per midpoint."""
    x, b = np.asarray(crossing, dtype=float), np.asarray(end, dtype=float)
    length = float(np.hypot(*(b - x)))
    if length <= 0.0:
        return None
    step = 1e-6 / length
    at = lambda s: holds(part, label, x + s * (b - x))  # noqa: E731
    if not at(min(step, 1.0)):
        q = x + min(step, 1.0) * (b - x)
        return float(q[0]), float(q[1])
    if at(1.0):
        return None
    lo, hi = step, 1.0
    while hi - lo > 1e-3 * step:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if at(mid) else (lo, mid)
    q = x + min(hi + step, 1.0) * (b - x)
    return float(q[0]), float(q[1])


def raw_rule(judge: _ExistenceJudge, points: np.ndarray) -> np.ndarray:
    """The vectorised rule alone (FlushRule's terms against find_state's thresholds), no close calls."""
    m = judge.rule(points[:, 0], points[:, 1])
    slack, length = 1e-9 * judge.part.diameter, DEVICE.palm_length  # find_state's (states._make_state)
    return (is_kink_minimum(m.slope_before, m.slope_after, judge.part.diameter) & (m.flush_near >= -slack)
            & (m.flush_far <= length + slack) & (m.other >= -slack) & (m.other <= length + slack))


def counted(judge: _ExistenceJudge) -> list[float]:
    """Make the judge record where it falls back on find_state."""
    calls: list[float] = []
    scalar = judge.holds

    def holds_and_count(s: float) -> bool:
        calls.append(s)
        return scalar(s)

    judge.holds = holds_and_count  # type: ignore[method-assign]
    return calls


@pytest.mark.parametrize("part,label,x,b", CASES, ids=IDS)
def test_the_release_point_is_the_scalar_bisections_to_the_bit(part, label, x, b):
    q = release_point(part, DEVICE, label, x, b)
    assert q == scalar_release_point(part, label, x, b)
    # and it is a release: the state is gone there, and still there a few bisection widths before it
    assert not holds(part, label, q)
    d = (np.asarray(b) - np.asarray(x)) / math.hypot(*(np.asarray(b) - np.asarray(x)))
    if q != tuple(float(v) for v in np.asarray(x) + 1e-6 * d):  # bisected: the state existed just past x
        assert holds(part, label, np.asarray(q) - 1.01e-6 * d)


@pytest.mark.parametrize("part,label,x,b", CASES, ids=IDS)
def test_the_batched_verdicts_are_find_states_along_the_crossing(part, label, x, b):
    x, b = np.asarray(x), np.asarray(b)
    q = release_point(part, DEVICE, label, x, b)
    rng = np.random.default_rng(7)
    length = math.hypot(*(b - x))
    vanish = math.hypot(*(np.asarray(q) - x)) / length - 1e-6 / length   # the bisection's last hi
    near = vanish + rng.choice([-1.0, 1.0], 40) * 10.0 ** rng.uniform(-13, -4, 40) / length  # 1e-13 to 1e-4 deg away
    s = np.concatenate([rng.uniform(0.0, 1.0, 20), near]).clip(0.0, 1.0).tolist()
    judge = _ExistenceJudge(part, DEVICE, label, x, b)
    deferred = counted(judge)
    verdict = judge.batch(s)
    answers = [verdict(n) for n in range(len(s))]
    assert answers == [holds(part, label, x + v * (b - x)) for v in s]
    assert False in answers
    if vanish > 1e-6 / length:  # bisected: the state exists before the release
        assert any(answers)  # and one where it still exists
    assert len(deferred) < len(s)  # most points are decided by the vectorised rule


def test_close_calls_go_to_find_state_where_the_rule_alone_would_be_wrong():
    # 6e-11 rad from a double flush of the 30-gon (edge 4-5 on R, another on L): the curve merges the
    # two breakpoints, the single-support rule does not
    label, x, b = CASES[5][1:]
    p = np.array([63.26615823327157, 64.03035468218596])
    judge = _ExistenceJudge(THIRTY, DEVICE, label, np.asarray(x), np.asarray(b))
    assert bool(raw_rule(judge, p[None, :])[0]) != holds(THIRTY, label, p)
    s = float(np.dot(p - np.asarray(x), np.asarray(b) - np.asarray(x)) / np.dot(np.subtract(b, x), np.subtract(b, x)))
    point = np.asarray(x) + s * (np.asarray(b) - np.asarray(x))
    deferred = counted(judge)
    assert judge.batch([s])(0) == holds(THIRTY, label, point)
    assert deferred == [s]


def test_samples_where_the_rule_decides_agree_with_find_state_on_every_example_part():
    device_parts = [HOUSE, THIRTY, TWENTY] + [load_part(p) for p in sorted((ROOT / "examples" / "parts").glob("*.json"))
                                              if p.stem not in ("house", "20-gon")]
    rng = np.random.default_rng(11)
    decided = 0
    for part in device_parts:
        for palm in ("L", "R"):
            i, j = part.hull_edges()[rng.integers(len(part.hull_edges()))]
            label = f"{palm}:{i}-{j}"
            x, b = np.array([rng.uniform(1, 89), rng.uniform(1, 89)]), np.array([rng.uniform(1, 89), rng.uniform(1, 89)])
            if x.sum() >= 179 or b.sum() >= 179:
                continue
            judge = _ExistenceJudge(part, DEVICE, label, x, b)
            s = np.linspace(0.0, 1.0, 25).tolist()
            deferred = counted(judge)
            verdict = judge.batch(s)
            assert [verdict(n) for n in range(len(s))] == [holds(part, label, x + v * (b - x)) for v in s], (part.name, label)
            decided += len(s) - len(deferred)
    assert decided > 300


def test_labels_naming_no_hull_edge_and_refused_configurations_behave_as_before():
    x, b = (17.297, 24.69), (14.591, 17.16)
    for label in ("L:2-9", "R:0-1|L:2-3", "X:2-3"):
        assert release_point(HOUSE, DEVICE, label, x, b) == scalar_release_point(HOUSE, label, x, b)
    assert release_point(HOUSE, DEVICE, "L:2-3", x, x) is None
    # the state exists at x; the end is beyond the left joint limit: find_state's configuration refuses it
    with pytest.raises(DeviceError, match="phi_left 95 deg is outside the left palm's joint limits"):
        scalar_release_point(HOUSE, "L:2-3", x, (95.0, 24.69))
    with pytest.raises(DeviceError, match="phi_left 95 deg is outside the left palm's joint limits"):
        release_point(HOUSE, DEVICE, "L:2-3", x, (95.0, 24.69))
