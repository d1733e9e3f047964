"""Configurations that friction up to mu_max can hold although the frictionless model says the part
moves: vertex-vertex wedges and edge-flush formations outside their frictionless region.

At a palm configuration, for every pair of hull vertices (one per palm) the wedged part has a
continuum of poses, one per orientation on the piece of U where that pair supports it; for every
flush edge there is one pose. Each pose is judged by formulations' vectorised closed form (static
equilibrium with Coulomb friction mu_max at the touching vertices); the held orientations of a
vertex pair form intervals, whose ends are refined by bisection. Poses within the uncertain band
of the closed form are reported as held (a sensorless plan must assume the worst).

>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> square = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
>>> held = friction_held(square, Device(), Device().home(), mu_max=0.5)
>>> sorted({h.kind for h in held}), all(h.theta_range_deg[0] < h.theta_range_deg[1] for h in held)
(['vertex_vertex'], True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import formulations as fm

from .bisection import midpoint_tree
from .device import Configuration, Device
from .geometry import FloatArray
from .part import Part
from .potential import GRAVITY, PotentialCurve, wedged_hulls, wrap_signed
from .states import stable_states

SAMPLES_PER_PIECE = 64
BISECTION_STEPS = 40
#: How close (degrees) a held wedge's orientation interval may come to a state's before
#: :func:`held_beside` reports it.
BESIDE_TOL_DEG = 0.5


@dataclass(frozen=True)
class HeldConfiguration:
    """A friction-held configuration: a vertex pair over an interval of orientations, or a flush edge.

    ``theta_deg`` and ``com`` are those of the middle of the interval (the flush pose for an edge).
    """

    label: str
    kind: str
    theta_deg: float
    theta_range_deg: tuple[float, float]
    com: FloatArray
    potential: float

    def to_dict(self) -> dict[str, object]:
        return {"label": self.label, "kind": self.kind, "theta_deg": self.theta_deg,
                "theta_range_deg": list(self.theta_range_deg), "com": [float(self.com[0]), float(self.com[1])],
                "potential_j": self.potential, "friction_held": True}


def _held(part: Part, config: Configuration, thetas: np.ndarray, supports: list[tuple[str, int]], mu: float) -> np.ndarray:
    """Which of the wedged poses at ``thetas`` are held with the given touching vertices."""
    hulls = wedged_hulls(part, config, thetas)  # (N, h, 2) world hull corners
    index = {int(k): n for n, k in enumerate(part.hull)}
    points = np.stack([hulls[:, index[v], :] for _, v in supports], axis=1)
    normals = np.broadcast_to(np.array([config.palm_normal(p) for p, _ in supports]), points.shape).copy()
    c, s = np.cos(thetas), np.sin(thetas)
    com_part = part.center_of_mass - part.hull_points[0]
    com = hulls[:, 0, :] + np.stack([c * com_part[0] - s * com_part[1], s * com_part[0] + c * com_part[1]], -1)
    status, _ = fm.equilibrium_batch(points, normals, np.full(len(thetas), mu), com, part.mass,
                                     length_scale=part.diameter)
    return status != "infeasible"


def friction_held(part: Part, device: Device, config: Configuration, mu_max: float) -> list[HeldConfiguration]:
    """Every friction-held configuration at ``config`` that is not a frictionless state."""
    curve = PotentialCurve(part, config)
    frictionless = {s.label for s in stable_states(part, device, config)}
    out: list[HeldConfiguration] = []
    if mu_max <= 0:
        return out
    for piece in curve.pieces:  # vertex-vertex wedges
        a, b = piece.support
        ts = piece.start + np.linspace(0.0, piece.length, SAMPLES_PER_PIECE + 2)[1:-1]
        ok = _held(part, config, ts, [("L", a), ("R", b)], mu_max)
        k = 0
        while k < len(ts):
            if not ok[k]:
                k += 1
                continue
            first = k
            while k + 1 < len(ts) and ok[k + 1]:
                k += 1
            lo = _edge(part, config, [("L", a), ("R", b)], mu_max, ts[first], ts[first - 1] if first > 0 else piece.start)
            hi = _edge(part, config, [("L", a), ("R", b)], mu_max, ts[k], ts[k + 1] if k + 1 < len(ts) else piece.end)
            out.append(_record(part, config, curve, f"L:{a}|R:{b}", "vertex_vertex", lo, hi, device))
            k += 1
    for bp in curve.breakpoints:  # flush edges held by friction outside their frictionless region
        for palm, edge in bp.edges:
            label = f"{palm}:{edge[0]}-{edge[1]}"
            if label in frictionless or len(bp.edges) > 1:
                continue
            other = "R" if palm == "L" else "L"
            w = curve.support_vertex(other, bp.theta)
            supports = [(palm, edge[0]), (palm, edge[1]), (other, w)]
            if _held(part, config, np.array([bp.theta]), supports, mu_max)[0]:
                kind = "edge_left" if palm == "L" else "edge_right"
                out.append(_record(part, config, curve, label, kind, bp.theta, bp.theta, device))
    return [h for h in out if h is not None]


def held_beside(part: Part, device: Device, config: Configuration, mu_max: float, label: str,
                tol_deg: float = BESIDE_TOL_DEG) -> list[str]:
    """The vertex-vertex wedges friction up to mu_max can hold at orientations reaching the
    frictionless state ``label``'s at ``config`` (an interval containing it or ending within
    ``tol_deg`` of it): where one exists the part may stay wedged beside the state instead of
    turning into it as the palms move.

    An L-bracket plan whose waypoints had the wedge L:2|R:4 beside the expected state failed 129
    of 200 simulated trials at mu >= 0.1, every one resting in that wedge (benchmarks/experiments.py
    run at 628296b, before this check).

    >>> from palmopt.part import Part
    >>> bracket = Part.from_vertices([[0, 0], [0.05, 0], [0.05, 0.015], [0.015, 0.015], [0.015, 0.04], [0, 0.04]])
    >>> q = Device().configuration(30.0, 50.0)
    >>> held_beside(bracket, Device(), q, 0.3, "L:1-2"), held_beside(bracket, Device(), q, 0.0, "L:1-2")
    (['L:2|R:4', 'L:1|R:4'], [])
    """
    state = next((s for s in stable_states(part, device, config) if label in s.identities), None)
    if state is None or mu_max <= 0:
        return []
    theta = state.theta_deg
    out = []
    for h in friction_held(part, device, config, mu_max):
        if h.kind != "vertex_vertex":
            continue
        lo, hi = h.theta_range_deg
        inside = wrap_signed(math.radians(theta - lo)) >= 0 and wrap_signed(math.radians(hi - theta)) >= 0
        gap = min(abs(math.degrees(wrap_signed(math.radians(theta - lo)))), abs(math.degrees(wrap_signed(math.radians(theta - hi)))))
        if inside or gap <= tol_deg:
            out.append(h.label)
    return out


#: Levels of the bisection decided by one batched closed-form call (2**BISECTION_LEVELS_PER_CALL - 1 poses).
BISECTION_LEVELS_PER_CALL = 4


def _edge(part, config, supports, mu, inside: float, outside: float) -> float:
    """Bisect between a held and a not-held orientation (or a piece end) for the interval's end.

    BISECTION_STEPS halvings, the same as one pose at a time: every midpoint the next
    BISECTION_LEVELS_PER_CALL halvings may visit is judged in one vectorised call, and the walk
    down that tree of midpoints picks the ones bisection would have visited."""
    a, b = inside, outside
    steps = 0
    while steps < BISECTION_STEPS:
        levels = min(BISECTION_LEVELS_PER_CALL, BISECTION_STEPS - steps)
        tree = midpoint_tree(a, b, levels)
        held = _held(part, config, np.array(tree), supports, mu)
        node = 0  # the tree in heap order: node n has children 2n + 1 (towards a) and 2n + 2 (towards b)
        for _ in range(levels):
            if held[node]:
                a = tree[node]
                node = 2 * node + 2
            else:
                b = tree[node]
                node = 2 * node + 1
        steps += levels
    return a


def _record(part, config, curve, label, kind, lo, hi, device) -> HeldConfiguration | None:
    mid = 0.5 * (lo + hi)
    hull = wedged_hulls(part, config, np.array([mid]))[0]
    for palm in ("L", "R"):  # contacts beyond a palm end cannot be held
        u = config.palm_direction(palm)
        n = config.palm_normal(palm)
        touching = hull[np.abs(hull @ n) <= 1e-9 * part.diameter]
        if len(touching) and float(np.max(touching @ u)) > device.palm_length:
            return None
    _, com = curve.pose(mid)
    return HeldConfiguration(label, kind, math.degrees(wrap_signed(mid)),
                             (math.degrees(wrap_signed(lo)), math.degrees(wrap_signed(lo) + (hi - lo))), com,
                             part.mass * GRAVITY * float(com[1]))
