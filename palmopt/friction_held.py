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
    return _held_many(part, config, [(thetas, supports)], mu)[0]


def _held_many(part: Part, config: Configuration, groups: list[tuple[np.ndarray, list[tuple[str, int]]]],
               mu: float) -> list[np.ndarray]:
    """:func:`_held` of each group (thetas, touching vertices), the groups with as many touching
    vertices judged in one vectorised closed-form call (row by row: the answers of one call per
    group). The wedged poses of the groups of several orientations are computed in one
    :func:`~palmopt.potential.wedged_hulls` call, those of a single orientation one by one, as
    :func:`_held` computes them: LAPACK's solve of one right-hand side differs in the last bits
    from that of several, which agree with each other whatever their number."""
    hulls: list[np.ndarray] = [np.empty((0, 0, 2))] * len(groups)
    several = [n for n, (thetas, _) in enumerate(groups) if len(thetas) > 1]
    if several:
        together = wedged_hulls(part, config, np.concatenate([groups[n][0] for n in several]))
        start = 0
        for n in several:
            hulls[n] = together[start:start + len(groups[n][0])]
            start += len(groups[n][0])
    for n, (thetas, _) in enumerate(groups):
        if len(thetas) <= 1:
            hulls[n] = wedged_hulls(part, config, thetas)
    poses = [_poses(part, config, hull, thetas, supports) for hull, (thetas, supports) in zip(hulls, groups)]
    out: list[np.ndarray] = [np.empty(0, dtype=bool)] * len(groups)
    by_size: dict[int, list[int]] = {}
    for n, (_, supports) in enumerate(groups):
        by_size.setdefault(len(supports), []).append(n)
    for ns in by_size.values():
        points, normals, com = (np.concatenate([poses[n][k] for n in ns]) for k in range(3))
        status, _ = fm.equilibrium_batch(points, normals, np.full(len(points), mu), com, part.mass, length_scale=part.diameter)
        start = 0
        for n in ns:
            out[n] = status[start:start + len(groups[n][0])] != "infeasible"
            start += len(groups[n][0])
    return out


def _poses(part: Part, config: Configuration, hulls: np.ndarray, thetas: np.ndarray, supports: list[tuple[str, int]]
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(contact points (N, k, 2), inward normals (N, k, 2), centres of mass (N, 2)) of the wedged
    poses at ``thetas`` (world hull corners ``hulls``, (N, h, 2)) with the touching vertices
    ``supports`` ((palm, hull vertex) pairs)."""
    index = {int(k): n for n, k in enumerate(part.hull)}
    points = np.stack([hulls[:, index[v], :] for _, v in supports], axis=1)
    normals = np.broadcast_to(np.array([config.palm_normal(p) for p, _ in supports]), points.shape).copy()
    c, s = np.cos(thetas), np.sin(thetas)
    com_part = part.center_of_mass - part.hull_points[0]
    com = hulls[:, 0, :] + np.stack([c * com_part[0] - s * com_part[1], s * com_part[0] + c * com_part[1]], -1)
    return points, normals, com


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """The (first, last) indices of each run of consecutive True values of ``ok``.

    >>> _runs(np.array([True, False, True, True]))
    [(0, 0), (2, 3)]
    """
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    return [(int(i), int(j) - 1) for i, j in zip(edges[::2], edges[1::2])]


def friction_held(part: Part, device: Device, config: Configuration, mu_max: float) -> list[HeldConfiguration]:
    """Every friction-held configuration at ``config`` that is not a frictionless state.

    The closed-form calls are batched: the samples of every piece of U in one call, the
    bisections of every held interval's ends side by side (:func:`_edges`), the flush edges in
    one call; each answer is the one a call of its own gives."""
    curve = PotentialCurve(part, config)
    frictionless = {s.label for s in stable_states(part, device, config)}
    if mu_max <= 0:
        return []
    pieces = list(curve.pieces)  # vertex-vertex wedges
    samples = [piece.start + np.linspace(0.0, piece.length, SAMPLES_PER_PIECE + 2)[1:-1] for piece in pieces]
    supports = [[("L", piece.support[0]), ("R", piece.support[1])] for piece in pieces]
    intervals = []  # (piece, touching vertices, (inside, outside) of its low end, of its high end)
    for piece, ts, touching, ok in zip(pieces, samples, supports, _held_many(part, config, list(zip(samples, supports)), mu_max)):
        for first, last in _runs(ok):
            intervals.append((piece, touching, (ts[first], ts[first - 1] if first > 0 else piece.start),
                              (ts[last], ts[last + 1] if last + 1 < len(ts) else piece.end)))
    ends = _edges(part, config, mu_max, [(touching, *end) for _, touching, low, high in intervals for end in (low, high)])
    out = [_record(part, config, curve, f"L:{piece.support[0]}|R:{piece.support[1]}", "vertex_vertex", lo, hi, device)
           for (piece, *_), lo, hi in zip(intervals, ends[::2], ends[1::2])]
    flush = []  # flush edges held by friction outside their frictionless region
    for bp in curve.breakpoints:
        for palm, edge in bp.edges:
            label = f"{palm}:{edge[0]}-{edge[1]}"
            if label in frictionless or len(bp.edges) > 1:
                continue
            other = "R" if palm == "L" else "L"
            flush.append((bp, palm, label, [(palm, edge[0]), (palm, edge[1]), (other, curve.support_vertex(other, bp.theta))]))
    held = _held_many(part, config, [(np.array([bp.theta]), touching) for bp, _, _, touching in flush], mu_max)
    for (bp, palm, label, _), ok in zip(flush, held):
        if ok[0]:
            out.append(_record(part, config, curve, label, "edge_left" if palm == "L" else "edge_right", bp.theta, bp.theta, device))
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


def _edges(part: Part, config: Configuration, mu: float, requests: list[tuple[list[tuple[str, int]], float, float]]
           ) -> list[float]:
    """The interval end of each request (touching vertices, a held orientation, a not-held one
    or a piece end), bisections run side by side.

    BISECTION_STEPS halvings each, the same as one pose at a time: every midpoint the next
    BISECTION_LEVELS_PER_CALL halvings may visit is judged, for all requests in one vectorised
    call (:func:`_held_many`), and the walk down each tree of midpoints picks the ones bisection
    would have visited."""
    brackets = [(inside, outside) for _, inside, outside in requests]
    steps = 0
    while steps < BISECTION_STEPS and requests:
        levels = min(BISECTION_LEVELS_PER_CALL, BISECTION_STEPS - steps)
        trees = [midpoint_tree(a, b, levels) for a, b in brackets]
        helds = _held_many(part, config, [(np.array(tree), supports) for tree, (supports, _, _) in zip(trees, requests)], mu)
        for n, (tree, held) in enumerate(zip(trees, helds)):
            a, b = brackets[n]
            node = 0  # the tree in heap order: node n has children 2n + 1 (towards a) and 2n + 2 (towards b)
            for _ in range(levels):
                if held[node]:
                    a = tree[node]
                    node = 2 * node + 2
                else:
                    b = tree[node]
                    node = 2 * node + 1
            brackets[n] = (a, b)
        steps += levels
    return [a for a, _ in brackets]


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
