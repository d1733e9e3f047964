"""CPU time of ``palmopt.graph.transition_graph`` (every transition labelled by clarabel) before and
after a speed change, and whether the graphs are the same.

For every example part (examples/parts/*.json), the built-in default house and pipeline.py's
``polygon_30()``, at mu_max 0 and 0.3: the region map is computed once by the *reference* code
(``--reference-commit``, a git worktree) and pickled, so that both sides label the very same
regions; then one subprocess per side builds ``transition_graph(part, Device(), mu, region_map,
calibration_deg=1.0)`` and reports its CPU seconds (``time.process_time``) and the graph: every
edge with its usable flag, reason and certificate. The two graphs are compared: the same edges,
flags and reasons, and every certificate number's relative difference (the largest is reported,
with the release points' difference in degrees separately, since those come from a bisection).

The reference is also run a second time with another solver history (``--spread``: the same graph
built after the part's graph at the other mu_max in the same process), which measures how much
clarabel's answers depend on the solves before them: a certificate difference between the two
sides is within clarabel's run-to-run spread when it is no larger than that. Since 4f5f43a
(reused solvers answer bit for bit like new ones) the spread is zero.

Appends a section to benchmarks/results/graph_speed.md (``--quick``: the house and the 30-gon only,
printed, not written).

    python benchmarks/graph_speed.py [--quick] [--reference-commit REV] [--reference DIR] [--isolate DIR]
                                     [--cache DIR] [--spread] [--repeats N] [--components]
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import pickle
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
REFERENCE_COMMIT = "eb732d5"  # the parent of the graph-labelling speed work (helper h2; begun at 5e62f78, rebased on eb732d5)
MUS = (0.0, 0.3)
#: the files the change is in (copied into a reference worktree by --isolate): the mode LPs' build and solve path
#: (helper s8g; the earlier graph-labelling work also copied palmopt/certify.py, impact.py, device.py,
#: friction_held.py, formulations/impact.py and closed_form.py, which this change does not touch)
OWN = ("palmopt/graph.py", "formulations/friction.py", "formulations/equilibrium.py", "formulations/modes.py",
       "formulations/dense_lp.py", "formulations/clarabel_backend.py", "formulations/cone_program.py",
       "formulations/results.py", "formulations/memo.py")
#: the graph's CPU-time target of this change (issue 4: the whole 30-vertex pipeline in 10 s)
TARGET_S = {"polygon_30": 3.0}
CALIBRATION_DEG = 1.0
#: Below this magnitude a certificate number is zero to rounding (e.g. a kinetic energy of 1e-33 J):
#: relative differences are taken against it.
ABSOLUTE_FLOOR = 1e-12


def _part_specs() -> list[str]:
    return (["default"] + [str(Path(p).relative_to(ROOT)) for p in sorted(glob.glob(str(ROOT / "examples" / "parts" / "*.json")))]
            + ["polygon_30"])


#: --components: the parts whose graphs at mu_max 0.3 give the mode enumerations timed, and the
#: friction_held grid's parts and friction coefficients
COMPONENT_PARTS = ("default", "examples/parts/pseudotriangle.json", "examples/parts/l-bracket.json")
HELD_PARTS = ("default", "examples/parts/hexagon.json", "examples/parts/l-bracket.json", "examples/parts/kite.json",
              "examples/parts/pseudotriangle.json")
HELD_MUS = (0.2, 0.3, 0.5)


def _load(spec: str):
    from palmopt.part_io import load_part
    from palmopt.parts import default_part
    if spec == "default":
        return default_part()
    if spec == "polygon_30":
        sys.path.insert(1, str(ROOT / "benchmarks"))
        from pipeline import polygon_30
        return polygon_30()
    return load_part(str(ROOT / spec))


def _components(cache: Path, out: str) -> None:
    """--components, in a subprocess of one side: CPU s and a digest of the answers of (1)
    formulations.enumerate_modes on the formations the graphs of COMPONENT_PARTS at mu_max 0.3
    enumerate (recorded once, by the reference, into ``cache``), with every mode LP
    (formulations.modes._mode_lp at four mu intervals) hashed byte for byte; (2)
    palmopt.friction_held.friction_held_many on a grid of configurations of HELD_PARTS at HELD_MUS;
    (3) formulations.closed_form.margin_batch on 4,000 flush formations of the house; and after the timing, a digest
    of every clarabel solve of (1): the data each solver holds when it solves and its answer (_solves_digest)."""
    import hashlib
    import itertools

    import numpy as np

    import formulations as fm
    import formulations.closed_form as cf
    import formulations.modes as fmm
    from palmopt.device import Device
    from palmopt.formation import flush_formation_arrays
    from palmopt.friction_held import friction_held_many
    record = cache / "modes.formations.pkl"
    if not record.exists():
        import palmopt.certify as certify
        from palmopt.graph import transition_graph
        seen: list = []
        enumerate_modes = fm.enumerate_modes

        def recording(formation, *a, **k):
            seen.append((formation, a, k))
            return enumerate_modes(formation, *a, **k)

        certify.fm.enumerate_modes = recording
        for spec in COMPONENT_PARTS:
            with open(cache / f"{Path(spec).stem}.regions.pkl", "rb") as f:
                transition_graph(_load(spec), Device(), 0.3, pickle.load(f), calibration_deg=CALIBRATION_DEG)
        certify.fm.enumerate_modes = enumerate_modes
        with open(record, "wb") as f:
            pickle.dump(seen, f)
    with open(record, "rb") as f:
        seen = pickle.load(f)
    result: dict = {}
    t0 = time.process_time()
    modes = [fm.enumerate_modes(f, *a, **k) for f, a, k in seen]
    result["modes_s"] = time.process_time() - t0
    result["modes"] = len(seen)
    result["modes_digest"] = hashlib.sha256(repr([(m.possible, m.doubtful, m.outcome) for m in modes]).encode()).hexdigest()[:16]
    h, lps = hashlib.sha256(), 0
    for f, _, _ in seen:
        env = np.zeros((f.k, 2))
        for mode in itertools.product(fmm.CONTACT_MODES, repeat=f.k):
            for lo, hi in ((0.0, 0.0), (0.3, 0.3), (0.0, 0.3), (0.075, 0.15)):
                lp, columns = fmm._mode_lp(f, mode, lo, hi, env)
                for array in (lp.objective, lp.eq_matrix, lp.eq_rhs, lp.in_matrix, lp.in_rhs, *(c[1] for c in columns)):
                    h.update(str(array.shape).encode() + np.ascontiguousarray(array).tobytes())
                lps += 1
    result["lps"], result["lps_digest"] = lps, h.hexdigest()[:16]
    result["solves"], result["solves_digest"] = _solves_digest(seen)
    device, h, found, held_s = Device(), hashlib.sha256(), 0, 0.0
    configs = [device.configuration(float(a), float(b)) for a in range(10, 85, 5) for b in range(10, 85, 7) if a + b < 170]
    for spec in HELD_PARTS:
        part = _load(spec)
        for mu in HELD_MUS:
            t0 = time.process_time()
            held = friction_held_many(part, device, configs, mu)
            held_s += time.process_time() - t0
            for answers in held:
                for x in answers:
                    found += 1
                    h.update(repr(x.to_dict()).encode())
    result.update(held_s=held_s, held=found, held_configs=len(configs) * len(HELD_PARTS) * len(HELD_MUS),
                  held_digest=h.hexdigest()[:16])
    part = _load("default")
    rng = np.random.default_rng(0)
    points, normals, com = flush_formation_arrays(part, np.column_stack([rng.uniform(20, 80, 4000), rng.uniform(20, 80, 4000)]),
                                                  "L", (1, 2))
    arrays = cf._batch_geometry(points, normals, com, part.mass, (0.0, -9.81), (0.0, 0.0, 0.0), part.diameter)
    generators, d = cf._generators(arrays[0], arrays[1], np.full(len(points), 0.3))
    t0 = time.process_time()
    for _ in range(20):
        margin, y = cf.margin_batch(generators, d, arrays[2])
    result["margin_ms"] = (time.process_time() - t0) / 20 * 1000
    result["margin_digest"] = hashlib.sha256(margin.tobytes() + y.tobytes()).hexdigest()[:16]
    Path(out).write_text(json.dumps(result))


def _solves_digest(seen: list) -> tuple[int, str]:
    """(count, sha256) of every clarabel solve the enumerate_modes calls ``seen`` make: the data
    each solver holds when it solves (A, q, b, cones, equilibration) and its answer (x, z, status,
    iterations, objective), with clarabel's solver class wrapped (after the timing, so that the
    wrapper costs nothing there)."""
    import hashlib

    import numpy as np

    import formulations as fm
    import formulations.clarabel_backend as cb
    real, h, count = cb.clarabel, hashlib.sha256(), [0]

    class Solver:
        def __init__(self, P, q, A, b, cones, settings):
            self.solver = real.DefaultSolver(P, q, A, b, cones, settings)
            self.A, self.q, self.b = A.copy(), np.array(q, float), np.array(b, float)
            self.what = repr(cones) + str(settings.equilibrate_enable)

        def update(self, A=None, b=None, q=None):
            if A is not None:
                if isinstance(A, tuple):
                    self.A.data[np.asarray(A[0])] = A[1]
                else:
                    self.A.data[:] = A
            self.b = self.b if b is None else np.array(b, float)
            self.q = self.q if q is None else np.array(q, float)
            changes = {k: v for k, v in (("A", A), ("b", b), ("q", q)) if v is not None}
            self.solver.update(**changes)

        def solve(self):
            answer = self.solver.solve()
            for array in (self.A.toarray(), self.q, self.b, np.array(answer.x), np.array(answer.z)):
                h.update(str(array.shape).encode() + np.ascontiguousarray(array).tobytes())
            h.update((self.what + str(answer.status) + str(answer.iterations) + repr(float(answer.obj_val))).encode())
            count[0] += 1
            return answer

    class Proxy:
        def __getattr__(self, name):
            return Solver if name == "DefaultSolver" else getattr(real, name)

    cb.clear()                                   # every structure's solver built anew, through the wrapper
    cb.clarabel = Proxy()
    try:
        for f, a, k in seen:
            fm.enumerate_modes(f, *a, **k)
    finally:
        cb.clarabel = real
        cb.clear()
    return count[0], h.hexdigest()[:16]


def _child(root: str, spec: str, mu: float | None, regions_pkl: str, out: str, kind: str = "graph") -> None:
    """Run in a subprocess with ``root``'s palmopt: build the region map (mu None) or the graph."""
    sys.path.insert(0, root)
    import palmopt  # noqa: F401  (the root's package, before pipeline.py puts this tree first)
    if kind == "components":
        _components(Path(regions_pkl), out)
        return
    if kind == "revision":  # the commit of the root's palmopt (pipeline.revision)
        sys.path.insert(1, str(ROOT / "benchmarks"))
        from pipeline import revision
        Path(out).write_text(json.dumps({"revision": revision()}))
        return
    from palmopt.device import Device
    from palmopt.graph import transition_graph
    from palmopt.regions import regions
    part = _load(spec)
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
    if kind.startswith("farkas:"):
        import numpy as np
        from palmopt.certify import formation_held
        label, end = kind.split(":", 1)[1].split("@")
        q = np.array([float(v) for v in end.split(",")])
        wrench = formation_held(part, device, label, q, mu).certificate.wrench
        Path(out).write_text(json.dumps({"wrench": [float(v) for v in wrench]}))
        return
    if kind == "warm":  # another solver history first: the part's graph at the other mu_max
        transition_graph(part, device, 0.3 if mu == 0.0 else 0.0, region_map, calibration_deg=CALIBRATION_DEG)
    t0 = time.process_time()
    g = transition_graph(part, device, mu, region_map, calibration_deg=CALIBRATION_DEG)
    cpu = time.process_time() - t0
    edges = {f"{u} -> {v}": {"usable": d["usable"], "reason": d["reason"], "kinds": d["kinds"],
                             "length_deg": d["length_deg"], "certificate": d.get("certificate")}
             for u, v, d in g.edges(data=True)}
    Path(out).write_text(json.dumps({"cpu_s": cpu, "name": part.name, "edges": edges}))


def _run_child(root: Path, spec: str, mu: float | None, regions_pkl: Path, out: Path, kind: str = "graph") -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(root), spec,
           "none" if mu is None else repr(mu), str(regions_pkl), str(out), kind]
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
           "max_rel": 0.0, "max_rel_at": "", "max_rel_edge": None, "max_rel_path": "", "max_release_deg": 0.0}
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
                rel = abs(x - y) / max(abs(x), abs(y), ABSOLUTE_FLOOR) if x != y else 0.0
            if path.startswith(".release_span_deg"):
                out["max_release_deg"] = max(out["max_release_deg"], abs(x - y))
            elif rel > out["max_rel"]:
                out["max_rel"], out["max_rel_at"] = rel, f"{key} {path}: {x!r} vs {y!r}"
                out["max_rel_edge"], out["max_rel_path"] = key, path
    return out


def _same(diff: dict) -> bool:
    return diff["same_edges"] and not diff["flag_diffs"] and not diff["reason_diffs"] and not diff["shape_diffs"]


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        root, spec, mu, pkl, out, kind = sys.argv[2:8]
        _child(root, spec, None if mu == "none" else float(mu), pkl, out, kind)
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the house and the 30-gon only; print, do not write")
    parser.add_argument("--reference-commit", default=REFERENCE_COMMIT, help="the revision to compare with")
    parser.add_argument("--reference", type=Path, default=None,
                        help="a git worktree of the reference commit (default /tmp/graph_speed_ref_REV, created if missing)")
    parser.add_argument("--cache", type=Path, default=None,
                        help="where the region maps and the reference graphs are kept (default /tmp/graph_speed_cache_REV)")
    parser.add_argument("--fresh-reference", action="store_true", help="re-time the reference even if cached")
    parser.add_argument("--spread", action="store_true",
                        help="run the reference a second time after another graph (clarabel's run-to-run spread)")
    parser.add_argument("--repeats", type=int, default=1,
                        help="time each side this many times, alternating (the least CPU time is kept)")
    parser.add_argument("--components", action="store_true",
                        help="also time and compare, both sides, the mode enumerations of the house, pseudotriangle and "
                             "L-bracket graphs at mu 0.3 (and every clarabel solve they make, bit for bit), "
                             "friction_held_many on a grid and margin_batch")
    parser.add_argument("--isolate", type=Path, default=None, metavar="DIR",
                        help="time 'after' in a worktree DIR of the reference commit with this tree's files of the change "
                             "copied in (the change alone, without other uncommitted edits of this tree)")
    args = parser.parse_args()
    rev = args.reference_commit
    args.reference = args.reference or Path(f"/tmp/graph_speed_ref_{rev}")
    args.cache = args.cache or Path(f"/tmp/graph_speed_cache_{rev}")
    for tree in (args.reference, args.isolate):
        if tree is not None and not (tree / "palmopt").is_dir():
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", str(tree), rev, "--detach"], check=True)
    after_root = ROOT
    if args.isolate is not None:
        for name in OWN:
            target = args.isolate / name
            if target.is_symlink():
                target.unlink()
            shutil.copyfile(ROOT / name, target)
        after_root = args.isolate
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
            before_s, after_s = [], []
            for rep in range(max(1, args.repeats)):
                if rep or args.fresh_reference or not ref_out.exists():
                    before = _run_child(args.reference, spec, mu, pkl, ref_out)
                else:
                    before = json.loads(ref_out.read_text())
                before_s.append(before["cpu_s"])
                after = _run_child(after_root, spec, mu, pkl, args.cache / f"{stem}.mu{mu:g}.after.json")
                after_s.append(after["cpu_s"])
            diff = compare(before["edges"], after["edges"])
            spread = None
            if args.spread:
                warm = _run_child(args.reference, spec, mu, pkl, args.cache / f"{stem}.mu{mu:g}.warm.json", "warm")
                spread = compare(before["edges"], warm["edges"])
            rows.append({"part": before["name"] + (" (built-in)" if spec == "default" else ""), "spec": spec, "mu": mu,
                         "edges": len(after["edges"]), "usable": sum(e["usable"] for e in after["edges"].values()),
                         "before_s": min(before_s), "after_s": min(after_s), "same": _same(diff), "spread": spread, **diff})
            r = rows[-1]
            print(f"{r['part']:>22} mu={mu:g}: {r['before_s']:7.2f} -> {r['after_s']:6.2f} CPU s, {r['edges']} edges "
                  f"({r['usable']} usable), identical labels: {r['same']}, max rel diff {r['max_rel']:.2g}, "
                  f"release points moved <= {r['max_release_deg']:.2g} deg"
                  + (f"; reference spread: labels {'same' if _same(spread) else 'DIFFER'}, max rel {spread['max_rel']:.2g}"
                     if spread else ""), flush=True)
            for key in diff["flag_diffs"] + diff["shape_diffs"]:
                print("   differs:", key, flush=True)
            for key, rb, ra in diff["reason_diffs"]:
                print(f"   reason differs: {key}\n     before: {rb}\n     after:  {ra}", flush=True)
    components = []
    if args.components:
        for spec in COMPONENT_PARTS:  # the region maps the recorded graphs are built on (the reference's)
            pkl = args.cache / f"{Path(spec).stem}.regions.pkl"
            if not pkl.exists():
                _run_child(args.reference, spec, None, pkl, args.cache / f"{Path(spec).stem}.regions.json")
        for rep in range(max(1, args.repeats)):
            for side, root in (("before", args.reference), ("after", after_root)):
                info = _run_child(root, "default", 0.0, args.cache, args.cache / f"components.{side}.json", "components")
                components.append((side, info))
                print(f"components {side}: enumerate_modes {info['modes_s']:.2f} s ({info['modes']} formations, {info['modes_digest']}), "
                      f"{info['lps']} mode LPs {info['lps_digest']}, {info['solves']} clarabel solves {info['solves_digest']}; friction_held_many {info['held_s']:.2f} s ({info['held']} held "
                      f"at {info['held_configs']} configurations, {info['held_digest']}); margin_batch {info['margin_ms']:.1f} ms "
                      f"({info['margin_digest']})", flush=True)
    if args.quick:
        return
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from pipeline import append_section, machine
    command = "python benchmarks/graph_speed.py" + "".join(" " + a for a in sys.argv[1:])
    lines = [f"## Run at {_run_child(after_root, 'default', None, Path(), args.cache / 'revision.json', 'revision')['revision']} against {rev}", "",
             f"Generated by `{command}`, 'after' at {_run_child(after_root, 'default', None, Path(), args.cache / 'revision.json', 'revision')['revision']}: `transition_graph(part, Device(), mu, region_map, "
             f"calibration_deg={CALIBRATION_DEG:g})`, CPU seconds (`time.process_time`) of one subprocess each"
             + (f", the least of {args.repeats} runs per side, alternating" if args.repeats > 1 else "")
             + f", before (commit {rev}, a git worktree) and after (this tree's code), on the same pickled region map "
             "(computed by the reference code). "
             + (f"'After' is commit {rev} with this tree's {', '.join(f'`{n}`' for n in OWN)} copied in (`--isolate`), "
                "so other uncommitted work in the tree does not enter the comparison. " if args.isolate is not None else "")
             + "*Identical* means the same edges, the same usable flags, the same reasons "
             "and the same certificate fields; the certificate numbers' largest relative difference (against at least "
             f"{ABSOLUTE_FLOOR:g}, below which a number is zero to rounding) is given apart from the "
             "release points (release_span_deg, the end of a bisection), whose largest difference is in degrees."
             + (" *Spread*: the reference's own graph built a second time after the part's graph at the other mu_max "
                "(another clarabel history), against its first: the run-to-run spread a difference is measured against."
                if args.spread else ""), "",
             "### Machine", ""]
    lines += [f"- {k}: {v}" for k, v in machine().items()]
    lines += ["- shared by several sessions: the load varies during the run; CPU time is less sensitive to it than wall time", "",
              "### Results", "",
              "| part | mu_max | edges | usable | before CPU s | after CPU s | speed-up | identical | max rel. diff of certificate numbers | release points moved (deg) |"
              + (" spread: labels, max rel. diff |" if args.spread else ""),
              "|---|---|---|---|---|---|---|---|---|---|" + ("---|" if args.spread else "")]
    for r in rows:
        sp = r["spread"]
        lines.append(f"| {r['part']} | {r['mu']:g} | {r['edges']} | {r['usable']} | {r['before_s']:.2f} | {r['after_s']:.2f} | "
                     f"{r['before_s'] / max(r['after_s'], 1e-9):.1f}x | {'yes' if r['same'] else 'NO'} | {r['max_rel']:.1e} | "
                     f"{r['max_release_deg']:.1e} |"
                     + (f" {'same' if _same(sp) else 'DIFFER'}, {sp['max_rel']:.1e} |" if sp else ""))
    total_before, total_after = sum(r["before_s"] for r in rows), sum(r["after_s"] for r in rows)
    lines += ["", f"All graphs: {total_before:.1f} -> {total_after:.1f} CPU s ({total_before / max(total_after, 1e-9):.2f}x); "
              f"identical labels in {sum(r['same'] for r in rows)} of {len(rows)}.", ""]
    worst = max(rows, key=lambda r: r["max_rel"])
    lines += [f"Largest certificate difference: {worst['max_rel']:.2e} ({worst['part']}, mu {worst['mu']:g}: "
              f"{worst['max_rel_at'] or 'none'}).", ""]
    if worst["max_rel_edge"] and "farkas_wrench" in worst["max_rel_path"]:
        # the same must-move program at the same end point, solved by the reference code in a fresh process
        stem = Path(worst["spec"]).stem
        cert = json.loads((args.cache / f"{stem}.mu{worst['mu']:g}.before.json").read_text())["edges"][worst["max_rel_edge"]]["certificate"]
        after_cert = json.loads((args.cache / f"{stem}.mu{worst['mu']:g}.after.json").read_text())["edges"][worst["max_rel_edge"]]["certificate"]
        label = worst["max_rel_edge"].split(" -> ")[0]
        end = ",".join(repr(v) for v in cert["end_deg"])
        fresh = _run_child(args.reference, worst["spec"], worst["mu"], args.cache / f"{stem}.regions.pkl",
                           args.cache / "farkas.json", f"farkas:{label}@{end}")["wrench"]
        lines += [f"That is a Farkas wrench, a ray of the dual of an infeasible LP, which need not be unique: the "
                  f"reference code itself, solving the same program at the same end point {tuple(cert['end_deg'])} (identical "
                  f"on both sides: {cert['end_deg'] == after_cert['end_deg']}) in a fresh process, returns "
                  f"{[round(v, 9) for v in fresh]}, against {[round(v, 9) for v in cert['must_move']['farkas_wrench']]} inside its "
                  f"graph run and {[round(v, 9) for v in after_cert['must_move']['farkas_wrench']]} inside the new one.", ""]
    by_name = {(r["spec"], r["mu"]): r for r in rows}
    targets = [(spec, mu, limit) for spec, limit in TARGET_S.items() for mu in MUS if (spec, mu) in by_name]
    if targets:
        lines += ["### Targets", "", "The graph's CPU time after the change (issue 4: states, regions, graph and plan of a "
                  "30-vertex part within 10 s; this change's share, the graph, about 3 s):", ""]
        for spec, mu, limit in targets:
            took = by_name[(spec, mu)]["after_s"]
            lines.append(f"- {by_name[(spec, mu)]['part']} at mu_max {mu:g} <= {limit:g} s: "
                         f"{'met' if took <= limit else 'NOT met'} ({took:.2f} s)")
        lines.append("")
    if components:
        best = {side: {k: min(i[k] for sd, i in components if sd == side) for k in ("modes_s", "held_s", "margin_ms")}
                for side in ("before", "after")}
        info = {side: next(i for sd, i in components if sd == side) for side in ("before", "after")}
        same = {k: all(i[k] == info["before"][k] for _, i in components) for k in ("modes_digest", "lps_digest", "held_digest",
                                                                                     "margin_digest", "solves_digest")}
        lines += ["### Components", "",
                  "CPU of the pieces of the change on their own, before -> after (the least of the runs), and whether every answer "
                  "is the same (sha256 digests of the answers, both sides):", "",
                  "| what | before | after | identical |", "|---|---|---|---|",
                  f"| formulations.enumerate_modes on the {info['after']['modes']} formations the house, pseudotriangle and "
                  f"L-bracket graphs enumerate at mu_max 0.3 (possible, doubtful, outcome) | {best['before']['modes_s']:.2f} s | "
                  f"{best['after']['modes_s']:.2f} s | {'yes' if same['modes_digest'] else 'NO'} |",
                  f"| their {info['after']['lps']:,} mode LPs (every mode, mu 0, 0.3, [0, 0.3], [0.075, 0.15]), byte for byte | | | "
                  f"{'yes' if same['lps_digest'] else 'NO'} |",
                  f"| their {info['after']['solves']:,} clarabel solves: each solver's data when it solves (A, q, b, cones) and its "
                  f"answer (x, z, status, iterations, objective), bit for bit | | | {'yes' if same['solves_digest'] else 'NO'} |",
                  f"| palmopt.friction_held.friction_held_many at {info['after']['held_configs']:,} configurations x parts x mu "
                  f"({info['after']['held']:,} held configurations) | {best['before']['held_s']:.2f} s | {best['after']['held_s']:.2f} s | "
                  f"{'yes' if same['held_digest'] else 'NO'} |",
                  f"| formulations.closed_form.margin_batch, 4,000 flush formations of the house (margins and wrenches) | "
                  f"{best['before']['margin_ms']:.1f} ms | {best['after']['margin_ms']:.1f} ms | {'yes' if same['margin_digest'] else 'NO'} |",
                  ""]
    diffs = [r for r in rows if not r["same"]]
    if diffs:
        lines += ["### Differences", ""]
        for r in diffs:
            for key in r["flag_diffs"] + r["shape_diffs"]:
                lines.append(f"- {r['part']} mu {r['mu']:g}: {key}")
            for key, rb, ra in r["reason_diffs"]:
                lines.append(f"- {r['part']} mu {r['mu']:g}: {key}: before `{rb}`, after `{ra}`")
        lines.append("")
    append_section(RESULTS / "graph_speed.md", "# Transition graph speed (every transition labelled by clarabel)\n\n", lines)
    print("appended to", RESULTS / "graph_speed.md")


if __name__ == "__main__":
    main()
