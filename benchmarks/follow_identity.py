"""What a change to :func:`palmopt.continuation.follow` changed in its results, call by call: a
before tree (a git worktree) against this one, on the calls of benchmarks/follow_speed.py (every
``follow`` call of the mu-0 plans of the house, kite, l-bracket and pseudotriangle, and random
paths on every example part, the house and the 30-gon), plus the house's plan.

Each call's result is put in one of these classes:

* **identical**: outcome, final state (label, identities, theta by its bits), every event (kind,
  where by its bits, the states before and after likewise);
* **events' before-state and place only**: the same final state and the same events by kind and
  state after (label and identities), differing only in the state before an event, where it is
  and so the state after's theta there (the double-flush fix:
  a formation change out of a double flush used to be reported as X -> X at the step past it);
* **other event differences**: the same final state, events differing otherwise;
* **final differs**: a different outcome or final state; then the region map's walk (this tree,
  motion by motion, in one motion where the path is straight) says which side it agrees with.

And per side: how many of the house plan's moves follow refuses (planner._quasistatic_agrees's
blacklist reasons "the quasistatic re-run ...") and the plan's fingerprint. Appends a section to
benchmarks/results/follow_identity.md.

    python benchmarks/follow_identity.py --before-tree DIR [--random N]
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
BEFORE_ONLY = "events' before-state and place only"


def _summary(run) -> list:
    """A comparable form of a Continuation: floats by their bits."""
    def state(s):
        return None if s is None else [s.label, sorted(s.identities), s.theta.hex()]
    return [run.outcome, state(run.final),
            [[e.kind, state(e.before), state(e.after), e.at.phi_left.hex(), e.at.phi_right.hex()] for e in run.events]]


def _recorder(spec_path: str, out_path: str) -> None:
    """Every follow call of the mu-0 plans of follow_speed.PLANNED, in the tree on PYTHONPATH
    (follow_speed imports palmopt only inside its functions, so from that tree)."""
    from follow_speed import _record_planner_calls

    from palmopt.part import Part

    spec = json.loads(Path(spec_path).read_text())
    parts = [Part.from_vertices(p["vertices"], p["center_of_mass"], p["mass"], p["mu_max"], name=p["name"]) for p in spec["parts"]]
    Path(out_path).write_text(json.dumps(_record_planner_calls(parts)[0]))


def _worker(spec_path: str, out_path: str) -> None:
    import palmopt
    import palmopt.planner as planner
    from palmopt.continuation import follow
    from palmopt.device import Configuration, Device
    from palmopt.part import Part

    spec = json.loads(Path(spec_path).read_text())
    parts = [Part.from_vertices(p["vertices"], p["center_of_mass"], p["mass"], p["mu_max"], name=p["name"]) for p in spec["parts"]]
    out: dict = {"palmopt": palmopt.__file__}
    for name in ("planner", "random"):
        results = []
        for c in spec[name]:
            device = Device(c["palm_length"], tuple(c["left"]), tuple(c["right"]))
            try:
                results.append(_summary(follow(parts[c["part"]], device, c["start"], [Configuration(a, b) for a, b in c["path"]],
                                               step_deg=c["step_deg"])))
            except Exception as exc:  # the error path is compared too
                results.append(["raised", type(exc).__name__, str(exc)])
        out[name] = results
    refused: list[str] = []
    original = planner._Search.blacklist

    def blacklist(self, label, a, b, why):
        if why.startswith("the quasistatic re-run"):
            refused.append(f"{label} {a} -> {b}: {why}")
        return original(self, label, a, b, why)

    planner._Search.blacklist = blacklist
    house = next(p for p in parts if p.name == "house")
    p = planner.plan(house, mu_max=0.0)
    out["house"] = {"refused": refused, "sha": hashlib.sha256(p.to_json().encode()).hexdigest()[:12], "goal": p.goal,
                    "start": list(p.start_deg), "waypoints": [list(w) for w in p.waypoints]}
    Path(out_path).write_text(json.dumps(out))


def _walked(region_maps: dict, part, device, label: str, path_deg: list[tuple[float, float]]) -> str | None:
    """The region map's walk of ``label`` along the path (in one motion if the path is straight)."""
    from palmopt.regions import regions
    from palmopt.walk import walk

    key = (id(part), device.palm_length)
    if key not in region_maps:
        region_maps[key] = regions(part, device)
    (x0, y0), (x1, y1) = path_deg[0], path_deg[-1]
    if all(abs((x - x0) * (y1 - y0) - (y - y0) * (x1 - x0)) < 1e-9 for x, y in path_deg):
        path_deg = [path_deg[0], path_deg[-1]]
    for a, b in zip(path_deg[:-1], path_deg[1:]):
        label = walk(region_maps[key], label, a, b).final_label
        if label is None:
            return None
    return label


def _classify(before: list, after: list) -> str:
    if before == after:
        return "identical"
    if before[0] == "raised" or after[0] == "raised" or before[:2] != after[:2]:
        return "final differs"
    eb, ea = before[2], after[2]
    if len(eb) == len(ea) and all(x[0] == y[0] and (x[2] or [])[:2] == (y[2] or [])[:2] for x, y in zip(eb, ea)):
        return BEFORE_ONLY
    return "other event differences"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-tree", type=Path, help="a checkout of the code before the change (required)")
    parser.add_argument("--random", type=int, default=2400, help="random follow calls (spread over the parts)")
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    parser.add_argument("--recorder", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker or args.recorder:
        (_worker if args.worker else _recorder)(*(args.worker or args.recorder))
        return
    if args.before_tree is None:
        parser.error("--before-tree is required")
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from follow_speed import PLANNED, _part_entry, _random_follows, _revision
    from pipeline import append_section, machine, polygon_30

    from palmopt import load_part
    from palmopt.device import Configuration, Device
    from palmopt.parts import default_part

    cpu0 = time.process_time()
    parts = [load_part(p) for p in sorted(glob.glob(str(ROOT / "examples" / "parts" / "*.json")))] + [default_part(), polygon_30()]
    spec: dict = {"parts": [_part_entry(p) for p in parts]}
    sides = {"before": args.before_tree.resolve(), "after": ROOT}
    results = {}
    with tempfile.TemporaryDirectory(prefix="follow_identity_") as tmp_name:
        tmp = Path(tmp_name)
        (tmp / "calls.json").write_text(json.dumps(spec))
        planner_calls: list[dict] = []
        for side, tree in sides.items():  # the planner's calls in either tree, each distinct call once
            subprocess.run([sys.executable, str(Path(__file__).resolve()), "--recorder", str(tmp / "calls.json"),
                            str(tmp / f"{side}.calls.json")], check=True, env=dict(os.environ, PYTHONPATH=str(tree)), cwd=str(tmp))
            planner_calls += [c for c in json.loads((tmp / f"{side}.calls.json").read_text()) if c not in planner_calls]
        spec.update(planner=planner_calls, random=_random_follows(parts, args.random, 1))
        (tmp / "calls.json").write_text(json.dumps(spec))
        for side, tree in sides.items():
            out = tmp / f"{side}.json"
            subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(tmp / "calls.json"), str(out)],
                           check=True, env=dict(os.environ, PYTHONPATH=str(tree)), cwd=str(tmp))
            results[side] = json.loads(out.read_text())
            if not results[side]["palmopt"].startswith(str(tree)):
                raise SystemExit(f"the {side} run imported palmopt from {results[side]['palmopt']}, not from {tree}")
    lines = [f"## Run at {_revision(ROOT)} (before: {_revision(sides['before'])})", "",
             "| calls | count | identical | events' before-state and place only | other event differences | final differs "
             "| of which the map's walk agrees with: before / after / neither |", "| --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    region_maps: dict = {}
    examples = []
    for name in ("planner", "random"):
        counts: Counter = Counter()
        agree: Counter = Counter()
        for call, b, a in zip(spec[name], results["before"][name], results["after"][name]):
            kind = _classify(b, a)
            counts[kind] += 1
            if kind != "final differs":
                continue
            part = parts[call["part"]]
            device = Device(call["palm_length"], tuple(call["left"]), tuple(call["right"]))
            path_deg = [Configuration(x, y).as_deg() for x, y in call["path"]]
            try:
                walked = _walked(region_maps, part, device, call["start"], path_deg)
            except Exception:  # noqa: BLE001 - a start the map does not know
                walked = None
            final = {side: (r[1][1] if r[0] == "resting" and r[1] else []) for side, r in (("before", b), ("after", a))}
            verdict = ("before" if walked in final["before"] and walked not in final["after"] else
                       "after" if walked in final["after"] and walked not in final["before"] else "neither")
            agree[verdict] += 1
            if len(examples) < 12:
                label = lambda r: (f"{r[1][0]} at {math.degrees(float.fromhex(r[1][2])):.3f} deg" if r[0] == "resting" else r[0])  # noqa: E731
                examples.append(f"- {part.name} {call['start']} along {[tuple(round(v, 6) for v in q) for q in path_deg]}: "
                                f"before {label(b)}, after {label(a)}, the map's walk {walked}")
        what = "the planner's (mu 0 plans of " + ", ".join(PLANNED) + ", either tree's)" if name == "planner" else "random paths"
        row = [counts[k] for k in ("identical", BEFORE_ONLY, "other event differences", "final differs")]
        lines.append(f"| follow, {what} | {len(spec[name])} | " + " | ".join(map(str, row))
                     + f" | {agree['before']} / {agree['after']} / {agree['neither']} |")
    lines += ["", "Calls whose final state differs (first few):", ""] + (examples or ["- none"])
    lines += ["", "The house's plan (mu 0):", ""]
    for side in sides:
        h = results[side]["house"]
        lines.append(f"- {side}: {len(h['refused'])} moves refused by follow; plan {h['sha']} to {h['goal']} from "
                     f"{tuple(h['start'])} via {[tuple(w) for w in h['waypoints']]}")
    lines += ["", "Machine:", ""] + [f"- {k}: {v}" for k, v in machine().items()]
    lines.append(f"- this script's own CPU time (driver): {time.process_time() - cpu0:.1f} s")
    heading = ("# follow() identity\n\n`benchmarks/follow_identity.py`: what a change to `palmopt.continuation.follow` changed "
               "in its results, call by call, and the region map's verdict where a final state differs (see the script's "
               "docstring).\n\n")
    append_section(RESULTS / "follow_identity.md", heading, lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
