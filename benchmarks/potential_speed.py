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
    args = parser.parse_args()
    if args.worker:
        _worker(args.worker[0], args.worker[1], args.repeats, args.numbers)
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

    lines = ["# PotentialCurve construction speed", "",
             f"`benchmarks/potential_speed.py`: CPU microseconds (`time.process_time`; the median over {args.rounds} alternating "
             f"before/after rounds of each round's fastest of {args.repeats} repeats) per "
             f"`PotentialCurve(part, config)` over 64 configurations of the default device, and per call of the most used "
             f"methods, before (commit {BEFORE_COMMIT}) and after (this tree), each in its own subprocess on identical parts.", "",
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
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "potential_speed.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
