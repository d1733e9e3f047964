"""The orientability report: which states of a part a robust sensorless plan can reach from an
unknown start, and why the others cannot be reached.

For every state of the part's region map the planner (:mod:`palmopt.planner`) is asked for a plan
from an unknown start (all of them share one search, so the cost is close to that of one plan).
States that the part's rotational symmetry maps onto each other have the same mechanics in every
configuration: every palm motion carries the pair to a pair, so no plan can tell them apart; they
are named as such instead of being searched.

>>> from palmopt.part import Part
>>> square = Part.from_vertices([[0, 0], [0.02, 0], [0.02, 0.02], [0, 0.02]])
>>> symmetry(square)[0], symmetric_labels(square, "L:0-1")
(4, ('L:1-2', 'L:2-3', 'L:3-0'))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .device import Device
from .errors import NoPlanError
from .part import Part
from .forked import checked_workers
from .planner import DEFAULT_CALIBRATION_DEG, DEFAULT_GRID_STEP_DEG, DEFAULT_SPEED_DEG_S, Plan, _setup, _solve, checked_request
from .regions import Region

SYMMETRY_TOLERANCE = 1e-6  # relative to the part's diameter: files round coordinates


def symmetry(part: Part) -> tuple[int, dict[int, int]]:
    """The order k of the part's rotational symmetry about its centre of mass (1: none) and the
    vertex map of the rotation by 360/k degrees (hull vertex index -> hull vertex index).

    >>> from palmopt.parts import default_part
    >>> symmetry(default_part())[0]
    1
    """
    hull = list(part.hull)
    points = np.asarray([part.vertices[i] for i in hull], dtype=float) - np.asarray(part.center_of_mass, dtype=float)
    tol = SYMMETRY_TOLERANCE * part.diameter
    for k in range(len(hull), 1, -1):
        if len(hull) % k:
            continue
        a = 2.0 * math.pi / k
        rotation = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        rotated = points @ rotation.T
        mapping = {}
        for i, p in zip(hull, rotated):
            d = np.hypot(*(points - p).T)
            j = int(np.argmin(d))
            if d[j] > tol:
                break
            mapping[i] = hull[j]
        else:
            return k, mapping
    return 1, {i: i for i in hull}


def symmetric_labels(part: Part, label: str) -> tuple[str, ...]:
    """The other state labels the part's rotational symmetry maps ``label`` onto (edge-flush labels
    such as ``"L:0-1"``), in rotation order."""
    k, mapping = symmetry(part)
    palm, edge = label.split(":")
    i, j = (int(v) for v in edge.split("-"))
    out = []
    for _ in range(k - 1):
        i, j = mapping[i], mapping[j]
        out.append(f"{palm}:{i}-{j}")
    return tuple(out)


@dataclass
class GoalReport:
    """Whether a robust sensorless plan reaches one state, with its length and weakest margins."""

    label: str
    reachable: bool
    moves: int | None = None
    margins: dict[str, float | None] = field(default_factory=dict)
    reason: str = ""
    symmetric_with: tuple[str, ...] = ()
    plan: Plan | None = None

    def to_dict(self) -> dict:
        p = self.plan
        return {"label": self.label, "reachable": self.reachable, "moves": self.moves, "weakest_margins": self.margins,
                "reason": self.reason, "symmetric_with": list(self.symmetric_with),
                "start": {"phi_left_deg": p.start_deg[0], "phi_right_deg": p.start_deg[1],
                          "states": [s.label for s in p.start_states]} if p else None,
                "waypoints": [list(w) for w in p.waypoints] if p else None}


@dataclass
class OrientabilityReport:
    """The answer of :func:`analyze` for one part."""

    part: str
    mu_max: float
    calibration_deg: float
    start_candidates: int
    symmetry_order: int
    goals: list[GoalReport]

    @property
    def reachable(self) -> list[str]:
        return [g.label for g in self.goals if g.reachable]

    def table(self) -> str:
        """The report as text: a header and one row per state."""
        sym = ("no rotational symmetry" if self.symmetry_order == 1
               else f"{self.symmetry_order}-fold rotational symmetry: states it maps onto each other cannot be told apart")
        lines = [f"{self.part}: {len(self.reachable)} of {len(self.goals)} states reachable by a robust sensorless plan "
                 f"from an unknown start ({self.start_candidates} candidate start configurations); mu_max {self.mu_max:g}, "
                 f"calibration {self.calibration_deg:g} deg; {sym}"]
        rows = [("state", "plan", "start", "moves", "calibration", "friction", "robust", "reason")]
        for g in self.goals:
            m = g.margins

            def fmt(key, unit=""):
                return "-" if m.get(key) is None else f"{m[key]:.3g}{unit}"

            start = f"({g.plan.start_deg[0]:g}, {g.plan.start_deg[1]:g})" if g.plan else "-"
            rows.append((g.label, "yes" if g.reachable else "no", start, str(g.moves) if g.moves is not None else "-",
                         fmt("calibration_deg", " deg"), fmt("friction"), fmt("robust"), g.reason))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
        lines += ["  ".join([c.ljust(w) for c, w in zip(r[:-1], widths)] + [r[-1]]).rstrip() for r in rows]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"part": self.part, "mu_max": self.mu_max, "calibration_deg": self.calibration_deg,
                "start_candidates": self.start_candidates,
                "symmetry_order": self.symmetry_order, "states": [g.to_dict() for g in self.goals]}


def analyze(part: Part, mu_max: float | None = None, calibration_deg: float = DEFAULT_CALIBRATION_DEG,
            device: Device | None = None, region_map: dict[str, Region] | None = None,
            start_deg: tuple[float, float] | None = None, grid_step_deg: float = DEFAULT_GRID_STEP_DEG,
            workers: int = 1) -> OrientabilityReport:
    """Which states a robust sensorless plan reaches from an unknown start (see the module).

    Parameters are those of :func:`palmopt.plan`. Takes as long as a few plans, so the example is
    not run as a doctest (tests/test_analyze.py runs it)::

        report = analyze(default_part(), mu_max=0.0)
        print(report.table())
    """
    device = device or Device()
    mu = checked_request(part, mu_max, calibration_deg)
    checked_workers(workers)
    ctx = _setup(part, device, float(mu), float(calibration_deg), DEFAULT_SPEED_DEG_S, grid_step_deg, region_map, start_deg, None,
                 None, workers)
    order, _ = symmetry(part)
    goals = []
    for label in sorted(ctx.region_map):
        twins = tuple(t for t in symmetric_labels(part, label) if t in ctx.region_map) if order > 1 else ()
        if twins:
            goals.append(GoalReport(label, False, reason=f"the part's {order}-fold rotational symmetry maps it onto "
                                    f"{', '.join(twins)}: no plan can tell them apart", symmetric_with=twins))
            continue
        try:
            p = _solve(ctx, label)
        except NoPlanError as exc:
            goals.append(GoalReport(label, False, reason=str(exc)))
            continue
        goals.append(GoalReport(label, True, moves=len(p.steps), margins=p.weakest_margins(), plan=p))
    return OrientabilityReport(part.name, float(mu), float(calibration_deg), len(ctx.starts), order, goals)
