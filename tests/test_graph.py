"""The transition graph against continuation, and its friction labels."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from palmopt.continuation import follow
from palmopt.device import Device
from palmopt.graph import PSEUDO_NODES, transition_graph
from palmopt.parts import default_part
from palmopt.regions import regions

DEVICE = Device()


@functools.lru_cache(maxsize=None)
def _graphs():
    part = default_part()
    region_map = regions(part, DEVICE)
    return part, region_map, {mu: transition_graph(part, DEVICE, mu, region_map) for mu in (0.0, 0.3)}


def test_nodes_are_the_states_and_edges_cover_every_boundary_piece():
    _, region_map, graphs = _graphs()
    g = graphs[0.0]
    assert set(region_map) <= set(g.nodes) and set(PSEUDO_NODES) <= set(g.nodes)
    for label, region in region_map.items():
        covered = sum(d["length_deg"] for _, _, d in g.out_edges(label, data=True))
        assert covered == pytest.approx(region.geometry.boundary.length, rel=1e-9)


def test_certified_frictionless_edges_agree_with_continuation():
    part, region_map, graphs = _graphs()
    checked = 0
    for u, v, data in graphs[0.0].edges(data=True):
        if not data["usable"] or "transition" not in data["kinds"] or data.get("certificate") is None:
            continue
        (x0, y0), (x1, y1) = data["certificate"]["release_span_deg"]
        region = region_map[u]
        # start inside u near the crossing, cross it, stop a little beyond
        direction = np.array([x0, y0]) - np.asarray(region.geometry.representative_point().coords[0])
        start = np.array([x0, y0]) - 0.5 * direction / np.hypot(*direction)
        end = np.array([x0, y0]) + 0.5 * direction / np.hypot(*direction)
        if not region.contains(*start, margin_deg=0.1) or not DEVICE.contains(*end):
            continue
        run = follow(part, DEVICE, u, [DEVICE.configuration(*start), DEVICE.configuration(*end)])
        if run.outcome == "resting" and run.transitions:
            assert run.transitions[0].after.label == data["certificate"]["landing"], (u, v)
            checked += 1
    assert checked >= 3


def test_friction_makes_fewer_transitions_usable_and_says_why():
    _, _, graphs = _graphs()
    usable = {mu: {(u, v) for u, v, d in g.edges(data=True) if d["usable"]} for mu, g in graphs.items()}
    assert usable[0.3] < usable[0.0]
    for u, v, d in graphs[0.3].edges(data=True):
        if not d["usable"]:
            assert d["reason"], (u, v)
