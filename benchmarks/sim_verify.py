"""The full Monte Carlo of the physics judge on two hand-made one-waypoint plans for a 4 x 2 cm
box resting on its short edge 3-0 on the left palm at (20, 5) deg: raising the left palm tips it
onto its long edge (R:0-1) at the closed-form angle atan(1/2) = 26.565 deg.

- "boundary": the waypoint is exactly the tipping angle; with 1 deg calibration error it must fail
  in about half the trials.
- "robust": the waypoint is 8 deg past it; every claimed-start trial must succeed. Random drops are
  reported separately: the hand-made plan claims only one start state, so drops that land in
  other states are expected failures (a real plan would claim them all).

    .venv/bin/python benchmarks/sim_verify.py [--trials N] [--workers W]

Writes benchmarks/results/sim_verify.md.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import time

from palmopt.device import Device
from palmopt.part import Part
from palmopt.sim import one_waypoint_plan, verify

ROOT = pathlib.Path(__file__).resolve().parent.parent
BOX = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.02], [0, 0.02]], mu_max=0.3, name="box")
TIP_DEG = math.degrees(math.atan(0.5))


def box_plan(waypoint_phi_left: float) -> dict:
    theta = 70.0  # edge 0 -> 3 along u_L at phi_L = 20 deg, vertex 0 in the hinge
    t = math.radians(theta)
    c = BOX.center_of_mass
    com = (math.cos(t) * c[0] - math.sin(t) * c[1], math.sin(t) * c[0] + math.cos(t) * c[1])
    return one_waypoint_plan(BOX, Device(), (20, 5), [("L:3-0", theta, com)], (waypoint_phi_left, 5), "R:0-1",
                             calibration_deg=1.0, speed_deg_s=5.0)


def main() -> None:
    parser = argparse.ArgumentParser(description="Monte Carlo of the physics judge on two box plans")
    parser.add_argument("--trials", type=int, default=120)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seed", type=int, default=2026)
    args = parser.parse_args()
    lines = ["# Monte Carlo of the physics judge (benchmarks/sim_verify.py)", "",
             f"{args.trials} trials per plan, seed {args.seed}, {args.workers} worker(s); mu in [0, 0.3] (ends first),"
             " calibration errors uniform within +-1 deg per palm, speed 5 deg/s +-10%.", ""]
    for name, waypoint in (("boundary", TIP_DEG), ("robust", TIP_DEG + 8.0)):
        t0 = time.perf_counter()
        report = verify(box_plan(waypoint), args.trials, args.seed, workers=args.workers)
        wall = time.perf_counter() - t0
        lines += [f"## {name}: waypoint phi_L = {waypoint:.3f} deg ({wall:.1f} s wall)", "", "```", report.table(), "```", ""]
        failures = report.failures[:8]
        if failures:
            lines += ["First failures (replay one with `palmopt.sim.run_trial(plan, spec)`):", ""]
            lines += [f"- {f.spec.to_dict()} -> start {f.start_label_sim}, final {f.final_label}, flags {list(f.flags)}"
                      for f in failures]
            lines.append("")
    out = ROOT / "benchmarks" / "results" / "sim_verify.md"
    out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
