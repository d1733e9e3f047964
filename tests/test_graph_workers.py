"""The transition graph labelled in two forked processes is the graph labelled in one: the same
edges in the same order, the same pieces (the region map's own objects), flags, reasons and
certificate numbers."""

from __future__ import annotations

import pytest

from palmopt.device import Device
from palmopt.errors import PlanningError
from palmopt.graph import transition_graph
from palmopt.parts import default_part
from palmopt.regions import regions

DEVICE = Device()


@pytest.fixture(scope="module")
def house_map():
    return regions(default_part(), DEVICE)


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_two_workers_label_the_graph_one_does(house_map, mu):
    one = transition_graph(default_part(), DEVICE, mu, house_map, calibration_deg=1.0)
    two = transition_graph(default_part(), DEVICE, mu, house_map, calibration_deg=1.0, workers=2)
    assert list(two.nodes) == list(one.nodes) and two.graph == one.graph
    assert list(two.edges) == list(one.edges) and one.number_of_edges() > 20
    for u, v, attrs in one.edges(data=True):
        other = two.edges[u, v]
        assert all(a is b for a, b in zip(other["pieces"], attrs["pieces"])) and len(other["pieces"]) == len(attrs["pieces"])
        assert {k: x for k, x in other.items() if k != "pieces"} == {k: x for k, x in attrs.items() if k != "pieces"}
    assert any(d.get("certificate") for *_, d in one.edges(data=True))  # certified edges were compared


def test_a_bad_workers_count_is_refused_naming_it(house_map):
    with pytest.raises(PlanningError, match=r"workers must be a whole number >= 1, got 0"):
        transition_graph(default_part(), DEVICE, 0.0, house_map, workers=0)
