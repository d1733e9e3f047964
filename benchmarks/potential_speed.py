"""CPU time of building a :class:`palmopt.potential.PotentialCurve` and of its most called methods,
before (commit 52f19e4, in a git worktree) and after (this tree), per example part; and whether the
two give the same numbers.

Each side runs in its own subprocess with ``PYTHONPATH`` pointing at its tree, on the very same parts
(vertices passed as JSON, so both build identical floats): every example part, the default house and
``pipeline.polygon_30()``. Same numbers means: on a dense set of configurations per part (a 5-degree
grid over the default device's joint limits, random ones, a wide 0-179 degree device, and
configurations within 1e-12..1e-6 degrees of an exact double flush), the breakpoints (theta and
edges), the pieces (start, length, support, alpha, beta), ``piece_at`` on both sides of every
breakpoint and at random orientations, ``height`` and ``pose`` are compared bit for bit; the largest
relative difference is reported. Times are CPU seconds (``time.process_time``): each side's timing runs alternate
(before, after, before, ...) so a change of load hits both alike; the median over rounds of each
round's fastest repeat is reported. Writes benchmarks/results/potential_speed.md.

    python benchmarks/potential_speed.py [--before-tree DIR] [--repeats N] [--rounds N]

``--probes`` measures instead what the walks, ``follow()`` and the regions call of
:mod:`palmopt.potential` and :mod:`palmopt.states` (CPU microseconds per call of ``CurveStructure``,
``PotentialCurve``, ``probe_held_structure``, ``probe_held_with``, ``find_state`` and
``stable_states`` at fresh configurations, so that nothing kept from an earlier call answers them)
and the CPU seconds of ``palmopt.plan(part, mu_max=0.0)`` and ``palmopt.regions(part)`` for the
house and the 30-gon (one worker), before (``--before-tree DIR``, or a temporary worktree of
``--before REV``) and after (this tree), in alternating subprocesses; the section is appended to
benchmarks/results/potential_speed.md (as every run's section is).

    python benchmarks/potential_speed.py --probes --before REV [--rounds N] [--no-regions]
"""

from __future__ import annotations

import argparse
import gc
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
BEFORE_COMMIT = "52f19e4"
RESULTS = ROOT / "benchmarks" / "results"


# worker: runs inside the tree under test ---------------------------------------------------------
def _configurations(name: str, seed: int) -> list[tuple[str, float, float]]:
    """(device, phi_left_deg, phi_right_deg) for the comparison; device 'default' or 'wide'."""
    import numpy as np

    rng = np.random.default_rng(seed)
    out = [("default", float(a), float(b)) for a in np.arange(0.0, 90.01, 5.0) for b in np.arange(0.0, 90.01, 5.0)
           if 0.0 < 180.0 - a - b < 180.0]
    out += [("default", float(a), float(b)) for a, b in rng.uniform(0.0, 90.0, (150, 2))]
    wide = rng.uniform(0.0, 179.0, (400, 2))
    out += [("wide", float(a), float(b)) for a, b in wide if 1.0 < 180.0 - a - b < 179.0][:100]
    for base in (30.0, 45.0, 60.0):  # near exact double flushes of symmetric parts (square-ish, hexagon)
        for delta in (1e-12, 1e-10, 1e-8, 1e-6):
            out += [("default", base + delta, base), ("default", base, base - delta), ("default", base + delta, 90.0 - base)]
    return out


def _worker(spec_path: str, out_path: str, repeats: int, with_numbers: bool) -> None:
    import numpy as np

    import palmopt
    from palmopt.device import Device
    from palmopt.part import Part
    from palmopt.potential import PotentialCurve

    spec = json.loads(Path(spec_path).read_text())
    devices = {"default": Device(), "wide": Device(left_limits_deg=(0.0, 179.0), right_limits_deg=(0.0, 179.0))}
    report: dict = {"palmopt": palmopt.__file__, "parts": {}}
    for k, p in enumerate(spec["parts"]):
        part = Part.from_vertices(p["vertices"], p["center_of_mass"], p["mass"], p["mu_max"], name=p["name"])
        rng = np.random.default_rng(100 + k)
        numbers = []
        for device_name, a, b in (_configurations(part.name, k) if with_numbers else []):
            device = devices[device_name]
            if not device.contains(a, b):
                continue
            config = device.configuration(a, b)
            curve = PotentialCurve(part, config)
            thetas = [bp.theta for bp in curve.breakpoints] + rng.uniform(0.0, 2 * math.pi, 6).tolist()
            evals = []
            for theta in thetas:
                after, before = curve.piece_at(theta, +1), curve.piece_at(theta, -1)
                t, com = curve.pose(theta)
                evals.append((after.start, before.start, curve.height(theta), *t.tolist(), *com.tolist()))
            numbers.append({"config": (device_name, a, b),
                            "breakpoints": [(bp.theta, bp.edges) for bp in curve.breakpoints],
                            "pieces": [(q.start, q.length, q.support, q.alpha, q.beta) for q in curve.pieces],
                            "evals": evals})
        timing_configs = [Device().configuration(float(a), float(b)) for a in range(5, 90, 12) for b in range(5, 90, 12)]
        per_build = []
        for _ in range(repeats):
            t0 = time.process_time()
            for config in timing_configs:
                PotentialCurve(part, config)
            per_build.append((time.process_time() - t0) / len(timing_configs))
        curves = [PotentialCurve(part, config) for config in timing_configs]
        thetas = np.linspace(0.0, 2 * math.pi, 40, endpoint=False).tolist()
        methods = {}
        for name, call in (("slopes_at_breakpoint", lambda c: [c.slopes_at_breakpoint(i) for i in range(len(c.breakpoints))]),
                           ("height", lambda c: [c.height(t) for t in thetas]),
                           ("pose", lambda c: [c.pose(t) for t in thetas])):
            calls = sum(len(c.breakpoints) if name == "slopes_at_breakpoint" else len(thetas) for c in curves)
            samples = []
            for _ in range(repeats):
                t0 = time.process_time()
                for c in curves:
                    call(c)
                samples.append((time.process_time() - t0) / calls)
            methods[name] = min(samples)
        report["parts"][part.name] = {"vertices": len(part.vertices), "hull": len(part.hull),
                                      "build_s": min(per_build), "methods": methods, "numbers": numbers}
    Path(out_path).write_bytes(pickle.dumps(report))


def _probe_worker(out_path: str, regions_too: bool) -> None:
    """Per-call CPU of the probes and the curve, and of one plan and one region map per part."""
    import importlib

    import numpy as np

    import palmopt
    from palmopt.device import Device
    from palmopt.part import Part

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from pipeline import polygon_30

    potential = importlib.import_module("palmopt.potential")
    states = importlib.import_module("palmopt.states")
    geometry_of = getattr(potential, "part_geometry", None) or potential._geometry
    device = Device()
    report: dict = {"palmopt": palmopt.__file__, "calls": {}, "whole": {}}
    for base in (palmopt.default_part(), polygon_30()):
        rng = np.random.default_rng(11)
        calls: dict[str, list[float]] = {}
        for repeat in range(5):  # a fresh part (nothing kept per part from a repeat before) and fresh configurations
            part = Part.from_vertices(base.vertices, base.center_of_mass, base.mass, base.mu_max, name=base.name)
            geo = geometry_of(part)
            labels = geo.labels
            degrees = rng.uniform(1.0, 89.0, (6, 200, 2))
            sets = [[device.configuration(float(a), float(b)) for a, b in block] for block in degrees]
            ids = [frozenset({labels[k % len(labels)]}) for k in range(200)]
            near = []  # a structure and a configuration it is valid at (same_structure_between)
            for q in sets[3]:
                q2 = device.configuration(q.phi_left_deg + 0.01, q.phi_right_deg + 0.01)
                here = states.CurveStructure(geo, q.phi_left, q.phi_right)
                if states.same_structure_between(here, states.CurveStructure(geo, q2.phi_left, q2.phi_right), geo):
                    near.append((here, device.configuration(q.phi_left_deg + 0.005, q.phi_right_deg + 0.005)))
            # each call's result is dropped at once (as the walks mostly do), so that no job's garbage
            # collections depend on what an earlier one kept
            jobs = [("CurveStructure", lambda: [None for q in sets[0] if potential.CurveStructure(geo, q.phi_left, q.phi_right) is None], 200),
                    ("PotentialCurve", lambda: [None for q in sets[1] if potential.PotentialCurve(part, q) is None], 200),
                    ("probe_held_structure", lambda: [None for q, i in zip(sets[2], ids) if states.probe_held_structure(part, device, q, i) is None], 200),
                    ("probe_held_with", lambda: [None for (a, q), i in zip(near, ids) if states.probe_held_with(a, part, device, q, i) is None], len(near)),
                    ("find_state", lambda: [None for q, i in zip(sets[4], ids) if states.find_state(potential.PotentialCurve(part, q), device, i) is None], 200),
                    ("stable_states", lambda: [None for q in sets[5][:100] if states.stable_states(part, device, q) is None], 100)]
            for name, job, count in jobs:
                gc.collect()
                t0 = time.process_time()
                job()
                calls.setdefault(name, []).append((time.process_time() - t0) / max(count, 1))
        report["calls"][base.name] = {name: min(v) for name, v in calls.items()}
        whole = {}
        part = Part.from_vertices(base.vertices, base.center_of_mass, base.mass, base.mu_max, name=base.name)
        t0 = time.process_time()
        try:
            palmopt.plan(part, mu_max=0.0)
        except palmopt.NoPlanError:
            pass
        whole["plan mu 0"] = time.process_time() - t0
        if regions_too:
            part = Part.from_vertices(base.vertices, base.center_of_mass, base.mass, base.mu_max, name=base.name)
            t0 = time.process_time()
            palmopt.regions(part, device)
            whole["regions"] = time.process_time() - t0
        report["whole"][base.name] = whole
    Path(out_path).write_bytes(pickle.dumps(report))


def _probes_main(args: argparse.Namespace) -> None:
    """``--probes``: the probes, one plan and one region map per part, before and after."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from pipeline import append_section, machine, revision

    cpu0 = time.process_time()
    with tempfile.TemporaryDirectory(prefix="potential_probes_") as tmp_name:
        tmp = Path(tmp_name)
        before_tree = args.before_tree
        if before_tree is None:
            before_tree = tmp / "before"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(before_tree), args.before],
                           check=True, capture_output=True)
        runs: dict[str, list[dict]] = {"before": [], "after": []}
        try:
            for _ in range(args.rounds):  # alternate, so that a change of load hits both sides alike
                for side, tree in (("before", before_tree.resolve()), ("after", ROOT)):
                    out = tmp / f"{side}.pkl"
                    command = [sys.executable, str(Path(__file__).resolve()), "--probe-worker", str(out)]
                    subprocess.run(command + (["--no-regions"] if args.no_regions else []), check=True,
                                   env=dict(os.environ, PYTHONPATH=str(tree)), cwd=str(tmp))
                    report = pickle.loads(out.read_bytes())
                    if not report["palmopt"].startswith(str(tree)):
                        raise SystemExit(f"the {side} run imported palmopt from {report['palmopt']}, not from {tree}")
                    runs[side].append(report)
        finally:
            if args.before_tree is None:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before_tree)], capture_output=True)
    median = statistics.median
    parts = list(runs["after"][0]["calls"])
    names = list(runs["after"][0]["calls"][parts[0]])
    before_name = args.before if args.before_tree is None else str(args.before_tree)
    if args.before_label:
        before_name += f" ({args.before_label})"
    lines = [f"## Probes and curves, {time.strftime('%Y-%m-%d %H:%M')}: {before_name} -> {revision()}", "",
             f"`python benchmarks/potential_speed.py {' '.join(sys.argv[1:])}`: CPU (`time.process_time`), the median over "
             f"{args.rounds} alternating before/after rounds (subprocesses). Per call: microseconds, the fastest of 5 "
             "repeats, each on a fresh part object and 100-200 fresh random configurations of the default device (so "
             "nothing kept from an earlier call answers; each result dropped at once). Whole: seconds of one `palmopt.plan(part, mu_max=0.0)` and one "
             "`palmopt.regions(part, Device())` (one worker), each on a fresh part object.", "",
             "| part | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for part in parts:
        cells = [f"{median(r['calls'][part][n] for r in runs['before']) * 1e6:.1f} -> "
                 f"{median(r['calls'][part][n] for r in runs['after']) * 1e6:.1f}" for n in names]
        lines.append(f"| {part} | " + " | ".join(cells) + " |")
    wholes = list(runs["after"][0]["whole"][parts[0]])
    lines += ["", "Whole runs: the median, and in brackets the fastest and slowest round.", "",
              "| part | " + " | ".join(f"{w} CPU s" for w in wholes) + " |", "|---|" + "---:|" * len(wholes)]

    def spread(side: str, part: str, what: str) -> str:
        values = [r["whole"][part][what] for r in runs[side]]
        return f"{median(values):.2f} [{min(values):.2f}-{max(values):.2f}]"

    for part in parts:
        cells = [f"{spread('before', part, w)} -> {spread('after', part, w)}" for w in wholes]
        lines.append(f"| {part} | " + " | ".join(cells) + " |")
    lines += ["", "Machine: " + "; ".join(f"{k} {v}" for k, v in machine().items()) +
              f"; the driver's own CPU {time.process_time() - cpu0:.1f} s; shared by several sessions (2 cores)."]
    append_section(RESULTS / "potential_speed.md", "# PotentialCurve construction speed\n\n", lines)
    print("\n".join(lines))


# driver ------------------------------------------------------------------------------------------
def _parts_spec() -> dict:
    sys.path.insert(0, str(ROOT))
    from palmopt import load_part
    from palmopt.parts import default_part

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from pipeline import polygon_30

    parts = [default_part(), polygon_30()]
    for path in sorted(glob.glob(str(ROOT / "examples" / "parts" / "*.json"))):
        parts.append(load_part(path))
    return {"parts": [{"name": p.name, "vertices": p.vertices.tolist(), "center_of_mass": p.center_of_mass.tolist(),
                       "mass": p.mass, "mu_max": p.mu_max} for p in parts]}


def _run_side(tree: Path, spec: Path, repeats: int, tmp: Path, label: str, with_numbers: bool) -> dict:
    out = tmp / f"{label}.pkl"
    env = dict(os.environ, PYTHONPATH=str(tree))
    command = [sys.executable, str(Path(__file__).resolve()), "--worker", str(spec), str(out), "--repeats", str(repeats)]
    subprocess.run(command + (["--numbers"] if with_numbers else []), check=True, env=env, cwd=str(tmp))
    report = pickle.loads(out.read_bytes())
    if not report["palmopt"].startswith(str(tree)):
        raise SystemExit(f"the {label} run imported palmopt from {report['palmopt']}, not from {tree}")
    return report


def _flatten(x: object) -> list:
    if isinstance(x, (list, tuple)):
        return [y for item in x for y in _flatten(item)]
    if isinstance(x, dict):
        return [y for key in sorted(x) for y in _flatten(x[key])]
    return [x]


def _compare(before: dict, after: dict) -> dict:
    """Curves and numbers compared, how many differ, and the largest relative difference."""
    curves = values = differing = 0
    largest = 0.0
    for name, b in before["parts"].items():
        a = after["parts"][name]
        if len(a["numbers"]) != len(b["numbers"]):
            raise SystemExit(f"{name}: {len(b['numbers'])} curves before, {len(a['numbers'])} after")
        for nb, na in zip(b["numbers"], a["numbers"]):
            curves += 1
            fb, fa = _flatten(nb), _flatten(na)
            if len(fb) != len(fa):
                differing += 1
                largest = math.inf
                continue
            bad = False
            for x, y in zip(fb, fa):
                values += 1
                if isinstance(x, float) or isinstance(y, float):
                    if x != y:
                        bad = True
                        largest = max(largest, abs(x - y) / max(abs(x), abs(y), 1e-300))
                elif x != y:
                    bad, largest = True, math.inf
            differing += bad
    return {"curves": curves, "values": values, "differing": differing, "largest": largest}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-tree", type=Path, help=f"a checkout of {BEFORE_COMMIT} (default: a temporary git worktree)")
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats per round (the minimum is kept)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating before/after timing rounds (the median is kept)")
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    parser.add_argument("--numbers", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--probes", action="store_true", help="time the probes, one plan and one region map per part instead")
    parser.add_argument("--before", default=BEFORE_COMMIT, help="with --probes: the revision to compare with (a temporary worktree)")
    parser.add_argument("--no-regions", action="store_true", help="with --probes: leave out the region maps")
    parser.add_argument("--before-label", help="with --probes: what the before tree is, for the report")
    parser.add_argument("--probe-worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(args.worker[0], args.worker[1], args.repeats, args.numbers)
        return
    if args.probe_worker:
        _probe_worker(args.probe_worker, not args.no_regions)
        return
    if args.probes:
        _probes_main(args)
        return
    cpu0 = time.process_time()
    with tempfile.TemporaryDirectory(prefix="potential_speed_") as tmp_name:
        tmp = Path(tmp_name)
        spec = tmp / "parts.json"
        spec.write_text(json.dumps(_parts_spec()))
        before_tree = args.before_tree
        if before_tree is None:
            before_tree = tmp / "before"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(before_tree), BEFORE_COMMIT],
                           check=True, capture_output=True)
        try:
            before = _run_side(before_tree.resolve(), spec, 1, tmp, "before", True)
            after = _run_side(ROOT, spec, 1, tmp, "after", True)
            timings: dict[str, list[dict]] = {"before": [], "after": []}
            for _ in range(args.rounds):  # alternate, so that a change of load hits both sides alike
                timings["before"].append(_run_side(before_tree.resolve(), spec, args.repeats, tmp, "before", False))
                timings["after"].append(_run_side(ROOT, spec, args.repeats, tmp, "after", False))
        finally:
            if args.before_tree is None:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before_tree)], capture_output=True)
    same = _compare(before, after)
    for side, report in (("before", before), ("after", after)):  # the median over rounds of each round's minimum
        for name, entry in report["parts"].items():
            runs = [r["parts"][name] for r in timings[side]]
            entry["build_s"] = statistics.median(r["build_s"] for r in runs)
            entry["methods"] = {m: statistics.median(r["methods"][m] for r in runs) for m in entry["methods"]}
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from pipeline import machine

    before_name = f"commit {BEFORE_COMMIT}" if args.before_tree is None else f"{args.before_tree} at {_tree_revision(args.before_tree)}"
    after_name = _tree_revision(ROOT)
    lines = ["# PotentialCurve construction speed", "",
             f"`benchmarks/potential_speed.py`: CPU microseconds (`time.process_time`; the median over {args.rounds} alternating "
             f"before/after rounds of each round's fastest of {args.repeats} repeats) per "
             f"`PotentialCurve(part, config)` over 64 configurations of the default device, and per call of the most used "
             f"methods, before ({before_name}) and after (this tree, {after_name}), each in its own subprocess on identical "
             f"parts.", "",
             "| part | vertices | hull | build before (us) | build after (us) | speed-up |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, b in before["parts"].items():
        a = after["parts"][name]
        lines.append(f"| {name} | {b['vertices']} | {b['hull']} | {b['build_s'] * 1e6:.1f} | {a['build_s'] * 1e6:.1f} | "
                     f"{b['build_s'] / a['build_s']:.1f}x |")
    lines += ["", "Methods, microseconds per call (before -> after):", "",
              "| part | slopes_at_breakpoint | height (piece_at) | pose |", "| --- | ---: | ---: | ---: |"]
    for name, b in before["parts"].items():
        a = after["parts"][name]
        cells = [f"{b['methods'][m] * 1e6:.2f} -> {a['methods'][m] * 1e6:.2f}" for m in ("slopes_at_breakpoint", "height", "pose")]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    verdict = "bit-identical" if same["differing"] == 0 else f"{same['differing']} curves differ"
    lines += ["", "## Same numbers", "",
              f"{same['curves']} curves (every part above; a 5-degree grid and 150 random configurations of the default "
              f"device, up to 100 random ones of a 0-179 degree device, and configurations within 1e-12..1e-6 degrees of exact "
              f"double flushes), {same['values']} numbers compared (breakpoints, pieces, piece_at on both sides of every "
              f"breakpoint and at 6 random orientations, height, pose): **{verdict}**, largest relative difference "
              f"{same['largest']:.3g}.", "",
              "## Machine", ""]
    lines += [f"- {k}: {v}" for k, v in machine().items()]
    lines += [f"- this script's own CPU time (driver only): {time.process_time() - cpu0:.1f} s; shared load (2 cores, 5 sessions)"]
    from pipeline import append_section

    lines[0] = f"## PotentialCurve construction, {time.strftime('%Y-%m-%d %H:%M')}"  # a section of the collected runs
    append_section(RESULTS / "potential_speed.md", "# PotentialCurve construction speed\n\n", lines)
    print("\n".join(lines))


def _tree_revision(tree: Path) -> str:
    """The commit checked out in ``tree``, with '+changes' where its palmopt/ differs from it."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(tree), *args], capture_output=True, text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + ("+changes" if git("status", "--porcelain", "--", "palmopt", "formulations") else "")


if __name__ == "__main__":
    main()
