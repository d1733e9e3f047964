"""How faithful the region maps are: per part, the map's parts, holes, boundary pieces and the share of
"uncertain" boundary, and the random configurations where the map and the existence rule disagree
farther than 0.01 degrees from the map's boundary (the refinement tolerance).

The judge is the state's own existence rule (:class:`palmopt.flush.FlushRule`, the rule regions()
contours), evaluated at uniformly random configurations of the device (seeded). Appends one table per run
to benchmarks/results/regions_quality.md, headed with the revision of the palmopt it imported, so runs of
two revisions (e.g. one with ``PYTHONPATH`` at a worktree) can be compared.

    python benchmarks/regions_quality.py [--samples N] [--parts NAME ...]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import palmopt  # noqa: E402
from palmopt import Device, load_part  # noqa: E402
from palmopt.flush import FlushRule  # noqa: E402
from palmopt.regions import regions  # noqa: E402
from pipeline import append_section, machine, polygon_30, revision  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "regions_quality.md"
PARTS = ["house", "kite", "l-bracket", "pseudotriangle", "hexagon", "long-rectangle", "20-gon", "30-gon"]


def quality(part, device: Device, samples: int, seed: int = 1) -> dict:
    """The counts of one part's map (see the module docstring)."""
    t = time.process_time()
    region_map = regions(part, device)
    cpu = time.process_time() - t
    rng = np.random.default_rng(seed)
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    pts = np.column_stack([rng.uniform(l0, l1, samples), rng.uniform(r0, r1, samples)])
    pts = pts[pts.sum(axis=1) < 180.0]
    row = {"part": part.name, "cpu": cpu, "parts": 0, "holes": 0, "pieces": 0, "uncertain": 0, "length": 0.0,
           "uncertain_length": 0.0, "wrong": 0, "samples": len(pts) * len(region_map)}
    for region in region_map.values():
        exists = FlushRule(part, region.palm, region.edge).exists(device, pts[:, 0], pts[:, 1])
        inside = shapely.contains_xy(region.geometry, pts[:, 0], pts[:, 1])
        differ = np.flatnonzero(exists != inside)
        if len(differ):
            far = shapely.distance(region.geometry.boundary, shapely.points(pts[differ])) > 0.01
            row["wrong"] += int(far.sum())
        polygons = list(getattr(region.geometry, "geoms", [region.geometry]))
        row["parts"] += len(polygons)
        row["holes"] += sum(len(p.interiors) for p in polygons)
        row["pieces"] += len(region.pieces)
        for piece in region.pieces:
            row["length"] += piece.line.length
            if piece.kind == "uncertain":
                row["uncertain"] += 1
                row["uncertain_length"] += piece.line.length
    return row


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=50000, help="random configurations per part (20,000 for the 30-gon)")
    parser.add_argument("--parts", nargs="+", default=PARTS)
    args = parser.parse_args(argv)
    device = Device()
    rows = []
    for name in args.parts:
        part = polygon_30() if name == "30-gon" else load_part(ROOT / "examples" / "parts" / f"{name}.json")
        rows.append(quality(part, device, min(args.samples, 20000) if name == "30-gon" else args.samples))
        print(rows[-1], flush=True)
    m = machine()
    lines = [f"## palmopt at {revision()} ({time.strftime('%Y-%m-%d %H:%M')})", "",
             f"`python benchmarks/regions_quality.py {' '.join(sys.argv[1:])}`; {m['cpu']}, {m['cores']} cores, load average "
             f"at the end {', '.join(f'{x:.2f}' for x in os.getloadavg())}.", "",
             "| part | regions CPU s | polygon parts | holes | pieces | uncertain pieces | uncertain share of boundary length "
             "| samples x states | map and rule disagree > 0.01 deg from the boundary |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['part']} | {r['cpu']:.1f} | {r['parts']} | {r['holes']} | {r['pieces']} | {r['uncertain']} | "
                     f"{100 * r['uncertain_length'] / max(r['length'], 1e-300):.3f} % | {r['samples']} | {r['wrong']} |")
    append_section(RESULTS, "# Region map quality per part\n\nAppended by `benchmarks/regions_quality.py`, one table per "
                            "run (module docstring: what is counted).\n\n", lines)


if __name__ == "__main__":
    main()
