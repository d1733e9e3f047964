"""CPU time of :func:`palmopt.continuation.follow` and :func:`palmopt.continuation.descend` before
(commit bf04a3a, in a git worktree) and after (this tree), and whether the two give the same results
bit for bit.

The calls compared:

* **planner**: every ``follow`` call the planner makes in ``palmopt.plan(part, mu_max=0.0)`` for the
  house, kite, l-bracket and pseudotriangle (recorded in this tree by wrapping ``planner.follow``),
  replayed in the order the planner made them, so the cross-call reuse a plan gets is measured too;
* **random**: follow along random paths of 2-4 waypoints over the default device's joint limits, from a
  random stable state of the first waypoint, on every example part, the default house and
  ``pipeline.polygon_30()``, with the default palms and short ones (6 cm, so states leave the palms),
  a few step sizes, and a few start labels that do not exist (the error path);
* **descend**: ``descend(PotentialCurve(part, q), device, theta)`` at random configurations and
  orientations on the same parts, palm lengths 0.3, 0.06 and 0.03 m;
* **graph descend**: every ``descend`` call of ``transition_graph`` of the 30-gon at mu 0 (with its
  region map; recorded in this tree by wrapping the modules' ``descend``), replayed on a
  ``PotentialCurve`` of the same configuration (``--no-graph`` leaves it out).

Each side runs in its own subprocess with ``PYTHONPATH`` at its tree, on parts rebuilt from the same
vertex lists. Same results means: the outcome, start and final state, every event's kind,
configuration, states before and after, released energy and reason (descend: the state, kind and
reason), with every float compared by its bits (``float.hex``) and every array element too. Times are
CPU seconds (``time.process_time``) per call (for descend the call alone: its curve is built
beforehand, untimed); each timing round is a fresh process per side (so the planner replay starts
as cold as a plan does), rounds alternate before/after, and the median over rounds is reported.
Appends a section to benchmarks/results/follow_speed.md.

    python benchmarks/follow_speed.py [--before-tree DIR] [--rounds N] [--random N] [--descends N]
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BEFORE_COMMIT = "bf04a3a"
RESULTS = ROOT / "benchmarks" / "results"
PLANNED = ("house", "kite", "l-bracket", "pseudotriangle")


# serialisation: every float by its bits ---------------------------------------------------------
def _dump(x: object) -> object:
    """A comparable form of a result: floats as their hex (bit) strings, arrays and states spelled out."""
    import numpy as np

    from palmopt.device import Configuration
    from palmopt.states import Contact, State

    if isinstance(x, float):
        return x.hex()
    if isinstance(x, np.ndarray):
        return [_dump(v) for v in x.tolist()]
    if isinstance(x, np.floating):
        return ("numpy", float(x).hex())
    if isinstance(x, (State, Contact, Configuration)):
        return (type(x).__name__, {k: _dump(v) for k, v in vars(x).items()})
    if isinstance(x, frozenset):
        return sorted(_dump(v) for v in x)  # type: ignore[type-var]
    if isinstance(x, (list, tuple)):
        return [_dump(v) for v in x]
    return x


def _run_follow(parts: list, call: dict) -> object:
    from palmopt.continuation import follow
    from palmopt.device import Configuration, Device

    device = Device(call["palm_length"], tuple(call["left"]), tuple(call["right"]))
    path = [Configuration(a, b) for a, b in call["path"]]
    try:
        run = follow(parts[call["part"]], device, call["start"], path, step_deg=call["step_deg"])
    except Exception as exc:  # the error path is compared too
        return ("raised", type(exc).__name__, str(exc))
    events = [(e.kind, e.at, e.before, e.after, e.released_energy, e.reason) for e in run.events]
    return (run.outcome, run.start, run.final, events)


def _run_descends(parts: list, calls: list[dict]) -> tuple[list, float]:
    """descend per call and the CPU seconds of the descend calls alone (the curves and devices are
    built first, untimed, 200 at a time)."""
    from palmopt.continuation import descend
    from palmopt.device import Configuration, Device
    from palmopt.potential import PotentialCurve

    results, seconds = [], 0.0
    for start in range(0, len(calls), 200):
        chunk = calls[start:start + 200]
        inputs = [(PotentialCurve(parts[c["part"]], Configuration(*c["config"])), Device(c["palm_length"]), c["theta"]) for c in chunk]
        t0 = time.process_time()
        out = [descend(curve, device, theta) for curve, device, theta in inputs]
        seconds += time.process_time() - t0
        results += out
    return results, seconds


def _run_follows(parts: list, calls: list[dict]) -> tuple[list, float]:
    """follow per call and the CPU seconds of all of them."""
    t0 = time.process_time()
    results = [_run_follow(parts, c) for c in calls]
    return results, time.process_time() - t0


# worker: runs inside the tree under test ---------------------------------------------------------
def _revision(tree: Path) -> str:
    """The tree's commit, with '+changes' when its palmopt/ differs from it (as pipeline.revision says it)."""
    try:
        head = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(tree), "status", "--porcelain", "--", "palmopt"], capture_output=True,
                               text=True, check=True).stdout.strip()
        return head + ("+changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _worker(spec_path: str, out_path: str, mode: str) -> None:
    import palmopt
    from palmopt.part import Part

    spec = json.loads(Path(spec_path).read_text())
    parts = [Part.from_vertices(p["vertices"], p["center_of_mass"], p["mass"], p["mu_max"], name=p["name"]) for p in spec["parts"]]
    report: dict = {"palmopt": palmopt.__file__, "revision": _revision(Path(palmopt.__file__).resolve().parents[1])}
    for name, runner in (("planner", _run_follows), ("random", _run_follows), ("descend", _run_descends),
                         ("graph", _run_descends)):
        calls = spec.get(name, [])
        results, report[name + "_s"] = runner(parts, calls)
        report[name + "_calls"] = len(calls)
        if mode == "results":
            report[name] = [_dump(r) for r in results]
    Path(out_path).write_bytes(pickle.dumps(report))


# driver ------------------------------------------------------------------------------------------
def _part_entry(part) -> dict:
    return {"name": part.name, "vertices": part.vertices.tolist(), "center_of_mass": part.center_of_mass.tolist(),
            "mass": part.mass, "mu_max": part.mu_max}


def _record_planner_calls(parts: list) -> tuple[list[dict], dict[str, float]]:
    """Every follow call of ``plan(part, mu_max=0.0)`` for the planned parts, in order, and each plan's CPU time."""
    import palmopt.planner as planner
    from palmopt.planner import plan

    calls: list[dict] = []
    index = {id(p): k for k, p in enumerate(parts)}
    original = planner.follow

    def recording(part, device, start, path, step_deg=0.1):
        calls.append({"part": index[id(part)], "start": start if isinstance(start, str) else start.label,
                      "path": [(q.phi_left, q.phi_right) for q in path], "step_deg": step_deg,
                      "palm_length": device.palm_length, "left": list(device.left_limits_deg),
                      "right": list(device.right_limits_deg)})
        return original(part, device, start, path, step_deg=step_deg)

    planner.follow = recording
    seconds = {}
    try:
        for name in PLANNED:
            part = next(p for p in parts if p.name == name)  # the example part (listed first)
            t0 = time.process_time()
            try:
                plan(part, mu_max=0.0)
            except Exception as exc:  # a part without a plan still makes follow calls
                print(f"{name}: {type(exc).__name__}: {exc}", file=sys.stderr)
            seconds[name] = time.process_time() - t0
    finally:
        planner.follow = original
    return calls, seconds


def _record_graph_descends(parts: list) -> tuple[list[dict], float]:
    """Every descend call of the 30-gon's transition graph at mu 0, and the graph's CPU time."""
    from palmopt.continuation import descend
    from palmopt.device import Device
    from palmopt.graph import transition_graph
    from palmopt.regions import regions

    k = next(k for k, p in enumerate(parts) if p.name == "30-gon")
    device = Device()
    region_map = regions(parts[k], device)
    calls: list[dict] = []
    # every palmopt module that imported descend (palmopt.impact is also a function's name: sys.modules)
    modules = [m for name, m in sorted(sys.modules.items()) if name.startswith("palmopt.") and getattr(m, "descend", None) is descend]
    originals = [m.descend for m in modules]

    def recording(curve, device, theta):
        calls.append({"part": k, "config": (curve.config.phi_left, curve.config.phi_right), "theta": float(theta),
                      "palm_length": device.palm_length})
        return descend(curve, device, theta)

    for m in modules:
        m.descend = recording
    try:
        t0 = time.process_time()
        transition_graph(parts[k], device, 0.0, region_map)
        seconds = time.process_time() - t0
    finally:
        for m, original in zip(modules, originals):
            m.descend = original
    return calls, seconds


def _random_follows(parts: list, count: int, seed: int) -> list[dict]:
    import numpy as np

    from palmopt.device import Device
    from palmopt.states import stable_states

    rng = np.random.default_rng(seed)
    follows: list[dict] = []
    per_part = max(1, count // len(parts))
    for k, part in enumerate(parts):
        made = 0
        while made < per_part:
            palm_length = float(rng.choice([0.3, 0.3, 0.06]))
            device = Device(palm_length)
            waypoints = rng.uniform(0.0, 90.0, (int(rng.integers(2, 5)), 2))
            if np.any(waypoints.sum(axis=1) <= 0.5):
                continue
            path = [device.configuration(float(a), float(b)) for a, b in waypoints]
            states = stable_states(part, device, path[0])
            if made % 25 == 0:
                start = "L:98-99"  # no such state: the error path
            elif not states:
                continue
            else:
                start = states[int(rng.integers(len(states)))].label
            follows.append({"part": k, "start": start, "path": [(q.phi_left, q.phi_right) for q in path],
                            "step_deg": float(rng.choice([0.1, 0.1, 0.05, 0.5])), "palm_length": palm_length,
                            "left": [0.0, 90.0], "right": [0.0, 90.0]})
            made += 1
    return follows


def _random_descends(parts: list, count: int, seed: int) -> list[dict]:
    import numpy as np

    rng = np.random.default_rng(seed)
    out = []
    per_part = max(1, count // len(parts))
    for k in range(len(parts)):
        for _ in range(per_part):
            a, b = rng.uniform(0.5, 90.0, 2)
            out.append({"part": k, "config": (math.radians(float(a)), math.radians(float(b))),
                        "theta": float(rng.uniform(0.0, 2 * math.pi)), "palm_length": float(rng.choice([0.3, 0.06, 0.03]))})
    return out


def _run_side(tree: Path, spec: Path, tmp: Path, label: str, mode: str) -> dict:
    out = tmp / f"{label}.pkl"
    env = dict(os.environ, PYTHONPATH=str(tree))
    subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(spec), str(out), mode],
                   check=True, env=env, cwd=str(tmp))
    report = pickle.loads(out.read_bytes())
    if not report["palmopt"].startswith(str(tree)):
        raise SystemExit(f"the {label} run imported palmopt from {report['palmopt']}, not from {tree}")
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-tree", type=Path, help=f"a checkout of {BEFORE_COMMIT} (default: a temporary git worktree)")
    parser.add_argument("--rounds", type=int, default=3, help="alternating before/after timing rounds (the median is kept)")
    parser.add_argument("--random", type=int, default=2400, help="random follow calls (spread over the parts)")
    parser.add_argument("--descends", type=int, default=4000, help="random descend calls (spread over the parts)")
    parser.add_argument("--no-graph", action="store_true", help="leave out the 30-gon's transition graph descends")
    parser.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(*args.worker)
        return
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from pipeline import append_section, machine, polygon_30

    from palmopt import load_part
    from palmopt.parts import default_part

    load_start = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    cpu0 = time.process_time()
    examples = [load_part(p) for p in sorted(glob.glob(str(ROOT / "examples" / "parts" / "*.json")))]
    parts = examples + [default_part(), polygon_30()]
    planner_calls, plan_seconds = _record_planner_calls(parts)
    random_follows = _random_follows(parts, args.random, 1)
    descends = _random_descends(parts, args.descends, 2)
    graph_calls, graph_seconds = ([], 0.0) if args.no_graph else _record_graph_descends(parts)
    spec_data = {"parts": [_part_entry(p) for p in parts], "planner": planner_calls, "random": random_follows,
                 "descend": descends, "graph": graph_calls}
    with tempfile.TemporaryDirectory(prefix="follow_speed_") as tmp_name:
        tmp = Path(tmp_name)
        spec = tmp / "calls.json"
        spec.write_text(json.dumps(spec_data))
        before_tree = args.before_tree
        if before_tree is None:
            before_tree = tmp / "before"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(before_tree), BEFORE_COMMIT],
                           check=True, capture_output=True)
        before_tree = before_tree.resolve()
        try:
            sides = {"before": before_tree, "after": ROOT}
            results = {side: _run_side(tree, spec, tmp, side, "results") for side, tree in sides.items()}
            rounds: dict[str, list[dict]] = {"before": [], "after": []}
            for _ in range(args.rounds):  # alternate, so that a change of load hits both sides alike
                for side, tree in sides.items():
                    rounds[side].append(_run_side(tree, spec, tmp, side, "timing"))
        finally:
            if args.before_tree is None:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before_tree)], capture_output=True)
    lines = [f"## Run at {results['after']['revision']} (before: {results['before']['revision']})", "",
             "| calls | count | identical | before (ms per call) | after (ms per call) | speed-up |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]
    differences = []
    for name, what in (("planner", "follow, the planner's (mu 0 plans of " + ", ".join(PLANNED) + ")"),
                       ("random", "follow, random paths"), ("descend", "descend, random"),
                       ("graph", "descend, the 30-gon's transition graph (mu 0)")):
        b, a = results["before"][name], results["after"][name]
        if not b:
            continue
        same = sum(x == y for x, y in zip(b, a))
        differences += [(name, k) for k, (x, y) in enumerate(zip(b, a)) if x != y][:5]
        per = {side: statistics.median(r[name + "_s"] for r in rounds[side]) / max(1, len(b)) for side in rounds}
        lines.append(f"| {what} | {len(b)} | {same} | {per['before'] * 1e3:.3f} | {per['after'] * 1e3:.3f} | "
                     f"{per['before'] / per['after']:.1f}x |")
    per_part = {name: sum(1 for c in planner_calls if parts[c["part"]].name == name) for name in PLANNED}  # examples only
    lines += ["", "Follow calls per plan: " + ", ".join(f"{n} {per_part[n]}" for n in PLANNED)
              + "; the plans (this tree, recording) took " + ", ".join(f"{n} {plan_seconds[n]:.1f} s" for n in PLANNED) + " CPU"
              + ("" if args.no_graph else f"; the 30-gon's graph {graph_seconds:.1f} s") + ".",
              f"Times: the median over {args.rounds} alternating rounds, each side in a fresh process per round. "
              f"Identical: every float of the results equal bit for bit (float.hex)."]
    if differences:
        lines.append("Differing calls (first few): " + ", ".join(f"{n}[{k}]" for n, k in differences))
    lines += ["", "Machine:", ""] + [f"- {k}: {v}" for k, v in machine().items()]
    lines += [f"- load average (1, 5, 15 min) at the start: {load_start}",
              f"- this script's own CPU time (driver: recording the plans, generating calls): {time.process_time() - cpu0:.1f} s"]
    heading = ("# follow and descend speed\n\n`benchmarks/follow_speed.py`: CPU per call of "
               "`palmopt.continuation.follow` and `descend` before and after, and whether they give the same results "
               "bit for bit (see the script's docstring for the calls and the comparison).\n\n")
    append_section(RESULTS / "follow_speed.md", heading, lines)
    print("\n".join(lines))
    if differences:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
