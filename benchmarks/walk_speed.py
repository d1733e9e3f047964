"""palmopt.walk.walk against the shapely implementation it replaced: the same answers, and how much faster.

(a) Sameness: walks of every example part below along >= 20,000 segments of the (phi_L, phi_R)
    plane (pairs of the planner's grid waypoints, uniform random pairs, motions along integer grid
    lines, starting, ending or passing exactly at a region's boundary vertex, running along a
    boundary chord, of zero length, from outside the start state's region; each grid, random and
    grid-line motion also shifted by the four (+-1, +-1) degree corners as the planner checks it)
    are made with :func:`palmopt.walk.walk` and with :func:`palmopt.walk._walk_reference`, the
    first implementation (STR tree and shapely intersections), and compared: the same outcome,
    reason and final state, the same crossings (labels and boundary piece), fractions, points and
    piece clearances within 1e-9 (the script also counts the walks that agree bit for bit).
(b) Speed: the time per walk of both over all those segments (and the planner's pattern of one
    motion plus its four shifted copies, walked one by one and with :func:`palmopt.walk.walks`),
    and a full ``palmopt.plan(part, mu_max=0.0)`` of the house and of the kite with each (the
    reference monkeypatched into palmopt.planner and palmopt.certify, in this same run, so that
    the planner is the same), checking that the plans are the same; the planner calls walks(), which
    is served by the reference one motion at a time, by walk() one at a time, and by walks() itself.
(c) Batches: the planner's calls ``walks(m, label, motions)`` from a grid waypoint a of
    ``candidate_waypoints(Device(), 1.0, 10.0)`` to every other b, each with its four (+-1, +-1)
    shifted copies (about 380 motions per call, for every state at a), on some waypoints per part:
    CPU us per motion for batches of 5, 50 and 400 motions against walk() one by one, and every walk of
    every batch compared bit for bit with walk() as it was at ``--baseline`` (default 52f19e4, loaded
    from git), as is walk() over the whole segment set of (a).

(d) Recorded batches (``--recorded``): the planner's own ``walks_from()`` calls, recorded during the
    plans of RECORDED (house, kite, l-bracket and pseudotriangle at mu 0; the house at mu 0.3 from
    a known start), replayed by walk.py at ``--reference`` (default 557d60f, loaded from git) and by
    walks_from() now in one process: every walk compared bit for bit, CPU per motion by batch size
    with the garbage collector on and off, and the plans with each serving the planner. Appended
    to the results file as a section of its own (``--quick``: the house only, printed).

Writes benchmarks/results/walk_speed.md (``--quick``: a tenth of the segments, no plans, the report printed only),
keeping the sections ``--recorded`` appended.
Times are CPU seconds of this process (``time.process_time``; the 2-core machine is shared, so
wall-clock times swing with the load) and wall seconds beside them.

    python benchmarks/walk_speed.py [--quick] [--baseline REV]
    python benchmarks/walk_speed.py --recorded [--reference REV] [--reps N] [--quick]
    python benchmarks/walk_speed.py --fork [--reps N]
    python benchmarks/walk_speed.py --boundaries [--reference REV] [--reps N]

(e) Forked (``--fork``): the nominal walks of the planner's levels (its batches of >= FORK_MIN motions on
    the house's and the kite's frictionless plans) walked in this process and with half of them in a
    forked process (palmopt.forked.forked_pool), wall and CPU seconds, every walk compared bit for bit.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import palmopt  # noqa: E402
import palmopt.certify  # noqa: E402
import palmopt.planner  # noqa: E402
from palmopt.device import Device  # noqa: E402
from palmopt.planner import candidate_waypoints  # noqa: E402
from palmopt.regions import Region, regions  # noqa: E402
from palmopt.walk import Walk, _walk_reference, walk, walks, walks_from  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
PARTS = ["house", "kite", "l-bracket", "pseudotriangle", "20-gon"]
PLAN_PARTS = ["house", "kite"]
TOLERANCE = 1e-9
CORNERS = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))

Segment = tuple[str, tuple[float, float], tuple[float, float]]  # (start label, start, end), degrees


def labels_at(region_map: dict[str, Region], q: tuple[float, float]) -> list[str]:
    """The states whose regions hold q (as the planner's belief does, within 1e-9 degrees)."""
    return [label for label, r in region_map.items() if r.contains(*q) or r.depth(*q) >= -1e-9]


def _shifted(label: str, a: tuple[float, float], b: tuple[float, float]) -> list[Segment]:
    """The motion and its copies shifted by the four calibration corners, as the planner makes them."""
    return [(label, a, b)] + [(label, (a[0] + dl, a[1] + dr), (b[0] + dl, b[1] + dr)) for dl, dr in CORNERS]


def segments(region_map: dict[str, Region], rng: np.random.Generator, scale: float = 1.0) -> dict[str, list[Segment]]:
    """Test motions over one region map, by family (``scale`` multiplies every family's count)."""
    n = lambda k: max(1, int(round(k * scale)))  # noqa: E731
    device = Device()
    grid = candidate_waypoints(device, 1.0, 10.0)
    out: dict[str, list[Segment]] = {k: [] for k in ("grid", "random", "grid line", "vertex", "chord", "zero length", "outside")}
    uniform = lambda: (float(rng.uniform(0.0, 90.0)), float(rng.uniform(0.0, 90.0)))  # noqa: E731
    for _ in range(n(110)):
        a, b = grid[rng.integers(len(grid))], grid[rng.integers(len(grid))]
        for label in labels_at(region_map, a):
            out["grid"] += _shifted(label, a, b)
    for _ in range(n(110)):
        a, b = uniform(), uniform()
        for label in labels_at(region_map, a):
            out["random"] += _shifted(label, a, b)
    for _ in range(n(60)):
        x, y0, y1 = (float(v) for v in rng.integers(1, 90, 3))
        a, b = ((x, y0), (x, y1)) if rng.random() < 0.5 else ((y0, x), (y1, x))
        for label in labels_at(region_map, a):
            out["grid line"] += _shifted(label, a, b)
    # exactly at boundary vertices and along boundary chords of every region
    for label, region in region_map.items():
        rings = [np.asarray(p.line.coords) for p in region.pieces]
        for _ in range(n(12)):
            ring = rings[rng.integers(len(rings))]
            k = int(rng.integers(len(ring) - 1))
            v, w = (float(ring[k][0]), float(ring[k][1])), (float(ring[k + 1][0]), float(ring[k + 1][1]))
            e = uniform()
            u = rng.normal(size=2)
            u = u / np.hypot(*u) * rng.uniform(0.5, 20.0)
            through = ((v[0] - float(u[0]), v[1] - float(u[1])), (v[0] + float(u[0]), v[1] + float(u[1])))
            out["vertex"] += [(label, v, e), (label, e, v) if label in labels_at(region_map, e) else (label, v, w),
                              (label,) + through]
            out["vertex"] += [(other, through[0], through[1]) for other in labels_at(region_map, through[0])]
            beyond = ((1.5 * v[0] - 0.5 * w[0], 1.5 * v[1] - 0.5 * w[1]), (1.5 * w[0] - 0.5 * v[0], 1.5 * w[1] - 0.5 * v[1]))
            out["chord"] += [(label, v, w), (label, w, v), (label,) + beyond]
        for _ in range(n(2)):
            a = uniform()
            out["outside"] += [(label, a, uniform())]
    for _ in range(n(30)):
        a = uniform()
        out["zero length"] += [(label, a, a) for label in labels_at(region_map, a)]
    return out


def difference(new: Walk, old: Walk) -> str:
    """What differs between two walks of one motion ('' if they agree within TOLERANCE)."""
    if (new.outcome, new.reason, new.final_label, new.start_label) != (old.outcome, old.reason, old.final_label, old.start_label):
        return f"outcome {new.outcome!r}/{new.final_label} ({new.reason}) vs {old.outcome!r}/{old.final_label} ({old.reason})"
    if len(new.crossings) != len(old.crossings):
        return f"{len(new.crossings)} crossings vs {len(old.crossings)}"
    for k, (c, e) in enumerate(zip(new.crossings, old.crossings)):
        if (c.from_label, c.to_label) != (e.from_label, e.to_label) or c.piece is not e.piece:
            return f"crossing {k}: {c.from_label}->{c.to_label} vs {e.from_label}->{e.to_label} (or another piece)"
        if abs(c.fraction - e.fraction) > TOLERANCE or max(abs(c.at[0] - e.at[0]), abs(c.at[1] - e.at[1])) > TOLERANCE:
            return f"crossing {k}: fraction {c.fraction!r} vs {e.fraction!r}"
        same_clearance = c.piece_clearance_deg == e.piece_clearance_deg or abs(c.piece_clearance_deg - e.piece_clearance_deg) <= TOLERANCE
        if not same_clearance:
            return f"crossing {k}: clearance {c.piece_clearance_deg!r} vs {e.piece_clearance_deg!r}"
    return ""


def identical(new: Walk, old: Walk) -> bool:
    """Whether two walks agree bit for bit."""
    return not difference(new, old) and all(
        (c.fraction, c.at, c.piece_clearance_deg) == (e.fraction, e.at, e.piece_clearance_deg) for c, e in zip(new.crossings, old.crossings))


def compare(region_map: dict[str, Region], cases: Iterable[Segment]) -> tuple[int, int, list[str]]:
    """(walks, walks identical bit for bit, differences) of the new walk against the reference."""
    count, same, problems = 0, 0, []
    for label, a, b in cases:
        new, old = walk(region_map, label, a, b), _walk_reference(region_map, label, a, b)
        count += 1
        why = difference(new, old)
        if why:
            problems.append(f"{label} {a} -> {b}: {why}")
        elif identical(new, old):
            same += 1
    return count, same, problems


def baseline_walk(rev: str, name: str = "palmopt._walk_baseline"):  # type: ignore[no-untyped-def]
    """palmopt/walk.py as it was at git revision ``rev``, loaded as the module ``name`` (it imports
    palmopt's other modules as they are now: the same region maps)."""
    import importlib.util
    import subprocess
    import tempfile

    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:palmopt/walk.py"], check=True, capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "walk_baseline.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules[spec.name] = module  # type: ignore[union-attr]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def planner_batches(region_map: dict[str, Region], waypoints: int, rng: np.random.Generator) -> list[tuple[str, list]]:
    """The planner's walks() calls from ``waypoints`` grid waypoints: (label, motions) per state there,
    the motions to every other grid waypoint, each followed by its four shifted copies."""
    grid = candidate_waypoints(Device(), 1.0, 10.0)
    out = []
    for i in sorted(rng.choice(len(grid), min(waypoints, len(grid)), replace=False).tolist()):
        a = grid[i]
        motions = [m for b in grid if b != a for m in [(a, b)] + [((a[0] + dl, a[1] + dr), (b[0] + dl, b[1] + dr)) for dl, dr in CORNERS]]
        out += [(label, motions) for label in labels_at(region_map, a)]
    return out


BATCH_SIZES = (5, 50, 400)


def batch_timing(region_map: dict[str, Region], batches: list[tuple[str, list]], old) -> dict:  # type: ignore[no-untyped-def]
    """CPU seconds of walk() one by one (now and at the baseline) and of walks() in batches of each
    size, over the same motions; and how many walks of the batches differ from the baseline's bit for bit."""
    motions = sum(len(m) for _, m in batches)
    row: dict = {"motions": motions}
    row["baseline walk"], _, before = timed(lambda: [[old.walk(region_map, label, a, b) for a, b in m] for label, m in batches])
    row["walk"], _, single = timed(lambda: [[walk(region_map, label, a, b) for a, b in m] for label, m in batches])
    differ = sum(1 for xs, ys in zip(single, before) for x, y in zip(xs, ys) if not identical(x, y))  # type: ignore[arg-type]
    for size in BATCH_SIZES:
        row[size], _, got = timed(lambda: [[w for k in range(0, len(m), size) for w in walks(region_map, label, m[k:k + size])]
                                           for label, m in batches])
        differ += sum(1 for xs, ys in zip(got, before) for x, y in zip(xs, ys) if not identical(x, y))  # type: ignore[arg-type]
    row["differ"] = differ
    return row


def timed(fn: Callable[[], object]) -> tuple[float, float, object]:
    """(CPU seconds, wall seconds, result) of one call."""
    c0, t0 = time.process_time(), time.perf_counter()
    result = fn()
    return time.process_time() - c0, time.perf_counter() - t0, result


def plans(name: str) -> dict:
    """A frictionless plan of one part with the planner's walks_from() calls served by the reference
    walk one motion at a time, by walk() one at a time, and by walks_from() itself (batched)."""
    part = palmopt.load_part(ROOT / "examples" / "parts" / f"{name}.json")
    region_map = regions(part, Device())
    row: dict = {"part": name}
    originals = palmopt.planner.walks_from, palmopt.certify.walk
    calls = [0]

    def one_by_one(fn: Callable) -> Callable:
        def call(region_map, motions):  # type: ignore[no-untyped-def]
            calls[0] += len(motions)
            return [fn(region_map, label, a, b) for label, a, b in motions]
        return call

    def batched(region_map, motions):  # type: ignore[no-untyped-def]
        calls[0] += len(motions)
        return walks_from(region_map, motions)

    try:
        for kind, fn, certify in (("reference", one_by_one(_walk_reference), _walk_reference), ("new", one_by_one(walk), walk),
                                  ("batched", batched, walk)):
            calls[0] = 0
            palmopt.planner.walks_from, palmopt.certify.walk = fn, certify
            cpu, wall, p = timed(lambda: palmopt.plan(part, mu_max=0.0, region_map=region_map))
            row[kind] = (cpu, wall, calls[0], (p.start_deg, tuple(p.waypoints), p.goal))
    finally:
        palmopt.planner.walks_from, palmopt.certify.walk = originals
    return row


#: The plans whose walks_from() batches --recorded replays: (part, plan() keywords).
RECORDED = [("house", {"mu_max": 0.0}), ("kite", {"mu_max": 0.0}), ("l-bracket", {"mu_max": 0.0}),
            ("pseudotriangle", {"mu_max": 0.0}),
            ("house", {"mu_max": 0.3, "start": "R:0-1", "goal": "L:4-0", "start_deg": (45.0, 50.0)})]
RECORDED_HEADING = "## Planner batches recorded"
SIZES = ((0, 100, "< 100"), (100, 2000, "100 - 1999"), (2000, 10 ** 12, ">= 2000"))


def _walk_bits(w: Walk) -> tuple:
    """Everything a walk says, floats bit for bit (pieces by identity)."""
    return (w.start_label, w.final_label, w.outcome, w.reason,
            [(c.from_label, c.to_label, c.at, c.fraction, id(c.piece), c.piece_clearance_deg) for c in w.crossings])


def record(name: str, keywords: dict, walks_from_fn: Callable) -> tuple[dict[str, Region], list[list], float, object]:
    """The walks_from() batches of ``palmopt.plan(part, region_map=..., **keywords)``, served by
    ``walks_from_fn``: (region map, batches, CPU seconds of those calls, the plan)."""
    part = palmopt.load_part(ROOT / "examples" / "parts" / f"{name}.json")
    region_map = regions(part, Device())
    batches: list[list] = []
    spent = [0.0]

    def recording(region_map, motions):  # type: ignore[no-untyped-def]
        batches.append(list(motions))
        c0 = time.process_time()
        out = walks_from_fn(region_map, motions)
        spent[0] += time.process_time() - c0
        return out

    original = palmopt.planner.walks_from
    palmopt.planner.walks_from = recording
    try:
        plan = palmopt.plan(part, region_map=region_map, **keywords)
    finally:
        palmopt.planner.walks_from = original
    return region_map, batches, spent[0], plan


def replay(region_map: dict[str, Region], batches: list[list], implementations: dict[str, Callable], reps: int,
           collect: bool) -> dict[str, list[float]]:
    """Per implementation, the CPU seconds of each size class of batches (SIZES): per batch the
    least of ``reps`` calls (the implementations alternating call by call, so that both see the
    same load), summed; with the garbage collector on or off."""
    import gc

    spent = {k: [0.0] * len(SIZES) for k in implementations}
    enabled = gc.isenabled()
    (gc.enable if collect else gc.disable)()
    try:
        for motions in batches:
            k = next(n for n, (lo, hi, _) in enumerate(SIZES) if lo <= len(motions) < hi)
            best = dict.fromkeys(implementations, math.inf)
            for _ in range(reps):
                for kind, fn in implementations.items():
                    c0 = time.process_time()
                    fn(region_map, motions)
                    best[kind] = min(best[kind], time.process_time() - c0)
            for kind in implementations:
                spent[kind][k] += best[kind]
    finally:
        (gc.enable if enabled else gc.disable)()
        gc.collect()
    return spent


def recorded(reference_rev: str, reps: int, quick: bool) -> tuple[list[str], bool]:
    """The --recorded report: the planner's real walks_from() batches, recorded on RECORDED's plans
    (served by the reference, walk.py at ``reference_rev``), replayed by the reference and by
    walks_from() now in this one process: every walk compared bit for bit, CPU per motion; and the
    plans themselves with each serving the planner. Returns (report lines, all identical)."""
    ref = baseline_walk(reference_rev, "palmopt._walk_reference_rev")
    implementations = {"reference": ref.walks_from, "now": walks_from}
    load_start = os.getloadavg()
    cases = RECORDED[:1] if quick else RECORDED
    rows, plan_rows, identical_all = [], [], True
    for name, keywords in cases:
        region_map, batches, _, plan = record(name, keywords, ref.walks_from)
        motions = sum(len(b) for b in batches)
        same = 0
        for b in batches:  # first walks of both: their region arrays are built here, outside the timing
            same += sum(_walk_bits(x) == _walk_bits(y) for x, y in zip(walks_from(region_map, b), ref.walks_from(region_map, b)))
        identical_all &= same == motions
        sizes = [sum(len(b) for b in batches if lo <= len(b) < hi) for lo, hi, _ in SIZES]
        on = replay(region_map, batches, implementations, reps, collect=True)
        off = replay(region_map, batches, implementations, reps, collect=False)
        rows.append((name, keywords, len(batches), motions, same, sizes, on, off))
        # the plan again, its walks_from() served by each (fresh region maps: the arrays are built inside)
        for kind, fn in implementations.items():
            _, again, spent, p = record(name, keywords, fn)
            plan_rows.append((name, keywords, kind, sum(len(b) for b in again), spent, (p.start_deg, tuple(p.waypoints), p.goal)))
        print(name, keywords, f"{motions} motions in {len(batches)} batches, {same} identical", flush=True)
    from pipeline import revision

    m = machine()
    load_end = os.getloadavg()
    lines = [f"{RECORDED_HEADING} (at {revision()}, against walk.py at {reference_rev})", "",
             f"Made by `python benchmarks/walk_speed.py --recorded --reference {reference_rev} --reps {reps}{' --quick' if quick else ''}`. "
             f"Machine: {m['cpu']}, {m['cores']} cores, shared with other sessions (load average 1/5/15 min "
             f"{', '.join(f'{x:.2f}' for x in load_start)} at the start, {', '.join(f'{x:.2f}' for x in load_end)} at the end); "
             f"Python {m['python']}, numpy {m['numpy']}, shapely {m['shapely']} (GEOS {m['GEOS']}).", "",
             "The motions of every `palmopt.planner.walks_from` call of each plan below were recorded (the planner served by the "
             f"reference: palmopt/walk.py at {reference_rev}, loaded from git beside the palmopt of this run, so both walk the same "
             "region maps) and replayed by the reference and by `walks_from` now, alternating call by call, "
             f"{reps} times each; CPU microseconds per motion (`time.process_time`; per batch the least of its {reps} calls, summed), "
             "per batch size and in all, "
             "with the garbage collector on (as in the planner) and off; every walk compared bit for bit (labels, points, "
             "fractions, pieces, clearances, outcome, reason, final state).", "",
             "| plan | batches | motions | identical | batch size | motions there | reference, gc on | now, gc on | speed-up | "
             "reference, gc off | now, gc off | speed-up |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, keywords, count, motions, same, sizes, on, off in rows:
        title = f"{name} {keywords}"
        for k, (_, _, label) in enumerate(list(SIZES) + [(0, 0, "all")]):
            n = sizes[k] if k < len(SIZES) else motions
            if not n:
                continue
            pick = (lambda v: v[k]) if k < len(SIZES) else sum  # noqa: E731
            r_on, n_on, r_off, n_off = (pick(d[kind]) / n * 1e6 for d in (on, off) for kind in ("reference", "now"))
            lines.append(f"| {title if k == 0 else ''} | {count if k == 0 else ''} | {motions if k == 0 else ''} | "
                         f"{same if k == 0 else ''} | {label} | {n} | {r_on:.1f} | {n_on:.1f} | {r_on / n_on:.2f}x | "
                         f"{r_off:.1f} | {n_off:.1f} | {r_off / n_off:.2f}x |")
    lines += ["", "The plans, the planner's walks_from() served by each (region maps computed fresh, outside the timing; "
              "the walks' CPU includes building their region arrays):", "",
              "| plan | walk | motions | walks_from CPU s | CPU us per motion | start, waypoints, goal |", "| --- | --- | --- | --- | --- | --- |"]
    for name, keywords, kind, motions, spent, result in plan_rows:
        lines.append(f"| {name} {keywords} | {kind} | {motions} | {spent:.3f} | {spent / max(motions, 1) * 1e6:.1f} | {result} |")
    same_plans = all(len({r[5] for r in plan_rows if (r[0], str(r[1])) == key}) == 1 for key in {(r[0], str(r[1])) for r in plan_rows})
    lines += ["", "Every walk identical: " + ("yes" if identical_all else "NO") + "; the same plans with either: "
              + ("yes" if same_plans else "NO") + "."]
    return lines, identical_all and same_plans


def machine() -> dict[str, str]:
    """pipeline.py's machine description plus the GEOS version (walk reproduces its arithmetic)."""
    import shapely

    from pipeline import machine as described

    return {**described(), "GEOS": ".".join(map(str, shapely.geos_version))}


#: Batches of at least this many motions are timed by --fork (the planner's levels' nominal carries).
FORK_MIN = 2000
_FORK_JOB: tuple | None = None  # (region map, motions) of the forked half in progress (read by the child)


def _fork_child() -> bytes:
    """Walk the forked half and send its walks back compactly: each crossing's piece as (state, index)."""
    import pickle

    assert _FORK_JOB is not None
    region_map, motions = _FORK_JOB
    where = {id(p): k for region in region_map.values() for k, p in enumerate(region.pieces)}
    return pickle.dumps([(w.start_label, w.final_label, w.outcome, w.reason,
                          [(c.from_label, c.to_label, c.at, c.fraction, where[id(c.piece)], c.piece_clearance_deg, c.piece_along_deg)
                           for c in w.crossings]) for w in walks_from(region_map, motions)], protocol=5)


def _half_forked(region_map: dict[str, Region], motions: list) -> list[Walk]:
    """walks_from(region_map, motions) with the second half walked by a forked process
    (palmopt.forked.forked_pool) while this one walks the first; its walks rebuilt here (the same
    fields, the same piece objects)."""
    import pickle

    from palmopt.forked import forked_pool
    from palmopt.walk import Crossing

    global _FORK_JOB
    half = len(motions) // 2
    _FORK_JOB = (region_map, motions[half:])
    try:
        with forked_pool(1) as pool:
            theirs = pool.submit(_fork_child)
            mine = walks_from(region_map, motions[:half])
            rows = pickle.loads(theirs.result())
    finally:
        _FORK_JOB = None
    out = []
    for start, final, outcome, reason, crossings in rows:
        w = Walk(start, [Crossing(f, t, at, fr, region_map[f].pieces[k], cl, al) for f, t, at, fr, k, cl, al in crossings], final)
        w.outcome, w.reason = outcome, reason
        out.append(w)
    return mine + out


def forked(reps: int) -> tuple[list[str], bool]:
    """The --fork report: the nominal walks of the planner's levels (its walks_from() batches of at
    least FORK_MIN motions, recorded on the house's and the kite's frictionless plans, the region
    map built first) walked in this process and half in a forked one, alternating, ``reps`` times
    each: the least wall and CPU seconds of each (CPU: this process's, and with the forked child's),
    and every walk compared bit for bit."""
    rows, same_all = [], True
    for name in ("house", "kite"):
        region_map, batches, _, _ = record(name, {"mu_max": 0.0}, walks_from)
        for motions in (b for b in batches if len(b) >= FORK_MIN):
            best = {"in this process": [math.inf] * 3, "half forked": [math.inf] * 3}
            same = True
            for _ in range(reps):
                for kind, fn in (("in this process", walks_from), ("half forked", _half_forked)):
                    t0, w0 = os.times(), time.perf_counter()
                    got = fn(region_map, motions)
                    w1, t1 = time.perf_counter(), os.times()
                    own = t1.user + t1.system - t0.user - t0.system
                    child = t1.children_user + t1.children_system - t0.children_user - t0.children_system
                    for n, v in enumerate((w1 - w0, own, own + child)):
                        best[kind][n] = min(best[kind][n], v)
                    if kind == "half forked":
                        same &= [_walk_bits(w) for w in got] == [_walk_bits(w) for w in walks_from(region_map, motions)]
            same_all &= same
            rows.append((name, len(motions), best, same))
            print(rows[-1], flush=True)
    lines = [f"{RECORDED_HEADING}, walked half in a forked process (--fork, {time.strftime('%Y-%m-%d %H:%M')})", "",
             f"`python benchmarks/walk_speed.py --fork --reps {reps}`; machine: " + "; ".join(f"{k} {v}" for k, v in machine().items())
             + f"; load average at the end {', '.join(f'{v:.2f}' for v in os.getloadavg())}.", "",
             "The planner's levels' nominal walks (walks_from() batches of >= %d motions of the frictionless plans, region map "
             "built first), least of %d alternating calls each: wall s, CPU s of this process, and CPU s with the forked "
             "child's (os.times). Half forked: palmopt.forked.forked_pool(1) walks the second half while this process walks "
             "the first; its walks come back pickled (pieces as (state, index)) and are rebuilt here." % (FORK_MIN, reps), "",
             "| part | motions | wall s in process -> half forked | CPU s this process | CPU s with the child | walks identical |",
             "|---|---|---|---|---|---|"]
    for name, n, best, same in rows:
        a, b = best["in this process"], best["half forked"]
        lines.append(f"| {name} | {n:,} | {a[0]:.3f} -> {b[0]:.3f} | {a[1]:.3f} -> {b[1]:.3f} | {a[2]:.3f} -> {b[2]:.3f} | "
                     f"{'yes' if same else 'NO'} |")
    return lines, same_all


def _same_value(a: object, b: object) -> bool:
    """Whether two attribute values are the same: arrays of one dtype and shape equal (NaN where
    NaN), lists, tuples and dicts item by item, floats to the bit (repr)."""
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f")))
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b))  # type: ignore[arg-type]
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same_value(a[k], b[k]) for k in a)
    if isinstance(a, float):
        return isinstance(b, float) and repr(a) == repr(b)
    return a == b


def boundaries(reference_rev: str, reps: int) -> tuple[list[str], bool]:
    """The --boundaries report: every region's :class:`palmopt.walk._Boundary` (the arrays a walk
    reads) built by walk.py now and at ``reference_rev``, every attribute both versions have compared
    (one held by only one version, e.g. the ``neighbours`` dict walk.py dropped, is not), and the CPU seconds to build all of a part's boundaries (least of ``reps``, alternating,
    the collector off as in walks_from)."""
    import gc

    from palmopt import walk as now

    ref = baseline_walk(reference_rev, "palmopt._walk_boundaries_rev")
    rows, same_all = [], True
    for name in PARTS:
        region_map = regions(palmopt.load_part(ROOT / "examples" / "parts" / f"{name}.json"), Device())
        compared = differ = 0
        for region in region_map.values():
            old, new = ref._Boundary(region), now._Boundary(region)
            for key in sorted((set(vars(old)) & set(vars(new))) - {"prepared", "_geos", "inside_at"}):
                compared += 1
                differ += not _same_value(getattr(old, key), getattr(new, key))
        best = {"reference": math.inf, "now": math.inf}
        enabled = gc.isenabled()
        gc.disable()
        try:
            for _ in range(reps):
                for kind, module in (("reference", ref), ("now", now)):
                    c0 = time.process_time()
                    for region in region_map.values():
                        module._Boundary(region)
                    best[kind] = min(best[kind], time.process_time() - c0)
        finally:
            if enabled:
                gc.enable()
        same_all &= not differ
        rows.append((name, len(region_map), compared, differ, best["reference"], best["now"]))
        print(rows[-1], flush=True)
    lines = [f"## Region boundaries' arrays (--boundaries, {time.strftime('%Y-%m-%d %H:%M')}): walk.py now against {reference_rev}", "",
             f"`python benchmarks/walk_speed.py --boundaries --reference {reference_rev} --reps {reps}`; machine: "
             + "; ".join(f"{k} {v}" for k, v in machine().items()) + ".", "",
             "Every region's _Boundary built by both, every attribute compared (arrays by dtype, shape and value, floats "
             "to the bit); CPU s to build all of a part's, least of %d alternating rounds, collector off." % reps, "",
             "| part | regions | attributes compared | different | CPU s reference -> now |", "|---|---|---|---|---|"]
    lines += [f"| {n} | {r} | {c:,} | {d} | {a:.4f} -> {b:.4f} |" for n, r, c, d, a, b in rows]
    return lines, same_all


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a tenth of the segments and no plans")
    ap.add_argument("--baseline", default="52f19e4", help="git revision whose walk() the new one must equal bit for bit")
    ap.add_argument("--recorded", action="store_true",
                    help="only the planner's recorded walks_from() batches against --reference (appended to the results)")
    ap.add_argument("--reference", default="557d60f", help="git revision of walk.py the recorded batches are compared with")
    ap.add_argument("--reps", type=int, default=5, help="calls per batch and implementation in the recorded replay (the least CPU is kept)")
    ap.add_argument("--fork", action="store_true",
                    help="only the planner's levels' nominal walks, in this process and half in a forked one (appended to the results)")
    ap.add_argument("--boundaries", action="store_true",
                    help="only every region's boundary arrays against --reference, identity and build time (appended to the results)")
    args = ap.parse_args(argv)
    if args.boundaries:
        from pipeline import append_section

        lines, ok = boundaries(args.reference, args.reps)
        append_section(RESULTS / "walk_speed.md", "# walk: the array implementation against the shapely reference\n\n", lines)
        print("\n".join(lines))
        return 0 if ok else 1
    if args.fork:
        from pipeline import append_section

        lines, ok = forked(args.reps)
        append_section(RESULTS / "walk_speed.md", "# walk: the array implementation against the shapely reference\n\n", lines)
        print("\n".join(lines))
        return 0 if ok else 1
    if args.recorded:
        from pipeline import append_section

        lines, ok = recorded(args.reference, args.reps, args.quick)
        if args.quick:
            print("\n".join(lines))
        else:
            append_section(RESULTS / "walk_speed.md", "# walk: the array implementation against the shapely reference\n\n", lines)
            print(f"appended to {(RESULTS / 'walk_speed.md').relative_to(ROOT)}")
        return 0 if ok else 1
    old = baseline_walk(args.baseline)
    scale = 0.1 if args.quick else 1.0
    rng = np.random.default_rng(2024)
    load_start = os.getloadavg()
    rows, problems, families, timing = [], [], {}, {"new": [0.0, 0.0], "reference": [0.0, 0.0]}
    batch_rows, batch_rows2 = [], []
    total = 0
    for name in PARTS:
        part = palmopt.load_part(ROOT / "examples" / "parts" / f"{name}.json")
        region_map = regions(part, Device())
        by_family = segments(region_map, rng, scale)
        cases = [c for family in by_family.values() for c in family]
        count, same, found = compare(region_map, cases)
        before = [old.walk(region_map, *c) for c in cases]
        # against the baseline: walk() one by one, and walks() on all of one start state's segments at once
        off = sum(1 for c, w in zip(cases, before) if not identical(walk(region_map, *c), w))
        by_label: dict[str, list[int]] = {}
        for k, c in enumerate(cases):
            by_label.setdefault(c[0], []).append(k)
        for label, ks in by_label.items():
            got = walks(region_map, label, [(cases[k][1], cases[k][2]) for k in ks])
            off += sum(1 for k, w in zip(ks, got) if not identical(w, before[k]))
        if off:
            problems.append(f"{name}: {off} walks differ bit for bit from walk() at {args.baseline}")
        batch_rows2.append((name, batch_timing(region_map, planner_batches(region_map, 2 if args.quick else 10, rng), old), off, count))
        total += count
        problems += [f"{name}: {p}" for p in found]
        for family, cs in by_family.items():
            families[family] = families.get(family, 0) + len(cs)
        # speed: every segment, walked again by each (the regions' arrays are built by now)
        for kind, fn in (("new", walk), ("reference", _walk_reference)):
            cpu, wall, _ = timed(lambda: [fn(region_map, *c) for c in cases])
            timing[kind][0] += cpu
            timing[kind][1] += wall
        # the planner's pattern: a grid motion and its four shifted copies
        groups = [by_family["grid"][k:k + 5] for k in range(0, len(by_family["grid"]), 5)]
        one = timed(lambda: [[walk(region_map, *c) for c in g] for g in groups])
        many = timed(lambda: [walks(region_map, g[0][0], [(c[1], c[2]) for c in g]) for g in groups])
        ref = timed(lambda: [[_walk_reference(region_map, *c) for c in g] for g in groups])
        agree = all(not difference(x, y) for ga, gb in zip(one[2], many[2]) for x, y in zip(ga, gb))  # type: ignore[arg-type]
        batch_rows.append((name, 5 * len(groups), ref[0], one[0], many[0], agree))
        if not agree:
            problems.append(f"{name}: walks() differs from walk() on the grid groups")
        rows.append((name, len(region_map), sum(len(_chords(r)) for r in region_map.values()), count, same, len(found)))
        print(f"{name}: {count} walks, {same} identical bit for bit, {len(found)} differences", flush=True)
    plan_rows = [] if args.quick else [plans(name) for name in PLAN_PARTS]
    for r in plan_rows:
        print(r["part"], {k: v[:3] for k, v in r.items() if k != "part"}, flush=True)
    report = render(rows, families, timing, total, batch_rows, plan_rows, problems, load_start, os.getloadavg(), args.quick)
    report += "\n" + render_batches(batch_rows2, args.baseline) + "\n"
    if args.quick:  # a check, not a result: printed only
        print(report)
    else:
        out = RESULTS / "walk_speed.md"
        kept = out.read_text() if out.exists() else ""
        kept = kept[kept.index(RECORDED_HEADING):] if RECORDED_HEADING in kept else ""  # --recorded's sections stay
        out.write_text(report + kept)
        print(f"wrote {out.relative_to(ROOT)}")
    plan_mismatch = any(len({v[3] for k, v in r.items() if k != "part"}) != 1 for r in plan_rows)
    return 1 if problems or plan_mismatch or total < (2000 if args.quick else 20000) else 0


def _chords(region: Region) -> list:
    return [c for p in region.pieces for c in zip(p.line.coords[:-1], p.line.coords[1:])]


def render(rows, families, timing, total, batch_rows, plan_rows, problems, load_start, load_end, quick) -> str:  # type: ignore[no-untyped-def]
    m = machine()
    lines = ["# walk: the array implementation against the shapely reference", "",
             f"Made by `python benchmarks/walk_speed.py{' --quick' if quick else ''}`. Machine: {m['cpu']}, "
             f"{m['cores']} cores, shared with other sessions (load average 1/5/15 min "
             f"{', '.join(f'{x:.2f}' for x in load_start)} at the start, {', '.join(f'{x:.2f}' for x in load_end)} at the end); "
             f"Python {m['python']}, numpy {m['numpy']}, shapely {m['shapely']} (GEOS {m['GEOS']}). "
             "CPU times are this process's (`time.process_time`), so the load inflates them less than wall time.", "",
             "## Sameness", "",
             f"{total} walks; a walk agrees if its outcome, reason, final state, crossing labels and boundary pieces are "
             f"the same and every fraction, crossing point and piece clearance is within {TOLERANCE:g}.", "",
             "| part | regions | boundary chords | walks | identical bit for bit | differences |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {n} | {k} | {c} | {w} | {s} | {d} |" for n, k, c, w, s, d in rows]
    lines += ["", "Walks per family (all parts): " + ", ".join(f"{k} {v}" for k, v in families.items()) + ".", ""]
    if problems:
        lines += ["Differences:", ""] + [f"- {p}" for p in problems[:50]] + [""]
    else:
        lines += ["No differences.", ""]
    (nc, nw), (rc, rw) = timing["new"], timing["reference"]
    lines += ["## Time per walk", "",
              "| implementation | CPU us per walk | wall us per walk |", "| --- | --- | --- |",
              f"| reference (shapely) | {rc / total * 1e6:.1f} | {rw / total * 1e6:.1f} |",
              f"| walk | {nc / total * 1e6:.1f} | {nw / total * 1e6:.1f} |", "",
              f"Speed-up {rc / nc:.2f}x (CPU), {rw / nw:.2f}x (wall), over the {total} walks above.", "",
              "The planner's pattern (a grid motion and its four copies shifted by the calibration corners), CPU us per walk:", "",
              "| part | walks | reference | walk, one by one | walks(), five at once | same results |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {n} | {w} | {r / w * 1e6:.1f} | {o / w * 1e6:.1f} | {b / w * 1e6:.1f} | {'yes' if a else 'NO'} |" for n, w, r, o, b, a in batch_rows]
    lines += [""]
    if plan_rows:
        lines += ["## Plans", "",
                  "`palmopt.plan(part, mu_max=0.0, region_map=...)` (the region map computed once, outside the timing), "
                  "with the planner's `walks_from()` calls served by the reference walk one motion at a time (and the reference in palmopt.certify), "
                  "by `walk()` one at a time, and by `walks_from()` itself (batched); walk calls counts the planner's motions:", "",
                  "| part | walk | CPU s | wall s | walk calls | start, waypoints, goal |", "| --- | --- | --- | --- | --- | --- |"]
        for r in plan_rows:
            for kind in ("reference", "new", "batched"):
                cpu, wall, calls, (start, waypoints, goal) = r[kind]
                lines.append(f"| {r['part']} | {kind} | {cpu:.1f} | {wall:.1f} | {calls} | {start}, {list(waypoints)}, {goal} |")
            same = len({r[k][3] for k in ("reference", "new", "batched")}) == 1
            lines.append(f"| {r['part']} | | speed-up {r['reference'][0] / r['new'][0]:.2f}x (new), "
                         f"{r['reference'][0] / r['batched'][0]:.2f}x (batched), CPU | | | {'same plan' if same else 'PLANS DIFFER'} |")
        lines += [""]
    return "\n".join(lines)


def render_batches(rows, baseline: str) -> str:  # type: ignore[no-untyped-def]
    lines = ["## Batches: the planner's walks() calls", "",
             f"Every walk above, by walk() one by one and by walks() on all segments of one start state at once, compared bit for bit "
             f"with walk() at {baseline}; then the planner's calls: from 10 grid waypoints (2 with --quick) of "
             "candidate_waypoints(Device(), 1.0, 10.0) per part, for every state there, walks() of the motions to every other grid "
             "waypoint each with its four (+-1, +-1) shifted copies (about 380 per call), cut into batches of 5, 50 or 400, "
             "against walk() one by one (now, and at the baseline); CPU us per motion, every walk of every batch compared "
             f"bit for bit with walk() at {baseline}.", "",
             "| part | segment walks differing from the baseline | batch motions | walk() at baseline | walk() | "
             + " | ".join(f"walks(), batches of {n}" for n in BATCH_SIZES) + " | batch walks differing |",
             "| --- | --- | --- | --- | --- | " + " | ".join("---" for _ in BATCH_SIZES) + " | --- |"]
    for name, r, off, count in rows:
        n = r["motions"]
        lines.append(f"| {name} | {off} of {2 * count} | {n} | {r['baseline walk'] / n * 1e6:.1f} | {r['walk'] / n * 1e6:.1f} | "
                     + " | ".join(f"{r[k] / n * 1e6:.1f}" for k in BATCH_SIZES) + f" | {r['differ']} of {n * (1 + len(BATCH_SIZES))} |")
    return "\n".join(lines + [""])


if __name__ == "__main__":
    sys.exit(main())
