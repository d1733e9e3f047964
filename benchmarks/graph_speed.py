"""CPU time of ``palmopt.graph.transition_graph`` (every transition labelled by clarabel) before and
after the speed work on graph.py, certify.py and formation.py, and whether the graphs are the same.

For every example part (examples/parts/*.json), the built-in default house and pipeline.py's
``polygon_30()``, at mu_max 0 and 0.3: the region map is computed once by the *reference* code
(commit 52f19e4, a git worktree) and pickled, so that both sides label the very same regions; then
one subprocess per side builds ``transition_graph(part, Device(), mu, region_map,
calibration_deg=1.0)`` and reports its CPU seconds (``time.process_time``) and the graph: every
edge with its usable flag, reason and certificate. The two graphs are compared: the same edges,
flags and reasons, and every certificate number's relative difference (the largest is reported,
with the release points' difference in degrees separately, since those come from a bisection).

Writes benchmarks/results/graph_speed.md (``--quick``: the house and the 30-gon only, printed, not
written).

    python benchmarks/graph_speed.py [--quick] [--reference /tmp/ref_graph] [--cache DIR]
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
REFERENCE_COMMIT = "52f19e4"
MUS = (0.0, 0.3)
CALIBRATION_DEG = 1.0


def _part_specs() -> list[str]:
    return (["default"] + [str(Path(p).relative_to(ROOT)) for p in sorted(glob.glob(str(ROOT / "examples" / "parts" / "*.json")))]
            + ["polygon_30"])


def _child(root: str, spec: str, mu: float | None, regions_pkl: str, out: str) -> None:
    """Run in a subprocess with ``root``'s palmopt: build the region map (mu None) or the graph."""
    sys.path.insert(0, root)
    import palmopt  # noqa: F401  (the root's package, before pipeline.py puts this tree first)
    from palmopt.device import Device
    from palmopt.graph import transition_graph
    from palmopt.part_io import load_part
    from palmopt.parts import default_part
    from palmopt.regions import regions
    if spec == "default":
        part = default_part()
    elif spec == "polygon_30":
        sys.path.insert(1, str(ROOT / "benchmarks"))
        from pipeline import polygon_30
        part = polygon_30()
    else:
        part = load_part(str(ROOT / spec))
    device = Device()
    if mu is None:
        t0 = time.process_time()
        region_map = regions(part, device)
        with open(regions_pkl, "wb") as f:
            pickle.dump(region_map, f)
        Path(out).write_text(json.dumps({"regions_cpu_s": time.process_time() - t0, "name": part.name}))
        return
    with open(regions_pkl, "rb") as f:
        region_map = pickle.load(f)
    t0 = time.process_time()
    g = transition_graph(part, device, mu, region_map, calibration_deg=CALIBRATION_DEG)
    cpu = time.process_time() - t0
    edges = {f"{u} -> {v}": {"usable": d["usable"], "reason": d["reason"], "kinds": d["kinds"],
                             "length_deg": d["length_deg"], "certificate": d.get("certificate")}
             for u, v, d in g.edges(data=True)}
    Path(out).write_text(json.dumps({"cpu_s": cpu, "name": part.name, "edges": edges}))


def _run_child(root: Path, spec: str, mu: float | None, regions_pkl: Path, out: Path) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(root), spec,
           "none" if mu is None else repr(mu), str(regions_pkl), str(out)]
    env = dict(os.environ, PYTHONPATH=str(root), OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"child {cmd} failed:\n{proc.stderr[-3000:]}")
    return json.loads(out.read_text())


def _numbers(value, path: str = ""):
    """(path, number) for every number in a certificate dict (recursively)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return
    if isinstance(value, (int, float)):
        yield path, float(value)
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from _numbers(v, f"{path}.{k}")
    elif isinstance(value, (list, tuple)):
        for k, v in enumerate(value):
            yield from _numbers(v, f"{path}[{k}]")


def _shape(value):
    """The certificate with every number replaced by a marker (to compare the non-numeric parts)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return "#"
    if isinstance(value, dict):
        return {k: _shape(v) for k, v in value.items()}
    return [_shape(v) for v in value]


def compare(before: dict, after: dict) -> dict:
    """How two graph dumps differ: edge sets, flags, reasons, certificate numbers."""
    out = {"same_edges": set(before) == set(after), "flag_diffs": [], "reason_diffs": [], "shape_diffs": [],
           "max_rel": 0.0, "max_rel_at": "", "max_release_deg": 0.0}
    for key in sorted(set(before) & set(after)):
        b, a = before[key], after[key]
        if b["usable"] != a["usable"]:
            out["flag_diffs"].append(key)
        if b["reason"] != a["reason"]:
            out["reason_diffs"].append((key, b["reason"], a["reason"]))
        if _shape(b["certificate"]) != _shape(a["certificate"]) or b["kinds"] != a["kinds"]:
            out["shape_diffs"].append(key)
            continue
        nb, na = dict(_numbers(b["certificate"])), dict(_numbers(a["certificate"]))
        for path, x in nb.items():
            y = na[path]
            if math.isinf(x) or math.isinf(y):
                rel = 0.0 if x == y else math.inf
            else:
                rel = abs(x - y) / max(abs(x), abs(y), 1e-300) if x != y else 0.0
            if path.startswith(".release_span_deg"):
                out["max_release_deg"] = max(out["max_release_deg"], abs(x - y))
            elif rel > out["max_rel"]:
                out["max_rel"], out["max_rel_at"] = rel, f"{key} {path}: {x!r} vs {y!r}"
    return out


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        root, spec, mu, pkl, out = sys.argv[2:7]
        _child(root, spec, None if mu == "none" else float(mu), pkl, out)
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the house and the 30-gon only; print, do not write")
    parser.add_argument("--reference", type=Path, default=Path("/tmp/ref_graph"),
                        help=f"a git worktree of commit {REFERENCE_COMMIT} (created if missing)")
    parser.add_argument("--cache", type=Path, default=Path("/tmp/graph_speed_cache"),
                        help="where the region maps and the reference graphs are kept between runs")
    parser.add_argument("--fresh-reference", action="store_true", help="re-time the reference even if cached")
    args = parser.parse_args()
    if not (args.reference / "palmopt").is_dir():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", str(args.reference), REFERENCE_COMMIT, "--detach"], check=True)
    args.cache.mkdir(parents=True, exist_ok=True)
    specs = _part_specs()
    if args.quick:
        specs = ["default", "polygon_30"]
    rows = []
    for spec in specs:
        stem = Path(spec).stem
        pkl = args.cache / f"{stem}.regions.pkl"
        if not pkl.exists():
            info = _run_child(args.reference, spec, None, pkl, args.cache / f"{stem}.regions.json")
            print(f"{spec}: regions {info['regions_cpu_s']:.1f} CPU s (reference code)", flush=True)
        for mu in MUS:
            ref_out = args.cache / f"{stem}.mu{mu:g}.before.json"
            if args.fresh_reference or not ref_out.exists():
                before = _run_child(args.reference, spec, mu, pkl, ref_out)
            else:
                before = json.loads(ref_out.read_text())
            after = _run_child(ROOT, spec, mu, pkl, args.cache / f"{stem}.mu{mu:g}.after.json")
            diff = compare(before["edges"], after["edges"])
            same = diff["same_edges"] and not diff["flag_diffs"] and not diff["reason_diffs"] and not diff["shape_diffs"]
            rows.append({"part": before["name"] + (" (built-in)" if spec == "default" else ""), "spec": spec, "mu": mu,
                         "edges": len(after["edges"]), "usable": sum(e["usable"] for e in after["edges"].values()),
                         "before_s": before["cpu_s"], "after_s": after["cpu_s"], "same": same, **diff})
            r = rows[-1]
            print(f"{r['part']:>22} mu={mu:g}: {r['before_s']:7.2f} -> {r['after_s']:6.2f} CPU s, {r['edges']} edges "
                  f"({r['usable']} usable), identical labels: {same}, max rel diff {r['max_rel']:.2g}, "
                  f"release points moved <= {r['max_release_deg']:.2g} deg", flush=True)
            for key in diff["flag_diffs"] + diff["shape_diffs"]:
                print("   differs:", key, flush=True)
            for key, rb, ra in diff["reason_diffs"]:
                print(f"   reason differs: {key}\n     before: {rb}\n     after:  {ra}", flush=True)
    if args.quick:
        return
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from pipeline import machine
    lines = ["# Transition graph speed (every transition labelled by clarabel)", "",
             "Generated by `python benchmarks/graph_speed.py`: `transition_graph(part, Device(), mu, region_map, "
             f"calibration_deg={CALIBRATION_DEG:g})`, CPU seconds (`time.process_time`) of one subprocess each, "
             f"before (commit {REFERENCE_COMMIT}, a git worktree) and after (this tree), on the same pickled region map "
             "(computed by the reference code). *Identical* means the same edges, the same usable flags, the same reasons "
             "and the same certificate fields; the certificate numbers' largest relative difference is given apart from the "
             "release points (release_span_deg, the end of a bisection), whose largest difference is in degrees.", "",
             "## Machine", ""]
    lines += [f"- {k}: {v}" for k, v in machine().items()]
    lines += ["- shared by several sessions: the load varies during the run; CPU time is less sensitive to it than wall time", "",
              "## Results", "",
              "| part | mu_max | edges | usable | before CPU s | after CPU s | speed-up | identical | max rel. diff of certificate numbers | release points moved (deg) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['part']} | {r['mu']:g} | {r['edges']} | {r['usable']} | {r['before_s']:.2f} | {r['after_s']:.2f} | "
                     f"{r['before_s'] / max(r['after_s'], 1e-9):.1f}x | {'yes' if r['same'] else 'NO'} | {r['max_rel']:.1e} | "
                     f"{r['max_release_deg']:.1e} |")
    worst = max(rows, key=lambda r: r["max_rel"])
    lines += ["", f"Largest certificate difference: {worst['max_rel']:.2e} ({worst['part']}, mu {worst['mu']:g}: "
              f"{worst['max_rel_at'] or 'none'}).", ""]
    diffs = [r for r in rows if not r["same"]]
    if diffs:
        lines += ["## Differences", ""]
        for r in diffs:
            for key in r["flag_diffs"] + r["shape_diffs"]:
                lines.append(f"- {r['part']} mu {r['mu']:g}: {key}")
            for key, rb, ra in r["reason_diffs"]:
                lines.append(f"- {r['part']} mu {r['mu']:g}: {key}: before `{rb}`, after `{ra}`")
        lines.append("")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "graph_speed.md").write_text("\n".join(lines) + "\n")
    print("wrote", RESULTS / "graph_speed.md")


if __name__ == "__main__":
    main()
