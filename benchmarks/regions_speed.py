"""CPU time of palmopt.regions.regions() per example part and the 30-gon, before and after, and
whether the region maps are the same.

"Before" is the code at ``--baseline`` (default 52f19e4): a git worktree of that revision is made
(or reused) under the system's temporary directory and each part's map is computed there in a
subprocess (``PYTHONPATH`` pointing at it), which writes the map and its CPU seconds to a pickle.
"After" is this tree, in this process. The maps are compared state by state: the same states, the
same boundary pieces in the same order with the same kind, next state and reason; the geometry
(region polygons and piece lines) bit for bit as WKB, and the largest Hausdorff distance between
old and new region polygons (degrees; the piece lines only bit for bit: paired by position, a
change in the pieces' order would read as a large distance).

Sampling check: up to 3c99239 the labelling computed the outcome of crossing a region's boundary at
least every 2 degrees of boundary and at every change between two samples (binary search), and gave
the chords between two equal samples their outcome, so a piece lying wholly between two equal
samples was missed. Now every chord is labelled by its own crossing outcome (``LABEL_SPACING_DEG =
0``, "dense"); the script also runs the sampled scheme (``SAMPLED_SPACING_DEG``) and compares the
pieces, so what the sampling misses shows (and why the maps differ from 52f19e4's).

Writes benchmarks/results/regions_speed.md (``--quick``: the small parts only, printed).
Times are CPU seconds (``time.process_time``) on a shared 2-core machine.

The maps are also compared up to order: the pieces' (kind, next state, reason) as a multiset per
region, and each changed region's vertices once normalised (``shapely.normalize``; within
``SAME_VERTEX_DEG``): a change in the order of shapely's overlay operations moves rings, their starts
and the intersection points they compute, and so the order of the pieces.

``--switch-seeds STEP`` sets ``palmopt.regions.SEED_STEP_DEG`` for "after" (the repair's samples
along the openings where the corner on the other palm changes; off by default) and writes the
report to regions_speed_switch_seeds.md instead (regions_speed.md records the default).

``--tips N`` measures instead what the tracing of thin tips (``palmopt.regions._extend_tips``)
costs, in this tree: per part, N runs of ``regions()`` with ``TIP_PROBE_DEG = 0`` (off) and the
default, alternating, the least CPU of each, the CPU spent inside ``_extend_tips`` (least of the N)
and the boundary chords the maps have (the labelling's work grows with them); written to
regions_speed_tips.md.

    python benchmarks/regions_speed.py [--quick] [--baseline REV] [--tree PATH] [--no-dense] [--switch-seeds STEP]
    python benchmarks/regions_speed.py --tips N [--quick]
"""

from __future__ import annotations

import argparse
import glob
import importlib
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from palmopt import Device, Part, load_part  # noqa: E402
from palmopt.part_io import save_part  # noqa: E402
from palmopt.parts import default_part  # noqa: E402
from palmopt.regions import regions  # noqa: E402

regions_module = importlib.import_module("palmopt.regions")  # the module (palmopt.regions is also the function)
from pipeline import machine, polygon_30, revision  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"

#: Run in the baseline tree: compute one part's map, pickle it with its CPU time.
_DUMP = r"""
import pickle, sys, time
import shapely
from palmopt import Device, load_part
from palmopt.regions import regions
part = load_part(sys.argv[1])
t = time.process_time()
region_map = regions(part, Device())
cpu = time.process_time() - t
data = {label: (shapely.to_wkb(r.geometry), [(shapely.to_wkb(p.line), p.kind, p.next_label, p.reason) for p in r.pieces])
        for label, r in region_map.items()}
pickle.dump({"cpu": cpu, "map": data}, open(sys.argv[2], "wb"))
"""


def _parts(quick: bool) -> list[Part]:
    parts = [default_part()]
    for path in sorted(glob.glob(str(ROOT / "examples" / "parts" / "*.json"))):
        part = load_part(path)
        if quick and len(part.hull) > 8:
            continue
        parts.append(part)
    if not quick:
        parts.append(polygon_30())
    return parts


def _baseline_tree(rev: str) -> Path:
    tree = Path(tempfile.gettempdir()) / f"palmopt_regions_baseline_{rev}"
    if not (tree / "palmopt" / "regions.py").exists():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), rev], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return tree


def _before(part: Part, tree: Path, work: Path, key: str) -> dict:
    part_file, out = work / f"{key}.json", work / f"{key}.pkl"
    save_part(part, part_file)
    env = dict(os.environ, PYTHONPATH=str(tree))
    subprocess.run([sys.executable, "-c", _DUMP, str(part_file), str(out)], check=True, env=env, cwd=str(tree))
    with open(out, "rb") as f:
        return pickle.load(f)


#: Vertices of two maps closer than this (degrees) count as the same vertex, once both are normalised
#: (shapely.normalize: rings and parts in a canonical order and start): what two orders of the same
#: shapely overlay operations move (their intersection points at a window's border, ~5e-8 deg).
SAME_VERTEX_DEG = 1e-7


def _compare(old: dict, new: dict) -> dict:
    """Differences between two maps (old: the pickled form, new: Region objects)."""
    same_states = list(old) == list(new)
    pieces_same, reasons_same, bitwise, unordered = True, True, True, True
    hausdorff = 0.0
    changed: list[str] = []
    normalised_same: list[bool] = []
    for label, (geometry_wkb, old_pieces) in old.items():
        region = new.get(label)
        if region is None:
            same_states = False
            continue
        bitwise &= shapely.to_wkb(region.geometry) == geometry_wkb
        old_geometry = shapely.from_wkb(geometry_wkb)
        if shapely.to_wkb(region.geometry) != geometry_wkb:
            changed.append(label)
            normalised_same.append(bool(shapely.get_num_coordinates(old_geometry) == shapely.get_num_coordinates(region.geometry))
                                   and bool(shapely.equals_exact(shapely.normalize(old_geometry), shapely.normalize(region.geometry),
                                                                 SAME_VERTEX_DEG)))
        hausdorff = max(hausdorff, old_geometry.hausdorff_distance(region.geometry))
        outcomes = sorted((kind, next_label or "", reason) for _, kind, next_label, reason in old_pieces)
        unordered &= outcomes == sorted((p.kind, p.next_label or "", p.reason) for p in region.pieces)
        if len(old_pieces) != len(region.pieces):
            pieces_same = False
            continue
        for (line_wkb, kind, next_label, reason), piece in zip(old_pieces, region.pieces):
            pieces_same &= (kind, next_label) == (piece.kind, piece.next_label)
            reasons_same &= reason == piece.reason
            bitwise &= shapely.to_wkb(piece.line) == line_wkb
    return {"states": same_states, "pieces": pieces_same, "reasons": reasons_same, "bitwise": bitwise, "hausdorff": hausdorff,
            "changed": changed, "normalised": sum(normalised_same), "unordered": unordered}


SAMPLED_SPACING_DEG = 2.0  # the labelling's sample spacing up to 3c99239


def sampled_map(part: Part, device: Device) -> tuple[dict, float]:
    """regions() labelled by samples every SAMPLED_SPACING_DEG of boundary (bisection between
    differing samples, the chords between equal samples filled in), and its CPU seconds."""
    spacing = regions_module.LABEL_SPACING_DEG
    regions_module.LABEL_SPACING_DEG = SAMPLED_SPACING_DEG
    try:
        t = time.process_time()
        result = regions(part, device)
        return result, time.process_time() - t
    finally:
        regions_module.LABEL_SPACING_DEG = spacing


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small parts only; print, do not write the report")
    ap.add_argument("--baseline", default="52f19e4", help="git revision of 'before' (default 52f19e4)")
    ap.add_argument("--no-dense", action="store_true", help="skip the check against the sampled labelling")
    ap.add_argument("--tree", help="an existing checkout of the baseline to use (default: a worktree made for it)")
    ap.add_argument("--switch-seeds", type=float, default=None, metavar="STEP",
                    help="palmopt.regions.SEED_STEP_DEG for 'after' (report: regions_speed_switch_seeds.md)")
    ap.add_argument("--tips", type=int, default=None, metavar="N",
                    help="the tips' tracing: N alternating runs off and on per part (report: regions_speed_tips.md)")
    args = ap.parse_args()
    if args.tips:
        return _tips_cost(args.tips, args.quick)
    if args.switch_seeds is not None:
        regions_module.SEED_STEP_DEG = args.switch_seeds
    device = Device()
    tree = Path(args.tree) if args.tree else _baseline_tree(args.baseline)
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for k, part in enumerate(_parts(args.quick)):
            before = _before(part, tree, Path(work), f"part{k}")
            t = time.process_time()
            region_map = regions(part, device)
            after = time.process_time() - t
            cmp = _compare(before["map"], region_map)
            row = {"part": part.name + (" (default part)" if k == 0 else ""), "hull": len(part.hull), "n_states": len(region_map),
                   "n_pieces": sum(len(r.pieces) for r in region_map.values()),
                   "shortest": min((p.line.length for r in region_map.values() for p in r.pieces), default=float("nan")),
                   "before": before["cpu"], "after": after, **cmp}
            if not args.no_dense:
                sampled_regions, row["dense_cpu"] = sampled_map(part, device)
                dense = region_map
                missed, differing = 0, 0
                for label, r in region_map.items():
                    sampled = [(p.kind, p.next_label) for p in sampled_regions[label].pieces]
                    chordwise = [(p.kind, p.next_label) for p in dense[label].pieces]
                    if sampled != chordwise:
                        differing += 1
                        missed += max(0, len(chordwise) - len(sampled))
                row["dense_regions_differing"], row["dense_pieces_missed"] = differing, missed
                row["dense_pieces"] = sum(len(r.pieces) for r in dense.values())
                row["sampled_pieces"] = sum(len(r.pieces) for r in sampled_regions.values())
                row["dense_shortest"] = min((p.line.length for r in dense.values() for p in r.pieces), default=float("nan"))
            rows.append(row)
            print(json.dumps(row), flush=True)
    report = _report(rows, args, machine())
    print(report)
    if not args.quick:
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / ("regions_speed.md" if args.switch_seeds is None else "regions_speed_switch_seeds.md")).write_text(report)
    return 0


def _tips_cost(runs: int, quick: bool) -> int:
    """``--tips``: what the tracing of thin tips costs per part (module docstring)."""
    device, probe, extend = Device(), regions_module.TIP_PROBE_DEG, regions_module._extend_tips
    spent = [0.0]

    def timed(*args):
        t = time.process_time()
        out = extend(*args)
        spent[0] += time.process_time() - t
        return out

    lines = ["# What the tracing of thin tips costs", "",
             f"Produced by `benchmarks/regions_speed.py --tips {runs}` at {revision()}: per part {runs} runs of "
             "`regions(part, Device())` with `TIP_PROBE_DEG = 0` (off) and the default (on), alternating; the least "
             "CPU seconds of each (`time.process_time`, one process, workers=1), the least CPU inside `_extend_tips`, "
             "and the boundary chords of the maps (the labelling computes an outcome per chord).", "",
             "| part | off CPU s | on CPU s | difference | inside _extend_tips | chords off | chords on |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    regions_module._extend_tips = timed
    try:
        for part in _parts(quick):
            cpu: dict[bool, list[float]] = {False: [], True: []}
            inside, chords = [], {}
            for _ in range(runs):
                for on in (False, True):
                    regions_module.TIP_PROBE_DEG = probe if on else 0.0
                    spent[0] = 0.0
                    t = time.process_time()
                    region_map = regions(part, device)
                    cpu[on].append(time.process_time() - t)
                    if on:
                        inside.append(spent[0])
                    chords[on] = sum(len(r.segments[0]) for r in region_map.values())
            row = (f"| {part.name} | {min(cpu[False]):.2f} | {min(cpu[True]):.2f} | {min(cpu[True]) - min(cpu[False]):+.2f} | "
                   f"{min(inside):.2f} | {chords[False]} | {chords[True]} |")
            print(row, flush=True)
            lines.append(row)
    finally:
        regions_module.TIP_PROBE_DEG, regions_module._extend_tips = probe, extend
    info = machine()
    lines += ["", "Machine:", ""] + [f"- {k}: {v}" for k, v in info.items()] + [""]
    if not quick:
        (RESULTS / "regions_speed_tips.md").write_text("\n".join(lines))
    return 0


def _report(rows: list[dict], args: argparse.Namespace, info: dict[str, str]) -> str:
    lines = ["# regions() speed: before and after, and the same maps", "",
             f"Produced by `benchmarks/regions_speed.py`; before = the code at {args.baseline} (a worktree, "
             "in a subprocess), after = this tree" + ("" if args.switch_seeds is None else
                                                        f" with `SEED_STEP_DEG = {args.switch_seeds}` (--switch-seeds)")
             + ". CPU seconds of one `regions(part, Device())` call (`time.process_time`, one process, workers=1).", "",
             "| part | hull corners | states | pieces | before CPU s | after CPU s | speed-up | same states, pieces, kinds, next states, reasons | the same up to the pieces' order | geometry bit for bit | regions whose geometry changed | of them the same vertices once normalised | max Hausdorff (deg) |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- | --- | --- | ---: | ---: |"]
    for r in rows:
        same = "yes" if (r["states"] and r["pieces"] and r["reasons"]) else "NO"
        lines.append(f"| {r['part']} | {r['hull']} | {r['n_states']} | {r['n_pieces']} | {r['before']:.2f} | {r['after']:.2f} | "
                     f"{r['before'] / r['after']:.1f}x | {same} | {'yes' if r['states'] and r['unordered'] else 'NO'} | {'yes' if r['bitwise'] else 'no'} | "
                     f"{len(r['changed'])}{(': ' + ', '.join(r['changed'][:6]) + (' ...' if len(r['changed']) > 6 else '')) if r['changed'] else ''} | "
                     f"{r['normalised']} | {r['hausdorff']:.3g} |")
    if rows and "dense_regions_differing" in rows[0]:
        lines += ["", "Sampling check: regions() as it labels now (`LABEL_SPACING_DEG = 0`: every chord of every "
                  "boundary ring labelled with its own crossing outcome, 'dense') against the sampled labelling of "
                  f"{args.baseline} up to 3c99239 (outcomes at least every {SAMPLED_SPACING_DEG:g} deg of boundary, "
                  "bisection between samples that differ, the chords between equal samples given their outcome). "
                  "Same geometry; the pieces differ where a stretch lies wholly between two equal samples, which is "
                  "why the maps above differ from the baseline's.", "",
                  "| part | pieces sampled | pieces dense | regions whose pieces differ | pieces the sampling misses (at least) | shortest dense piece (deg) | sampled CPU s |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for r in rows:
            lines.append(f"| {r['part']} | {r['sampled_pieces']} | {r['dense_pieces']} | {r['dense_regions_differing']} | "
                         f"{r['dense_pieces_missed']} | {r['dense_shortest']:.3g} | {r['dense_cpu']:.2f} |")
    lines += ["", "Machine:", ""] + [f"- {k}: {v}" for k, v in info.items()] + [""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
