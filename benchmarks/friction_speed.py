"""The planner's friction checks against an earlier revision: CPU per phase and identity of every verdict.

Each case (part, mu_max, unknown or known start) runs ``palmopt.plan(..., workers=1)`` once with this
tree's palmopt and once with the reference's (a worktree of an earlier commit), each in a new Python
process, the region map and transition graph built first and not timed (as benchmarks/pipeline.py
hands them to plan). Every carry's verdict (final label, crossings, calibration margin, reason, as the
search holds it at the end; a blacklisted carry's reason) that both revisions checked in full, every
``friction_held`` answer at a configuration both asked about, and the plan (sha256 of its file, or
the no-plan message's verdict, the message without its list of refused moves' causes) are compared;
the times are CPU seconds (time.process_time) inside plan and inside the phases (inclusive, they
nest). Since the friction checks are made only for the moves the search may keep (e782ac7) and the
start configurations' held configurations are only labelled (friction_held.held_labels), found in full
where a candidate plan starts, a revision after those checks fewer carries and asks friction_held at
fewer configurations than one before: the columns say how many both did. The labels of the held
configurations (held_labels', or those of friction_held's answers) are compared at every
configuration both labelled.

    git worktree add /tmp/ref <rev> --detach
    python benchmarks/friction_speed.py --reference /tmp/ref [--tree /tmp/new] [--parts house kite] [--mu 0.3 0.5]

``--tree`` measures another checkout instead of this one (e.g. the reference plus only the files of
the change, when the shared working tree holds others' unfinished edits).

A known start is the first state (by label) at the first of KNOWN_START_DEG where every state lies
calibration x sqrt 2 inside its region (as plan() requires of a start), its goal the last. Results
are appended to benchmarks/results/friction_speed.md.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results" / "friction_speed.md"
PARTS = ["house", "kite", "pseudotriangle", "l-bracket", "hexagon"]
KNOWN_START_DEG = [(45.0, 50.0), (50.0, 45.0), (40.0, 55.0), (55.0, 40.0), (45.0, 45.0), (40.0, 40.0), (50.0, 50.0)]
#: planner functions timed (those present in the revision run; inclusive CPU s)
PHASES = ["quick_reject", "quick_rejects", "_friction_held_at", "friction_held", "friction_held_many", "held_labels",
          "held_outcomes", "certify_transition"]


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=Path, help="a worktree of the earlier revision")
    parser.add_argument("--tree", type=Path, default=ROOT, help="the checkout measured (default: this one)")
    parser.add_argument("--parts", nargs="+", default=PARTS)
    parser.add_argument("--mu", nargs="+", type=float, default=[0.3, 0.5])
    parser.add_argument("--child", nargs=3, metavar=("CODE", "CASE", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(*args.child)
        return
    if args.reference is None:
        parser.error("--reference is required")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    sys.path.insert(0, str(ROOT))
    from pipeline import append_section, machine

    rows = []
    for name in args.parts:
        for mu in args.mu:
            for known in (False, True):
                case = {"part": name, "mu": mu, "known": known}
                ref, new = _run(args.reference, case), _run(args.tree, case)
                rows.append((case, ref, new, _compare(ref, new)))
                print(_row(*rows[-1]), flush=True)
    same = sum(1 for *_, c in rows if c["identical"])
    carries, held = sum(c["carries"] for *_, c in rows), sum(c["held"] for *_, c in rows)
    cpu = [sum(r[k]["cpu"] for r in rows) for k in (1, 2)]
    lines = [f"## {time.strftime('%Y-%m-%d %H:%M')}: {_revision(args.tree)} against {_revision(args.reference)}", "",
             f"`python benchmarks/friction_speed.py {' '.join(sys.argv[1:])}`; machine: "
             + "; ".join(f"{k} {v}" for k, v in machine().items()) + ".", "",
             "CPU s, reference -> this tree (plan() with workers=1; phases inclusive; friction_held with held_labels). "
             "Identity: every carry's verdict (final, crossings, margin, reason) both checked in full, every friction_held "
             "answer at a configuration both asked about (and the held configurations' labels where both labelled them), "
             "and the plan (or the no-plan message's verdict).", "",
             "| part | mu_max | start | plan CPU s | quick_reject(s) | friction_held | carries identical (of those both checked; "
             "checked: reference / this) | friction_held identical (both asked; labels both labelled) | same outcome |",
             "|---|---|---|---|---|---|---|---|---|"]
    lines += [_row(*r) for r in rows]
    lines += ["", f"{same} of {len(rows)} cases identical in every verdict, friction_held answer and plan both have "
                  f"({sum(c['same_carries'] for *_, c in rows):,} of {carries:,} carry verdicts, "
                  f"{sum(c['same_held'] for *_, c in rows):,} of {held:,} friction_held answers); "
                  f"plan CPU over all cases {cpu[0]:.1f} -> {cpu[1]:.1f} s."]
    append_section(RESULTS, "# The planner's friction checks: speed and identity\n\nAppended by "
                            "`benchmarks/friction_speed.py`, one table per run.\n\n", lines)


def _revision(tree: Path) -> str:
    """The commit checked out at ``tree``, with '+changes' when its palmopt/ or formulations/ differ from it."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(tree), *args], capture_output=True, text=True).stdout.strip()

    return git("rev-parse", "--short", "HEAD") + ("+changes" if git("status", "--porcelain", "--", "palmopt", "formulations") else "")


def _run(code: Path, case: dict) -> dict:
    """One case with the palmopt of ``code``, in a new process; its record (see :func:`_child`)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "record.pickle"
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", str(code), json.dumps(case), str(out)],
                       check=True, cwd=tmp, env={"PYTHONPATH": str(code), "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1",
                                                 "OPENBLAS_NUM_THREADS": "1"})
        with open(out, "rb") as f:
            return pickle.load(f)


def _compare(ref: dict, new: dict) -> dict:
    """The verdicts and friction_held answers both runs have (by carry, by configuration), how many agree."""
    both = ref["verdicts"].keys() & new["verdicts"].keys()
    same_carries = sum(ref["verdicts"][k] == new["verdicts"][k] for k in both)
    asked = ref["held"].keys() & new["held"].keys()
    same_held = sum(ref["held"][k] == new["held"][k] for k in asked)
    labels = [{k: tuple(h[0] for h in answer) for k, answer in r["held"].items()} | r.get("labels", {}) for r in (ref, new)]
    labelled = labels[0].keys() & labels[1].keys()
    same_labels = sum(labels[0][k] == labels[1][k] for k in labelled)
    same_plan = ref["outcome"] == new["outcome"]
    return {"carries": len(both), "same_carries": same_carries, "held": len(asked), "same_held": same_held, "same_plan": same_plan,
            "checked": (len(ref["verdicts"]), len(new["verdicts"])), "labelled": len(labelled), "same_labels": same_labels,
            "identical": same_carries == len(both) and same_held == len(asked) and same_labels == len(labelled) and same_plan}


def _row(case: dict, ref: dict, new: dict, c: dict) -> str:
    def phase(record: dict, *names: str) -> float:
        return sum(record["phases"].get(n, 0.0) for n in names)

    held = ("friction_held", "friction_held_many", "held_labels")
    request = new["request"]
    start = (f"{request['start']} at {request['start_deg']} -> {request['goal']}" if case["known"] else "unknown")
    return (f"| {case['part']} | {case['mu']:g} | {start} | {ref['cpu']:.2f} -> {new['cpu']:.2f} | "
            f"{phase(ref, 'quick_reject', 'quick_rejects'):.2f} -> {phase(new, 'quick_reject', 'quick_rejects'):.2f} | "
            f"{phase(ref, *held):.2f} -> {phase(new, *held):.2f} | "
            f"{c['same_carries']:,} of {c['carries']:,} ({c['checked'][0]:,} / {c['checked'][1]:,}) | {c['same_held']:,} of {c['held']:,}; "
            f"labels {c['same_labels']:,} of {c['labelled']:,} | "
            f"{'yes' if c['same_plan'] else 'NO'}: {new['outcome'].split()[0]} |")


def _child(code: str, case_text: str, out: str) -> None:
    """Run one case with the palmopt under ``code`` and pickle its record: CPU of plan and of the
    phases, the verdicts of the carries checked in full (by carry), the friction_held answers (by
    configuration), the outcome."""
    sys.path.insert(0, code)
    import palmopt
    from palmopt import Device, friction_held as held_module, planner
    from palmopt.graph import transition_graph
    from palmopt.regions import regions
    from palmopt.states import stable_states

    assert Path(palmopt.__file__).resolve().is_relative_to(Path(code).resolve()), palmopt.__file__
    case = json.loads(case_text)
    part = palmopt.load_part(ROOT / "examples" / "parts" / f"{case['part']}.json")
    device = Device()
    region_map = regions(part, device, workers=1)
    graph = transition_graph(part, device, case["mu"], region_map, calibration_deg=planner.DEFAULT_CALIBRATION_DEG, workers=1)
    kwargs: dict = {"mu_max": case["mu"], "region_map": region_map, "graph": graph, "workers": 1}
    if case["known"]:
        q = next((q for q in KNOWN_START_DEG if all(
            s.label in region_map and region_map[s.label].depth(*q) >= planner.DEFAULT_CALIBRATION_DEG * 2 ** 0.5
            for s in stable_states(part, device, device.configuration(*q)))), KNOWN_START_DEG[0])
        labels = sorted(s.label for s in stable_states(part, device, device.configuration(*q)))
        kwargs.update(start=labels[0], goal=labels[-1], start_deg=q)
    case["request"] = {k: v for k, v in kwargs.items() if k in ("start", "goal", "start_deg")}
    phases: dict[str, float] = {}
    for name in PHASES:
        if hasattr(planner, name):
            setattr(planner, name, _timed(getattr(planner, name), name, phases))
    held: dict = {}
    searches: list = []
    init = planner._Search.__init__

    def kept(self, *args, **kw):  # the searches made, to read their verdicts at the end
        init(self, *args, **kw)
        searches.append(self)

    def keep(config, mu_max, found) -> None:
        held[(config.phi_left, config.phi_right, mu_max)] = tuple(
            (h.label, h.kind, h.theta_deg, h.theta_range_deg, tuple(h.com.tolist()), h.potential) for h in found)

    def recording(f):
        def recorded(part, device, config, mu_max):
            found = f(part, device, config, mu_max)
            keep(config, mu_max, found)
            return found
        return recorded

    def recording_many(f):  # friction_held at many configurations at once (recorded one by one)
        def recorded(part, device, configs, mu_max, *rest):
            found = f(part, device, configs, mu_max, *rest)
            for config, answer in zip(configs, found):
                keep(config, mu_max, answer)
            return found
        return recorded

    labelled: dict = {}

    def recording_labels(f):  # the held configurations' labels alone, where they are sure (after 315c2ca)
        def recorded(part, device, configs, mu_max, *rest):
            found = f(part, device, configs, mu_max, *rest)
            labelled.update(((config.phi_left, config.phi_right, mu_max), labels) for config, labels in zip(configs, found)
                            if labels is not None)
            return found
        return recorded

    if hasattr(planner, "held_labels"):
        planner.held_labels = recording_labels(planner.held_labels)
    planner._Search.__init__ = kept
    # the planner's calls, and held_beside's (through friction_held's module): each answer once
    for module in (planner, held_module):
        if hasattr(module, "friction_held"):
            module.friction_held = recording(module.friction_held)
    if hasattr(planner, "friction_held_many"):
        planner.friction_held_many = recording_many(planner.friction_held_many)
    cpu = time.process_time()
    try:
        p = palmopt.plan(part, **kwargs)
        outcome = "plan " + hashlib.sha256(p.to_json().encode()).hexdigest()[:12]
    except palmopt.PalmoptError as exc:
        verdict = str(exc).split("; moves ")[0]
        outcome = f"{type(exc).__name__} " + hashlib.sha256(verdict.encode()).hexdigest()[:12]
    cpu = time.process_time() - cpu
    verdicts: dict = {}
    for search in searches:  # the carries checked in full: all but those whose friction checks were never made
        unchecked = getattr(search, "unchecked", set())
        for key, r in search.cache.items():
            if key not in unchecked:
                verdicts[key] = (r[0], tuple((c.from_label, c.to_label, c.piece.kind, tuple(c.at)) for c in r[1]), r[2], r[3])
        for key, reason in search.uncertified.items():
            verdicts[key] = ("refused", reason)
    with open(out, "wb") as f:
        pickle.dump({"cpu": cpu, "phases": phases, "verdicts": verdicts, "held": held, "labels": labelled, "outcome": outcome,
                     "request": case["request"]}, f)


def _timed(f, name: str, totals: dict[str, float]):
    def timed(*args, **kwargs):
        t = time.process_time()
        try:
            return f(*args, **kwargs)
        finally:
            totals[name] = totals.get(name, 0.0) + time.process_time() - t
    return timed


if __name__ == "__main__":
    main()
