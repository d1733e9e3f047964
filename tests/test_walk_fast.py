"""The array walk against the shapely reference on about 2,000 motions of the house and kite maps
(the same families and comparison as benchmarks/walk_speed.py, which runs >= 20,000 over five parts)."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from palmopt.device import Device
from palmopt.part_io import load_part
from palmopt.regions import regions

ROOT = Path(__file__).resolve().parent.parent


@functools.lru_cache(maxsize=None)
def _benchmark():
    spec = importlib.util.spec_from_file_location("walk_speed", ROOT / "benchmarks" / "walk_speed.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


@functools.lru_cache(maxsize=None)
def _map(name: str):
    return regions(load_part(ROOT / "examples" / "parts" / f"{name}.json"), Device())


@pytest.mark.parametrize("name", ["house", "kite"])
def test_the_walk_agrees_with_the_reference_on_a_thousand_motions(name):
    bench = _benchmark()
    region_map = _map(name)
    by_family = bench.segments(region_map, np.random.default_rng(17), scale=0.2)
    cases = [c for family in by_family.values() for c in family]
    count, identical, problems = bench.compare(region_map, cases)
    assert problems == []
    assert count >= 1000 and identical >= 0.99 * count
    assert all(len(by_family[f]) > 0 for f in ("grid", "random", "grid line", "vertex", "chord", "zero length", "outside"))


def test_the_comparison_sees_a_changed_walk():
    bench = _benchmark()
    region_map = _map("house")
    good = bench.walk(region_map, "L:1-2", (20.0, 40.0), (80.0, 40.0))
    other = bench.walk(region_map, "L:1-2", (20.0, 40.0), (30.0, 40.0))
    assert bench.difference(good, good) == "" and bench.identical(good, good)
    assert "outcome" in bench.difference(good, other) or "crossings" in bench.difference(good, other)
