"""The transition graph: states as nodes, boundary crossings as edges (networkx ``DiGraph``).

Each node is a state label carrying its :class:`~palmopt.regions.Region`. Each edge ``s -> t``
stands for the boundary pieces of s's region whose crossing leads to t (a ``transition`` or a
``formation change``); it carries the pieces, and for a transition the friction certification of
one representative crossing: the middle of the longest piece, crossed along its outward normal
to one ``probe_deg`` step beyond the first step where mu_max can no longer hold the old formation. Pieces that lead off the palms, to a joint limit or to an uncertain
outcome appear as edges to the pseudo-nodes ``"left the palms"``, ``"joint limit"`` and
``"uncertain"``, marked ``usable = False`` with the reason. The planner itself certifies every
transition it uses at the exact crossing of its moves (:mod:`palmopt.planner`); the graph is the
map and the report.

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

from .certify import DECISIVE_MARGIN, certify_transition, formation_held, held_margins, prepare_ends, release_brackets
from .device import Device
from .errors import PalmoptError
from .impact import release_points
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


def _release_points(part: Part, device: Device, mu: float, label: str,
                    probes: list[tuple[tuple[float, float], np.ndarray]], step: float) -> list[tuple[float, float] | None]:
    """For each probe (crossing point, outward unit normal) of state ``label``: the first point along
    the normal, in steps of ``step`` degrees, where mu cannot hold the old formation (clarabel says
    'infeasible'; one more step beyond it), or None if the device ends first.

    The steps of all probes are screened in one vectorised closed-form batch: a step whose
    closed-form margin lies more than DECISIVE_MARGIN above the decision band is held, so clarabel
    cannot call it infeasible, and is passed over; clarabel decides every other step, in order.
    """
    scans: list[list[np.ndarray]] = []
    for at, normal in probes:
        steps = []
        for k in range(1, int(60 / step) + 1):
            q = np.asarray(at) + k * step * normal
            if not device.contains(float(q[0]), float(q[1])):
                break
            steps.append(q)
        scans.append(steps)
    flat = [q for steps in scans for q in steps]
    margins = iter(held_margins(part, label, np.array(flat), mu)[1] if flat else [])
    ends: list[tuple[float, float] | None] = []
    for (_, normal), steps in zip(probes, scans):
        end = None
        screened = [next(margins) for _ in steps]
        for q, margin in zip(steps, screened):
            if margin > DEFAULT_BAND + DECISIVE_MARGIN:
                continue
            if formation_held(part, device, label, q, mu).status == "infeasible":
                q = q + step * normal
                end = (float(q[0]), float(q[1])) if device.contains(float(q[0]), float(q[1])) else None
                break
        ends.append(end)
    return ends


def _release_point(part: Part, device: Device, mu: float, label: str, at: tuple[float, float], normal: np.ndarray,
                   step: float) -> tuple[float, float] | None:
    """:func:`_release_points` for one probe."""
    return _release_points(part, device, mu, label, [(at, normal)], step)[0]


def _prepare(part: Part, device: Device, mu: float, label: str, motions: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Build the end formations of ``label``'s transitions (with their minimum friction's closed-form
    parts) and run the bisections their certifications will ask for side by side, so that each
    finds its answer kept (:func:`palmopt.certify.release_brackets` with friction,
    :func:`palmopt.impact.release_points` without: at mu 0 most transitions reach the impact
    check, with friction few). The answers are those of one bisection at a time; a motion the
    batch cannot judge (an error) is left to its certification, which meets the error itself."""
    if not motions:
        return
    prepare_ends(part, device, label, [b for _, b in motions], mu)
    try:
        if mu > 0:
            release_brackets(part, label, motions, mu)
        else:
            release_points(part, device, label, [((float(x[0]), float(x[1])), (float(b[0]), float(b[1]))) for x, b in motions])
    except PalmoptError:
        pass


def transition_graph(part: Part, device: Device | None = None, mu_max: float | None = None,
                     region_map: dict[str, Region] | None = None, probe_deg: float = 2.0,
                     calibration_deg: float = 0.0) -> nx.DiGraph:
    """The part's transition graph with edges labelled by friction certification (see module)."""
    device = device or Device()
    mu = part.mu_max if mu_max is None else float(mu_max)
    region_map = region_map if region_map is not None else regions(part, device)
    g = nx.DiGraph(part=part.name, mu_max=mu)
    for label, region in region_map.items():
        g.add_node(label, region=region, area_deg2=float(region.geometry.area))
    for node in PSEUDO_NODES:
        g.add_node(node, region=None)
    for label, region in region_map.items():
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
        _prepare(part, device, mu, label, [(np.asarray(probes[t][0], dtype=float), np.asarray(ends[t], dtype=float))
                                           for t in probes if ends.get(t) is not None])
        for target, attrs in edges:
            if ends.get(target) is not None:
                cert = certify_transition(part, device, mu, label, target, probes[target][0], ends[target],
                                          calibration_deg, region_map)
                attrs.update(usable=bool(cert.certified), reason=cert.reason, certificate=cert.to_dict())
            g.add_edge(label, target, **attrs)
    return g
