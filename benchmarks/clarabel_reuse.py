"""Clarabel solver reuse: the cost per solve of the options, and whether an answer depends on the
solves made before it in the process.

formulations' clarabel backend keeps one ``DefaultSolver`` per program structure and refills it
with ``update``; Clarabel rescales updated data with the Ruiz equilibration it computed for the
*first* data the solver was built with (``update_A``/``update_b``/``update_q`` reapply the stored
``equilibration.d``/``e``; the API has no way to recompute or reset it), so a reused equilibrated
solver answers each instance according to history. This script collects every clarabel program
formulations solves while building ``transition_graph(part, mu_max=0.3)`` for the house
(examples/parts/house.json) and pipeline.py's ``polygon_30()``, and replays them in the run's order
with raw clarabel under each option:

- ``reuse, equilibrated``: the backend before (one solver per structure, ``update()``);
- ``new, equilibrated`` (option a): a new solver per solve, Clarabel's defaults;
- ``new, unequilibrated``: a new solver per solve, ``equilibrate_enable = False``;
- ``reuse, unequilibrated + 2nd try`` (option b, the backend now): one unequilibrated solver per
  structure, ``update()``; a new equilibrated solver when the first try is not clean.

It reports CPU microseconds per solve (``time.process_time``, best of ``--repeats`` alternating passes; the
replay passes whole A, where the backend's margin hot path passes only the changed entries), how
many answers (status, x, z, objective) equal the instance's cold answer bit for bit, the statuses,
and the objective's differences to the equilibrated new solve and to a tight-tolerance (1e-12)
solve. It checks the backend itself: every answer the graph run got equals the same instance solved
cold (after ``clarabel_backend.clear()``) and, for a sample, in a fresh process. With ``--before
DIR`` (a worktree of the code before) it builds the graph in one subprocess per tree
(benchmarks/graph_speed.py's child, calibration 1 deg): before as it was, before with every solve
made by a new solver (option a on the old code), and after; it times them and compares the graphs.

Appends a section to benchmarks/results/clarabel_reuse.md (``--quick``: the house only, printed).

    python benchmarks/clarabel_reuse.py [--before /tmp/ref] [--after DIR] [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Hashable

import clarabel
import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parent.parent
GRAPH_CHILD = sys.argv[1:2] == ["--graph-child"]               # runs another tree's palmopt: import it first
sys.path.insert(0, sys.argv[2] if GRAPH_CHILD else str(ROOT))
sys.path.insert(1, str(ROOT / "benchmarks"))

from formulations import clarabel_backend  # noqa: E402
from formulations.cone_program import ConeProgram  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "clarabel_reuse.md"
PARTS = {"house": "examples/parts/house.json", "30-gon": "polygon_30"}
MU = 0.3
KINDS = {"ZeroConeT": "zero", "NonnegativeConeT": "nonneg", "SecondOrderConeT": "soc"}
SAMPLE_EVERY = 25          # of the instances re-solved in a fresh process


@dataclass
class Instance:
    """One clarabel program of the run (A whole, in CSC order) and the answer the run's backend gave."""

    key: Hashable
    A: sp.csc_matrix
    q: np.ndarray
    h: np.ndarray
    cones: list
    answer: tuple | None = None

    def program(self) -> ConeProgram:
        cols = np.repeat(np.arange(self.A.shape[1]), np.diff(self.A.indptr))
        cones = tuple((KINDS[type(c).__name__], int(c.dim)) for c in self.cones)
        return ConeProgram(("replay",) + tuple(self.key), self.q, self.A.indices.copy(), cols, self.A.data.copy(),
                           self.h, cones)


def _answer(raw) -> tuple:
    """(status, x, z, objective) of a clarabel solution or a formulations RawSolution."""
    status = str(getattr(raw, "raw_status", None) or raw.status)
    objective = raw.objective if hasattr(raw, "objective") else raw.obj_val
    return status, np.asarray(raw.x, dtype=float), np.asarray(raw.z, dtype=float), float(objective)


def same(a: tuple, b: tuple) -> bool:
    """Bit for bit: the same status, x, z and objective."""
    return (a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
            and (a[3] == b[3] or (np.isnan(a[3]) and np.isnan(b[3]))))


def collect(spec: str) -> tuple[list[Instance], float]:
    """Every clarabel program of the part's transition graph at mu 0.3, with the run's answers, and
    the graph's CPU seconds (recording included)."""
    import palmopt
    from pipeline import polygon_30
    part = polygon_30() if spec == "polygon_30" else palmopt.load_part(str(ROOT / spec))
    instances: list[Instance] = []
    keys: dict[int, Hashable] = {}
    solve_filled, solve_values = clarabel_backend.solve_filled, clarabel_backend.solve_values

    def record(pattern, a, q, h) -> Instance:
        if id(pattern) not in keys:
            keys.update({id(p): k for k, p in clarabel_backend._PATTERNS.items()})
        A = pattern.A.copy()
        A.data = a
        instances.append(Instance(keys[id(pattern)], A, q, h, pattern.cones))
        return instances[-1]

    def filled(program, pattern, reuse=True):
        inst = record(pattern, pattern.A.data.copy(), np.array(program.q, float), np.array(program.h, float))
        raw = solve_filled(program, pattern, reuse)
        inst.answer = _answer(raw)
        return raw

    def values(pattern, vals, h_head, reuse=True):
        a = pattern.A.data.copy()
        a[pattern.slots] = vals
        h = pattern.template_h.copy()
        h[: len(h_head)] = h_head
        inst = record(pattern, a, pattern.template_q.copy(), h)
        raw = solve_values(pattern, vals, h_head, reuse)
        inst.answer = _answer(raw)
        return raw

    clarabel_backend.clear()
    clarabel_backend.solve_filled, clarabel_backend.solve_values = filled, values
    try:
        t0 = time.process_time()
        palmopt.transition_graph(part, mu_max=MU)
        cpu = time.process_time() - t0
    finally:
        clarabel_backend.solve_filled, clarabel_backend.solve_values = solve_filled, solve_values
    return instances, cpu


def _settings(equilibrate: bool, tight: bool = False) -> clarabel.DefaultSettings:
    s = clarabel_backend.settings(equilibrate)
    if tight:
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = s.tol_infeas_abs = s.tol_infeas_rel = 1e-12
        s.tol_ktratio, s.max_iter = 1e-10, 500
    return s


def replay(instances: list[Instance], reuse: bool, equilibrate: bool, second: bool,
           tight: bool = False) -> tuple[list[tuple], float, int]:
    """Answers in the run's order under one option, the CPU seconds, and the number of second tries."""
    settings, fallback = _settings(equilibrate, tight), _settings(True)
    solvers: dict = {}
    zeros = {inst.key: sp.csc_matrix((inst.A.shape[1], inst.A.shape[1])) for inst in instances}  # P, as cached
    answers, tries = [], 0
    t0 = time.process_time()
    for inst in instances:
        P = zeros[inst.key]
        solver = solvers.get(inst.key) if reuse else None
        if solver is None:
            solver = clarabel.DefaultSolver(P, inst.q, inst.A, inst.h, inst.cones, settings)
            if reuse:
                solvers[inst.key] = solver
        else:
            solver.update(A=inst.A.data, b=inst.h, q=inst.q)
        solution = solver.solve()
        if second and str(solution.status) not in ("Solved", "PrimalInfeasible", "DualInfeasible"):
            tries += 1
            solution = clarabel.DefaultSolver(P, inst.q, inst.A, inst.h, inst.cones, fallback).solve()
        answers.append((str(solution.status), np.array(solution.x), np.array(solution.z), float(solution.obj_val)))
    return answers, time.process_time() - t0, tries


def cold_backend(instances: list[Instance]) -> list[tuple]:
    """Each instance solved by the backend as the first of its structure (after ``clear()``)."""
    out = []
    for inst in instances:
        clarabel_backend.clear()
        out.append(_answer(clarabel_backend.solve(inst.program())))
    clarabel_backend.clear()
    return out


def fresh_process(instances: list[Instance]) -> list[tuple]:
    """:func:`cold_backend` of ``instances`` in a new Python process."""
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "in.pkl"
        data.write_bytes(pickle.dumps([inst.program() for inst in instances]))
        subprocess.run([sys.executable, __file__, "--child", str(data)], check=True)
        return pickle.loads((Path(tmp) / "out.pkl").read_bytes())


def _child(data: Path) -> None:
    answers = []
    for program in pickle.loads(data.read_bytes()):
        clarabel_backend.clear()
        answers.append(_answer(clarabel_backend.solve(program)))
    (data.parent / "out.pkl").write_bytes(pickle.dumps(answers))


def _objective_gaps(instances: list[Instance], a: list[tuple], b: list[tuple]) -> dict[str, float]:
    """Per program family, the largest |objective difference| where both answers are Solved."""
    gaps: dict[str, float] = defaultdict(float)
    for inst, x, y in zip(instances, a, b):
        if x[0] == y[0] == "Solved":
            gaps[inst.key[0]] = max(gaps[inst.key[0]], abs(x[3] - y[3]))
    return dict(gaps)


def analyse(name: str, instances: list[Instance], repeats: int) -> list[str]:
    options = {"reuse, equilibrated (before)": (True, True, False), "new, equilibrated (a)": (False, True, False),
               "new, unequilibrated": (False, False, False), "reuse, unequilibrated + 2nd try (b, now)": (True, False, True)}
    passes: dict[str, list] = defaultdict(list)
    for _ in range(repeats):                                     # the options alternate, pass after pass
        for label, option in options.items():
            passes[label].append(replay(instances, *option))
    runs = {label: (p[0][0], min(r[1] for r in p), p[0][2]) for label, p in passes.items()}
    cold_eq = runs["new, equilibrated (a)"][0]
    cold_b, _, _ = replay(instances, False, False, True)           # option b, every instance cold
    tight = replay(instances, False, True, False, tight=True)[0]
    n = len(instances)
    families = Counter(inst.key[0] for inst in instances)
    lines = [f"### {name}: {n} clarabel solves, {len(set(i.key for i in instances))} structures "
             f"({', '.join(f'{k} {v}' for k, v in sorted(families.items()))})", "",
             "| option | CPU us / solve | equal to its own cold answer | statuses | 2nd tries |", "|---|---|---|---|---|"]
    colds = {"reuse, equilibrated (before)": cold_eq, "new, equilibrated (a)": cold_eq,
             "new, unequilibrated": runs["new, unequilibrated"][0], "reuse, unequilibrated + 2nd try (b, now)": cold_b}
    for label, (answers, cpu, tries) in runs.items():
        equal = sum(same(a, c) for a, c in zip(answers, colds[label]))
        statuses = ", ".join(f"{k} {v}" for k, v in Counter(a[0] for a in answers).most_common())
        lines.append(f"| {label} | {1e6 * cpu / n:.1f} | {equal} of {n} | {statuses} | {tries} |")
    before = runs["reuse, equilibrated (before)"][0]
    changed = Counter((c[0], a[0]) for a, c in zip(before, cold_eq) if a[0] != c[0])
    b_vs_a = Counter((c[0], a[0]) for a, c in zip(cold_b, cold_eq) if a[0] != c[0])
    gap_before = _objective_gaps(instances, before, cold_eq)
    gap_b = _objective_gaps(instances, cold_b, cold_eq)
    lines += ["", f"- Before: the status of {sum(changed.values())} instance(s) differs from its cold (new, equilibrated) "
              f"solve ({dict(changed) or 'none'}); largest objective difference to it per family: "
              + ", ".join(f"{k} {v:.1e}" for k, v in sorted(gap_before.items())) + ".",
              f"- Now (b) against (a): statuses differ on {sum(b_vs_a.values())} instance(s) ({dict(b_vs_a) or 'none'}); "
              "largest objective difference per family: " + ", ".join(f"{k} {v:.1e}" for k, v in sorted(gap_b.items())) + "."]
    for label, answers in (("(a) new, equilibrated", cold_eq), ("(b) now", cold_b)):
        err = defaultdict(list)
        for inst, a, t in zip(instances, answers, tight):
            if a[0] == t[0] == "Solved":
                err[inst.key[0]].append(abs(a[3] - t[3]))
        lines.append(f"- {label} against a tight-tolerance equilibrated solve (1e-12): |objective error| max / 99th "
                     "percentile per family: " + ", ".join(f"{k} {max(v):.1e} / {np.quantile(v, 0.99):.1e}"
                                                          for k, v in sorted(err.items())) + ".")
    in_run = [inst.answer for inst in instances]
    cold = cold_backend(instances)
    sample = [k for k in range(n) if k % SAMPLE_EVERY == 0 or cold_b[k][0] != runs["new, unequilibrated"][0][k][0]]
    fresh = fresh_process([instances[k] for k in sample])
    lines += [f"- The backend: {sum(same(a, c) for a, c in zip(in_run, cold))} of {n} answers the graph run got equal "
              f"the instance solved cold by the backend (after `clear()`); {sum(same(a, c) for a, c in zip(cold, cold_b))} "
              f"of {n} equal option (b) replayed cold; in a fresh process {sum(same(in_run[k], f) for k, f in zip(sample, fresh))} "
              f"of {len(sample)} sampled answers (every {SAMPLE_EVERY}th and each second try) equal the run's.", ""]
    return lines


def _graph_child(root: str, spec: str, regions_pkl: str, out: str, cold: str) -> None:
    """graph_speed.py's child (the graph at mu 0.3 with ``root``'s code, as JSON); with ``cold`` every
    clarabel solve is made by a new solver (the reused one dropped first): option (a) on that tree."""
    import graph_speed
    if cold == "cold":
        solve_filled, solve_values = clarabel_backend.solve_filled, clarabel_backend.solve_values

        def filled(program, pattern, reuse=True):
            pattern.solver = None
            return solve_filled(program, pattern, reuse)

        def values(pattern, vals, h_head, reuse=True):
            pattern.solver = None
            return solve_values(pattern, vals, h_head, reuse)

        clarabel_backend.solve_filled, clarabel_backend.solve_values = filled, values
    graph_speed._child(root, spec, MU, regions_pkl, out)


def _graph(root: Path, spec: str, regions_pkl: Path, out: Path, cold: bool) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--graph-child", str(root), spec, str(regions_pkl), str(out),
           "cold" if cold else "reuse"]
    subprocess.run(cmd, check=True, env=dict(os.environ, PYTHONPATH=str(root), OMP_NUM_THREADS="1"))
    return json.loads(out.read_text())


def graphs(before: Path, after: Path, cache: Path) -> list[str]:
    """The graph at mu 0.3 built by the tree before (as it was, and with every solve cold: option a)
    and after: CPU seconds (the least of two alternating runs) and how the graphs differ."""
    import graph_speed
    sides = {"before": (before, False), "before, every solve cold (a)": (before, True), "after (b)": (after, False)}
    lines = ["| part | graph | CPU s | edges | against | same flags, reasons, modes | max rel. diff of certificate numbers | differing |",
             "|---|---|---|---|---|---|---|---|"]
    for name, spec in PARTS.items():
        pkl = cache / f"{name}.regions.pkl"
        graph_speed._run_child(before, spec, None, pkl, cache / f"{name}.regions.json")
        runs: dict[str, list] = defaultdict(list)
        for _ in range(2):
            for side, (root, cold) in sides.items():
                runs[side].append(_graph(root, spec, pkl, cache / f"{name}.{list(sides).index(side)}.json", cold))
        for side, against in (("before", None), ("before, every solve cold (a)", "before"),
                              ("after (b)", "before"), ("after (b)", "before, every solve cold (a)")):
            mine = runs[side][0]["edges"]
            row = f"| {name} | {side} | {min(r['cpu_s'] for r in runs[side]):.2f} | {len(mine)} |"
            if against is None:
                lines.append(row + " | | | |")
                continue
            diff = graph_speed.compare(runs[against][0]["edges"], mine)
            same = diff["same_edges"] and not diff["flag_diffs"] and not diff["reason_diffs"] and not diff["shape_diffs"]
            differing = diff["flag_diffs"] + [k for k, _, _ in diff["reason_diffs"]] + diff["shape_diffs"]
            modes = [f"{k}: {sorted(set(runs[against][0]['edges'][k]['certificate']['modes']) ^ set(mine[k]['certificate']['modes']))}"
                     for k in diff["shape_diffs"] if (mine[k]["certificate"] or {}).get("modes") is not None]
            lines.append(row + f" {against} | {'yes' if same else 'NO'} | {diff['max_rel']:.1e} | "
                         f"{'; '.join(modes) or ', '.join(differing) or '-'} |")
    return lines


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        _child(Path(sys.argv[2]))
        return
    if GRAPH_CHILD:
        _graph_child(*sys.argv[2:7])
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, help="a worktree of the code before, to time and compare the graphs")
    parser.add_argument("--after", type=Path, default=ROOT, help="the tree to compare with --before (default: this one)")
    parser.add_argument("--repeats", type=int, default=3, help="replay passes per option (the least CPU time is kept)")
    parser.add_argument("--quick", action="store_true", help="the house only; print, do not write")
    args = parser.parse_args()
    from pipeline import append_section, machine, revision
    lines = [f"## {time.strftime('%Y-%m-%d %H:%M')} at {revision()}", "",
             f"`python benchmarks/clarabel_reuse.py{''.join(' ' + a for a in sys.argv[1:])}`; machine: "
             + "; ".join(f"{k} {v}" for k, v in machine().items()) + " (shared: CPU time, compare within a run).", ""]
    print("\n".join(lines), flush=True)
    for name, spec in list(PARTS.items())[: 1 if args.quick else None]:
        instances, cpu = collect(spec)
        part = analyse(f"{name} (graph {cpu:.1f} CPU s while recording)", instances, args.repeats)
        print("\n".join(part), flush=True)
        lines += part
    if args.before is not None and not args.quick:
        with tempfile.TemporaryDirectory() as tmp:
            part = [f"### The graph at mu {MU:g} (calibration 1 deg): before ({args.before}) and after ({args.after})", ""]
            part += graphs(args.before, args.after, Path(tmp)) + [""]
        print("\n".join(part), flush=True)
        lines += part
    if args.quick:
        return
    append_section(RESULTS, "# Clarabel solver reuse and solve history\n\nAppended by `benchmarks/clarabel_reuse.py`, one "
                   "section per run: the cost per solve of the ways to reuse clarabel solvers, and whether an answer "
                   "depends on the solves made before it.\n\n", lines)


if __name__ == "__main__":
    main()
