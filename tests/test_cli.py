"""The command line: output parses and agrees with dense sampling; user mistakes are one line."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings

from oracles import angular_gap, max_contact_distance, sampled_minima, wedged_heights
from palmopt.cli import main
from palmopt.device import Device
from palmopt.part_io import part_to_dict, save_part
from strategies import configurations, star_parts

import numpy as np


def _run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's own mistakes
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_states_without_arguments_prints_the_house_at_home(capsys):
    code, out, err = _run(capsys, "states")
    assert code == 0 and err == ""
    assert out.startswith("house: 7 stable state(s) at phi_left = 45 deg, phi_right = 45 deg")
    assert "L:2-3|R:3-4" in out and "both" in out


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(part=star_parts(), config=configurations())
def test_states_json_agrees_with_dense_sampling(tmp_path_factory, capsys, part, config):
    path = tmp_path_factory.mktemp("p") / "part.json"
    save_part(part, path)
    code, out, _ = _run(capsys, "states", str(path), "--phi-left", repr(config.phi_left_deg),
                        "--phi-right", repr(config.phi_right_deg), "--json")
    assert code == 0
    doc = json.loads(out)
    states = doc["states"]
    sampled, step = sampled_minima(part, config)
    for s in states:
        assert set(s) >= {"label", "kind", "theta_deg", "com", "potential_j", "friction_held"}
        assert s["friction_held"] is False
        theta = math.radians(s["theta_deg"])
        # the pose: com from the direct wedged solve at that orientation
        height = wedged_heights(part, config, np.array([theta]))[0]
        assert s["com"][1] == pytest.approx(height, abs=1e-12)
        assert s["potential_j"] == pytest.approx(part.mass * 9.81 * height, rel=1e-9)
    # every sampled minimum whose contacts are on the palms (0.3 m, clear of the ends) is listed
    listed = [math.radians(s["theta_deg"]) for s in states]
    for theta in sampled:
        if max_contact_distance(part, config, float(theta)) < 0.3 - 1e-3:
            assert min((angular_gap(theta, t) for t in listed), default=9) <= 2 * step


@pytest.mark.parametrize("argv,message", [
    (["states", "--phi-left", "95"], "palmopt: error: phi_left 95 deg is outside the left palm's joint limits [0, 90] deg"),
    (["states", "--phi-right", "nan"], "palmopt: error: phi_right must be a finite number of degrees, got nan"),
    (["states", "--phi-left", "0", "--phi-right", "0"], "palmopt: error: the opening must be below 180 deg"),
    (["states", "/no/such/part.json"], "palmopt: error: cannot read part file '/no/such/part.json': No such file or directory"),
    (["states", "--phi-left", "abc"], "palmopt: error: argument --phi-left: invalid float value: 'abc'"),
    (["states", "--bogus"], "palmopt: error: unrecognized arguments: --bogus"),
    (["teleport"], "palmopt: error: argument command: invalid choice: 'teleport'"),
])
def test_user_mistakes_are_one_line(capsys, argv, message):
    code, out, err = _run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.startswith(message)
    assert err.count("\n") == 1


def test_bad_part_file_gives_one_line_and_no_traceback(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "palmopt-part/1", "vertices": [[0, 0], [0.02, 0.02], [0.02, 0], [0, 0.02]]}))
    proc = subprocess.run([sys.executable, "-m", "palmopt.cli", "states", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip().startswith("palmopt: error: the outline intersects itself")
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


def test_states_table_for_an_example_part(capsys):
    code, out, _ = _run(capsys, "states", "examples/parts/l-bracket.json", "--phi-left", "30", "--phi-right", "50")
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("l-bracket: 9 stable state(s)")
    assert lines[1].split() == ["label", "formation", "kind", "theta", "deg", "com", "x", "m", "com", "y", "m", "potential", "J"]
    assert any(line.startswith("L:2-4 ") for line in lines)  # the hull edge over the notch


def test_regions_lists_labelled_boundary_pieces(capsys):
    code, out, err = _run(capsys, "regions", "examples/parts/long-rectangle.json")
    assert code == 0, err
    heads = [line for line in out.splitlines() if not line.startswith(" ")]
    assert heads and all(h.split(":")[0] in "LR" for h in heads)
    assert "joint limit" in out and any(line.strip().split()[0].startswith(("L:", "R:")) for line in out.splitlines() if line.startswith(" "))


def test_plan_without_a_robust_plan_exits_3_with_the_reason(capsys, tmp_path):
    square = tmp_path / "square.json"
    square.write_text(json.dumps({"format": "palmopt-part/1", "name": "square",
                                  "vertices": [[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]]}))
    code, out, err = _run(capsys, "plan", str(square), "--mu-max", "0")
    assert code == 3
    assert err.startswith("palmopt: no robust plan: no robust plan brings the start states") and err.count("\n") == 1
    assert "exhaustive" in err


def test_joint_limits_on_the_command_line(capsys):
    code, out, _ = _run(capsys, "states", "--joint-limits", "0", "130", "--phi-left", "40", "--phi-right", "120", "--json")
    assert code == 0 and json.loads(out)["states"]          # a configuration outside the default limits
    code, _, err = _run(capsys, "states", "--joint-limits", "0", "200")
    assert code == 2 and err == ("palmopt: error: --joint-limits 0 200: joint limits must satisfy "
                                 "0 <= low < high < 180 deg, got [0, 200]\n")


def test_plan_start_deg_is_the_start_of_the_plan_file(capsys, tmp_path):
    out = tmp_path / "house.plan.json"
    code, text, err = _run(capsys, "plan", "--start", "L:0-1", "--goal", "R:2-3", "--mu-max", "0",
                           "--start-deg", "45", "50", "--json", str(out))
    assert code == 0, err
    start = json.loads(out.read_text())["start"]
    assert (start["phi_left_deg"], start["phi_right_deg"]) == (45.0, 50.0)
    assert [s["label"] for s in start["states"]] == ["L:0-1"] and start["known"] is True
    assert "from start state L:0-1 at (45, 50) deg" in text


@pytest.mark.parametrize("argv,message", [
    (["plan", "--start-deg", "45"], "palmopt: error: argument --start-deg: expected 2 arguments (see 'palmopt plan --help')"),
    (["plan", "--start-deg", "45", "abc"], "palmopt: error: argument --start-deg: invalid float value: 'abc'"),
    (["plan", "--start-deg", "95", "50"],
     "palmopt: error: --start-deg 95 50: phi_left 95 deg is outside the left palm's joint limits [0, 90] deg"),
    (["plan", "--start-deg", "45", "nan"], "palmopt: error: --start-deg 45 nan: phi_right must be a finite number of degrees, got nan"),
    (["analyze", "--joint-limits", "0", "60", "--start-deg", "30", "70"],
     "palmopt: error: --start-deg 30 70: phi_right 70 deg is outside the right palm's joint limits [0, 60] deg"),
    (["analyze", "--start-deg", "90", "90"],
     "palmopt: error: --start-deg 90 90: the opening 180 - phi_left - phi_right must be positive, got 0 deg"),
])
def test_a_bad_start_deg_is_one_line_naming_the_value(capsys, argv, message):
    code, out, err = _run(capsys, *argv)
    assert (code, out) == (2, "")
    assert err.startswith(message) and err.count("\n") == 1


def test_an_unknown_top_level_argument_points_to_palmopt_help(capsys):
    code, _, err = _run(capsys, "states", "--bogus")  # the top-level parser reports it (it said 'palmopt palmopt')
    assert code == 2 and err == "palmopt: error: unrecognized arguments: --bogus (see 'palmopt --help')\n"


@pytest.mark.parametrize("argv,message", [
    (["plan", "--workers", "0"], "palmopt: error: workers must be a whole number >= 1, got 0"),
    (["analyze", "--workers", "-1"], "palmopt: error: workers must be a whole number >= 1, got -1"),
    (["plan", "--workers", "two"], "palmopt: error: argument --workers: invalid int value: 'two'"),
])
def test_a_bad_workers_count_is_one_line_naming_the_value(capsys, argv, message):
    code, out, err = _run(capsys, *argv)
    assert (code, out) == (2, "")
    assert err.startswith(message) and err.count("\n") == 1
