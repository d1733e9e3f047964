"""End-to-end time of palmopt's main job per example part: states, regions, the transition graph
with every transition labelled through formulations (clarabel), and a plan from an unknown start.

Writes benchmarks/results/pipeline.csv and pipeline.md (``--quick``: pipeline.quick.csv/.md, the
house and the 30-gon at their own mu_max only; ``--parts``: pipeline.parts.csv/.md, the parts named,
at mu 0 and their own mu_max). Targets (issue 4): <= 1 s for a 5-vertex part and
<= 10 s for a 30-vertex part on this 2-core machine. The report sets every stage time beside the
one in the results file it replaces (``--previous``; by default the results file there before the
run, or pipeline.csv), so a speed change is measured by this script on both sides.

    python benchmarks/pipeline.py [--quick | --parts house pseudotriangle] [--previous OLD.csv] [--plan-workers N]

``--plan-workers N`` plans with ``workers=N`` instead of 2 (the regions and the graph keep 2) and
writes to a results file of its own (``<stem>.w<N>.csv/.md``): to measure what forking buys the plan.
"""

from __future__ import annotations

import argparse
import csv
import glob
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from palmopt import Device, Part, load_part, stable_states  # noqa: E402
from palmopt.errors import NoPlanError  # noqa: E402
from palmopt.graph import transition_graph  # noqa: E402
from palmopt.planner import DEFAULT_CALIBRATION_DEG, plan  # noqa: E402
from palmopt.regions import regions  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"


def polygon_30() -> Part:
    """A convex 30-gon: 30 points on an ellipse 4 x 2.8 cm at jittered angles (fixed seed), with the
    centre of mass off the centroid, so that every vertex is a hull corner."""
    rng = np.random.default_rng(30)
    angles = np.linspace(0, 2 * math.pi, 30, endpoint=False) + rng.uniform(-0.04, 0.04, 30)
    pts = np.stack([0.02 * np.cos(angles), 0.014 * np.sin(angles)], 1)
    return Part.from_vertices(pts, center_of_mass=[0.002, -0.001], name="30-gon")


def revision() -> str:
    """The commit of the palmopt this run imported (a worktree's when PYTHONPATH points at one), with
    '+changes' when its palmopt/ or formulations/ differ from that commit."""
    import subprocess

    import palmopt

    where = Path(palmopt.__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(where), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--", "palmopt", "formulations"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return head + ("+changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def append_section(path: Path, heading: str, lines: list[str]) -> None:
    """Append one run's section to a results file that collects runs, writing ``heading`` (the
    file's title and what it holds) first when the file is new."""
    head = "" if path.exists() else heading
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:
        f.write(head + "\n".join(lines) + "\n\n")


def machine() -> dict[str, str]:
    model = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import clarabel, cvxpy, shapely  # noqa: E401

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return {"cpu": model, "cores": str(os.cpu_count()), "load average (1, 5, 15 min) at the end": load,
            "python": platform.python_version(),
            "numpy": np.__version__, "shapely": shapely.__version__, "clarabel": clarabel.__version__,
            "cvxpy": cvxpy.__version__}


def run(part: Part, mu: float, plan_workers: int = 2) -> dict:
    device = Device()
    row: dict = {"part": part.name, "vertices": len(part.vertices), "mu_max": mu}
    t0 = time.perf_counter()
    stable_states(part, device, device.home())
    t1 = time.perf_counter()
    region_map = regions(part, device, workers=2)
    t2 = time.perf_counter()
    graph = transition_graph(part, device, mu, region_map, calibration_deg=DEFAULT_CALIBRATION_DEG, workers=2)  # the plan's
    t3 = time.perf_counter()
    try:
        p = plan(part, mu_max=mu, region_map=region_map, graph=graph, workers=plan_workers)  # with friction it needs the graph
        outcome = f"plan to {p.goal}, {len(p.waypoints)} waypoints"
    except NoPlanError as exc:
        outcome = "no plan: " + str(exc).split(";")[0]
    t4 = time.perf_counter()
    usable = sum(1 for *_, d in graph.edges(data=True) if d["usable"])
    row.update(states_s=t1 - t0, regions_s=t2 - t1, graph_s=t3 - t2, plan_s=t4 - t3, total_s=t4 - t0,
               regions=len(region_map), edges=graph.number_of_edges(), usable_edges=usable, outcome=outcome)
    return row


def run_alone(part: Part, mu: float, plan_workers: int = 2) -> dict:
    """:func:`run` in a new Python process, as a user's run of one part would be: no part's time
    depends on which parts ran before it in the process (their caches, the heap they leave)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(run, part, mu, plan_workers).result()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the house and the 30-gon only, mu_max of the part")
    parser.add_argument("--parts", nargs="+", default=None, metavar="NAME",
                        help="only these parts (names as in examples/parts, or 30-gon), at mu 0 and their mu_max")
    parser.add_argument("--previous", type=Path, default=None,
                        help="an earlier pipeline.csv to compare with (default: the one this run replaces)")
    parser.add_argument("--plan-workers", type=int, default=2, metavar="N",
                        help="processes for the plan (default 2); another number writes <stem>.wN.csv/.md")
    args = parser.parse_args()
    stem = "pipeline.quick" if args.quick else ("pipeline.parts" if args.parts else "pipeline")
    if args.plan_workers != 2:
        stem += f".w{args.plan_workers}"
    previous_path = args.previous if args.previous is not None else next(
        (p for p in (RESULTS / f"{stem}.csv", RESULTS / "pipeline.csv") if p.exists()), RESULTS / "pipeline.csv")
    previous = {}
    if previous_path.exists():
        with open(previous_path, newline="") as f:
            previous = {(r["part"], float(r["mu_max"])): r for r in csv.DictReader(f)}
    parts = [load_part(p) for p in sorted(glob.glob(str(ROOT / "examples" / "parts" / "*.json")))] + [polygon_30()]
    if args.quick:
        parts = [p for p in parts if p.name in ("house", "30-gon")]
    elif args.parts:
        unknown = sorted(set(args.parts) - {p.name for p in parts})
        if unknown:
            parser.error(f"no such part: {', '.join(unknown)}")
        parts = [p for p in parts if p.name in args.parts]
    rows = []
    for part in parts:
        for mu in ((part.mu_max,) if args.quick else (0.0, part.mu_max)):
            row = run_alone(part, mu, args.plan_workers)
            rows.append(row)
            print(f"{row['part']:>15} mu={mu:g}: total {row['total_s']:.1f} s (regions {row['regions_s']:.1f}, "
                  f"graph {row['graph_s']:.1f}, plan {row['plan_s']:.1f}); {row['outcome']}", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0])
    with open(RESULTS / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.3f}" if isinstance(v, float) else v) for k, v in r.items()})
    m = machine()
    five = [r for r in rows if r["vertices"] == 5]
    thirty = [r for r in rows if r["vertices"] == 30]
    lines = ["# Pipeline benchmark (states, regions, labelled transition graph, plan)", "",
             f"Generated by `python benchmarks/pipeline.py{' --quick' if args.quick else ''}"
             f"{' --parts ' + ' '.join(args.parts) if args.parts else ''}"
             f"{f' --plan-workers {args.plan_workers}' if args.plan_workers != 2 else ''}`.", "", "## Machine", ""]
    lines += [f"- {k}: {v}" for k, v in m.items()] + [f"- palmopt: {revision()}"]
    lines += ["", "## Results", "", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append("| " + " | ".join(f"{r[k]:.2f}" if isinstance(r[k], float) else str(r[k]) for k in keys) + " |")
    stages = ["states_s", "regions_s", "graph_s", "plan_s", "total_s"]
    before = [(r, previous.get((r["part"], float(r["mu_max"])))) for r in rows]
    if any(old is not None for _, old in before):
        lines += ["", f"## Compared with the previous results (`{previous_path.name}`, before this run)", "",
                  "Seconds, previous -> now (both measured by this script; the load of the shared machine differs).", "",
                  "| part | mu_max | " + " | ".join(stages) + " | same outcome |", "|" + "---|" * (len(stages) + 3)]
        for r, old in before:
            if old is None:
                continue
            cells = [f"{float(old[k]):.2f} -> {r[k]:.2f}" for k in stages]
            graph_same = int(old["edges"]) == r["edges"] and int(old["usable_edges"]) == r["usable_edges"]
            same = ("yes" if old["outcome"] == r["outcome"] else "NO") + ("" if graph_same else
                    f" (graph: edges {old['edges']} -> {r['edges']}, usable {old['usable_edges']} -> {r['usable_edges']})")
            lines.append(f"| {r['part']} | {r['mu_max']:.2f} | " + " | ".join(cells) + f" | {same} |")
    lines += ["", "## Targets", ""]
    if five:
        worst = max(r["total_s"] for r in five)
        lines.append(f"- 5-vertex part <= 1 s: {'met' if worst <= 1 else 'NOT met'} (worst {worst:.1f} s)")
    if thirty:
        worst = max(r["total_s"] for r in thirty)
        lines.append(f"- 30-vertex part <= 10 s: {'met' if worst <= 10 else 'NOT met'} (worst {worst:.1f} s)")
    lines += ["", "## Known limitations", "",
              "- Regions: the states are computed in groups (2 processes); every chord of every boundary ring is",
              "  labelled by its own crossing outcome, in numpy batches with the scalar rule near its thresholds",
              "  (benchmarks/results/regions_speed.md); cells where the refinement's samples contradict the map are",
              "  contoured again at 1/8 and 1/64 degree, and so are those where samples along the openings where the",
              "  corner on the other palm changes do (switch seeds), and so are those where the rule either side of",
              "  a refined chord does not change (chord checks; both most of the 30-gon's region time). Tips of",
              "  wedges thinner than ~0.05 degree are still cut off in the 20-gon's and 30-gon's maps (regions_scan.md).",
              "- The graph is labelled once, with the plan's calibration (1 degree), in 2 forked processes (states",
              "  shared out), and the plan reuses it (with friction it takes its forcing waypoints from it).",
              "- The plan search carries every state of every belief from each candidate waypoint to every other,",
              "  one walks_from() batch per search depth (benchmarks/results/plan_time.md counts the carries); the",
              "  four calibration-shifted copies are walked only for the moves the search keeps. The candidate plans",
              "  are then certified through clarabel and re-run with the quasistatic model. With friction the",
              "  closed-form checks of the transitions (quick_rejects, memoised) are made only for the moves that",
              "  may be kept (the children not screened out, one batch per depth; friction_speed.md), and the held",
              "  start configurations are labelled from samples of U at every candidate start (held_labels) and",
              "  found in full only where a candidate plan starts; plan(..., workers=2) labels them in 2 processes,",
              "  the carries' walks and checks run in one (forked workers lost their memos, and forked walks their",
              "  time to copying: mu0_speed.md, walk_speed.md).",
              "- Each part and mu_max runs in a new Python process (as a user's run would).",
              "- Timings move with the load of the shared 2-core machine (+-30 % between runs seen here; the",
              "  30-gon's regions and graph took 5.2 and 5.9 s in one run, 2.8 and 3.4 s in the next: pipeline.quick.084f2a6.md)."]
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
