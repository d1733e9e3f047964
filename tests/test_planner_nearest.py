"""``planner._margins`` gives the calibration margins the loop over each walk's crossings gives.

(The crossings' places along their pieces, which ``planner._nearest_chords`` once found again, are
the walk's own now: ``Crossing.piece_along_deg``, compared with shapely's in
tests/test_planner_sines.py.)
"""

from __future__ import annotations

import math

import numpy as np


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
        crossings = [Crossing("L:0-1", "L:1-2", (0.0, 0.0), 0.5, None, pick(), 0.0) for _ in range(k)]  # type: ignore[arg-type]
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
