"""The transition graph: states as nodes, boundary crossings as edges (networkx ``DiGraph``).

Each node is a state label carrying its :class:`~palmopt.regions.Region`. Each edge ``s -> t``
stands for the boundary pieces of s's region whose crossing leads to t (a ``transition`` or a
``formation change``); it carries the pieces, and for a transition the friction certification of
one representative crossing: the middle of the longest piece, crossed along its outward normal
to one ``probe_deg`` step beyond the first step where mu_max can no longer hold the old formation. Pieces that lead off the palms, to a joint limit or to an uncertain
outcome appear as edges to the pseudo-nodes ``"left the palms"``, ``"joint limit"`` and
``"uncertain"``, marked ``usable = False`` with the reason. The planner itself certifies every
transition it uses at the exact crossing of its moves (:mod:`palmopt.planner`); the graph is the
map and the report. The graph's own attributes say what it was built for: ``part`` (name),
``mu_max`` and ``calibration_deg`` (:func:`palmopt.planner.plan` checks them when given a graph).

Example (a few seconds, so not run as a doctest)::

    from palmopt.parts import default_part
    from palmopt.device import Device
    g = transition_graph(default_part(), Device(), mu_max=0.0)
    [(v, d["usable"]) for v, d in g["L:0-1"].items()]   # R:0-1, R:1-2, R:2-3 usable; limits not
"""

from __future__ import annotations

import networkx as nx
import numpy as np
from shapely.geometry import Point

from formulations.closed_form import DEFAULT_BAND

from .certify import (DECISIVE_MARGIN, Prepared, certify_transition, formation_held, held_margins, must_move, prepare_ends,
                      release_brackets)
from .device import Device
from .errors import MechanicsError
from .forked import checked_workers, forked_batches
from .impact import impact_descents, release_points
from .part import Part
from .regions import Region, regions

PSEUDO_NODES = ("left the palms", "joint limit", "uncertain")


def _probe(region: Region, piece, beyond: float) -> tuple[tuple[float, float], np.ndarray] | None:
    """(crossing point at the middle of a piece, outward unit normal there), or None."""
    line = piece.line
    mid = line.interpolate(0.5, normalized=True)
    a = np.asarray(line.interpolate(max(0.0, 0.5 * line.length - 0.05)).coords[0])
    b = np.asarray(line.interpolate(min(line.length, 0.5 * line.length + 0.05)).coords[0])
    t = b - a
    if not np.hypot(*t):
        return None
    normal = np.array([t[1], -t[0]]) / np.hypot(*t)
    m = np.asarray(mid.coords[0])
    if region.geometry.contains(Point(*(m + 1e-3 * normal))):
        normal = -normal
    return (float(m[0]), float(m[1])), normal


#: How many more steps of every probe still scanning each screening batch takes (None: all the
#: rest), without friction and with: without, nearly every transition lets go at its first step;
#: with, most probes run to the device's end, so one batch takes them all.
SCREEN_ROUNDS = {False: (1, 3, None), True: (None,)}


def _probe_steps(device: Device, at: tuple[float, float], normal: np.ndarray, step: float) -> list[np.ndarray]:
    """The points ``at + k step normal`` (k = 1, 2, ..., up to 60 degrees) before the first the
    device refuses (:meth:`Device.accepts` on all of them at once)."""
    qs = np.asarray(at) + (np.arange(1, int(60 / step) + 1) * step)[:, None] * normal[None, :]  # k * step, a float each
    inside = device.accepts(qs[:, 0], qs[:, 1])
    return list(qs[:int(np.argmin(inside)) if not inside.all() else len(qs)])


def _release_points(part: Part, device: Device, mu: float, label: str,
                    probes: list[tuple[tuple[float, float], np.ndarray]], step: float) -> list[tuple[float, float] | None]:
    """For each probe (crossing point, outward unit normal) of state ``label``: the first point along
    the normal, in steps of ``step`` degrees, where mu cannot hold the old formation (clarabel says
    'infeasible'; one more step beyond it), or None if the device ends first.

    The steps are screened in vectorised closed-form batches (the next ``SCREEN_ROUNDS`` steps of
    every probe still scanning; a step's margin does not depend on its batch): a step whose
    closed-form margin lies more than DECISIVE_MARGIN above the decision band is held, so clarabel
    cannot call it infeasible, and is passed over; clarabel decides every other step, in order.
    """
    scans = [_probe_steps(device, at, normal, step) for at, normal in probes]
    ends: list[tuple[float, float] | None] = [None] * len(probes)
    done = [0] * len(probes)                 # steps of each probe judged so far
    active = [n for n, steps in enumerate(scans) if steps]
    for size in SCREEN_ROUNDS[mu > 0]:
        if not active:
            break
        chunks = {n: scans[n][done[n]:None if size is None else done[n] + size] for n in active}
        flat = [q for n in active for q in chunks[n]]
        margins = iter(held_margins(part, label, np.array(flat), mu)[1].tolist())
        still = []
        for n in active:
            normal = probes[n][1]
            screened = [next(margins) for _ in chunks[n]]
            released = False
            for q, margin in zip(chunks[n], screened):
                done[n] += 1
                if margin > DEFAULT_BAND + DECISIVE_MARGIN:
                    continue
                if formation_held(part, device, label, q, mu).status == "infeasible":
                    q = q + step * normal
                    ends[n] = (float(q[0]), float(q[1])) if device.contains(float(q[0]), float(q[1])) else None
                    released = True
                    break
            if not released and done[n] < len(scans[n]):
                still.append(n)
        active = still
    return ends


def _release_point(part: Part, device: Device, mu: float, label: str, at: tuple[float, float], normal: np.ndarray,
                   step: float) -> tuple[float, float] | None:
    """:func:`_release_points` for one probe."""
    return _release_points(part, device, mu, label, [(at, normal)], step)[0]


def _prepare(part: Part, device: Device, mu: float, label: str, motions: list[tuple[np.ndarray, np.ndarray]]) -> list[Prepared]:
    """What the certifications of ``label``'s transitions (crossing, end) share, computed for all
    of them at once (:class:`palmopt.certify.Prepared`, one per motion): the end formations with
    clarabel's must-move answers (:func:`palmopt.certify.prepare_ends`, which also prepares their
    minimum friction's closed-form parts); for the transitions the part must leave, with friction
    the release bisections (:func:`palmopt.certify.release_brackets`), without the impact descents
    on the motions (:func:`palmopt.impact.release_points`, :func:`palmopt.impact.impact_descents`:
    at mu 0 nearly every such transition reaches the impact check, with friction few), each run
    side by side with the others. Every answer is the one a certification computes alone; where
    the batch meets an error the certification would meet alone (a PalmoptError at an end, a
    MechanicsError in the release bisections at mu 0) the answer is left to the certification."""
    if not motions:
        return []
    ends = prepare_ends(part, device, label, [b for _, b in motions], mu)
    moving = [n for n, end in enumerate(ends) if end is not None and must_move(end[1])]
    prepared = [Prepared(end=end) for end in ends]
    if not moving:
        return prepared
    if mu > 0:
        for n, brackets in zip(moving, release_brackets(part, label, [motions[n] for n in moving], mu)):
            prepared[n] = prepared[n]._replace(brackets=brackets)
        return prepared
    pairs = [((float(x[0]), float(x[1])), (float(b[0]), float(b[1]))) for x, b in (motions[n] for n in moving)]
    try:
        releases = release_points(part, device, label, pairs)
    except MechanicsError:  # the certifications meet it (or not) one by one
        return prepared
    released = [(n, q) for n, q in zip(moving, releases) if q is not None]
    descents = impact_descents(part, device, [(device.configuration(*q), label) for _, q in released])
    for n in moving:
        prepared[n] = prepared[n]._replace(motion_impact=None)  # no release: transition_impact's None
    for (n, _), descent in zip(released, descents):
        prepared[n] = prepared[n]._replace(motion_impact=descent)  # None also where the impact solver has no answer
    return prepared


def transition_graph(part: Part, device: Device | None = None, mu_max: float | None = None,
                     region_map: dict[str, Region] | None = None, probe_deg: float = 2.0,
                     calibration_deg: float = 0.0, workers: int = 1) -> nx.DiGraph:
    """The part's transition graph with edges labelled by friction certification (see module).

    ``workers`` > 1 labels the states' edges in that many forked processes (the same graph: each
    state's edges are labelled on their own, and formulations' answers do not depend on what a
    process solved before), and computes the region map so when it is not given."""
    device = device or Device()
    checked_workers(workers)
    mu = part.mu_max if mu_max is None else float(mu_max)
    region_map = region_map if region_map is not None else regions(part, device, workers=workers)
    g = nx.DiGraph(part=part.name, mu_max=mu, calibration_deg=float(calibration_deg))
    for label, region in region_map.items():
        g.add_node(label, region=region, area_deg2=float(region.geometry.area))
    for node in PSEUDO_NODES:
        g.add_node(node, region=None)
    labels = list(region_map)
    job = (part, device, mu, region_map, probe_deg, calibration_deg)

    def edges_of(batch: list[str]) -> list[list[tuple[str, dict]]]:  # pieces as indices: they travel between processes
        out = []
        for label in batch:
            index = {id(p): k for k, p in enumerate(region_map[label].pieces)}
            out.append([(target, {**attrs, "pieces": [index[id(p)] for p in attrs["pieces"]]})
                        for target, attrs in _state_edges(*job, label)])
        return out

    for label, edges in zip(labels, forked_batches(edges_of, labels, workers)):
        pieces = region_map[label].pieces
        for target, attrs in edges:
            g.add_edge(label, target, **{**attrs, "pieces": [pieces[k] for k in attrs["pieces"]]})
    return g


def _state_edges(part: Part, device: Device, mu: float, region_map: dict[str, Region], probe_deg: float,
                 calibration_deg: float, label: str) -> list[tuple[str, dict]]:
    """The labelled edges of one state, in the order of its region's pieces' targets."""
    region = region_map[label]
    by_target: dict[str, list] = {}
    for piece in region.pieces:
        target = piece.next_label if piece.next_label is not None else piece.kind
        by_target.setdefault(target, []).append(piece)
    edges: list[tuple[str, dict]] = []
    probes: dict[str, tuple[tuple[float, float], np.ndarray]] = {}  # per transition target
    for target, pieces in by_target.items():
        kinds = {p.kind for p in pieces}
        attrs = {"pieces": pieces, "length_deg": float(sum(p.line.length for p in pieces)), "kinds": sorted(kinds)}
        if target in PSEUDO_NODES:
            attrs.update(usable=False, reason=pieces[0].reason or target)
        elif kinds == {"formation change"}:
            attrs.update(usable=True, reason="the same minimum continues (no motion)")
        else:
            longest = max((p for p in pieces if p.kind == "transition"), key=lambda p: p.line.length)
            probe = _probe(region, longest, probe_deg)
            if probe is not None:
                probes[target] = probe
            attrs.update(usable=False, reason="the probe beyond the piece leaves the device", certificate=None)
        edges.append((target, attrs))
    ends = dict(zip(probes, _release_points(part, device, mu, label, list(probes.values()), probe_deg)))
    moving = [t for t in probes if ends.get(t) is not None]
    prepared = dict(zip(moving, _prepare(part, device, mu, label, [(np.asarray(probes[t][0], dtype=float),
                                                                    np.asarray(ends[t], dtype=float)) for t in moving])))
    for target, attrs in edges:
        if ends.get(target) is not None:
            cert = certify_transition(part, device, mu, label, target, probes[target][0], ends[target],
                                      calibration_deg, region_map, prepared=prepared[target])
            attrs.update(usable=bool(cert.certified), reason=cert.reason, certificate=cert.to_dict())
    return edges
