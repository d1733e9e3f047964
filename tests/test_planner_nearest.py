"""``planner._nearest_chords`` picks the same chord as the argmin over every chord of a piece, and
``planner._margins`` gives the calibration margins the loop over each walk's crossings gives.

The crossings' sines locate each crossing on its boundary piece by the first chord nearest to it
(GEOS's ``line_locate_point``); ``_nearest_chords`` measures only the chords whose boxes come
within a bound of the point. These tests compare it with the full ``np.argmin`` of
``walk._segment_distances`` over every piece of the house's and the kite's region maps, at the
pieces' vertices (where two chords are equally near and the first must win), on the chords, and
near and far from them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from palmopt import load_part
from palmopt.device import Device
from palmopt.planner import _nearest_chords, _piece_chords
from palmopt.regions import regions
from palmopt.walk import _segment_distances

PARTS = Path(__file__).resolve().parent.parent / "examples" / "parts"


@pytest.mark.parametrize("name", ["house", "kite"])
def test_same_chord_as_the_full_argmin(name: str) -> None:
    region_map = regions(load_part(PARTS / f"{name}.json"), Device())
    rng = np.random.default_rng(4)
    points = pruned = 0
    for region in region_map.values():
        for piece in region.pieces:
            _, xy, x0, y0, x1, y1, _, _ = _piece_chords(piece, {})
            t = rng.random(len(x0))
            on = np.concatenate([xy, np.c_[x0 + t * (x1 - x0), y0 + t * (y1 - y0)]])
            pts = np.concatenate([on, on + rng.normal(scale=1e-6, size=on.shape), on + rng.normal(scale=0.5, size=on.shape),
                                  on + rng.normal(scale=20.0, size=on.shape)])
            full = np.argmin(_segment_distances(pts[:, 0, None], pts[:, 1, None], x0, y0, x1, y1), axis=1)
            assert np.array_equal(_nearest_chords(pts[:, 0], pts[:, 1], x0, y0, x1, y1), full)
            points += len(pts)
            pruned += len(pts) if len(x0) >= 12 else 0
    assert pruned > 10_000, pruned  # the pruned path was exercised, not only the full one


def test_ties_go_to_the_first_chord() -> None:
    # a zigzag whose chords all pass through the points asked (each vertex is on two chords)
    x = np.arange(30.0)
    y = np.where(np.arange(30) % 2 == 0, 0.0, 1.0)
    x0, y0, x1, y1 = x[:-1], y[:-1], x[1:], y[1:]
    got = _nearest_chords(x[1:-1], y[1:-1], x0, y0, x1, y1)
    assert got.tolist() == list(range(28))  # vertex k + 1 ends chord k and starts chord k + 1: chord k
    far = _nearest_chords(np.array([100.0, -5.0]), np.array([0.5, 0.5]), x0, y0, x1, y1)
    assert far.tolist() == [28, 0]


def test_margins_are_the_loops() -> None:
    """planner._margins against the loop it replaces (``margin = min(margin, clearance * sine /
    sqrt 2)`` from the end's depth), to the bit (repr), with zeros of either sign, NaN and infinities."""
    from palmopt.planner import _margins
    from palmopt.walk import Crossing, Walk

    rng = np.random.default_rng(7)
    special = [0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300]
    root2 = math.sqrt(2.0)
    walked, counts, ends, sines = [], [], [], []
    for n in range(3000):
        k = int(rng.integers(0, 5))
        pick = lambda: special[int(rng.integers(len(special)))] if rng.random() < 0.1 else float(rng.normal(2.0, 1.5))  # noqa: E731
        crossings = [Crossing("L:0-1", "L:1-2", (0.0, 0.0), 0.5, None, pick()) for _ in range(k)]  # type: ignore[arg-type]
        walked.append(Walk("L:0-1", crossings, "L:1-2"))
        counts.append(k)
        ends.append(pick())
        sines += [abs(pick()) for _ in range(k)]
    sine = np.array(sines)
    got = _margins(np.array(ends) / root2, sine, counts, walked, root2)
    at = 0
    for w, end, k, value in zip(walked, ends, counts, got):
        margin = end / root2
        for c, s in zip(w.crossings, sines[at:at + k]):
            margin = min(margin, c.piece_clearance_deg * s / root2)
        at += k
        assert repr(value) == repr(margin), (w, end, value, margin)
