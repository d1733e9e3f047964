"""Speed of the physics judge: simulated time / wall time for a 6-waypoint plan.

Runs palmopt.sim.execute on the house part (palmopt/data/house.json) through six waypoints at
20 deg/s, from random drops at several friction coefficients, in one process, and writes
benchmarks/results/sim_speed.md.

    .venv/bin/python benchmarks/sim_speed.py [--runs N]
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import statistics
import subprocess
import time

import pymunk

from palmopt.device import Device
from palmopt.part_io import load_part
from palmopt.sim import DROP, execute, one_waypoint_plan

ROOT = pathlib.Path(__file__).resolve().parent.parent
WAYPOINTS = [(30, 60), (60, 30), (40, 40), (20, 60), (50, 50), (45, 45)]
SPEED_DEG_S = 20.0


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return platform.processor() or "unknown"
    lines = [line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")]
    return lines[0] if lines else "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=12)
    args = parser.parse_args()
    part = load_part(ROOT / "palmopt" / "data" / "house.json")
    device = Device()
    plan = one_waypoint_plan(part, device, (45, 45), [], WAYPOINTS[0], "", speed_deg_s=SPEED_DEG_S)
    plan["waypoints"] = [{"phi_left_deg": a, "phi_right_deg": b} for a, b in WAYPOINTS]
    del plan["steps"]  # no per-step claims: this measures speed only
    rows = []
    for k in range(args.runs):
        mu = (0.0, 0.15, 0.3)[k % 3]
        t0 = time.perf_counter()
        r = execute(part, device, plan, mu, DROP, seed=k)
        wall = time.perf_counter() - t0
        steps = round(r.sim_time_s * 1000)
        rows.append((k, mu, r.sim_time_s, wall, r.sim_time_s / wall, wall / steps * 1e6, r.final_label, r.flags))
    ratios = [row[4] for row in rows]
    per_step = [row[5] for row in rows]
    lines = [
        "# Simulator speed (benchmarks/sim_speed.py)",
        "",
        f"- machine: {cpu_model()}, 2 cores, one process; Python {platform.python_version()}, pymunk {pymunk.version}"
        f" (Chipmunk {pymunk.chipmunk_version})",
        f"- plan: house part, start (45, 45) by random drop, waypoints {WAYPOINTS}, {SPEED_DEG_S:g} deg/s,"
        " dt = 1 ms, settling until rest at every waypoint",
        f"- runs: {args.runs}; simulated / wall time: median {statistics.median(ratios):.0f}x,"
        f" min {min(ratios):.0f}x, max {max(ratios):.0f}x; wall time per step: median {statistics.median(per_step):.1f} us",
        "",
        "| run | mu | simulated s | wall s | sim/wall | us/step | final | flags |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    lines += [f"| {k} | {mu:g} | {sim:.2f} | {wall:.3f} | {ratio:.0f}x | {us:.1f} | {label} | {' '.join(flags) or '-'} |"
              for k, mu, sim, wall, ratio, us, label, flags in rows]
    out = ROOT / "benchmarks" / "results" / "sim_speed.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:5]))


if __name__ == "__main__":
    main()
