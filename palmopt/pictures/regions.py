"""Picture of the region map in the (phi_L, phi_R) plane, optionally with a plan's path.

The regions overlap (one palm configuration holds several states), so the picture has two parts:

* an overview: every region as a translucent fill with an outline in its state's colour, a legend,
  and the plan's path (start configuration, then the waypoints joined by straight lines, numbered);
* one panel per state: its region with every boundary piece drawn in the style of its kind
  (transition, formation change, left the palms, joint limit, uncertain) and labelled with what
  crossing it outwards leads to, and the plan's path faintly.

With a single state only its labelled panel is drawn.

A map of many states (more than ``FULL_LABELS_MAX_REGIONS``, e.g. the 20-gon's 40) cannot show 40
overlapping outlines or every piece's label: there the overview shows how many regions hold each
configuration (the colour key beside it; a double flush counts in both its regions), the legend lists the kinds of piece only (each
panel's title names its state in its colour), and each panel labels one piece per outcome, the
longest, at most ``CROWDED_LABELS_PER_PANEL`` of them; its x-axis label says how many outcomes
were left unlabelled, and the title says the rule. In every map, a label that would be pushed
out of its panel to clear the others is left out instead.

Example (computing the region map takes a few seconds, so not run as a doctest)::

    from palmopt.parts import default_part
    from palmopt.device import Device
    pic = draw_regions(default_part(), Device(), states=["L:0-1"])
    pic.figure.savefig("L01.png")
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import shapely
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.colors import to_hex, to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, PathPatch
from matplotlib.text import Text

from ..device import Device
from ..errors import PlanningError
from ..part import Part
from ..planner import Plan
from ..regions import Region, domain, regions
from .drawing import colour_of, declutter, geometry_patch, new_figure

#: Line style of each kind of boundary piece: (colour, linestyle, linewidth).
PIECE_STYLES: dict[str, tuple[str, object, float]] = {
    "transition": ("#111111", "-", 1.8),
    "formation change": ("#1f5fd6", (0, (4, 2)), 1.8),
    "left the palms": ("#e07b00", (0, (6, 2, 1.5, 2)), 1.8),
    "joint limit": ("#9a9a9a", (0, (1, 1.5)), 1.2),
    "uncertain": ("#d62728", (0, (1, 1)), 2.6),
}
#: Pieces shorter than this (degrees) are drawn but not labelled.
MIN_LABELLED_PIECE_DEG = 3.0
OVERVIEW_ALPHA = 0.06
PANEL_COLUMNS = 4
PANEL_INCHES = 3.4
#: How far a piece's label sits inside its region, as a fraction of the plane's size.
LABEL_INSET = 0.035
#: Maps of up to this many states label every piece and draw every region in the overview.
FULL_LABELS_MAX_REGIONS = 12
#: In a larger map: at most this many piece labels per panel (one per outcome, on its longest piece).
CROWDED_LABELS_PER_PANEL = 8
#: Grid step (degrees) of the overview's count of states in a larger map.
COUNT_STEP_DEG = 0.5


@dataclass
class RegionPicture:
    """The figure and what is drawn on it (degrees).

    ``labels``: the states drawn, in order; ``fills``: each state's filled patch in the overview
    (or in its panel: a single state, or a map of more than ``FULL_LABELS_MAX_REGIONS`` states);
    ``pieces``: per state, (kind, outcome text, label position or None) for every boundary piece
    (None: not labelled); ``path``: the plan's start configuration then its waypoints;
    ``crowded``: the map was drawn with the rules for many states (see the module);
    ``unlabelled``: per state, how many of its outcomes got no label; ``counts``: in a crowded
    map, the overview's grid (phi_L values, phi_R values) and number of regions holding each node.
    """

    figure: Figure
    labels: list[str] = field(default_factory=list)
    fills: dict[str, PathPatch] = field(default_factory=dict)
    pieces: dict[str, list[tuple[str, str, tuple[float, float] | None]]] = field(default_factory=dict)
    path: list[tuple[float, float]] = field(default_factory=list)
    crowded: bool = False
    unlabelled: dict[str, int] = field(default_factory=dict)
    counts: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _piece_text(kind: str, next_label: str | None) -> str:
    if next_label is not None:
        return ("= " if kind == "formation change" else "to ") + next_label
    return {"left the palms": "off palms", "uncertain": "uncertain"}.get(kind, "")


def _label_point(region: Region, piece, device: Device) -> tuple[float, float]:
    """The middle of a piece, moved a little into its region and kept inside the plane."""
    line = piece.line
    mid = np.asarray(line.interpolate(0.5, normalized=True).coords[0])
    a = np.asarray(line.interpolate(max(0.0, 0.5 * line.length - 0.5)).coords[0])
    b = np.asarray(line.interpolate(min(line.length, 0.5 * line.length + 0.5)).coords[0])
    t = b - a
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    inset = LABEL_INSET * max(l1 - l0, r1 - r0)
    p = mid
    if np.hypot(*t) > 0:
        normal = np.array([-t[1], t[0]]) / np.hypot(*t)
        if not region.contains(*(mid + 0.05 * normal)):
            normal = -normal
        p = mid + inset * normal
    return (float(np.clip(p[0], l0 + inset, l1 - inset)), float(np.clip(p[1], r0 + inset, r1 - inset)))


def _alignment(at: tuple[float, float], device: Device) -> dict[str, str]:
    """Text alignment that keeps a label near the plane's edges inside it."""
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    fx, fy = (at[0] - l0) / (l1 - l0), (at[1] - r0) / (r1 - r0)
    return {"ha": "right" if fx > 0.8 else ("left" if fx < 0.2 else "center"),
            "va": "top" if fy > 0.9 else ("bottom" if fy < 0.1 else "center")}


def _setup_plane(ax: Axes, device: Device, fontsize: float) -> None:
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    outline = geometry_patch(domain(device), facecolor="none", edgecolor="#bbbbbb", lw=0.8, zorder=0)
    if outline is not None:
        ax.add_patch(outline)
    pad = 0.02 * max(l1 - l0, r1 - r0)
    ax.set_xlim(l0 - pad, l1 + pad)
    ax.set_ylim(r0 - pad, r1 + pad)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=fontsize)
    ax.set_xlabel("phi_L (deg)", fontsize=fontsize + 0.5, labelpad=1)
    ax.set_ylabel("phi_R (deg)", fontsize=fontsize + 0.5, labelpad=1)


def _draw_path(ax: Axes, path: list[tuple[float, float]], faint: bool) -> None:
    """The plan's path: bold with the start S, numbered waypoints and arrows, or faint (panels)."""
    if not path:
        return
    xy = np.array(path)
    ax.plot(xy[:, 0], xy[:, 1], color="black", lw=0.8 if faint else 1.8, alpha=0.45 if faint else 1.0, zorder=8)
    if faint:
        ax.plot(xy[1:, 0], xy[1:, 1], "o", ms=2.5, color="black", alpha=0.45, zorder=8)
        ax.plot(xy[:1, 0], xy[:1, 1], "s", ms=3.5, color="black", alpha=0.45, zorder=8)
        return
    for a, b in zip(xy[:-1], xy[1:]):  # direction of travel at the middle of each move
        m = 0.5 * (a + b)
        ax.annotate("", xy=m + 0.01 * (b - a), xytext=m - 0.01 * (b - a),
                    arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.4, "mutation_scale": 14}, zorder=9)
    ax.plot(xy[:1, 0], xy[:1, 1], "s", ms=11, mfc="white", mec="black", mew=1.5, zorder=9)
    ax.text(xy[0, 0], xy[0, 1], "S", ha="center", va="center", fontsize=7.5, fontweight="bold", zorder=10)
    for (x, y), numbers in _numbered_stops(path[1:]):  # a configuration visited twice shows both numbers ("1,5")
        text = ",".join(map(str, numbers))
        ax.plot([x], [y], "o", ms=13 + 4 * (len(text) - 1), mfc="white", mec="black", mew=1.5, zorder=9)
        ax.text(x, y, text, ha="center", va="center", fontsize=8 if len(text) == 1 else 7, fontweight="bold", zorder=10)


def _numbered_stops(waypoints: list[tuple[float, float]]) -> list[tuple[tuple[float, float], list[int]]]:
    """Each distinct waypoint with the numbers (from 1) of the steps that stop there, in order.

    >>> _numbered_stops([(30.0, 10.0), (60.0, 60.0), (30.0, 10.0)])
    [((30.0, 10.0), [1, 3]), ((60.0, 60.0), [2])]
    """
    stops: dict[tuple[float, float], list[int]] = {}
    for k, (x, y) in enumerate(waypoints, 1):
        stops.setdefault((round(float(x), 9), round(float(y), 9)), []).append(k)
    return list(stops.items())


def _readable(colour: str) -> str:
    """``colour``, darkened if it is too light to read as text on white (the light half of the palette)."""
    r, g, b = to_rgb(colour)
    luminance = 0.2126 * r + 0.7152 * g + 0.0722 * b
    if luminance <= 0.55:
        return colour
    k = 0.55 / luminance
    return to_hex((r * k, g * k, b * k))


def _labelled_pieces(region: Region, crowded: bool) -> tuple[set[int], int]:
    """Indices of the pieces to label, and how many outcomes are left without a label.

    Every piece with a text and at least ``MIN_LABELLED_PIECE_DEG`` long; in a crowded map only the
    longest piece of each outcome, at most ``CROWDED_LABELS_PER_PANEL`` outcomes (longest first).
    """
    candidates = [k for k, p in enumerate(region.pieces) if _piece_text(p.kind, p.next_label)
                  and p.line.length >= MIN_LABELLED_PIECE_DEG]
    if not crowded:
        return set(candidates), 0
    longest: dict[str, int] = {}
    for k in sorted(candidates, key=lambda k: -region.pieces[k].line.length):
        longest.setdefault(_piece_text(region.pieces[k].kind, region.pieces[k].next_label), k)
    outcomes = {_piece_text(p.kind, p.next_label) for p in region.pieces} - {""}
    chosen = list(longest.values())[:CROWDED_LABELS_PER_PANEL]
    return set(chosen), len(outcomes) - len(chosen)


def _draw_panel(ax: Axes, part: Part, device: Device, region: Region, path: list[tuple[float, float]],
                fontsize: float, crowded: bool = False) -> tuple[PathPatch | None, list[tuple[str, str, Text | None]], int]:
    colour = colour_of(part, region.label)
    _setup_plane(ax, device, fontsize)
    fill = geometry_patch(region.geometry, facecolor=colour, alpha=0.28, edgecolor="none", zorder=1)
    if fill is not None:
        ax.add_patch(fill)
    chosen, unlabelled = _labelled_pieces(region, crowded)
    if unlabelled:
        ax.set_xlabel(f"phi_L (deg); {unlabelled} outcome(s) not labelled", fontsize=fontsize + 0.5, labelpad=1)
    drawn = []
    for index, piece in enumerate(region.pieces):
        c, ls, lw = PIECE_STYLES.get(piece.kind, PIECE_STYLES["uncertain"])
        xy = np.asarray(piece.line.coords)
        ax.plot(xy[:, 0], xy[:, 1], color=c, ls=ls, lw=lw, zorder=4, solid_capstyle="butt")
        if piece.kind == "uncertain":  # often tiny: a cross keeps it visible
            m = piece.line.interpolate(0.5, normalized=True)
            ax.plot([m.x], [m.y], marker="x", ms=6, mew=1.6, color=c, zorder=6, clip_on=False)
        text = _piece_text(piece.kind, piece.next_label)
        artist = None
        if index in chosen:
            at = _label_point(region, piece, device)
            artist = ax.text(*at, text, fontsize=fontsize - 0.5, color=c, zorder=8.5, **_alignment(at, device),
                             bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
        drawn.append((piece.kind, text, artist))
    _draw_path(ax, path, faint=True)
    ax.set_title(region.label, fontsize=fontsize + 2, color=_readable(colour), fontweight="bold", pad=3)
    return fill, drawn, unlabelled


def _chosen(region_map: dict[str, Region], states: Sequence[str] | None) -> list[str]:
    if states is None:
        return list(region_map)
    unknown = [s for s in states if s not in region_map]
    if unknown:
        raise PlanningError(f"no region for state(s) {', '.join(map(repr, unknown))}; the part's states are "
                            f"{', '.join(region_map)}")
    if not states:
        raise PlanningError("no states chosen for the region map")
    return list(dict.fromkeys(states))


def draw_regions(part: Part, device: Device, region_map: dict[str, Region] | None = None, plan: Plan | None = None,
                 states: Sequence[str] | None = None, mark_deg: tuple[float, float] | None = None,
                 crowded: bool | None = None) -> RegionPicture:
    """Draw the region map of ``part`` (all states or the chosen ``states``), with ``plan``'s path.

    Parameters
    ----------
    part, device
        The part and the device (its joint limits bound the plane).
    region_map
        From :func:`palmopt.regions.regions`; computed if not given.
    plan
        A plan of this part: its start configuration and waypoints are drawn.
    states
        State labels to draw (default: every region); an unknown label is a :class:`PlanningError`.
    mark_deg
        A configuration (phi_L, phi_R) to mark with a star.
    crowded
        Draw with the rules for many states (see the module); default: when more than
        ``FULL_LABELS_MAX_REGIONS`` states are drawn. Ignored for a single state.
    """
    region_map = region_map if region_map is not None else regions(part, device)
    labels = _chosen(region_map, states)
    path = [plan.start_deg, *plan.waypoints] if plan is not None else []
    n = len(labels)
    if n == 1:
        fig = new_figure(6.4, 6.4)
        ax = fig.add_subplot()
        pic = RegionPicture(fig, labels, path=path)
        fill, drawn, _ = _draw_panel(ax, part, device, region_map[labels[0]], [], fontsize=9.0)
        _draw_path(ax, path, faint=False)
        if fill is not None:
            pic.fills[labels[0]] = fill
        _mark(ax, mark_deg)
        _legend(fig, part, [], path, mark_deg)
        ax.set_title(f"{part.name}: region of {labels[0]}" + (f"; plan to {plan.goal}" if plan is not None else ""),
                     fontsize=11, color=_readable(colour_of(part, labels[0])), fontweight="bold", pad=4)
        marks = [(ax, x, y, 15.0) for x, y in path] + ([(ax, *mark_deg, 15.0)] if mark_deg is not None else [])
        _place_labels(pic, {labels[0]: drawn}, {labels[0]: marks})
        return pic

    crowded = n > FULL_LABELS_MAX_REGIONS if crowded is None else bool(crowded)
    cols = PANEL_COLUMNS
    cells_beside = 2 * (cols - 2)  # the overview takes a 2 x 2 block at the top left
    rows = 2 + max(0, math.ceil((n - cells_beside) / cols))
    fig = new_figure(cols * PANEL_INCHES, rows * PANEL_INCHES + 0.9)
    grid = fig.add_gridspec(rows, cols)
    overview = fig.add_subplot(grid[0:2, 0:2])
    pic = RegionPicture(fig, labels, path=path, crowded=crowded)
    _setup_plane(overview, device, 9.0)
    if crowded:
        pic.counts = _draw_counts(fig, overview, device, [region_map[label] for label in labels])
    else:
        for label in labels:
            colour = colour_of(part, label)
            fill = geometry_patch(region_map[label].geometry, facecolor=colour, alpha=OVERVIEW_ALPHA, edgecolor="none", zorder=1)
            line = geometry_patch(region_map[label].geometry, facecolor="none", edgecolor=colour, lw=1.5, zorder=2)
            if fill is not None and line is not None:
                overview.add_patch(fill)
                overview.add_patch(line)
                pic.fills[label] = fill
    _draw_path(overview, path, faint=False)
    _mark(overview, mark_deg)
    title = f"{part.name}: {n} equivalence regions" + (f"; plan to {plan.goal}" if plan is not None else "")
    if crowded:
        title += (f"\noverview: how many regions hold each configuration; panels label each outcome once,\n"
                  f"on its longest piece (at least {MIN_LABELLED_PIECE_DEG:g} deg), at most {CROWDED_LABELS_PER_PANEL} per panel")
    overview.set_title(title, fontsize=11, pad=4)
    cells = [(r, c) for r in range(2) for c in range(2, cols)] + [(r, c) for r in range(2, rows) for c in range(cols)]
    panels = {}
    for label, (r, c) in zip(labels, cells):
        ax = fig.add_subplot(grid[r, c])
        fill, panels[label], pic.unlabelled[label] = _draw_panel(ax, part, device, region_map[label], path,
                                                                  fontsize=7.0, crowded=crowded)
        if crowded and fill is not None:
            pic.fills[label] = fill
    _legend(fig, part, [] if crowded else labels, path, mark_deg, states_named=not crowded)
    _place_labels(pic, panels)
    return pic


def _draw_counts(fig: Figure, ax: Axes, device: Device, region_list: list[Region]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The overview of a crowded map: how many of the regions hold each configuration; returns
    the grid (phi_L values, phi_R values) and the counts, ``counts[i, j]`` at (xs[j], ys[i])."""
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    xs = np.arange(l0, l1 + 1e-9, COUNT_STEP_DEG)
    ys = np.arange(r0, r1 + 1e-9, COUNT_STEP_DEG)
    gx, gy = np.meshgrid(xs, ys)
    count = np.zeros(gx.shape, dtype=int)
    for region in region_list:
        count += shapely.contains_xy(region.geometry, gx, gy)
    inside = shapely.intersects_xy(domain(device), gx, gy)  # the plane, its edges included
    shown = np.ma.masked_where(~inside | (count == 0), count)
    top = max(1, int(count.max()))
    cmap = colormaps["viridis"].resampled(top)
    image = ax.pcolormesh(xs, ys, shown, cmap=cmap, vmin=0.5, vmax=top + 0.5, shading="nearest", zorder=1,
                          rasterized=True)
    bar = fig.colorbar(image, ax=ax, shrink=0.8, pad=0.02, ticks=range(1, top + 1, max(1, top // 10)))
    bar.set_label("regions holding the configuration", fontsize=9)
    bar.ax.tick_params(labelsize=8)
    return xs, ys, count


def _place_labels(pic: RegionPicture, panels: dict[str, list[tuple[str, str, Text | None]]],
                  marks: dict[str, list] | None = None) -> None:
    """Push overlapping piece labels apart (per panel, and off the numbered waypoints) and record
    where they ended up."""
    declutter(pic.figure, [[t for _, _, t in drawn if t is not None] for drawn in panels.values()], -1,
              obstacles=[(marks or {}).get(label, []) for label in panels])
    renderer = pic.figure.canvas.get_renderer()
    for label, drawn in panels.items():  # a label pushed out of its panel is left out
        for k, (kind, text, t) in enumerate(drawn):
            if t is not None and not _within(t, renderer):
                t.remove()
                drawn[k] = (kind, text, None)
    for label, drawn in panels.items():
        pic.pieces[label] = [(kind, text, None if t is None else tuple(map(float, t.get_position())))
                             for kind, text, t in drawn]


def _within(text: Text, renderer) -> bool:
    """Whether a label lies wholly inside its axes (1 pixel of slack)."""
    box, frame = text.get_window_extent(renderer), text.axes.get_window_extent(renderer)
    return box.x0 >= frame.x0 - 1 and box.x1 <= frame.x1 + 1 and box.y0 >= frame.y0 - 1 and box.y1 <= frame.y1 + 1


def _mark(ax: Axes, mark_deg: tuple[float, float] | None) -> None:
    if mark_deg is not None:
        ax.plot([mark_deg[0]], [mark_deg[1]], marker="*", ms=15, mfc="gold", mec="black", ls="", zorder=11)


def _legend(fig: Figure, part: Part, labels: list[str], path, mark_deg, states_named: bool = True) -> None:
    handles: list = [Patch(facecolor=colour_of(part, s), edgecolor=colour_of(part, s), alpha=0.6, label=s) for s in labels]
    for kind, (c, ls, lw) in PIECE_STYLES.items():
        marker = {"marker": "x", "ms": 6, "mew": 1.6} if kind == "uncertain" else {}
        handles.append(Line2D([], [], color=c, ls=ls, lw=lw, label=kind, **marker))
    if path:
        handles.append(Line2D([], [], color="black", lw=1.8, marker="o", mfc="white", label="plan: start S, waypoints 1, 2, ..."))
    if mark_deg is not None:
        handles.append(Line2D([], [], ls="", marker="*", ms=12, mfc="gold", mec="black",
                              label=f"({mark_deg[0]:g}, {mark_deg[1]:g}) deg"))
    ncol = min(len(handles), 8 if labels else 3)
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=8.5, frameon=False,
               title="states (overview fills)   |   boundary pieces: what crossing outwards does" if labels else
               "boundary pieces: what crossing outwards does" + ("" if states_named else
                                                                 " (each panel's title names its state)"),
               title_fontsize=8.5)
