"""One entry point for every picture: what ``palmopt show`` runs.

:func:`load_source` reads a part or a plan file (told apart by its ``format`` field);
:func:`show` checks the request (picture kind, output suffix, options that apply to it) before
any heavy computation, draws the picture and writes it.

>>> from palmopt.parts import default_part
>>> show(default_part(), "u.png", what="histogram")
Traceback (most recent call last):
    ...
palmopt.errors.PlanningError: unknown picture 'histogram'; choose one of potential, regions, graph, storyboard, animation
>>> show(default_part(), "u.jpg", what="potential")
Traceback (most recent call last):
    ...
palmopt.errors.PlanningError: cannot write a picture as 'u.jpg': the suffix must be one of .pdf, .png, .svg, got '.jpg'
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Sequence

from ..device import HOME_DEG, Device
from ..errors import PartError, PlanningError
from ..part import Part
from ..part_io import MAX_FILE_BYTES, PART_FORMAT, part_from_dict
from ..parts import default_part
from ..plan_io import PLAN_FORMAT, plan_from_dict
from ..planner import Plan
from .drawing import DEFAULT_DPI, output_format, save_figure

PICTURES = ("potential", "regions", "graph", "storyboard", "animation")
PLAN_ONLY = ("storyboard", "animation")


def load_source(path: str | os.PathLike[str] | None) -> Part | Plan:
    """The part or plan in a ``palmopt-part/1`` or ``palmopt-plan/1`` file; None: the default part.

    Every problem is one line: a :class:`PartError` for a file that cannot be read or is neither
    format, the readers' own errors for a bad part (PartError) or plan (PlanningError).
    """
    if path is None:
        return default_part()
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise PartError(f"file '{p}' is {size} bytes; the limit is {MAX_FILE_BYTES} bytes")
        text = p.read_text(encoding="utf-8")
    except PartError:
        raise
    except UnicodeDecodeError as exc:
        raise PartError(f"file '{p}' is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise PartError(f"cannot read part or plan file '{p}': {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PartError(f"file '{p}' is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    fmt = data.get("format") if isinstance(data, dict) else None
    if fmt == PLAN_FORMAT:
        return plan_from_dict(data, source=str(p))
    if fmt == PART_FORMAT:
        return part_from_dict(data, source=str(p))
    raise PartError(f"file '{p}' has format {fmt!r}; palmopt show reads {PART_FORMAT!r} and {PLAN_FORMAT!r} files")


def _check(source: Part | Plan, out, what: str, phi_deg, start, mu_max, states, step_deg) -> None:
    if what not in PICTURES:
        raise PlanningError(f"unknown picture {what!r}; choose one of {', '.join(PICTURES)}")
    output_format(out, animated=what == "animation")
    if what in PLAN_ONLY and not isinstance(source, Plan):
        raise PlanningError(f"the {what} picture needs a plan file ({PLAN_FORMAT}); "
                            f"'{source.name}' is a part (make a plan with 'palmopt plan')")
    for name, value, fits in (("--phi-left/--phi-right", phi_deg, ("potential", "regions")),
                              ("--start", start, ("animation",)), ("--mu-max", mu_max, ("graph",)),
                              ("--states", states, ("regions",)), ("--step-deg", step_deg, ("animation",))):
        if value is not None and what not in fits:
            raise PlanningError(f"{name} does not apply to the {what} picture (only to {' and '.join(fits)})")
    if mu_max is not None and not (math.isfinite(mu_max) and 0.0 <= mu_max <= 2.0):
        raise PlanningError(f"--mu-max must be in [0, 2], got {mu_max:g}")


def _configuration(phi_deg, plan: Plan | None) -> tuple[float, float]:
    """The given palm angles, each missing one from the plan's start (or home 45, 45)."""
    base = plan.start_deg if plan is not None else HOME_DEG
    given = phi_deg or (None, None)
    return (float(base[0] if given[0] is None else given[0]), float(base[1] if given[1] is None else given[1]))


def show(source: Part | Plan, out: str | os.PathLike[str], what: str = "regions",
         phi_deg: tuple[float | None, float | None] | None = None, start: str | None = None,
         mu_max: float | None = None, states: Sequence[str] | None = None, dpi: int | None = None,
         step_deg: float | None = None) -> Path:
    """Draw one picture of a part or a plan and write it to ``out``; returns the path.

    Parameters
    ----------
    source
        A :class:`Part` or a :class:`Plan` (its part, device and path are drawn).
    out
        Output file: ``.png``, ``.svg`` or ``.pdf``; ``.gif`` for the animation.
    what
        ``potential``, ``regions``, ``graph``, ``storyboard`` (plan) or ``animation`` (plan).
    phi_deg
        (phi_L, phi_R) in degrees, either may be None: the potential's configuration (default
        the plan's start, else home 45, 45) or a configuration marked on the region map.
    start, step_deg
        The animation's start state (default the plan's first) and palm motion per frame.
    mu_max
        The graph's friction bound (default the plan's, else the part's).
    states
        The region map's states (default all).
    dpi
        Resolution of raster output (default 100; 80 for the animation).
    """
    if phi_deg is not None and all(v is None for v in phi_deg):
        phi_deg = None
    _check(source, out, what, phi_deg, start, mu_max, states, step_deg)
    if dpi is not None and not (isinstance(dpi, int) and 20 <= dpi <= 600):
        raise PlanningError(f"dpi must be an integer in [20, 600], got {dpi!r}")
    plan = source if isinstance(source, Plan) else None
    part = plan.part if plan is not None else source
    device = plan.device if plan is not None else Device()
    assert isinstance(part, Part)
    if what == "animation":
        from .animation import DEFAULT_DPI as ANIMATION_DPI
        from .animation import DEFAULT_STEP_DEG, animate_plan

        assert plan is not None
        anim = animate_plan(plan, start, DEFAULT_STEP_DEG if step_deg is None else step_deg)
        return anim.save(out, dpi=dpi or ANIMATION_DPI)
    dpi = dpi or DEFAULT_DPI
    if what == "storyboard":
        from .storyboard import draw_storyboard

        assert plan is not None
        return save_figure(draw_storyboard(plan).figure, out, dpi)
    if what == "potential":
        from .potential import draw_potential

        q = _configuration(phi_deg, plan)
        return save_figure(draw_potential(part, device, device.configuration(*q)).figure, out, dpi)
    mark = None
    if what == "regions" and phi_deg is not None:
        mark = _configuration(phi_deg, plan)
        device.configuration(*mark)  # checked like every configuration, before the region map is computed
    from ..progress import regions_with_bar

    region_map = regions_with_bar(part, device)  # a bar on a terminal: a many-sided part takes seconds
    if what == "graph":
        from .graph import draw_graph

        mu = mu_max if mu_max is not None else (plan.mu_max if plan is not None else None)
        return save_figure(draw_graph(part, device, mu, region_map, plan=plan).figure, out, dpi)
    from .regions import draw_regions

    return save_figure(draw_regions(part, device, region_map, plan=plan, states=states, mark_deg=mark).figure, out, dpi)
