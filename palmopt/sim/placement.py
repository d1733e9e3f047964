"""Putting the part into the world: in a given pose (a start state a plan claims), nudged out of
any overlap with the palms, or dropped at a random orientation from above the V.

>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> from palmopt.sim.world import World
>>> w = World(Part.from_vertices([[0, 0], [0.02, 0], [0.02, 0.02], [0, 0.02]]), Device(), 45.0, 45.0, mu=0.0)
>>> place(w, 45.0, (0.0, 0.0))  # centre of mass in the hinge: lifted until no vertex is below a palm
>>> [round(g, 9) for g in palm_gaps(w)]
[0.0, 0.0]
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import SimulationError
from ..part import Part
from .classify import palm_frame, world_vertices
from .world import World


def palm_gaps(world: World) -> tuple[float, float]:
    """Smallest signed distance (m) of a part vertex from the left and the right palm line."""
    points = world.world_points()
    left, right = world.palm_angles()
    return tuple(float(np.min(points @ palm_frame(p, left, right)[1])) for p in ("L", "R"))  # type: ignore[return-value]


def _normals(world: World) -> np.ndarray:
    left, right = world.palm_angles()
    return np.array([palm_frame("L", left, right)[1], palm_frame("R", left, right)[1]])


def _translate(world: World, delta: np.ndarray) -> None:
    theta, com = world.pose()
    world.set_pose(theta, com + delta, world.body.angular_velocity)


def _shift(world: World, targets: tuple[float, float]) -> None:
    """Translate the part so that its gaps to the palms become ``targets`` (a 2x2 solve)."""
    try:
        delta = np.linalg.solve(_normals(world), np.asarray(targets) - np.array(palm_gaps(world)))
    except np.linalg.LinAlgError:
        raise SimulationError(f"the palms are parallel (opening 0 or 180 deg) at {world.palm_angles_deg()}") from None
    _translate(world, delta)


def place(world: World, theta_deg: float, com: Sequence[float], spin: float = 0.0) -> None:
    """Put the part at rest in the pose (theta_deg, centre of mass ``com`` in metres).

    If a vertex lies below a palm line (a claimed state at palms off by a calibration error, say),
    the part is lifted straight up the V's bisector until none does; it then falls back into the
    wedge. (Shifting it along the other palm instead would leave it friction-held off the hinge.)
    """
    if not (math.isfinite(theta_deg) and len(com) == 2 and all(math.isfinite(float(c)) for c in com)):
        raise SimulationError(f"a start pose needs a finite theta_deg and com [x, y], got {theta_deg!r}, {list(com)!r}")
    world.set_pose(math.radians(theta_deg), np.asarray(com, dtype=float), spin)
    gaps = np.array(palm_gaps(world))
    if gaps.min() < 0.0:
        normals = _normals(world)
        bisector = normals.sum(axis=0)
        bisector /= np.linalg.norm(bisector)
        lift = max(float(-g / (n @ bisector)) for g, n in zip(gaps, normals) if g < 0.0)
        _translate(world, lift * bisector)


def flush_palm(label: str) -> str | None:
    """The palm whose edge a state label keeps flush, if exactly one side is an edge.

    >>> flush_palm("L:2-3"), flush_palm("L:3|R:4-0"), flush_palm("L:2-3|R:3-4"), flush_palm("L:3|R:0")
    ('L', 'R', None, None)
    """
    edges = [side[0] for side in label.split("|") if "-" in side[2:]]
    return edges[0] if len(edges) == 1 else None


def transport(part: Part, theta_deg: float, com: Sequence[float], label: str, commanded_deg: tuple[float, float],
              actual_deg: tuple[float, float], touch_tol_m: float) -> tuple[float, np.ndarray]:
    """A claimed pose at the commanded palms carried over to the actual (miscalibrated) palms.

    The part keeps its orientation relative to the palm its label keeps an edge flush on (theta + phi_L
    on the left, theta - phi_R on the right), and its gap to each palm: zero where it touched (within
    ``touch_tol_m``), the claimed gap elsewhere. It starts in the claimed state at the real palms,
    instead of falling into it from an overlap (a drop that can release more energy than a shallow
    state's barrier holds, at mu = 0).
    """
    com = np.asarray(com, dtype=float)
    commanded = tuple(math.radians(a) for a in commanded_deg)
    actual = tuple(math.radians(a) for a in actual_deg)
    palm = flush_palm(label)
    turn = {"L": commanded[0] - actual[0], "R": actual[1] - commanded[1], None: 0.0}[palm]
    theta = math.radians(theta_deg)
    claimed = world_vertices(part, theta, com)
    gaps = [float(np.min(claimed @ palm_frame(p, *commanded)[1])) for p in ("L", "R")]
    targets = np.array([g if g > touch_tol_m else 0.0 for g in gaps])
    moved = world_vertices(part, theta + turn, com)
    normals = np.array([palm_frame(p, *actual)[1] for p in ("L", "R")])
    now = np.array([float(np.min(moved @ n)) for n in normals])
    return (math.degrees(theta + turn), com + np.linalg.solve(normals, targets - now))


def drop(world: World, rng: np.random.Generator, spin: float = 0.0) -> float:
    """Put the part at a random orientation above the V, clear of both palms; return theta_deg.

    The gaps to the two palms are drawn independently in [0.05, 0.3] x the part's diameter, so the
    part falls in from different heights and sides.
    """
    theta_deg = float(rng.uniform(-180.0, 180.0))
    world.set_pose(math.radians(theta_deg), np.zeros(2), spin)
    gaps = rng.uniform(0.05, 0.3, size=2) * world.part.diameter
    _shift(world, (float(gaps[0]), float(gaps[1])))
    return theta_deg
