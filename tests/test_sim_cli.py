"""The verify command's engine (palmopt.sim.cli_verify): table, failures file, replay, exit codes."""

from __future__ import annotations

import argparse
import json
import math
import shlex

import pytest

from palmopt.device import Device
from palmopt.errors import SimulationError
from palmopt.part import Part
from palmopt.sim import one_waypoint_plan
from palmopt.sim.cli_verify import configure_verify_parser

BOX = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.02], [0, 0.02]], mu_max=0.3, name="box")
TIP_DEG = math.degrees(math.atan(0.5))


def write_plan(tmp_path, waypoint_phi_left: float):
    theta = 70.0  # short edge 3-0 flush on the left palm at 20 deg, vertex 0 in the hinge
    t = math.radians(theta)
    c = BOX.center_of_mass
    com = (math.cos(t) * c[0] - math.sin(t) * c[1], math.sin(t) * c[0] + math.cos(t) * c[1])
    plan = one_waypoint_plan(BOX, Device(), (20, 5), [("L:3-0", theta, com)], (waypoint_phi_left, 5), "R:0-1",
                             calibration_deg=1.0, speed_deg_s=5.0)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    return path


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="palmopt verify")
    configure_verify_parser(parser)
    args = parser.parse_args(argv)
    return args.run(args)


def test_fragile_plan_exits_non_zero_and_every_failure_replays(tmp_path, capsys):
    path = write_plan(tmp_path, TIP_DEG)
    assert run([str(path), "--trials", "6", "--seed", "11", "--no-drops"]) == 1
    out = capsys.readouterr().out
    assert "expected final state R:0-1" in out and "L:3-0" in out and "mu band" in out
    failures = json.loads((tmp_path / "plan.failures.json").read_text())["failures"]
    assert failures and all(f["final_label"] == "L:3-0" for f in failures)
    command = shlex.split(failures[0]["command"])
    assert command[:3] == ["palmopt", "verify", str(path)] and command[3] == "--replay"
    assert run(command[2:]) == 1
    assert json.loads(capsys.readouterr().out)["final_label"] == failures[0]["final_label"]


def test_robust_plan_passes_and_threshold_is_checked(tmp_path, capsys):
    path = write_plan(tmp_path, TIP_DEG + 8.0)
    assert run([str(path), "--trials", "3", "--no-drops", "--failures", str(tmp_path / "f.json")]) == 0
    assert json.loads((tmp_path / "f.json").read_text())["failures"] == []
    with pytest.raises(SimulationError, match="--threshold must be in"):
        run([str(path), "--trials", "1", "--threshold", "1.5"])
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(SimulationError, match="is not valid JSON"):
        run([str(tmp_path / "bad.json")])


def test_a_known_start_plan_is_verified_without_random_drops(tmp_path, capsys):
    """A plan for one known start state claims nothing for a part dropped in: verify adds no drops."""
    from palmopt.cli import main
    from palmopt.planner import plan
    from palmopt.parts import default_part

    p = plan(default_part(), goal="L:4-0", start="R:0-1", mu_max=0.3, start_deg=(45.0, 50.0))  # friction_plans.md: 20/20
    assert p.known_start and json.loads(p.to_json())["start"]["known"] is True
    path = tmp_path / "known.plan.json"
    path.write_text(p.to_json())
    assert main(["verify", str(path), "--trials", "3", "--seed", "2"]) == 0
    out = capsys.readouterr().out
    assert "no random drops" in out and "drop" not in out.split("no random drops", 1)[1]
