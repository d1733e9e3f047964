"""CPU and wall time of one ``palmopt.plan`` call per part, with a fingerprint of the plan file.

The fingerprint (sha256 of the plan's JSON) shows whether a speed-up changed any result: run this
before and after a change and compare the ``plan sha256`` column. Results are appended to
benchmarks/results/plan_time.md, one table per run with the commit it ran at.

    python benchmarks/plan_time.py [--parts house kite] [--mu 0] [--known] [--phases] [--stage] [--workers 1]

``carries`` counts the planner's carries (one state on one move, walked nominally) and ``walked
shifted`` those whose four calibration-shifted copies were walked too. ``--known`` adds two known-start plans certified at mu_max 0.3 (as in docs/experiments.md). For a
request with no plan the fingerprint is that of the message with its counts left out (the counts of
refused moves depend on how the search got there; the verdict and its reasons do not), then that of
its verdict alone, the message without the refused moves' causes: since the friction checks are made
only for the moves the search keeps, fewer refusals are found and the causes listed (the three most
counted) may change with the search unchanged.
``--stage`` times the plan stage alone, as benchmarks/pipeline.py hands the region map and transition graph
to plan() (both built first, not timed); ``--workers`` is plan()'s (and then the map's and graph's).
``--repeat N`` makes N plan() calls per case and reports the least CPU and wall time (the later calls find
formulations' and the follow memos warm; on a loaded machine the least is the steadiest figure to compare;
the counts are the first call's, the phases summed over all).
``--friction-checks lazy|eager`` forces the way the planner checks friction (default: its own choice).
``--phases`` also counts the children of the search's levels screened out before they are sorted (where the
revision screens them).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import platform
import re
import sys
import time
from pathlib import Path
from typing import Sequence

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import palmopt  # noqa: E402
from pipeline import append_section, revision  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "plan_time.md"
#: known-start plans certified at mu_max 0.3 from (45, 50) (docs/experiments.md): part, start, goal
KNOWN_START = [("house", "R:0-1", "L:4-0"), ("kite", "L:3-0", "R:0-1")]


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=["house", "kite"])
    parser.add_argument("--mu", type=float, default=0.0)
    parser.add_argument("--known", action="store_true", help="add two known-start plans at mu_max 0.3")
    parser.add_argument("--phases", action="store_true", help="also say where the CPU time went (inclusive, overlapping)")
    parser.add_argument("--stage", action="store_true", help="the plan stage alone: region map and graph built first, not timed")
    parser.add_argument("--workers", type=int, default=1, help="plan()'s workers")
    parser.add_argument("--repeat", type=int, default=1,
                        help="plan() calls per case; the times are the least (phases and counts are summed / the first run's)")
    parser.add_argument("--friction-checks", choices=["lazy", "eager"],
                        help="force the planner's friction checks of the carries' transitions lazy (for the moves the search "
                             "may keep) or eager (every carry walked); default the planner's choice (eager at mu_max 0)")
    parser.add_argument("--needed", action="store_true",
                        help="also count the carries the search's moves need up to their first refusal, and the shifted walks _not_clear spares")
    args = parser.parse_args(argv)
    if args.friction_checks:
        _force_friction_checks(args.friction_checks == "eager")
    phases = _time_phases() if args.phases else None
    screened = _count_screened() if args.phases else None
    counted: list[tuple[str, tuple[int, ...]]] = []
    cases = [(name, f"{name}", {"mu_max": args.mu}) for name in args.parts]
    if args.known:
        cases += [(name, f"{name} {start} -> {goal} at mu 0.3", {"mu_max": 0.3, "start": start, "goal": goal, "start_deg": (45.0, 50.0)})
                  for name, start, goal in KNOWN_START]
    rows, spent = [], []
    for name, title, kwargs in cases:
        part = palmopt.load_part(ROOT / "examples" / "parts" / f"{name}.json")
        kwargs = dict(kwargs, workers=args.workers)
        if args.stage:
            kwargs.update(_stage(part, kwargs["mu_max"], args.workers))
        searches, carries = _count_searches(), _count_carries()
        needed = _count_needed() if args.needed else None  # (after _count_carries: it wraps its _not_clear)
        cpu, wall = time.process_time(), time.perf_counter()
        outcome, sha = _planned(part, kwargs)
        times = [(time.process_time() - cpu, time.perf_counter() - wall)]
        counts = (searches(), *carries())  # the first run's
        for _ in range(args.repeat - 1):
            cpu, wall = time.process_time(), time.perf_counter()
            if _planned(part, kwargs) != (outcome, sha):
                raise SystemExit(f"{title}: a repeated plan() gave another outcome")
            times.append((time.process_time() - cpu, time.perf_counter() - wall))
        rows.append((title, min(t for t, _ in times), min(w for _, w in times), *counts, outcome, sha))
        if phases is not None:
            spent.append((title, dict(phases), screened() if screened else None))
            phases.clear()
        if needed is not None:
            counted.append((title, needed()))
        print(rows[-1], flush=True)
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    what = ", the plan stage (map and graph handed in)" if args.stage else ""
    what += f", least of {args.repeat} plan() calls" if args.repeat > 1 else ""
    lines = [f"## {time.strftime('%Y-%m-%d %H:%M')} at {revision()}, mu_max {args.mu:g}{what}", "",
             f"`python benchmarks/plan_time.py {' '.join(sys.argv[1:])}` on {platform.machine()}, {os.cpu_count()} cores "
             f"(load average at the end {load}), Python {platform.python_version()}.", "",
             "| part | CPU s | wall s | searches | carries | walked shifted | outcome | plan sha256 |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {n} | {c:.2f} | {w:.2f} | {k} | {m:,} | {x:,} | {o} | {s} |" for n, c, w, k, m, x, o, s in rows]
    if spent:
        names = sorted({k for _, d, _ in spent for k in d})
        lines += ["", "CPU s inside each phase (inclusive: phases nest, e.g. quick_reject inside the carries' tests):", "",
                  "| part | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        lines += [f"| {title} | " + " | ".join(f"{d.get(k, 0.0):.2f}" for k in names) + " |" for title, d, _ in spent]
        if any(n for _, _, n in spent):
            lines += ["", "Children of the search's levels screened out before they are sorted (their belief contains one reached "
                          "before at their waypoint), of all children made: " +
                      "; ".join(f"{title} {n[0]:,} of {n[1]:,}" for title, _, n in spent if n)]
    if counted:
        lines += ["", "Carries the search's moves need (per (belief, waypoint) it expanded, each state's carry to every other "
                      "waypoint in label order up to the first refused) of the carries computed, and the calibration-shifted "
                      "checks _not_clear spares (quiet carries farther than the shifts from every chord, of the quiet ones "
                      "asked; each spares four walks): " +
                  "; ".join(f"{title} {n:,} of {c:,} needed, {p:,} of {q:,} spared" for title, (n, c, p, q) in counted)]
    append_section(RESULTS, "# Planning time per part\n\nAppended by `benchmarks/plan_time.py`, one table per run "
                            "(CPU time is this process's; the machine is shared).\n\n", lines)


def _planned(part, kwargs: dict) -> tuple[str, str]:
    """(outcome, fingerprint) of one plan() call: the plan's sha256, or the no-plan message's (its
    counts left out) and its verdict's (the message without the refused moves' causes)."""
    try:
        p = palmopt.plan(part, **kwargs)
        return f"plan to {p.goal}, {len(p.waypoints)} waypoints", hashlib.sha256(p.to_json().encode()).hexdigest()[:12]
    except palmopt.NoPlanError as exc:
        uncounted = re.sub(r" \(\d+\)", "", str(exc))
        verdict = str(exc).split("; moves ")[0]
        return ("no plan: " + str(exc).split(":")[0], f"message {hashlib.sha256(uncounted.encode()).hexdigest()[:12]}, "
                                                      f"verdict {hashlib.sha256(verdict.encode()).hexdigest()[:12]}")


def _stage(part, mu: float, workers: int) -> dict:
    """plan()'s region_map and graph for ``part`` at ``mu``, built as benchmarks/pipeline.py builds them."""
    from palmopt import Device, planner
    from palmopt.graph import transition_graph
    from palmopt.regions import regions

    device = Device()
    region_map = regions(part, device, workers=workers)
    graph = transition_graph(part, device, mu, region_map, calibration_deg=planner.DEFAULT_CALIBRATION_DEG, workers=workers)
    return {"region_map": region_map, "graph": graph}


#: (module, function) timed by --phases, those the revision has (quick_reject and friction_held were
#: called per crossing and per configuration before the planner batched them in quick_rejects and
#: friction_held_many; held_labels, since 315c2ca, labels them for _setup without refining their ends); _breadth_first is every search, _children and _claim the search's levels
#: (inside it), _quasistatic_agrees the candidates' follow() re-runs; _crossing_sine_array and _margins
#: are the carries' margin tests since 5de0a4a (_crossing_sines before)
PHASES = [("palmopt.planner", "_setup"), ("palmopt.planner", "walks_from"), ("palmopt.planner", "quick_reject"),
          ("palmopt.planner", "quick_rejects"),
          ("palmopt.planner", "certify_transition"), ("palmopt.planner", "follow"), ("palmopt.planner", "stable_states"),
          ("palmopt.planner", "friction_held"), ("palmopt.planner", "friction_held_many"), ("palmopt.planner", "held_labels"),
          ("palmopt.planner", "verify_quasistatic"), ("palmopt.planner", "_crossing_sines"),
          ("palmopt.planner", "_crossing_sine_array"), ("palmopt.planner", "_margins"),
          ("palmopt.planner", "_children"), ("palmopt.planner", "_claim"), ("palmopt.planner", "_breadth_first"),
          ("palmopt.planner", "_quasistatic_agrees")]


def _force_friction_checks(eager: bool) -> None:
    """Make every planner search check its carries' friction eagerly or lazily (``_Search.eager_friction``)."""
    from palmopt import planner

    init = planner._Search.__init__

    def forced(self, *args, **kwargs):
        init(self, *args, **kwargs)
        if not hasattr(self, "eager_friction"):
            raise SystemExit("--friction-checks: this revision's planner checks every carry eagerly")
        self.eager_friction = eager

    planner._Search.__init__ = forced


def _time_phases() -> dict[str, float]:
    """Wrap the PHASES functions (as the planner calls them) to add up their CPU time; returns the
    running totals (a dict the caller may clear)."""
    import importlib

    totals: dict[str, float] = {}
    for module_name, name in PHASES:
        module = importlib.import_module(module_name)
        original = getattr(module, name, None)
        if original is None:
            continue

        def timed(*args, _f=original, _name=name, **kwargs):
            t = time.process_time()
            try:
                return _f(*args, **kwargs)
            finally:
                totals[_name] = totals.get(_name, 0.0) + time.process_time() - t

        setattr(module, name, timed)
    return totals


def _count_screened():
    """Count the children the search's levels make and those screened out before sorting
    (planner._reached_before, where the revision has it), from now on; returns a function giving
    (screened, made) since its last call, or None."""
    from palmopt import planner

    screen = getattr(planner, "_plain_reached_before", getattr(planner, "_reached_before", None))
    if screen is None:
        return None
    planner._plain_reached_before = screen
    count = [0, 0]

    def counted(*args):
        out = screen(*args)
        count[0] += int(out.sum())
        count[1] += len(out)
        return out

    planner._reached_before = counted

    def since():
        got = tuple(count)
        count[:] = [0, 0]
        return got

    return since


def _count_carries():
    """Count the carries the planner computes and those whose calibration-shifted copies it walks,
    from now on; returns a function giving (carries, walked shifted) so far."""
    from palmopt import planner

    count = [0, 0]
    carries = getattr(planner._Search, "_plain_carries", planner._Search._carries)
    clear = getattr(planner._Search, "_plain_not_clear", planner._Search._not_clear)
    planner._Search._plain_carries, planner._Search._plain_not_clear = carries, clear

    def counted_carries(self, *args):  # (keys), or (label, from, targets) before 557d60f: the last one counts
        count[0] += len(args[-1])
        return carries(self, *args)

    def counted_clear(self, *args):
        walked = clear(self, *args)
        count[1] += len(walked)
        return walked

    planner._Search._carries, planner._Search._not_clear = counted_carries, counted_clear
    return lambda: tuple(count)


def _count_needed():
    """For the next plan, record the (belief, waypoint) pairs whose moves the search makes
    (_Search.successor_arrays) and what _not_clear is asked and spares; returns a function giving,
    for the plan since its last call, (carries needed up to each move's first refusal, carries
    computed, quiet carries spared their shifted walks, quiet carries asked)."""
    from palmopt import planner

    asked: list = []
    spared = [0, 0]
    successors = getattr(planner._Search, "_plain_successor_arrays", planner._Search.successor_arrays)
    planner._Search._plain_successor_arrays = successors

    def recorded(self, belief, a):
        asked.append((self, belief, a))
        return successors(self, belief, a)

    current = planner._Search._not_clear  # (perhaps _count_carries' wrapper of it)

    def recorded_clear(self, label, keys, reach):
        walked = current(self, label, keys, reach)
        quiet = sum(1 for k in keys if not self.cache[k][1])
        spared[0] += len(keys) - len(walked)
        spared[1] += quiet
        return walked

    planner._Search.successor_arrays, planner._Search._not_clear = recorded, recorded_clear

    def since():
        need: set = set()
        computed: set = set()
        for search, belief, a in dict.fromkeys(asked):
            for b in search.waypoints:
                if b == a:
                    continue
                for label in sorted(belief):
                    key = (label, a, b)
                    need.add(key)
                    got = search.cache.get(key)
                    if got is None or got[0] is None:
                        break
            computed.update((label, a, b) for label in belief for b in search.waypoints if b != a)
        out = (len(need), len(computed), spared[0], spared[1])
        asked.clear()
        spared[:] = [0, 0]
        return out

    return since


def _count_searches():
    """Count the planner's breadth-first searches from now on (one per lazy-certification round);
    returns a function giving the count so far."""
    from palmopt import planner

    count = [0]
    search = getattr(planner, "_plain_breadth_first", planner._breadth_first)
    planner._plain_breadth_first = search

    def counted(*args, **kwargs):
        count[0] += 1
        return search(*args, **kwargs)

    planner._breadth_first = counted
    return lambda: count[0]


if __name__ == "__main__":
    main()
