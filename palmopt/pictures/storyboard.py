"""Picture of a plan as a storyboard: the part in the palms at the start and at every waypoint.

One row per stage (the start configuration, then each waypoint); in each row one panel per state
the plan expects there, showing the palms (segments of the device's palm length from the hinge at
the origin), the part in that state's pose (``State.theta`` and ``State.position``) with its vertex
numbers and centre of mass, and the state label as the caption. Every panel uses the same scale
and view, so the panels compare directly.

Example (needs a plan file; planning takes seconds)::

    from palmopt.plan_io import load_plan
    pic = draw_storyboard(load_plan("house.plan.json"))
    [(p.stage, p.label) for p in pic.panels][:2]
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass, field

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..errors import PlanningError
from ..planner import Plan
from ..states import State, stable_states
from .drawing import colour_of, draw_palms, draw_part, new_figure, world_outline

PANEL_INCHES = 1.9
MAX_COLUMNS = 8
#: The figure is at least this wide (inches), so that the titles of a one-column plan fit.
MIN_WIDTH_INCHES = 5.2
TITLE_FONTSIZE = 10.0
HEAD_FONTSIZE = 9.0
#: Line height of the titles, inches per point of font size (1.3 line spacing).
_LINE_INCHES_PER_PT = 1.3 / 72.0


@dataclass(frozen=True)
class StoryPanel:
    """One drawn panel: the stage, its configuration (degrees), the state and its pose."""

    stage: str
    config_deg: tuple[float, float]
    label: str
    theta_deg: float
    position: tuple[float, float]
    outline: np.ndarray


@dataclass
class StoryboardPicture:
    figure: Figure
    panels: list[StoryPanel] = field(default_factory=list)


def plan_stages(plan: Plan) -> list[tuple[str, tuple[float, float], list[State]]]:
    """(stage name, configuration in degrees, expected states) for the start and each waypoint."""
    stages = [("start", plan.start_deg, list(plan.start_states))]
    for k, step in enumerate(plan.steps, 1):
        config = plan.device.configuration(*step.waypoint_deg)
        here = stable_states(plan.part, plan.device, config)
        chosen = []
        for label in step.expected:
            state = next((s for s in here if label in s.identities or label == s.label), None)
            if state is None:
                raise PlanningError(f"step {k}: the expected state {label!r} does not exist at {step.waypoint_deg} deg")
            chosen.append(state)
        stages.append((f"waypoint {k}", step.waypoint_deg, chosen))
    return stages


def stage_moves(plan: Plan, k: int) -> str:
    """What the states did on the way to waypoint ``k`` (1-based): the distinct crossings, in order."""
    seen: dict[tuple[str, str, str], None] = {}
    for r in plan.steps[k - 1].transitions:
        seen.setdefault((r.from_label, r.to_label, r.kind), None)
    moves = [f"{a} -> {b}" for a, b, kind in seen if kind == "transition"]
    same = [f"{a} = {b}" for a, b, kind in seen if kind != "transition"]
    parts = ([f"transitions {', '.join(moves)}"] if moves else []) + ([f"formation changes {', '.join(same)}"] if same else [])
    return "; ".join(parts) if parts else "no transition on the way"


def _view(plan: Plan, stages) -> tuple[float, float, float, float]:
    """A square view around the hinge and every drawn pose, with a margin."""
    pts = [np.zeros((1, 2))]
    for _, _, states in stages:
        pts += [world_outline(plan.part, s.theta, s.position) for s in states]
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    size = float(max(hi - lo)) * 1.25 + 0.2 * plan.part.diameter
    centre = 0.5 * (lo + hi)
    return (centre[0] - size / 2, centre[0] + size / 2, centre[1] - size / 2, centre[1] + size / 2)


def _panel(ax: Axes, plan: Plan, config, state: State, view, fontsize: float) -> None:
    draw_palms(ax, config, plan.device, linewidth=2.5)
    draw_part(ax, plan.part, state.theta, state.position, colour_of(plan.part, state.label), fontsize=fontsize - 1.5)
    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[2], view[3])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_color("#cccccc")
    ax.set_title(state.label, fontsize=fontsize + 0.5, fontweight="bold", color=colour_of(plan.part, state.label), pad=2)
    ax.text(0.5, 0.02, f"theta {state.theta_deg:.1f} deg", transform=ax.transAxes, ha="center", va="bottom",
            fontsize=fontsize - 1.5, color="#555555")


def _wrap(text: str, width_in: float, fontsize: float) -> str:
    """``text`` wrapped to lines that fit ``width_in`` inches at ``fontsize`` points (an average
    character of DejaVu Sans is taken as 0.62 em wide, a little wider than it is)."""
    chars = max(16, int(width_in * 72.0 / (0.62 * fontsize)))
    return "\n".join(textwrap.fill(line, chars) for line in text.split("\n"))


def draw_storyboard(plan: Plan) -> StoryboardPicture:
    """Draw the plan's storyboard (see the module docstring).

    Titles are wrapped to the figure's width, which is at least ``MIN_WIDTH_INCHES``: a plan whose
    every stage expects one state (one column) keeps its title and stage headings whole.
    """
    stages = plan_stages(plan)
    view = _view(plan, stages)
    columns = min(MAX_COLUMNS, max(len(states) for _, _, states in stages))
    rows_per_stage = [max(1, math.ceil(len(states) / columns)) for _, _, states in stages]
    width = max(columns * PANEL_INCHES + 0.2, MIN_WIDTH_INCHES)
    text_width = width - 0.3
    title = _wrap(f"{plan.part.name}: plan to {plan.goal} ({len(plan.steps)} waypoint(s), mu_max {plan.mu_max:g}); "
                  f"the part in every expected state, palms {plan.device.palm_length:g} m from the hinge",
                  text_width, TITLE_FONTSIZE)
    heads = []
    for index, (name, deg, states) in enumerate(stages):
        head = _wrap(f"{name}: phi_L = {deg[0]:g}, phi_R = {deg[1]:g} deg; expected: {', '.join(s.label for s in states)}",
                     text_width, HEAD_FONTSIZE)
        if index > 0:
            head += "\n" + _wrap(f"on the way: {stage_moves(plan, index)}", text_width, HEAD_FONTSIZE)
        heads.append(head)
    heights = [rows * (PANEL_INCHES + 0.35) + (head.count("\n") + 1) * HEAD_FONTSIZE * _LINE_INCHES_PER_PT + 0.1
               for rows, head in zip(rows_per_stage, heads)]
    title_in = (title.count("\n") + 1) * TITLE_FONTSIZE * _LINE_INCHES_PER_PT + 0.2
    fig = new_figure(width, sum(heights) + title_in)
    fig.suptitle(title, fontsize=TITLE_FONTSIZE)
    subfigs = fig.subfigures(len(stages), 1, height_ratios=heights)
    pic = StoryboardPicture(fig)
    for subfig, (name, deg, states), nrows, head in zip(np.atleast_1d(subfigs), stages, rows_per_stage, heads):
        config = plan.device.configuration(*deg)
        subfig.suptitle(head, fontsize=HEAD_FONTSIZE, x=0.01, ha="left", linespacing=1.3)
        axes = subfig.subplots(nrows, columns, squeeze=False)
        for k, ax in enumerate(axes.ravel()):
            if k >= len(states):
                ax.axis("off")
                continue
            s = states[k]
            _panel(ax, plan, config, s, view, fontsize=8.5)
            pic.panels.append(StoryPanel(name, (float(deg[0]), float(deg[1])), s.label, float(s.theta_deg),
                                         (float(s.position[0]), float(s.position[1])),
                                         world_outline(plan.part, s.theta, s.position)))
    return pic
