"""The orientability report: reachable states with margins, unreachable ones with the reason, and
the part's rotational symmetry named."""

from __future__ import annotations

import json

import pytest

from palmopt.analyze import analyze, symmetric_labels, symmetry
from palmopt.cli import main
from palmopt.errors import PlanningError
from palmopt.part import Part
from palmopt.part_io import load_part
from palmopt.planner import verify_quasistatic
from palmopt.states import stable_states

EXAMPLES = "examples/parts"


@pytest.mark.parametrize("name,order", [("hexagon", 6), ("long-rectangle", 2), ("house", 1), ("kite", 1), ("l-bracket", 1)])
def test_the_rotational_symmetry_of_the_example_parts(name, order):
    assert symmetry(load_part(f"{EXAMPLES}/{name}.json"))[0] == order


def test_symmetric_states_are_images_under_the_rotation():
    rectangle = Part.from_vertices([[0, 0], [0.06, 0], [0.06, 0.015], [0, 0.015]])
    assert symmetric_labels(rectangle, "L:0-1") == ("L:2-3",)
    assert symmetric_labels(rectangle, "R:1-2") == ("R:3-0",)
    # an off-centre centre of mass breaks the symmetry
    shifted = Part.from_vertices([[0, 0], [0.06, 0], [0.06, 0.015], [0, 0.015]], center_of_mass=[0.031, 0.0075])
    assert symmetry(shifted)[0] == 1


def test_a_symmetric_part_has_every_state_named_as_indistinguishable():
    report = analyze(load_part(f"{EXAMPLES}/long-rectangle.json"), mu_max=0.0)
    assert report.symmetry_order == 2 and report.reachable == []
    for g in report.goals:
        assert g.symmetric_with and "2-fold rotational symmetry" in g.reason
        assert all(t in {x.label for x in report.goals} for t in g.symmetric_with)


def test_every_reachable_state_has_a_plan_that_reaches_it_from_every_start_state():
    # the kite on a 15-degree grid (fast; the house's 15- and 20-degree grids reach no state now that
    # waypoints keep one palm >= 30 degrees steep and refuse transitions that may overshoot)
    report = analyze(load_part(f"{EXAMPLES}/kite.json"), mu_max=0.0, grid_step_deg=15.0)
    assert report.symmetry_order == 1
    assert report.reachable, report.table()
    for g in report.goals:
        if g.reachable:
            assert g.plan.goal == g.label and g.moves == len(g.plan.steps)
            here = stable_states(g.plan.part, g.plan.device, g.plan.device.configuration(*g.plan.start_deg))
            assert sorted(s.label for s in g.plan.start_states) == sorted(s.label for s in here)  # every state there
            assert verify_quasistatic(g.plan) == []      # follow() from every start state, +-calibration
            assert g.margins["calibration_deg"] >= 1.0 and g.margins["robust"] > 0
        else:
            assert g.reason.startswith("no robust plan")
    assert "states reachable by a robust sensorless plan" in report.table()


def test_analyze_on_the_command_line(capsys, tmp_path):
    code = main(["analyze", f"{EXAMPLES}/hexagon.json", "--mu-max", "0", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["symmetry_order"] == 6 and not any(s["reachable"] for s in out["states"])
    assert main(["analyze", "--mu-max", "5"]) == 2
    assert capsys.readouterr().err.strip() == "palmopt: error: mu_max must be a number in [0, 2], got 5.0"


def test_bad_requests():
    with pytest.raises(PlanningError, match=r"calibration_deg must be in \[0, 10\] degrees, got -1"):
        analyze(load_part(f"{EXAMPLES}/house.json"), calibration_deg=-1)
