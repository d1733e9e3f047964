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
    return _held_many(part, [(config, thetas, supports)], mu)[0]


def _held_many(part: Part, groups: list[tuple[Configuration, np.ndarray, list[tuple[str, int]]]], mu: float,
               contacts: list[tuple[list[int], list[tuple[float, float]]]] | None = None) -> list[np.ndarray]:
    """:func:`_held` of each group (configuration, thetas, touching vertices), the groups with as
    many touching vertices judged in one vectorised closed-form call (row by row: the answers of
    one call per group). The wedged poses of a configuration's groups of several orientations are
    computed in one :func:`~palmopt.potential.wedged_hulls` call, those of a single orientation
    one by one, as :func:`_held` computes them: LAPACK's solve of one right-hand side differs in
    the last bits from that of several, which agree with each other whatever their number.
    ``contacts`` is :func:`_contacts` of the groups if the caller has it (it asks again and again
    for the same configurations and touching vertices)."""
    hulls: list[np.ndarray] = [np.empty((0, 0, 2))] * len(groups)
    several: dict[Configuration, list[int]] = {}
    for n, (config, thetas, _) in enumerate(groups):
        if len(thetas) > 1:
            several.setdefault(config, []).append(n)
        else:
            hulls[n] = wedged_hulls(part, config, thetas)
    for config, ns in several.items():
        together = wedged_hulls(part, config, np.concatenate([groups[n][1] for n in ns]))
        start = 0
        for n in ns:
            hulls[n] = together[start:start + len(groups[n][1])]
            start += len(groups[n][1])
    out: list[np.ndarray] = [np.empty(0, dtype=bool)] * len(groups)
    by_size: dict[int, list[int]] = {}
    for n, (_, _, supports) in enumerate(groups):
        by_size.setdefault(len(supports), []).append(n)
    contacts = _contacts(part, groups) if contacts is None else contacts
    com_part = part.center_of_mass - part.hull_points[0]
    for ns in by_size.values():
        counts = [len(groups[n][1]) for n in ns]
        hull = np.concatenate([hulls[n] for n in ns])  # (rows, h, 2) world hull corners
        thetas = np.concatenate([groups[n][1] for n in ns])
        index = np.repeat(np.array([contacts[n][0] for n in ns], dtype=int), counts, axis=0)
        normals = np.repeat(np.array([contacts[n][1] for n in ns]), counts, axis=0)
        points = hull[np.arange(len(hull))[:, None], index]  # the touching vertices
        c, s = np.cos(thetas), np.sin(thetas)
        com = hull[:, 0, :] + np.stack([c * com_part[0] - s * com_part[1], s * com_part[0] + c * com_part[1]], -1)
        status, _ = fm.equilibrium_batch(points, normals, np.full(len(points), mu), com, part.mass, length_scale=part.diameter)
        start = 0
        for n, count in zip(ns, counts):
            out[n] = status[start:start + count] != "infeasible"
            start += count
    return out


def _contacts(part: Part, groups: list[tuple[Configuration, object, list[tuple[str, int]]]]
              ) -> list[tuple[list[int], list[tuple[float, float]]]]:
    """Per group (configuration, thetas, touching vertices): the touching vertices' columns in the
    part's hull and their palms' normals at the configuration."""
    column = {int(k): n for n, k in enumerate(part.hull)}
    normal: dict[tuple[Configuration, str], tuple[float, float]] = {}
    return [([column[v] for _, v in supports], [_normal(normal, config, p) for p, _ in supports]) for config, _, supports in groups]


def _normal(known: dict, config: Configuration, palm: str) -> tuple[float, float]:
    """``config.palm_normal(palm)``, once per configuration and palm in ``known``."""
    key = (config, palm)
    if key not in known:
        known[key] = tuple(config.palm_normal(palm))  # type: ignore[arg-type]
    return known[key]


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """The (first, last) indices of each run of consecutive True values of ``ok``.

    >>> _runs(np.array([True, False, True, True]))
    [(0, 0), (2, 3)]
    """
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    return [(int(i), int(j) - 1) for i, j in zip(edges[::2], edges[1::2])]


def friction_held(part: Part, device: Device, config: Configuration, mu_max: float) -> list[HeldConfiguration]:
    """Every friction-held configuration at ``config`` that is not a frictionless state (the
    one-configuration case of :func:`friction_held_many`)."""
    return friction_held_many(part, device, [config], mu_max)[0]


def friction_held_many(part: Part, device: Device, configs: list[Configuration], mu_max: float,
                       sampled: dict | None = None) -> list[list[HeldConfiguration]]:
    """:func:`friction_held` at each configuration of ``configs``, the closed-form calls batched
    over all of them: the samples of every piece of U in one call, the bisections of every held
    interval's ends side by side (:func:`_edges`), the flush edges in one call; each answer is
    the one a call of its own gives. ``sampled`` is what :func:`held_labels` kept of its samples
    (``keep``) with the same part and ``mu_max``: those configurations are not sampled again.

    >>> from palmopt.parts import default_part
    >>> configs = [Device().configuration(35.0, 50.0), Device().configuration(60.0, 30.0)]
    >>> both = [[h.to_dict() for h in found] for found in friction_held_many(default_part(), Device(), configs, 0.3)]
    >>> both == [[h.to_dict() for h in friction_held(default_part(), Device(), c, 0.3)] for c in configs], [len(h) for h in both]
    (True, [7, 7])
    """
    if mu_max <= 0:
        return [[] for _ in configs]
    found = _sampled(part, device, configs, mu_max, sampled)
    intervals = [(n, *interval) for n, (_, intervals, _) in enumerate(found) for interval in intervals]
    ends = _edges(part, mu_max, [(configs[n], touching, *end) for n, _, touching, low, high in intervals for end in (low, high)])
    out: list[list[HeldConfiguration | None]] = [[] for _ in configs]
    for (n, piece, *_), lo, hi in zip(intervals, ends[::2], ends[1::2]):
        out[n].append(_record(part, configs[n], found[n][0], _wedge_label(piece), "vertex_vertex", lo, hi, device))
    for n, (curve, _, flush) in enumerate(found):
        for bp, palm, label in flush:
            out[n].append(_record(part, configs[n], curve, label, "edge_left" if palm == "L" else "edge_right",
                                  bp.theta, bp.theta, device))
    return [[h for h in held if h is not None] for held in out]


def held_labels(part: Part, device: Device, configs: list[Configuration], mu_max: float,
                keep: dict | None = None) -> list[tuple[str, ...] | None]:
    """The labels of the friction-held configurations :func:`friction_held_many` finds at each of
    ``configs``, in its order, without refining the ends of the held intervals, where they are
    sure: where no contact of a pose touching both palms can lie beyond a palm's end
    (:func:`_within_palms`), every held interval and flush edge sampled is one held configuration;
    None elsewhere. The samples' findings are stored in ``keep`` (by configuration) if given, for
    :func:`friction_held_many` to finish.

    >>> from palmopt.parts import default_part
    >>> found = held_labels(default_part(), Device(), [Device().configuration(35.0, 50.0), Device().configuration(60.0, 30.0)], 0.3)
    >>> [len(labels) for labels in found], found[0][0]
    ([7, 7], 'L:4|R:0')
    """
    if mu_max <= 0:
        return [() for _ in configs]
    found = _sampled(part, device, configs, mu_max)
    if keep is not None:
        keep.update(zip(configs, found))
    return [tuple(_wedge_label(piece) for piece, *_ in intervals) + tuple(label for _, _, label in flush)
            if _within_palms(part, device, config) else None for config, (_, intervals, flush) in zip(configs, found)]


def _wedge_label(piece) -> str:
    """The label of a vertex-vertex configuration held on ``piece`` of U (its vertices on the palms)."""
    return f"L:{piece.support[0]}|R:{piece.support[1]}"


def _within_palms(part: Part, device: Device, config: Configuration) -> bool:
    """Whether every vertex on a palm's line of a pose touching both palms at ``config`` lies
    within the palm's length (so that :func:`_record` keeps every pose): such a vertex at distance
    a from the hinge and a vertex on the other palm are at most the part's diameter D apart, which
    bounds a by D / sin(opening) for an opening of the palms up to 90 degrees, by D beyond.
    Every configuration where a dropped part is caught (``planner.drop_reach`` at most 0.5) has
    it (the bound is at most half a palm length there)."""
    opening = math.radians(config.opening_deg)
    if opening <= 0.0:
        return False
    reach = part.diameter / (math.sin(opening) if opening < 0.5 * math.pi else 1.0)
    return reach < 0.999 * device.palm_length


def _sampled(part: Part, device: Device, configs: list[Configuration], mu_max: float, known: dict | None = None
             ) -> list[tuple[PotentialCurve, list[tuple], list[tuple]]]:
    """Per configuration, what :func:`friction_held_many` finds before refining the held
    intervals' ends: the potential curve; the held intervals of the vertex-vertex pieces of U, as
    (piece, touching vertices, (inside, outside) of the low end, of the high end), from
    ``SAMPLES_PER_PIECE`` samples of every piece of every configuration in one call; the flush
    edges held outside their frictionless region, as (breakpoint, palm, label), in one call.
    Configurations in ``known`` (found so before) are taken from it, the others found together
    (each configuration's findings are those of a call of its own)."""
    if known:
        todo = [config for config in configs if config not in known]
        found = dict(zip(todo, _sampled(part, device, todo, mu_max))) if todo else {}
        return [known[config] if config in known else found[config] for config in configs]
    curves = [PotentialCurve(part, config) for config in configs]
    frictionless = [{s.label for s in stable_states(part, device, config)} for config in configs]
    pieces = [(n, piece) for n, curve in enumerate(curves) for piece in curve.pieces]  # vertex-vertex wedges
    samples = [piece.start + np.linspace(0.0, piece.length, SAMPLES_PER_PIECE + 2)[1:-1] for _, piece in pieces]
    supports = [[("L", piece.support[0]), ("R", piece.support[1])] for _, piece in pieces]
    held = _held_many(part, [(configs[n], ts, touching) for (n, _), ts, touching in zip(pieces, samples, supports)], mu_max)
    intervals: list[list[tuple]] = [[] for _ in configs]
    for (n, piece), ts, touching, ok in zip(pieces, samples, supports, held):
        for first, last in _runs(ok):
            intervals[n].append((piece, touching, (ts[first], ts[first - 1] if first > 0 else piece.start),
                                 (ts[last], ts[last + 1] if last + 1 < len(ts) else piece.end)))
    flush = []  # flush edges held by friction outside their frictionless region
    for n, curve in enumerate(curves):
        for bp in curve.breakpoints:
            for palm, edge in bp.edges:
                label = f"{palm}:{edge[0]}-{edge[1]}"
                if label in frictionless[n] or len(bp.edges) > 1:
                    continue
                other = "R" if palm == "L" else "L"
                flush.append((n, bp, palm, label, [(palm, edge[0]), (palm, edge[1]), (other, curve.support_vertex(other, bp.theta))]))
    held = _held_many(part, [(configs[n], np.array([bp.theta]), touching) for n, bp, _, _, touching in flush], mu_max)
    flush_held: list[list[tuple]] = [[] for _ in configs]
    for (n, bp, palm, label, _), ok in zip(flush, held):
        if ok[0]:
            flush_held[n].append((bp, palm, label))
    return [(curve, found, edges) for curve, found, edges in zip(curves, intervals, flush_held)]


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


#: Levels of the bisection decided by one batched closed-form call (2**BISECTION_LEVELS_PER_CALL - 1 poses
#: per interval end; all ends of all configurations share the call, so its cost is mostly per pose:
#: 37 configurations of the house at mu 0.3 took 0.50 CPU s with 2 levels, 0.70 with 3, 0.81 with 4).
BISECTION_LEVELS_PER_CALL = 2


def _edges(part: Part, mu: float, requests: list[tuple[Configuration, list[tuple[str, int]], float, float]]) -> list[float]:
    """The interval end of each request (configuration, touching vertices, a held orientation, a
    not-held one or a piece end), bisections run side by side.

    BISECTION_STEPS halvings each, the same as one pose at a time: every midpoint the next
    BISECTION_LEVELS_PER_CALL halvings may visit is judged, for all requests in one vectorised
    call (:func:`_held_many`), and the walk down each tree of midpoints picks the ones bisection
    would have visited."""
    brackets = [(inside, outside) for _, _, inside, outside in requests]
    contacts = _contacts(part, [(config, None, supports) for config, supports, _, _ in requests])
    steps = 0
    while steps < BISECTION_STEPS and requests:
        levels = min(BISECTION_LEVELS_PER_CALL, BISECTION_STEPS - steps)
        trees = [midpoint_tree(a, b, levels) for a, b in brackets]
        helds = _held_many(part, [(config, np.array(tree), supports) for tree, (config, supports, _, _) in zip(trees, requests)], mu,
                           contacts)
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
