"""Does the impact-aware energy margin predict the simulator's overshoots?

For every crossing of benchmarks/results/mech_vs_sim.csv (the re-enacted certified transitions of
benchmarks/mech_vs_sim.py, judged by the pymunk simulator; that script is slow and is not rerun
here), the frictionless descent of the old state from the crossing is followed with Moreau's
inelastic impacts at every breakpoint (palmopt.impact) and the kinetic energy left after the
landing impact is compared with the barrier beyond the landing state:

    impact_energy_margin_j = barrier - kinetic energy after the landing impact

(``climb`` also counts the impacts on the way up to the barrier). The release is taken where the
planner's certificate takes it, one millionth of a degree past the frictionless crossing on the
certified motion, and also at the point where the simulated part really departed (``departed_deg``
in the CSV). Each margin is tabulated against the simulator's ``overshoot`` column, over the
crossings that came to rest unflagged from a persisted start (as mech_vs_sim.md's "Does the energy
margin predict overshoot?" table).

With ``--plans`` it also plans the house, kite, L-bracket, pseudotriangle and 20-gon without
friction from an unknown start, with palmopt.certify.ENFORCE_OVERSHOOT false (which transitions are
flagged) and true (does a plan survive); without it the plans section of the previous report is kept.

Writes benchmarks/results/overshoot_model.md.

    python benchmarks/overshoot_model.py [--csv benchmarks/results/mech_vs_sim.csv] [--plans]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import clarabel  # noqa: E402

from palmopt import Device, load_part  # noqa: E402
from palmopt.certify import OVERSHOOT_MARGIN_FRACTION  # noqa: E402
from palmopt.errors import PalmoptError  # noqa: E402
from palmopt import impact as impact_module  # noqa: E402
from palmopt.impact import impact_descent, release_point  # noqa: E402
from palmopt.potential import GRAVITY  # noqa: E402
from formulations.memo import MISSING  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
#: (seconds, impacts) of every uncached impact descent computed by :func:`evaluate`.
TIMINGS: list[tuple[float, int]] = []
#: Normalised-margin bins (margin / (m g d)) of the tables.
BINS = (-math.inf, -0.1, -0.05, -0.02, -0.01, 0.0, 0.01, 0.02, 0.05, 0.1, math.inf)


def _read_rows(path: Path) -> list[dict[str, Any]]:
    from mech_vs_sim import read_csv  # benchmarks/mech_vs_sim.py (imports the simulator; no run)

    return read_csv(path)


def _past(q: np.ndarray, end: np.ndarray) -> np.ndarray:
    """A point one millionth of a degree past ``q`` towards ``end`` (as palmopt.certify)."""
    d = end - q
    n = float(np.hypot(*d))
    return q + 1e-6 * d / n if n > 1e-12 else q


def evaluate(rows: list[dict[str, Any]], parts_dir: Path) -> list[dict[str, Any]]:
    """One result per CSV row: the impact descent at the crossing and at the departure point."""
    device = Device()
    parts: dict[str, Any] = {}
    out = []
    impact_module._CACHE.clear()
    for r in rows:
        part = parts.get(r["part"])
        if part is None:
            part = parts[r["part"]] = load_part(str(parts_dir / f"{r['part']}.json"))
        scale = part.mass * GRAVITY * part.diameter
        x, e = np.asarray(r["crossing_deg"], dtype=float), np.asarray(r["end_deg"], dtype=float)
        res: dict[str, Any] = {"row": r, "scale": scale, "judged": bool(r["start_persisted"]) and not r.get("flags")
                               and r["outcome"] != "start state did not persist"}
        for where in ("crossing", "departure"):
            d = None
            try:
                if where == "crossing":  # as the certificate: just past where the state really vanishes
                    q = release_point(part, device, r["from"], (float(x[0]), float(x[1])), (float(e[0]), float(e[1])))
                elif r.get("departed_deg"):
                    q = _past(np.asarray(r["departed_deg"], dtype=float), e)
                else:
                    q = None
                if q is not None:
                    config = device.configuration(float(q[0]), float(q[1]))
                    fresh = impact_module._CACHE.get((impact_module._part_key(part), device.palm_length, config.phi_left,
                                                      config.phi_right, r["from"]), refresh=False) is MISSING
                    t0 = time.perf_counter()
                    d = impact_descent(part, device, config, r["from"])
                    if fresh and d is not None:
                        TIMINGS.append((time.perf_counter() - t0, len(d.events)))
            except PalmoptError as exc:
                res[f"{where}_error"] = str(exc)
            res[where] = d
        out.append(res)
    return out


def _margin(res: dict[str, Any], where: str, kind: str) -> float | None:
    d = res.get(where)
    if d is None:
        return None
    value = d.impact_energy_margin_j if kind == "impact" else d.climb_energy_margin_j
    return value if math.isfinite(value) else None


def rule(results: list[dict[str, Any]], values: list[float | None]) -> dict[str, Any]:
    """Largest overshooting margin, smallest non-overshooting one, false negatives (overshoots with
    a margin >= 0) and false alarms (non-overshooting crossings with a margin < 0)."""
    pairs = [(v, bool(r["row"]["overshoot"])) for r, v in zip(results, values) if v is not None]
    over = [v for v, o in pairs if o]
    rest = [v for v, o in pairs if not o]
    return {"crossings": len(pairs), "overshoots": len(over),
            "max_overshoot": max(over) if over else None, "min_other": min(rest) if rest else None,
            "false_negatives": sum(v >= 0 for v in over), "false_alarms": sum(v < 0 for v in rest),
            "others_below_max_overshoot": sum(v <= max(over) for v in rest) if over else 0}


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.{digits}g}" if abs(v) < 1e-3 and v != 0 else f"{v:.{digits}f}"
    return str(v)


def _version(cmd: list[str]) -> str:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "?"


PLANS_BEGIN, PLANS_END = "<!-- plans: begin -->", "<!-- plans: end -->"
#: The parts whose frictionless unknown-start plans are measured with ``--plans``.
PLAN_PARTS = ("house", "kite", "l-bracket", "pseudotriangle", "20-gon")


def measure_plans(parts_dir: Path, names: tuple[str, ...] = PLAN_PARTS) -> str:
    """``palmopt.plan(part, mu_max=0.0)`` for each part, one at a time, with
    ``palmopt.certify.ENFORCE_OVERSHOOT`` false (which transitions are flagged) and true (does a
    plan survive); the report section, between markers so that a run without ``--plans`` keeps it."""
    import palmopt
    from palmopt import certify

    lines = [PLANS_BEGIN, "## Plans with the overshoot rule enforced", "",
             f"`palmopt.plan(part, mu_max=0.0)` from an unknown start, default device and calibration, measured by "
             f"`python benchmarks/overshoot_model.py --plans` (one plan at a time; load average before "
             f"{', '.join(f'{v:.2f}' for v in os.getloadavg())}). *Flagged*: transitions of the plan found with "
             "`ENFORCE_OVERSHOOT = False` whose certificate has `overshoot_risk` (impact margin in m g d). *Enforced*: the "
             "plan found with `ENFORCE_OVERSHOOT = True` (flagged transitions refused).", "",
             "| part | plan (ENFORCE_OVERSHOOT False) | s | transitions | flagged (from -> to: impact margin / m g d) | "
             "least impact margin / m g d | plan with ENFORCE_OVERSHOOT True | s |", "|---|---|---|---|---|---|---|---|"]
    saved = certify.ENFORCE_OVERSHOOT
    try:
        for name in names:
            part = palmopt.load_part(str(parts_dir / f"{name}.json"))
            scale = part.mass * GRAVITY * part.diameter
            cells = [name]
            for enforce in (False, True):
                certify.ENFORCE_OVERSHOOT = enforce
                t0 = time.perf_counter()
                try:
                    p = palmopt.plan(part, mu_max=0.0)
                    what = f"{p.start_deg} -> {' -> '.join(str(tuple(s.waypoint_deg)) for s in p.steps)}, goal {p.goal}"
                    records = [r for s in p.steps for r in s.transitions if r.kind == "transition"]
                except PalmoptError as exc:
                    p, what, records = None, f"none: {str(exc)[:300]}", []
                seconds = time.perf_counter() - t0
                if not enforce:
                    margins = [r.certificate.get("impact_energy_margin_j") for r in records]
                    flagged = [f"{r.from_label} -> {r.to_label}: {_fmt(r.certificate['impact_energy_margin_j'] / scale)}"
                               if r.certificate.get("impact_energy_margin_j") is not None else f"{r.from_label} -> {r.to_label}: -"
                               for r in records if r.certificate.get("overshoot_risk")]
                    known = [m / scale for m in margins if m is not None]
                    cells += [what, f"{seconds:.0f}", str(len(records)), "; ".join(flagged) or "none",
                              _fmt(min(known)) if known else "-"]
                else:
                    cells += [what, f"{seconds:.0f}"]
                print(f"{name} enforce={enforce}: {what} ({seconds:.0f} s)", flush=True)
            lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    finally:
        certify.ENFORCE_OVERSHOOT = saved
    lines.append(PLANS_END)
    return "\n".join(lines)


def previous_plans(path: Path) -> str:
    """The plans section of an earlier report at ``path`` (kept by runs without ``--plans``)."""
    if path.exists():
        text = path.read_text()
        if PLANS_BEGIN in text and PLANS_END in text:
            return text[text.index(PLANS_BEGIN): text.index(PLANS_END) + len(PLANS_END)]
    return f"{PLANS_BEGIN}\n## Plans with the overshoot rule enforced\n\nNot measured yet (`--plans`).\n{PLANS_END}"


def report(results: list[dict[str, Any]], seconds: float, csv_path: Path, plans_section: str) -> str:
    judged = [r for r in results if r["judged"]]
    lines = ["# Does the impact-aware energy margin predict overshoot?", "",
             f"Generated by `python benchmarks/overshoot_model.py` in {seconds:.1f} s on {platform.processor() or platform.machine()} "
             f"(AMD EPYC, 2 cores shared with other sessions; load average at the end "
             f"{', '.join(f'{v:.2f}' for v in os.getloadavg())}), Python {platform.python_version()}, numpy {np.__version__}, "
             f"clarabel {clarabel.__version__}, palmopt at {_version(['git', 'rev-parse', '--short', 'HEAD'])}"
             " (working tree at run time).", "",
             f"Input: {csv_path.relative_to(ROOT)} ({len(results)} crossings re-enacted in the pymunk simulator by "
             "benchmarks/mech_vs_sim.py, not rerun). Judged: the crossings that came to rest unflagged from a persisted "
             f"start: {len(judged)}, of which {sum(bool(r['row']['overshoot']) for r in judged)} overshoot.", "",
             "Margins (J), release one millionth of a degree past the frictionless crossing (the certificate's: "
             "`palmopt.impact.release_point`, where the old state's minimum really vanishes) or past the point where the "
             "simulated part departed:", "",
             "- *old*: the certificate's `energy_margin_j` (barrier - energy released; no dissipation), from the CSV;",
             "- *impact*: `impact_energy_margin_j` = barrier - kinetic energy after the landing impact, every breakpoint "
             "on the way down an inelastic frictionless impact (palmopt.impact);",
             "- *climb*: the same counting the impacts on the climb to the barrier too (least landing energy that gets "
             "over it - kinetic energy after the landing impact).", "",
             "False negatives: overshoots whose margin is >= 0 (the model says the part stops). False alarms: crossings "
             "that did not overshoot with a margin < 0.", ""]
    lines += ["## The margins against the simulator", "",
              "| mu | margin | release | crossings | overshoots | false negatives | false alarms | largest overshooting | "
              "smallest not overshooting | not overshooting at or below it |", "|---|---|---|---|---|---|---|---|---|---|"]
    for band, keep in (("0", lambda r: r["row"]["mu"] == 0), ("> 0", lambda r: r["row"]["mu"] > 0), ("all", lambda r: True)):
        group = [r for r in judged if keep(r)]
        old = [r["row"].get("energy_margin_j") for r in group]
        specs: list[tuple[str, str, list]] = [("old", "crossing", old)]
        for kind in ("impact", "climb"):
            for where in ("crossing", "departure"):
                specs.append((kind, where, [_margin(r, where, kind) for r in group]))
        specs.append(("impact / (m g d)", "crossing",
                      [(v / r["scale"]) if v is not None else None for r, v in zip(group, [_margin(r, "crossing", "impact") for r in group])]))
        for name, where, values in specs:
            rr = rule(group, values)
            lines.append(f"| {band} | {name} | {where} | {rr['crossings']} | {rr['overshoots']} | {rr['false_negatives']} | "
                         f"{rr['false_alarms']} | {_fmt(rr['max_overshoot'])} | {_fmt(rr['min_other'])} | "
                         f"{rr['others_below_max_overshoot']} |")
    lines += ["", "The old margin is missing for crossings whose certificate reported none (the CSV's empty cells); the "
              "impact margins exist for every crossing whose descent has a landing state.", ""]
    # bins of the normalised impact margin
    lines += ["## Overshoots / crossings by the impact margin normalised by m g diameter (release at the crossing)", "",
              "| part | mu | " + " | ".join(f"[{_fmt(a, 2)}, {_fmt(b, 2)})" for a, b in zip(BINS[:-1], BINS[1:])) + " |",
              "|---|---|" + "---|" * (len(BINS) - 1)]
    names = sorted({r["row"]["part"] for r in judged})
    for band, keep in (("0", lambda r: r["row"]["mu"] == 0), ("> 0", lambda r: r["row"]["mu"] > 0)):
        for name in names + ["all"]:
            group = [r for r in judged if keep(r) and (name == "all" or r["row"]["part"] == name)]
            cells = []
            for a, b in zip(BINS[:-1], BINS[1:]):
                inside = [r for r in group if (m := _margin(r, "crossing", "impact")) is not None and a <= m / r["scale"] < b]
                cells.append(f"{sum(bool(r['row']['overshoot']) for r in inside)}/{len(inside)}" if inside else "-")
            lines.append(f"| {name} | {band} | " + " | ".join(cells) + " |")
    # energy-driven and energy-starved overshoots
    with_d = [r for r in judged if r["crossing"] is not None and math.isfinite(r["crossing"].barrier_j)]
    driven = [r for r in with_d if r["row"]["overshoot"] and r["crossing"].released_energy_j > r["crossing"].barrier_j]
    starved = [r for r in with_d if r["row"]["overshoot"] and r["crossing"].released_energy_j <= r["crossing"].barrier_j]
    lines += ["", "## Energy-driven and energy-starved overshoots", "",
              "An overshoot is *energy-driven* when the energy the descent releases exceeds the barrier beyond the landing "
              "(without dissipation it could pass: the dynamic overshoot an energy margin is about), *energy-starved* when "
              "it does not (even with no dissipation at all it could not pass the barrier: the simulated part left its "
              "landing state for another reason, e.g. the palms moving on, the simulator's contact slop on states of "
              "tiny stability).", "",
              "| overshoots | crossings | parts | impact margin / (m g d): min | max |", "|---|---|---|---|---|"]
    for name, group in (("energy-driven", driven), ("energy-starved", starved)):
        values = [r["crossing"].impact_energy_margin_j / r["scale"] for r in group]
        lines.append(f"| {name} | {len(group)} | {', '.join(sorted({r['row']['part'] for r in group})) or '-'} | "
                     f"{_fmt(min(values)) if values else '-'} | {_fmt(max(values)) if values else '-'} |")
    # the threshold
    over = [m / r["scale"] for r in judged if r["row"]["overshoot"] and (m := _margin(r, "crossing", "impact")) is not None]
    largest = max(over) if over else None
    largest_driven = max((r["crossing"].impact_energy_margin_j / r["scale"] for r in driven), default=None)
    lines += ["", "## The threshold palmopt.certify uses", "",
              f"`overshoot_risk` when `impact_energy_margin_j < OVERSHOOT_MARGIN_FRACTION m g d`, OVERSHOOT_MARGIN_FRACTION "
              f"= {OVERSHOOT_MARGIN_FRACTION:g}. The largest normalised impact margin (release at the crossing) of an "
              f"energy-driven overshoot is {_fmt(largest_driven)}, of any overshoot {_fmt(largest)} (energy-starved). "
              "Judged crossings by threshold (release at the crossing):", "",
              "| threshold (m g d) | flagged | flagged that overshoot | not flagged that overshoot (false negatives) | "
              "of them energy-driven | not overshooting, flagged (false alarms) | not overshooting, not flagged |",
              "|---|---|---|---|---|---|---|"]
    for threshold in sorted({0.0, 0.005, OVERSHOOT_MARGIN_FRACTION, 0.02, 0.05, 0.1}):
        flagged = [r for r in with_d if r["crossing"].impact_energy_margin_j < threshold * r["scale"]]
        passed = [r for r in with_d if r not in flagged]
        mark = " (used)" if threshold == OVERSHOOT_MARGIN_FRACTION else ""
        lines.append(f"| {threshold:g}{mark} | {len(flagged)} | {sum(bool(r['row']['overshoot']) for r in flagged)} | "
                     f"{sum(bool(r['row']['overshoot']) for r in passed)} | {sum(r in driven for r in passed)} | "
                     f"{sum(not r['row']['overshoot'] for r in flagged)} | {sum(not r['row']['overshoot'] for r in passed)} |")
    lines += ["", f"For comparison, the old rule (certificate `energy_margin_j` < 0.1 m g d, crossings with one): "
              + (lambda g: f"{sum(1 for r in g if r['row']['energy_margin_j'] < 0.1 * r['scale'] and not r['row']['overshoot'])} "
                 f"of {sum(1 for r in g if not r['row']['overshoot'])} non-overshooting crossings flagged, "
                 f"{sum(1 for r in g if r['row']['energy_margin_j'] >= 0.1 * r['scale'] and r['row']['overshoot'])} overshoots missed.")(
                  [r for r in judged if r["row"].get("energy_margin_j") is not None]), ""]
    # false negatives listed
    fn = [r for r in judged if r["row"]["overshoot"] and (m := _margin(r, "crossing", "impact")) is not None and m >= 0]
    lines += ["## Overshoots with a non-negative impact margin (false negatives at threshold 0)", ""]
    if fn:
        lines += ["| part | source | from | to | landed | mu | crossing (deg) | released (J) | barrier (J) | impact margin (J) | "
                  "/ m g d | at departure (J) | departure - crossing (deg) | impacts (energy kept) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in fn:
            row, d = r["row"], r["crossing"]
            lines.append(f"| {row['part']} | {row['source']} | {row['from']} | {row['to']} | {row['landed']} | {row['mu']:g} | "
                         f"({row['crossing_deg'][0]:.2f}, {row['crossing_deg'][1]:.2f}) | {_fmt(d.released_energy_j)} | "
                         f"{_fmt(d.barrier_j)} | {_fmt(d.impact_energy_margin_j)} | "
                         f"{_fmt(d.impact_energy_margin_j / r['scale'])} | {_fmt(_margin(r, 'departure', 'impact'))} | "
                         f"{_fmt(row.get('crossing_error_deg'), 2)} | "
                         f"{', '.join(f'{e.kind} {e.ratio:.2f}' for e in d.events if e.kind != 'climb')} |")
    else:
        lines.append("None.")
    # agreement of the landing and the state beyond
    lines += ["", "## Landing and the state beyond the barrier", ""]
    same_landing = sum(1 for r in judged if r["crossing"] is not None and r["row"].get("landing_at_departure") == r["crossing"].landing)
    beyond_ok = [r for r in judged if r["row"]["overshoot"] and r["crossing"] is not None]
    beyond_hit = sum(1 for r in beyond_ok if r["crossing"].beyond is not None and r["row"]["landed"] is not None
                     and r["crossing"].beyond in r["row"]["landed"].split("|"))
    no_descent = sum(1 for r in judged if r["crossing"] is None)
    lift = sum(1 for r in judged if r["crossing"] is not None and r["crossing"].lift_off)
    lines += [f"- the landing of the impact model's descent is the CSV's `landing_at_departure` in {same_landing} of {len(judged)} "
              f"judged crossings ({no_descent} without a descent);",
              f"- of {len(beyond_ok)} overshoots, {beyond_hit} came to rest in the state the model names beyond the barrier "
              "(`beyond`; the others rolled on further or landed elsewhere);",
              f"- {lift} of the descents have an impact that lifts a contact the one-degree-of-freedom model keeps "
              "closed (`lift_off`): its kinetic energy is carried on in full.", ""]
    kinds = Counter(len([e for e in r["crossing"].events if e.kind != "climb"]) for r in judged if r["crossing"] is not None)
    lines += ["Impacts on the way down per descent (including the landing): "
              + ", ".join(f"{k}: {v}" for k, v in sorted(kinds.items())) + ".", ""]
    if TIMINGS:
        total, impacts = sum(t for t, _ in TIMINGS), sum(n for _, n in TIMINGS)
        median = float(np.median([t for t, _ in TIMINGS]))
        lines += ["## Cost", "",
                  f"{len(TIMINGS)} uncached descents (`palmopt.impact.impact_descent`, each impact one clarabel solve "
                  f"of formulations.impact, climb included): {impacts} impacts in {total:.2f} s, "
                  f"{1000 * total / impacts:.2f} ms per impact, median {1000 * median:.2f} ms per descent "
                  "(on the shared machine above; a repeated call is a cache hit).", ""]
    lines += [plans_section, ""]
    lines += ["## Known limitations", "",
              "- The model is frictionless and quasi-rigid: perfectly inelastic impacts (Chipmunk's elasticity 0 is the "
              "same law, solved iteratively), no flight between impacts, palms at rest (they move at 2 deg/s in the "
              "simulation). A frictionless impact dissipates least (formulations.impact), so friction can only lower the "
              "kinetic energy; but friction also moves the release point, which the margin at the departure point covers.",
              "- Where an impact would lift a contact that the one-degree-of-freedom descent keeps closed (`lift_off`), "
              "the full kinetic energy is carried on along the next piece: the real motion (a hop or slide off a palm) "
              "is not modelled.",
              "- The barrier is compared with the energy after the landing impact (the certificate's margin); the impacts "
              "on the climb (the *climb* margin) lower the energy further and are reported, not used.",
              "- Overshoot is the simulator's judgement of one slow (2 deg/s) sweep per crossing and friction level; "
              "crossings close to the threshold could go either way with other speeds.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--csv", default=str(RESULTS / "mech_vs_sim.csv"), help="mech_vs_sim.py's crossing rows")
    parser.add_argument("--parts-dir", default=str(ROOT / "examples" / "parts"))
    parser.add_argument("--out", default=str(RESULTS / "overshoot_model.md"))
    parser.add_argument("--plans", action="store_true",
                        help=f"also plan {', '.join(PLAN_PARTS)} with the overshoot rule off and on (minutes each)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    csv_path = Path(args.csv).resolve()
    results = evaluate(_read_rows(csv_path), Path(args.parts_dir))
    seconds = time.perf_counter() - t0
    plans = measure_plans(Path(args.parts_dir)) if args.plans else previous_plans(Path(args.out))
    Path(args.out).write_text(report(results, seconds, csv_path, plans))
    print(f"{len(results)} crossings in {seconds:.1f} s; wrote {args.out}")


if __name__ == "__main__":
    main()
