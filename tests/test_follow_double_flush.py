"""follow() at an exact double flush (a known defect, diagnosed, not fixed: docs/planning.md).

On the house's line phi_L + phi_R = 90 the V's opening equals its 90-degree corner at vertex 0, and
R:0-1 and L:4-0 rest there as one double flush. Going on towards (46, 36) the pose continues as
L:4-0 (R:0-1 stops being a minimum just past the line and is born again elsewhere, ~4 degrees of
theta away): the region map's walk says so, and so does follow() started 1e-6 degrees off the
line. A follow() step that lands exactly on the line tracks both labels from then on, so no later
step fails and it ends in the R:0-1 born elsewhere.
"""

from __future__ import annotations

import math

import pytest

from palmopt.continuation import follow
from palmopt.device import Device
from palmopt.parts import default_part
from palmopt.regions import regions
from palmopt.walk import walk

DEVICE = Device()


def _end(start_deg, end_deg=(46.0, 36.0)):
    c = follow(default_part(), DEVICE, "R:0-1", [DEVICE.configuration(*start_deg), DEVICE.configuration(*end_deg)])
    return c.outcome, c.final.label if c.final is not None else None, math.degrees(c.final.theta) if c.final else None


def test_off_the_line_follow_changes_formation_to_l40_as_the_map_does():
    outcome, label, theta = _end((61.000001, 61.0))
    assert outcome == "resting" and "L:4-0" in label, label
    assert theta == pytest.approx(44.0, abs=0.05)
    assert walk(regions(default_part(), DEVICE), "R:0-1", (61.0, 61.0), (46.0, 36.0)).final_label == "L:4-0"


@pytest.mark.xfail(strict=True, reason="known defect: a follow() step landing exactly on a double flush tracks "
                                       "both labels and ends in R:0-1 at 36.0 deg (docs/planning.md)")
def test_a_step_exactly_on_the_double_flush_line_follows_the_same_pose():
    outcome, label, theta = _end((61.0, 61.0))  # a 0.1-degree step lands on (49, 41), on the line
    assert outcome == "resting" and "L:4-0" in label and theta == pytest.approx(44.0, abs=0.05), (label, theta)
