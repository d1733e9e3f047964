"""How faithful the region maps are: per part, the map's parts, holes, boundary pieces and the share of
"uncertain" boundary, and the random configurations where the map and the existence rule disagree
farther than 0.01 degrees from the map's boundary (the refinement tolerance).

The judge is the state's own existence rule (:class:`palmopt.flush.FlushRule`, the rule regions()
contours), evaluated at uniformly random configurations of the device (seeded). Appends one table per run
to benchmarks/results/regions_quality.md, headed with the revision of the palmopt it imported, so runs of
two revisions (e.g. one with ``PYTHONPATH`` at a worktree) can be compared.

``--scan STEP`` judges every configuration of a lattice of STEP degrees over the joint limits instead
(0.1: 811,800 configurations per state, ~3 CPU s per state of the 30-gon), and counts the samples where
map and rule disagree farther than the tolerance from the boundary, farther than the issue's 0.05
degrees, how far the worst lies, and of the first those where the map misses an existing state, and of
those the ones where the other palm's angle is below ``PINCHED_DEG`` (the wedges pinched at that
palm's zero angle); appended to benchmarks/results/regions_scan.md. For the run,
``--repair-rounds N`` sets ``palmopt.regions.MAX_REPAIR_ROUNDS`` (the sub-grid repair's rounds),
``--chord-check DEG`` ``palmopt.regions.CHORD_CHECK_DEG`` (the repair checks the rule DEG either side
of every chord; 0 off), ``--switch-seeds STEP`` ``palmopt.regions.SEED_STEP_DEG`` (the repair also
checks samples every STEP degrees of phi_L along the openings where the corner on the other palm
changes; 0 off), ``--tips DEG`` ``palmopt.regions.TIP_PROBE_DEG`` (the tracing of thin tips the map cut
off probes the rule DEG from short chords; 0 off), ``--crossing-checks 0|1`` ``palmopt.regions.CROSSING_CHECKS`` (the repair also checks the
chords of a joined map at the points where its refined rings cross; ``--crossing-cost N`` prints what that
costs: regions() CPU per part, N runs alternating off and on, the CPU inside the checks, the maps' vertices). Without them, the module's defaults. (A revision without one of these settings
ignores it: the setting is made only if the module has it.)

    python benchmarks/regions_quality.py [--samples N] [--parts NAME ...] [--scan STEP] [--repair-rounds N]
                                         [--chord-check DEG] [--switch-seeds STEP] [--tips DEG]
                                         [--crossing-checks 0|1] [--crossing-cost N]
"""

from __future__ import annotations

import argparse
import importlib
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
SCAN_RESULTS = ROOT / "benchmarks" / "results" / "regions_scan.md"
#: The issue's accuracy target for the boundary (degrees); BOUNDARY_TOLERANCE_DEG is the refinement's.
ISSUE_TOLERANCE_DEG = 0.05
#: A scan also counts the disagreements where the state exists but the map has it not and the other
#: palm's angle is below this (degrees): there a flush state's region is a wedge whose width goes as
#: the sine of that angle (the centres of the kink's two sides meet as the other palm's normal turns
#: vertical), thinner than the grid.
PINCHED_DEG = 3.0
#: Configurations per call of the rule in a scan (bounds its (rows, hull) arrays).
_SCAN_CHUNK = 100_000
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


def scan(part, device: Device, step: float) -> dict:
    """One part's map against the rule on a lattice of ``step`` degrees over the joint limits."""
    t = time.process_time()
    region_map = regions(part, device)
    cpu = time.process_time() - t
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    xs, ys = np.meshgrid(np.arange(l0, l1 + 1e-9, step), np.arange(r0, r1 + 1e-9, step))
    pts = np.stack([xs.ravel(), ys.ravel()], -1)
    pts = pts[pts.sum(axis=1) < 180.0]
    row = {"part": part.name, "cpu": cpu, "samples": len(pts) * len(region_map), "wrong": 0, "wrong_issue": 0,
           "worst": 0.0, "regions_wrong": 0, "missed": 0, "pinched": 0}
    for region in region_map.values():
        rule = FlushRule(part, region.palm, region.edge)
        exists = np.concatenate([rule.exists(device, pts[k:k + _SCAN_CHUNK, 0], pts[k:k + _SCAN_CHUNK, 1])
                                 for k in range(0, len(pts), _SCAN_CHUNK)])
        differ = np.flatnonzero(exists != shapely.contains_xy(region.geometry, pts[:, 0], pts[:, 1]))
        if not len(differ):
            continue
        distance = shapely.distance(region.geometry.boundary, shapely.points(pts[differ]))
        far = distance > 0.01
        row["wrong"] += int(far.sum())
        missed = far & exists[differ]  # the state exists, the map has it not
        row["missed"] += int(missed.sum())
        other_palm_angle = pts[differ, 1] if region.palm == "L" else pts[differ, 0]
        row["pinched"] += int((missed & (other_palm_angle < PINCHED_DEG)).sum())
        row["wrong_issue"] += int((distance > ISSUE_TOLERANCE_DEG).sum())
        row["regions_wrong"] += int(far.any())
        row["worst"] = max(row["worst"], float(distance.max()))
    return row


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=50000, help="random configurations per part (20,000 for the 30-gon)")
    parser.add_argument("--parts", nargs="+", default=PARTS)
    parser.add_argument("--scan", type=float, metavar="STEP", help="judge a lattice of STEP degrees instead (regions_scan.md)")
    parser.add_argument("--repair-rounds", type=int, default=None, metavar="N",
                        help="palmopt.regions.MAX_REPAIR_ROUNDS for this run (default: the module's own)")
    parser.add_argument("--chord-check", type=float, default=None, metavar="DEG",
                        help="palmopt.regions.CHORD_CHECK_DEG for this run (default: the module's own)")
    parser.add_argument("--switch-seeds", type=float, default=None, metavar="STEP",
                        help="palmopt.regions.SEED_STEP_DEG for this run (default: the module's own)")
    parser.add_argument("--tips", type=float, default=None, metavar="DEG",
                        help="palmopt.regions.TIP_PROBE_DEG for this run (default: the module's own)")
    parser.add_argument("--crossing-checks", type=int, choices=(0, 1), default=None,
                        help="palmopt.regions.CROSSING_CHECKS for this run (default: the module's own)")
    parser.add_argument("--crossing-cost", type=int, default=None, metavar="N",
                        help="print the CPU s of regions() per part (--parts) with CROSSING_CHECKS off and on, N runs alternating")
    args = parser.parse_args(argv)
    device = Device()
    module = importlib.import_module("palmopt.regions")
    for name, value in (("MAX_REPAIR_ROUNDS", args.repair_rounds), ("CHORD_CHECK_DEG", args.chord_check),
                        ("SEED_STEP_DEG", args.switch_seeds), ("TIP_PROBE_DEG", args.tips),
                        ("CROSSING_CHECKS", None if args.crossing_checks is None else bool(args.crossing_checks))):
        if value is not None and hasattr(module, name):
            setattr(module, name, value)
    if args.crossing_cost:
        _crossing_cost(args.parts, device, args.crossing_cost)
        return
    if args.scan:
        _scan_report(args, device)
        return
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


def _crossing_cost(parts: list[str], device: Device, runs: int) -> None:
    """CPU seconds of regions() per part with the crossing checks off and on, ``runs`` times
    alternating; with them on, the CPU inside ``_crossing_checks`` (the rule's evaluations at its
    points and the windows they open are not in it) and the maps' boundary vertices either way."""
    module = importlib.import_module("palmopt.regions")
    checks = module._crossing_checks
    inside = [0.0]

    def timed(*a):
        t = time.process_time()
        try:
            return checks(*a)
        finally:
            inside[0] += time.process_time() - t

    module._crossing_checks = timed
    try:
        for name in parts:
            part = polygon_30() if name == "30-gon" else load_part(ROOT / "examples" / "parts" / f"{name}.json")
            cpu: dict[bool, list[float]] = {False: [], True: []}
            vertices: dict[bool, int] = {}
            inside[0] = 0.0
            for _ in range(runs):
                for on in (False, True):
                    module.CROSSING_CHECKS = on
                    t = time.process_time()
                    maps = regions(part, device)
                    cpu[on].append(time.process_time() - t)
                    vertices[on] = int(sum(shapely.get_num_coordinates(r.geometry) for r in maps.values()))
            print(f"{name}: off {' '.join(f'{x:.2f}' for x in cpu[False])}, on {' '.join(f'{x:.2f}' for x in cpu[True])}; "
                  f"median on - off {float(np.median(np.array(cpu[True]) - np.array(cpu[False]))):+.3f} s; "
                  f"inside _crossing_checks {inside[0] / runs:.3f} s a run; boundary vertices {vertices[False]} -> {vertices[True]}; "
                  f"load {os.getloadavg()[0]:.2f}", flush=True)
    finally:
        module._crossing_checks, module.CROSSING_CHECKS = checks, True


def _scan_report(args: argparse.Namespace, device: Device) -> None:
    rows = []
    for name in args.parts:
        part = polygon_30() if name == "30-gon" else load_part(ROOT / "examples" / "parts" / f"{name}.json")
        rows.append(scan(part, device, args.scan))
        print(rows[-1], flush=True)
    m = machine()
    lines = [f"## palmopt at {revision()} ({time.strftime('%Y-%m-%d %H:%M')})", "",
             f"`python benchmarks/regions_quality.py {' '.join(sys.argv[1:])}`; {m['cpu']}, {m['cores']} cores, load average "
             f"at the end {', '.join(f'{x:.2f}' for x in os.getloadavg())}.", "",
             f"| part | regions CPU s | lattice samples x states | disagree > 0.01 deg from the boundary | > {ISSUE_TOLERANCE_DEG} deg "
             f"| regions with one > 0.01 deg | farthest disagreement (deg) | of the first: state missed by the map "
             f"| of those: other palm's angle < {PINCHED_DEG:g} deg |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['part']} | {r['cpu']:.2f} | {r['samples']} | {r['wrong']} | {r['wrong_issue']} | {r['regions_wrong']} | "
                     f"{r['worst']:.3f} | {r['missed']} | {r['pinched']} |")
    append_section(SCAN_RESULTS, "# Region maps against the existence rule on a lattice\n\nAppended by `benchmarks/regions_quality.py "
                                 "--scan STEP`, one table per run: every configuration of a STEP-degree lattice over the joint "
                                 "limits, for every state (module docstring).\n\n", lines)


if __name__ == "__main__":
    main()
