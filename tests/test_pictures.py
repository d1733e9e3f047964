"""Pictures (palmopt.pictures, palmopt show): files that are what their suffix says, and drawings
whose marked points, fills, edges and poses agree with the mechanics they show."""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np
import pytest
from PIL import Image
import shapely
from shapely.geometry import Point

from palmopt.cli_show import configure_show_parser
from palmopt.continuation import follow
from palmopt.device import Device
from palmopt.errors import DeviceError, PartError, PlanningError
from palmopt.flush import flush_state_exists
from palmopt.graph import PSEUDO_NODES, transition_graph
from palmopt.part import Part
from palmopt.part_io import part_to_dict
from palmopt.parts import default_part
from palmopt.pictures import (animate_plan, draw_graph, draw_potential, draw_regions, draw_storyboard, load_source,
                              save_figure, show)
from palmopt.pictures.drawing import energy_samples, path_area, world_outline
from palmopt.pictures.potential import energy_at
from palmopt.plan_io import PLAN_FORMAT, load_plan, plan_from_dict
from palmopt.potential import PotentialCurve, potential
from palmopt.regions import BOUNDARY_TOLERANCE_DEG, regions
from palmopt.states import minima, stable_states

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
GIF_MAGICS = (b"GIF87a", b"GIF89a")
DEVICE = Device()
#: The path of the frictionless house plan (palmopt plan --mu-max 0): start, then waypoints.
HOUSE_PATH = [(40.0, 40.0), (10.0, 20.0), (60.0, 60.0), (20.0, 10.0)]
HOUSE_GOAL = "R:4-0"


@pytest.fixture(scope="module")
def house():
    return default_part()


@pytest.fixture(scope="module")
def region_map(house):
    return regions(house, DEVICE)


def _plan_doc(house: Part, path: list[tuple[float, float]], start_labels: list[str] | None = None) -> dict:
    """A palmopt-plan/1 document along ``path`` (start, then waypoints) from the given start states
    (default: every state at the start), its expected states and transitions taken from the
    quasistatic model."""
    starts = [s for s in stable_states(house, DEVICE, DEVICE.configuration(*path[0]))
              if start_labels is None or s.label in start_labels]
    current = {s.label: s for s in starts}
    steps = []
    for a, b in zip(path[:-1], path[1:]):
        records, after = [], {}
        for start_label, state in current.items():
            run = follow(house, DEVICE, state, [DEVICE.configuration(*a), DEVICE.configuration(*b)])
            assert run.outcome == "resting"
            after[start_label] = run.final
            label = state.label  # each event from the state the chain was in (follow() names an event out
            for e in run.events:  # of a double flush by the double flush; the plan's records by the state)
                if e.after.label != label:
                    records.append({"start_state": start_label, "from": label, "to": e.after.label, "kind": e.kind,
                                    "at_deg": list(e.at.as_deg()), "calibration_margin_deg": 0.0, "certificate": {}})
                label = e.after.label
        current = after
        steps.append({"waypoint": {"phi_left_deg": b[0], "phi_right_deg": b[1]},
                      "expected": sorted({s.label for s in current.values()}), "calibration_margin_deg": 0.0,
                      "transitions": records})
    (goal,) = {s.label for s in current.values()}  # the path really is a sensorless plan
    part = part_to_dict(house)
    part.pop("format")
    return {"format": PLAN_FORMAT, "part": part,
            "device": {"palm_length": DEVICE.palm_length, "left_limits_deg": list(DEVICE.left_limits_deg),
                       "right_limits_deg": list(DEVICE.right_limits_deg)},
            "mu_max": 0.0, "calibration_deg": 1.0, "speed_deg_s": 10.0,
            "start": {"phi_left_deg": path[0][0], "phi_right_deg": path[0][1],
                      "states": [{"label": s.label} for s in starts]},
            "waypoints": [{"phi_left_deg": w[0], "phi_right_deg": w[1]} for w in path[1:]],
            "goal": goal, "steps": steps}


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory, house):
    """A palmopt-plan/1 file along the house plan's path (planning itself takes ~20 s; the
    pictures only read the file)."""
    doc = _plan_doc(house, HOUSE_PATH)
    assert doc["goal"] == HOUSE_GOAL
    path = tmp_path_factory.mktemp("plan") / "house.plan.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture(scope="module")
def house_plan(plan_file):
    return load_plan(plan_file)


def _png_size(path) -> tuple[int, int]:
    assert path.read_bytes()[:8] == PNG_MAGIC
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        return im.size


def _wedged(outline: np.ndarray, config_deg: tuple[float, float]) -> tuple[float, float]:
    """The part's lowest signed distance above each palm line (zero when it touches the palm)."""
    q = DEVICE.configuration(*config_deg)
    return float(np.min(outline @ q.palm_normal("L"))), float(np.min(outline @ q.palm_normal("R")))


# --- potential -------------------------------------------------------------------------------

def test_the_potential_picture_marks_every_stable_state_at_its_minimum(house, tmp_path):
    config = DEVICE.home()
    pic = draw_potential(house, DEVICE, config)
    states = stable_states(house, DEVICE, config)
    assert [(label, round(theta, 9)) for label, theta, _ in pic.minima] == [(s.label, round(s.theta_deg, 9)) for s in states]
    for (label, theta, energy), s in zip(pic.minima, states):
        assert energy == pytest.approx(s.potential, rel=1e-12)
        for d in (-2.0, -0.5, 0.5, 2.0):  # the drawn line rises on both sides of every marked state
            assert energy_at(pic, theta + d) > energy
    for formation, theta, energy in pic.maxima:  # and falls on both sides of every barrier
        assert all(energy_at(pic, theta + d) < energy for d in (-1.0, 1.0))
    # the drawn line is U itself: compare with the direct wedged-pose solve, independent of the pieces
    x, u = pic.curve
    for k in range(0, len(x), 97):
        assert u[k] == pytest.approx(potential(house, config, math.radians(x[k])), abs=1e-12)
    curve = PotentialCurve(house, config)
    assert sorted(t for t, _ in pic.breakpoints) == pytest.approx(
        sorted(180.0 - (180.0 - math.degrees(b.theta)) % 360.0 for b in curve.breakpoints), abs=1e-9)
    assert {text for _, text in pic.breakpoints} >= {"L:0-1|R:1-2", "L:3-4", "R:4-0"}
    out = save_figure(pic.figure, tmp_path / "u.png", dpi=50)
    assert _png_size(out) == (500, 260)


def test_the_potential_picture_shows_minima_off_the_palms_apart(tmp_path):
    box = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.02], [0, 0.02]], name="box")
    short = Device(palm_length=0.03)
    config = short.configuration(20, 60)
    pic = draw_potential(box, short, config)
    on = stable_states(box, short, config)
    assert [label for label, _, _ in pic.minima] == [s.label for s in on]
    assert pic.off_palms, "a 3 cm palm cannot hold the 4 cm box in every minimum"
    every = minima(PotentialCurve(box, config), short)
    assert sorted(t for _, t, _ in pic.minima + pic.off_palms) == pytest.approx(sorted(s.theta_deg for s in every), abs=1e-9)
    assert {f for f, _, _ in pic.off_palms} == {s.formation for s in every if not s.on_palms}
    assert energy_samples(PotentialCurve(box, config), np.radians([10.0])).shape == (1,)


# --- region map ------------------------------------------------------------------------------

def test_the_region_map_fills_every_region_and_draws_the_plan_path(house, region_map, house_plan, tmp_path):
    pic = draw_regions(house, DEVICE, region_map, plan=house_plan)
    assert pic.labels == list(region_map) and not pic.crowded  # 10 states: every piece labelled
    assert pic.path == HOUSE_PATH
    for label, fill in pic.fills.items():  # what is filled is the region (holes subtracted)
        assert path_area(fill.get_path()) == pytest.approx(region_map[label].geometry.area, rel=1e-9)
    for label, drawn in pic.pieces.items():
        region = region_map[label]
        assert [kind for kind, _, _ in drawn] == [p.kind for p in region.pieces]
        for (kind, text, at), piece in zip(drawn, region.pieces):
            if piece.next_label is not None and piece.line.length >= 3.0:
                assert text.endswith(piece.next_label) and at is not None
                assert 0.0 < at[0] < 90.0 and 0.0 < at[1] < 90.0  # inside the plane, so never clipped
                assert piece.line.distance(Point(*at)) < 8.0  # and next to its own piece
    texts = [t.get_text() for ax in pic.figure.axes for t in ax.texts]
    assert "S" in texts and {"1", "2", "3"} <= set(texts)  # the start and the numbered waypoints
    width, height = _png_size(save_figure(pic.figure, tmp_path / "regions.png", dpi=40))
    assert width == round(40 * pic.figure.get_size_inches()[0]) and height > width


def test_a_waypoint_visited_twice_shows_both_step_numbers(house, region_map, tmp_path):
    doc = _plan_doc(house, HOUSE_PATH + [HOUSE_PATH[1]])  # back to waypoint 1's configuration as step 4
    path = tmp_path / "again.plan.json"
    path.write_text(json.dumps(doc))
    pic = draw_regions(house, DEVICE, region_map, plan=load_plan(path))
    texts = [t.get_text() for t in pic.figure.axes[0].texts]
    assert "1,4" in texts and "1" not in texts and "4" not in texts and {"2", "3", "S"} <= set(texts)


def test_one_state_of_the_region_map_with_a_marked_configuration(house, region_map, tmp_path):
    pic = draw_regions(house, DEVICE, region_map, states=["L:0-1"], mark_deg=(30.0, 50.0))
    assert pic.labels == ["L:0-1"] and len(pic.figure.axes) == 1
    assert path_area_of(pic, "L:0-1") == pytest.approx(region_map["L:0-1"].geometry.area, rel=1e-9)
    labels = {t.get_text() for t in pic.figure.axes[0].texts}
    assert {"to R:0-1", "to R:2-3", "off palms"} <= labels
    text = save_figure(pic.figure, tmp_path / "one.svg").read_text()
    assert text.startswith("<?xml") and "<svg" in text[:2000] and "to R:0-1" in text
    with pytest.raises(PlanningError, match=r"no region for state\(s\) 'X:9-9'"):
        draw_regions(house, DEVICE, region_map, states=["X:9-9"])


def test_a_crowded_region_map_labels_each_outcome_once_inside_its_panel(house, region_map, tmp_path):
    """The rules for many states (the 20-gon's 40 regions), forced on the house's 10 so the test is
    quick: one label per outcome on its longest piece, at most 8 per panel, every label inside
    its panel, and an overview that counts the regions holding each configuration."""
    pic = draw_regions(house, DEVICE, region_map, crowded=True)
    assert pic.crowded and not draw_regions(house, DEVICE, region_map, states=["L:0-1", "R:0-1"]).crowded
    # pieces longer than the map's tolerance (the traced tips end in pieces of a few thousandths of a degree)
    l01 = [(text, at is not None) for piece, (_, text, at) in zip(region_map["L:0-1"].pieces, pic.pieces["L:0-1"])
           if piece.line.length >= BOUNDARY_TOLERANCE_DEG]
    assert l01.count(("to R:1-2", True)) == 1 and l01.count(("to R:1-2", False)) == 1  # 51.7 and 39.8 deg: one label
    for label, drawn in pic.pieces.items():
        region = region_map[label]
        labelled = [(text, k) for k, (_, text, at) in enumerate(drawn) if at is not None]
        texts = [text for text, _ in labelled]
        assert len(texts) == len(set(texts)) <= 8, label
        for text, k in labelled:  # on the longest piece of its outcome
            same = [p.line.length for p, (_, t, _) in zip(region.pieces, drawn) if t == text]
            assert region.pieces[k].line.length == max(same)
        outcomes = {text for _, text, _ in drawn if text}
        long_enough = {t for p, (_, t, _) in zip(region.pieces, drawn) if t and p.line.length >= 3.0}
        assert set(texts) <= long_enough and pic.unlabelled[label] == len(outcomes) - len(texts)
        assert path_area(pic.fills[label].get_path()) == pytest.approx(region.geometry.area, rel=1e-9)
    renderer = pic.figure.canvas.get_renderer()
    for ax in pic.figure.axes[1:]:
        frame = ax.get_window_extent(renderer)
        for t in ax.texts:
            box = t.get_window_extent(renderer)
            assert frame.x0 - 1 <= box.x0 and box.x1 <= frame.x1 + 1 and frame.y0 - 1 <= box.y0 and box.y1 <= frame.y1 + 1
    assert _texts_outside(pic.figure) == []
    assert "how many regions hold each configuration" in pic.figure.axes[0].get_title()
    # the overview's counts against the exact existence rule, at nodes clear of every boundary
    xs, ys, counts = pic.counts
    gx, gy = np.meshgrid(xs, ys)
    truth = sum(flush_state_exists(house, DEVICE, r.palm, r.edge, gx.ravel(), gy.ravel()).astype(int)
                for r in region_map.values()).reshape(gx.shape)
    clear = np.ones(gx.shape, dtype=bool)
    for r in region_map.values():
        clear &= shapely.distance(r.boundary, shapely.points(gx, gy)) > 0.05
    # R:0-1's notch near (81, 54.5), narrower than the region grid, is wrong in the map (a known limit:
    # tests/test_regions_slivers.py's strict xfail); the overview draws the map, so it is left out here
    clear &= ~((gx > 80.0) & (gx < 82.0) & (gy > 53.5) & (gy < 55.5))
    assert clear.sum() > 0.9 * clear.size and np.array_equal(counts[clear], truth[clear])
    rows, cols = np.nonzero(clear & (gx + gy < 179.0))
    for k in np.random.default_rng(3).choice(len(rows), 20, replace=False):  # and against the states there
        here = stable_states(house, DEVICE, DEVICE.configuration(xs[cols[k]], ys[rows[k]]))
        assert counts[rows[k], cols[k]] == sum(len(s.identities) for s in here if s.on_palms)
    width, _ = _png_size(save_figure(pic.figure, tmp_path / "crowded.png", dpi=30))
    assert width == round(30 * pic.figure.get_size_inches()[0])


def path_area_of(pic, label: str) -> float:
    return path_area(pic.fills[label].get_path())


# --- transition graph ------------------------------------------------------------------------

def test_the_graph_picture_draws_every_edge_in_the_style_of_its_usability(house, region_map, house_plan, tmp_path):
    graph = transition_graph(house, DEVICE, 0.0, region_map)
    pic = draw_graph(house, DEVICE, graph=graph, plan=house_plan)
    assert set(pic.edges) == set(graph.edges)
    for (u, v), style in pic.edges.items():
        data = graph.edges[u, v]
        arrow = pic.arrows[(u, v)]
        dashed = arrow.get_linestyle() not in ("-", "solid")
        assert dashed == (not data["usable"]), (u, v)
        if data["usable"] and data["kinds"] == ["formation change"]:
            assert style == "formation change"
    pseudo = [n for n in PSEUDO_NODES if n in pic.positions]
    assert pseudo and max(pic.positions[n][1] for n in pseudo) < min(pic.positions[s][1] for s in region_map)
    assert {p for p in pic.positions if p.startswith("L:")} == {s for s in region_map if s.startswith("L:")}
    assert pic.plan_edges and pic.plan_edges <= set(graph.edges)
    assert ("L:4-0", "R:4-0") in pic.plan_edges  # the last move tips L:4-0 over into the goal
    width, height = _png_size(save_figure(pic.figure, tmp_path / "graph.png", dpi=60))
    assert width == 540 and height > 300


# --- storyboard ------------------------------------------------------------------------------

def test_the_storyboard_draws_each_expected_state_wedged_in_the_palms(house_plan, tmp_path):
    pic = draw_storyboard(house_plan)
    stages = [("start", house_plan.start_deg, [s.label for s in house_plan.start_states])]
    stages += [(f"waypoint {k}", s.waypoint_deg, list(s.expected)) for k, s in enumerate(house_plan.steps, 1)]
    assert [(p.stage, p.config_deg, p.label) for p in pic.panels] == [
        (name, tuple(q), label) for name, q, labels in stages for label in labels]
    for p in pic.panels:
        low_l, low_r = _wedged(p.outline, p.config_deg)
        assert low_l == pytest.approx(0.0, abs=1e-12) and low_r == pytest.approx(0.0, abs=1e-12)
        palm, edge = p.label.split(":")[0], tuple(int(v) for v in p.label.split(":")[1].split("-"))
        normal = DEVICE.configuration(*p.config_deg).palm_normal(palm)
        assert p.outline[list(edge)] @ normal == pytest.approx([0.0, 0.0], abs=1e-12)  # the labelled edge is flush
    assert pic.panels[-1].label == HOUSE_GOAL
    width, height = _png_size(save_figure(pic.figure, tmp_path / "story.png", dpi=50))
    assert width == round(50 * pic.figure.get_size_inches()[0]) and height > width / 2


def _texts_outside(fig) -> list[str]:
    """The visible texts of a drawn figure that reach beyond its edges (more than 1 pixel)."""
    from matplotlib.text import Text

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    undrawn = set()  # tick labels of hidden axes, or of ticks beyond an axis' limits, exist but are not drawn
    for ax in fig.axes:
        for labels, (lo, hi), k in ((ax.get_xticklabels(), sorted(ax.get_xlim()), 0),
                                    (ax.get_yticklabels(), sorted(ax.get_ylim()), 1)):
            undrawn |= {id(t) for t in labels if not ax.axison or not lo - 1e-9 <= t.get_position()[k] <= hi + 1e-9}
    out = []
    for t in fig.findobj(Text):
        if t.get_visible() and t.get_text().strip() and id(t) not in undrawn:
            box = t.get_window_extent(renderer)
            if box.x0 < -1 or box.y0 < -1 or box.x1 > width + 1 or box.y1 > height + 1:
                out.append(t.get_text())
    return out


@pytest.mark.parametrize("starts", [["L:4-0"], None], ids=["one column", "eight columns"])
def test_the_storyboard_titles_fit_in_the_figure(house, starts):
    """A one-column storyboard (a known start: one state per stage) had its title cut at both sides."""
    plan = plan_from_dict(_plan_doc(house, HOUSE_PATH, starts))
    pic = draw_storyboard(plan)
    columns = 1 if starts else 8
    assert {p.stage for p in pic.panels} == {"start", "waypoint 1", "waypoint 2", "waypoint 3"}
    assert len(pic.panels) == (4 if starts else 14)
    assert pic.figure.get_size_inches()[0] == pytest.approx(max(columns * 1.9 + 0.2, 5.2))
    assert _texts_outside(pic.figure) == []
    titles = [t.get_text() for t in [pic.figure._suptitle] + [f._suptitle for f in pic.figure.subfigs]]
    assert " ".join(titles[0].split()).startswith(f"house: plan to {HOUSE_GOAL} (3 waypoint(s), mu_max 0); the part")
    assert [t.split(":")[0] for t in titles[1:]] == ["start", "waypoint 1", "waypoint 2", "waypoint 3"]


# --- animation -------------------------------------------------------------------------------

def test_the_animation_follows_a_start_state_to_the_goal(house, house_plan, tmp_path):
    anim = animate_plan(house_plan, start="L:4-0", step_deg=5.0)
    assert anim.outcome == "resting" and anim.final == HOUSE_GOAL
    assert anim.transitions == [("L:4-0", "R:4-0")]
    for f in anim.frames:  # the part always rests on both palms
        low = _wedged(world_outline(house, f.theta, f.position), f.config_deg)
        assert low == pytest.approx((0.0, 0.0), abs=1e-12)
    waypoints = [f.config_deg for f in anim.frames if f.phase == "waypoint"]
    assert list(dict.fromkeys(waypoints)) == [tuple(w) for w in house_plan.waypoints]
    descent = [f for f in anim.frames if f.phase == "transition"]
    config = DEVICE.configuration(*descent[0].config_deg)
    energies = [potential(house, config, f.theta) for f in descent]
    assert energies[-1] < energies[0] and max(energies) <= potential(house, config, descent[0].theta) + 1e-12
    out = anim.save(tmp_path / "run.gif", dpi=40)
    assert out.read_bytes()[:6] in GIF_MAGICS
    with Image.open(out) as im:
        assert im.n_frames > 10 and im.size == (384, 216)


def test_animation_requests_are_checked(house_plan, tmp_path):
    with pytest.raises(PlanningError, match=r"'R:0-1' is not a start state of the plan"):
        animate_plan(house_plan, start="R:0-1")
    with pytest.raises(PlanningError, match=r"animation step must be a positive number of degrees, got 0"):
        animate_plan(house_plan, step_deg=0)
    anim = animate_plan(house_plan, step_deg=30.0)
    with pytest.raises(PlanningError, match=r"suffix must be one of \.gif, got '\.png' \(the animation is written as a GIF\)"):
        anim.save(tmp_path / "run.png")


# --- show and the command line ---------------------------------------------------------------

def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="palmopt show")
    configure_show_parser(parser)
    args = parser.parse_args(argv)
    return args.run(args)


def test_show_writes_each_picture_kind_from_the_command_line(plan_file, tmp_path, capsys):
    assert _run(["--out", str(tmp_path / "u.png"), "--what", "potential", "--phi-left", "30", "--phi-right", "50",
                 "--dpi", "40"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {tmp_path / 'u.png'}"
    assert _png_size(tmp_path / "u.png") == (400, 208)
    assert _run([str(plan_file), "--out", str(tmp_path / "story.pdf"), "--what", "storyboard"]) == 0
    assert (tmp_path / "story.pdf").read_bytes()[:5] == b"%PDF-"
    assert _run([str(plan_file), "--out", str(tmp_path / "run.gif"), "--what", "animation", "--start", "R:1-2",
                 "--step-deg", "10", "--dpi", "30"]) == 0
    with Image.open(tmp_path / "run.gif") as im:
        assert im.format == "GIF" and im.n_frames > 5


def test_show_draws_a_plan_at_its_start_configuration_and_a_part_file_s_regions(plan_file, house, region_map, tmp_path,
                                                                                  monkeypatch):
    plan = load_source(plan_file)
    assert plan.goal == HOUSE_GOAL and isinstance(load_source(None), Part)
    out = show(plan, tmp_path / "u.svg", what="potential")
    assert "40, phi_R = 40" in out.read_text()  # the plan's start configuration, in the title
    part_file = tmp_path / "house.json"
    part_file.write_text(json.dumps(part_to_dict(house)))
    assert isinstance(load_source(part_file), Part)
    monkeypatch.setattr(sys.modules["palmopt.regions"], "regions", lambda part, device, **kw: region_map)  # once per module
    assert _run([str(part_file), "--out", str(tmp_path / "r.png"), "--states", "L:0-1", "--phi-left", "20", "--dpi", "40"]) == 0
    assert _png_size(tmp_path / "r.png") == (256, 256)
    with pytest.raises(PlanningError, match=r"no region for state\(s\) 'L:9-9'"):
        _run(["--out", str(tmp_path / "r2.png"), "--states", "L:0-1, L:9-9"])


@pytest.mark.parametrize("argv, error, message", [
    (["--out", "x.png", "--what", "histogram"], PlanningError, r"unknown picture 'histogram'; choose one of potential, regions"),
    (["--out", "x.jpg", "--what", "potential"], PlanningError, r"cannot write a picture as 'x\.jpg': the suffix must be one of \.pdf, \.png, \.svg"),
    (["--out", "x.gif", "--what", "graph"], PlanningError, r"\(\.gif is only for the animation\)"),
    (["--out", "x", "--what", "potential"], PlanningError, r"got 'none'"),
    (["--out", "x.png", "--what", "storyboard"], PlanningError, r"the storyboard picture needs a plan file \(palmopt-plan/1\); 'house' is a part"),
    (["--out", "x.gif", "--what", "animation"], PlanningError, r"the animation picture needs a plan file"),
    (["--out", "x.png", "--what", "graph", "--phi-left", "20"], PlanningError, r"--phi-left/--phi-right does not apply to the graph picture"),
    (["--out", "x.png", "--what", "potential", "--start", "L:0-1"], PlanningError, r"--start does not apply to the potential picture \(only to animation\)"),
    (["--out", "x.png", "--what", "graph", "--mu-max", "-1"], PlanningError, r"--mu-max must be in \[0, 2\], got -1"),
    (["--out", "x.png", "--what", "potential", "--dpi", "5"], PlanningError, r"dpi must be an integer in \[20, 600\], got 5"),
    (["--out", "x.png", "--what", "potential", "--phi-left", "95"], DeviceError, r"phi_left 95 deg is outside the left palm's joint limits"),
    (["--out", "x.png", "--phi-left", "120"], DeviceError, r"phi_left 120 deg is outside"),
    (["/nonexistent/part.json", "--out", "x.png"], PartError, r"cannot read part or plan file '/nonexistent/part\.json': No such file"),
])
def test_bad_show_requests_are_one_line_errors(argv, error, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(error, match=message):
        _run(argv)
    assert not any(tmp_path.iterdir())  # nothing is written for a bad request


def test_files_that_are_neither_part_nor_plan_are_refused(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(PartError, match=r"file '.*bad\.json' is not valid JSON: Expecting property name"):
        load_source(bad)
    bad.write_text(json.dumps({"format": "palmopt-frame/1"}))
    with pytest.raises(PartError, match=r"has format 'palmopt-frame/1'; palmopt show reads 'palmopt-part/1' and 'palmopt-plan/1'"):
        load_source(bad)
    bad.write_text(json.dumps({"format": PLAN_FORMAT, "part": {}}))
    with pytest.raises(PlanningError, match=r"not a valid palmopt-plan/1 file"):
        load_source(bad)


def test_show_is_mounted_in_the_palmopt_command(tmp_path, capsys):
    from palmopt import cli

    assert "show" in [name for name, _, _ in cli._mounted_commands()]
    assert cli.main(["show", "--out", str(tmp_path / "x.png"), "--what", "nothing"]) == 2
    assert capsys.readouterr().err.strip() == "palmopt: error: unknown picture 'nothing'; choose one of potential, regions, graph, storyboard, animation"
