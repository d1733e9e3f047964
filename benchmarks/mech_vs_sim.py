"""Mechanics against the simulator: does palmopt's model predict what the physics does?

For every example part (every ``*.json`` in examples/parts/):

a. **states**: at sampled palm configurations, every frictionless state ``palmopt.stable_states``
   predicts is placed in the simulator and left to settle (mu = 0, mu_max/2, mu_max): does it stay
   in the same state, and how far does its orientation drift (degrees)?
b. **transitions**: every certified transition of the transition graph (at the part's mu_max and at
   mu_max = 0) and of the plans (benchmarks/experiments.py's: frictionless unknown-start plans and
   known-start friction plans) is re-enacted: the part is placed in the old state a little before
   the crossing and the palms are driven slowly (``SWEEP_SPEED_DEG_S``) along the certified motion
   past it. The palm angles where the part actually leaves its state (its orientation relative to
   the flush palm starts to change) are compared with the prediction: the frictionless crossing at
   mu = 0, the point where the simulated mu can no longer hold the old formation for mu > 0
   (palmopt.certify's bisection at that mu), which must lie in the certified release span. Where
   it lands (after settling at the end of the motion) is compared with the predicted landing.
c. **dynamic overshoot**: a landing in another state after the part rotated past the predicted
   landing orientation (the released energy carried it over the next barrier). Each crossing
   reports the planner's energy margin (certificate ``energy_margin_j`` = barrier - released
   energy at the frictionless crossing) and the margin at the predicted release point for the
   simulated mu; overshoots are listed in benchmarks/results/overshoot.json (format below).

Writes benchmarks/results/mech_vs_sim.md and mech_vs_sim.csv (one row per crossing and mu) and
benchmarks/results/overshoot.json (``--quick``: mech_vs_sim.quick.md, .quick.csv and
.quick.overshoot.json, so that a quick run never overwrites the full results).

    python benchmarks/mech_vs_sim.py [--quick] [--workers 2] [--parts-dir examples/parts]

``overshoot.json`` (``format: "palmopt-overshoot/1"``): ``{"format", "description", "generated_by",
"sweep_speed_deg_s", "overshoots": [...], "crossings_checked": N}``; each overshoot is ``{"part",
"source", "from", "to" (predicted landing), "landed" (simulated), "crossing_deg" (frictionless
crossing [phi_L, phi_R]), "release_span_deg", "start_deg", "end_deg" (the simulated motion), "mu",
"released_energy_j", "barrier_j", "energy_margin_j" (the planner's certificate),
"release_energy_margin_j" (at the predicted release point for this mu), "normalised_margin"
(energy_margin_j / (m g diameter)), "excursion_deg", "landing_rotation_deg"}``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from palmopt import Device, Part, load_part, regions, stable_states, transition_graph  # noqa: E402
from palmopt.certify import formation_held  # noqa: E402
from palmopt.continuation import descend  # noqa: E402
from palmopt.potential import GRAVITY, PotentialCurve, wrap  # noqa: E402
from palmopt.sim.classify import classify_pose  # noqa: E402
from palmopt.sim.drive import Watchdog, settle  # noqa: E402
from palmopt.sim.motion import RampProfile  # noqa: E402
from palmopt.sim.placement import place  # noqa: E402
from palmopt.sim.world import World  # noqa: E402
from palmopt.states import maxima  # noqa: E402
from palmopt.walk import walk  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
#: Palm speed of the re-enacted crossings (the farther palm), degrees per second.
SWEEP_SPEED_DEG_S = 2.0
#: How far before the crossing the part is placed, degrees along the motion (smaller if the old
#: state does not exist that far back). With friction the simulated part can leave its state a few
#: degrees *before* the frictionless crossing (dragged out by the sliding contacts), so the sweep
#: starts well before it.
APPROACH_DEG = (6.0, 4.0, 2.0, 1.0, 0.5, 0.25)
#: The part has left its state once its orientation relative to the flush palm changed by this much;
DEPART_DEG = 1.0
#: the departure point is the last recorded moment before that at which it had changed by no more than this.
ONSET_DEG = 0.02
#: Rotation past the predicted landing orientation that counts as having passed through it.
PASS_DEG = 2.0
#: Tolerance of the release-span check, degrees along the motion.
SPAN_TOL_DEG = 0.25
RECORD_STRIDE = 5  # steps between trace samples (5 ms; 0.01 deg of palm motion at 2 deg/s)
OVERSHOOT_FORMAT = "palmopt-overshoot/1"


# ----------------------------------------------------------------------------------------------
# labels and the overshoot rule


def flush_sides(label: str | None) -> frozenset[str]:
    """The flush edges a label names (``"L:2-3|R:3-4"`` -> both sides; vertex sides dropped).

    >>> sorted(flush_sides("L:2-3|R:3")), sorted(flush_sides("L:1|R:0"))
    (['L:2-3'], [])
    """
    if not label:
        return frozenset()
    return frozenset(s for s in label.split("|") if "-" in s.split(":", 1)[1])


def same_state(predicted: str | None, simulated: str | None) -> bool:
    """Whether a simulated label is the predicted state: equal, or a double flush of which the
    other names one side (the simulator names what touches; a state label names its region).

    >>> same_state("R:4-0", "L:0-1|R:4-0"), same_state("R:4-0", "R:3-4"), same_state(None, None)
    (True, False, False)
    """
    if predicted is None or simulated is None:
        return False
    if predicted == simulated:
        return True
    a, b = flush_sides(predicted), flush_sides(simulated)
    return bool(a and b and (a <= b or b <= a))


def detect_overshoot(predicted: str | None, landed: str | None, excursion_deg: float | None,
                     landing_rotation_deg: float | None, pass_deg: float = PASS_DEG) -> bool:
    """An overshoot: the part landed elsewhere than predicted *after* rotating past the predicted
    landing orientation by more than ``pass_deg`` (so the released energy carried it through the
    intended state, not a different motion such as a pivot).

    >>> detect_overshoot("R:4-0", "R:3-4", excursion_deg=130.0, landing_rotation_deg=40.0)
    True
    >>> detect_overshoot("R:4-0", "R:4-0", excursion_deg=41.0, landing_rotation_deg=40.0)
    False
    >>> detect_overshoot("R:4-0", "R:3-4", excursion_deg=12.0, landing_rotation_deg=40.0)
    False
    """
    if same_state(predicted, landed) or excursion_deg is None or landing_rotation_deg is None:
        return False
    return excursion_deg > landing_rotation_deg + pass_deg


def energy_at(part: Part, device: Device, from_label: str, q: Sequence[float]) -> tuple[str | None, float | None, float | None]:
    """(landing label, released energy J, barrier beyond the landing J) when ``from_label`` is
    released at configuration ``q`` (degrees): the frictionless descent from its breakpoint, and
    the next maximum of U beyond the landing in the direction the part arrives (as palmopt.certify)."""
    palm, edge = from_label.split(":")
    i, j = (int(v) for v in edge.split("-"))
    curve = PotentialCurve(part, device.configuration(float(q[0]), float(q[1])))
    theta = next((bp.theta for bp in curve.breakpoints if bp.edge_on(palm) == (i, j)), None)
    if theta is None:
        return None, None, None
    target, _, _ = descend(curve, device, theta)
    if target is None:
        return None, None, None
    released = part.mass * GRAVITY * curve.height(theta) - target.potential
    direction = 1.0 if wrap(target.theta - theta) < math.pi else -1.0
    tops = maxima(curve)
    if not tops:
        return target.label, float(released), math.inf
    ahead = min(tops, key=lambda m: wrap(direction * (m.theta - target.theta)))
    barrier = part.mass * GRAVITY * (ahead.height - curve.height(target.theta))
    return target.label, float(released), float(barrier)


def beyond_barrier(part: Part, device: Device, from_label: str, q: Sequence[float]) -> str | None:
    """The state the part reaches if, released from ``from_label`` at ``q``, it does not stop in
    its landing state but passes the next barrier beyond it (the overshoot landing)."""
    palm, edge = from_label.split(":")
    i, j = (int(v) for v in edge.split("-"))
    curve = PotentialCurve(part, device.configuration(float(q[0]), float(q[1])))
    theta = next((bp.theta for bp in curve.breakpoints if bp.edge_on(palm) == (i, j)), None)
    if theta is None:
        return None
    target, _, _ = descend(curve, device, theta)
    if target is None:
        return None
    direction = 1.0 if wrap(target.theta - theta) < math.pi else -1.0
    tops = maxima(curve)
    if not tops:
        return None
    ahead = min(tops, key=lambda m: wrap(direction * (m.theta - target.theta)))
    past, _, _ = descend(curve, device, ahead.theta + direction * 1e-6)
    return None if past is None else past.label


# ----------------------------------------------------------------------------------------------
# the simulated sweep across a boundary


@dataclass
class Sweep:
    """One simulated slow motion from ``start_deg`` to ``end_deg`` with the part placed in a state."""

    start_label: str | None
    final_label: str | None
    final_theta_deg: float
    flags: list[str]
    trace_deg: np.ndarray  # rows (phi_L, phi_R, theta) in degrees, theta unwrapped, every RECORD_STRIDE steps

    def relative_deg(self, palm: str) -> np.ndarray:
        """The part's orientation relative to ``palm`` along the trace (theta + phi_L or theta - phi_R)."""
        t = self.trace_deg
        return t[:, 2] + t[:, 0] if palm == "L" else t[:, 2] - t[:, 1]


def _label(world: World) -> str | None:
    theta, com = world.pose()
    s = world.settings
    return classify_pose(world.part, world.device.palm_length, *world.palm_angles(), theta, com,
                         s.flush_angle_tol_deg, s.touch_distance_tol_m).label


def sweep(part: Part, device: Device, mu: float, theta_deg: float, com: Sequence[float], start_deg: Sequence[float],
          end_deg: Sequence[float], speed_deg_s: float = SWEEP_SPEED_DEG_S, seed: int = 0) -> Sweep:
    """Place the part at (theta_deg, com) at ``start_deg``, let it settle, drive the palms slowly and
    smoothly (half-cosine ramps, as palmopt.sim.drive) to ``end_deg`` recording the pose, settle and
    classify."""
    world = World(part, device, float(start_deg[0]), float(start_deg[1]), mu)
    rng = np.random.default_rng(seed)
    spin = world.settings.perturbation_rad_s

    def kick() -> float:
        return spin * (1.0 if rng.random() < 0.5 else -1.0)

    place(world, theta_deg, com, kick())
    watch = Watchdog(world)
    rested = settle(world, watch)
    start_label = _label(world)
    rows = []
    if not watch.stopped:
        a = world.palm_angles()
        goal = (math.radians(end_deg[0]), math.radians(end_deg[1]))
        delta = (goal[0] - a[0], goal[1] - a[1])
        profile = RampProfile(math.degrees(max(abs(delta[0]), abs(delta[1]))), speed_deg_s, world.settings.ramp_s)
        dt = world.settings.dt
        n = max(1, math.ceil(profile.duration / dt - 1e-9))
        for k in range(1, n + 1):
            f = profile.fraction(k * dt) if k < n else 1.0
            now = world.palm_angles()
            world.step((a[0] + f * delta[0] - now[0]) / dt, (a[1] + f * delta[1] - now[1]) / dt)
            if k % RECORD_STRIDE == 0 or k == n:
                rows.append((*world.palm_angles_deg(), math.degrees(world.body.angle)))
            if watch.check():
                break
        world.palms["L"].angular_velocity = world.palms["R"].angular_velocity = 0.0
    if not watch.stopped:
        world.body.angular_velocity += kick()
        rested = settle(world, watch) and rested
        rows.append((*world.palm_angles_deg(), math.degrees(world.body.angle)))
    flags = [name for name, on in (("fell_out", watch.fell_out), ("jammed", watch.jammed),
                                   ("not_at_rest", not rested and not watch.stopped)) if on]
    final = None if watch.stopped else _label(world)
    theta = math.degrees(world.body.angle)
    return Sweep(start_label, final, theta, flags, np.array(rows, dtype=float).reshape(-1, 3))


@dataclass
class Departure:
    """Where the part left its state on a sweep: palm angles, the trace index, its rotation sense."""

    at_deg: tuple[float, float]
    index: int
    direction: float
    excursion_deg: float  # largest rotation from the departure orientation, in the direction it went


def departure(s: Sweep, palm: str) -> Departure | None:
    """The departure of the flush state on ``palm`` (None if it never left)."""
    rel = s.relative_deg(palm)
    if len(rel) == 0:
        return None
    dev = np.abs(rel - rel[0])
    over = np.nonzero(dev > DEPART_DEG)[0]
    if not len(over):
        return None
    i1 = int(over[0])
    quiet = np.nonzero(dev[: i1 + 1] <= ONSET_DEG)[0]
    i0 = int(quiet[-1]) if len(quiet) else 0
    theta = s.trace_deg[:, 2]
    direction = 1.0 if theta[i1] >= theta[i0] else -1.0
    excursion = float(np.max(direction * (theta[i0:] - theta[i0])))
    return Departure((float(s.trace_deg[i0, 0]), float(s.trace_deg[i0, 1])), i0, direction, excursion)


# ----------------------------------------------------------------------------------------------
# crossings to re-enact


@dataclass
class Case:
    """A certified crossing to re-enact: the state ``from_label`` crosses at ``crossing_deg`` on
    the straight motion ``start_deg -> end_deg`` and is predicted to land in ``to_label``."""

    part: str
    source: str
    from_label: str
    to_label: str
    start_deg: tuple[float, float]
    crossing_deg: tuple[float, float]
    end_deg: tuple[float, float]
    release_span_deg: tuple[tuple[float, float], tuple[float, float]]
    certified_mu: float
    released_energy_j: float | None
    barrier_j: float | None
    energy_margin_j: float | None
    theta_deg: float = 0.0
    com: tuple[float, float] = (0.0, 0.0)
    mus: tuple[float, ...] = field(default_factory=tuple)


def _along(a: np.ndarray, b: np.ndarray, distance: float) -> np.ndarray:
    d = b - a
    return a + distance * d / max(float(np.hypot(*d)), 1e-12)


def _placed(part: Part, device: Device, label: str, crossing: np.ndarray, towards: np.ndarray,
            before: np.ndarray | None = None) -> tuple[tuple[float, float], Any] | None:
    """A start point a little before the crossing (on the line back from ``towards``) where the state exists."""
    for back in APPROACH_DEG:
        q = _along(crossing, towards, -back)
        if before is not None and float((q - before) @ (crossing - before)) < 0.0:
            continue  # not before the move's own start
        if not device.contains(float(q[0]), float(q[1])):
            continue
        s = next((s for s in stable_states(part, device, device.configuration(float(q[0]), float(q[1])))
                  if label in s.identities), None)
        if s is not None:
            return (float(q[0]), float(q[1])), s
    return None


def graph_cases(part: Part, device: Device, region_map: dict, mu_max: float, limit: int | None = None) -> list[Case]:
    """The certified transition edges of the transition graph at ``mu_max``, the overshoot rule off:
    whether transitions overshoot is what this benchmark measures (benchmarks/overshoot_model.py
    validates the rule on its CSV), so the transitions the rule refuses are kept."""
    import palmopt.certify as certify

    enforced, certify.ENFORCE_OVERSHOOT = certify.ENFORCE_OVERSHOOT, False
    try:
        g = transition_graph(part, device, mu_max, region_map)
    finally:
        certify.ENFORCE_OVERSHOOT = enforced
    cases = []
    for u, v, data in sorted(g.edges(data=True), key=lambda e: (e[0], e[1])):
        cert = data.get("certificate")
        if not (data.get("usable") and cert and cert.get("certified") and cert.get("release_span_deg")):
            continue
        x, x_mu = (np.asarray(p, dtype=float) for p in cert["release_span_deg"])
        e = np.asarray(cert["end_deg"], dtype=float)
        placed = _placed(part, device, u, x, e)
        if placed is None:
            continue
        (a, state) = placed
        mus = (0.0, mu_max / 2, mu_max) if mu_max > 0 else (0.0,)
        cases.append(Case(part.name, f"graph mu_max {mu_max:g}", u, v, a, (float(x[0]), float(x[1])),
                          (float(e[0]), float(e[1])), ((float(x[0]), float(x[1])), (float(x_mu[0]), float(x_mu[1]))),
                          mu_max, cert.get("released_energy_j"), cert.get("barrier_j"), cert.get("energy_margin_j"),
                          state.theta_deg, (float(state.com[0]), float(state.com[1])), mus))
        if limit is not None and len(cases) >= limit:
            break
    return cases


def plan_cases(part: Part, device: Device, plan: dict, source: str) -> list[Case]:
    """The transitions of a plan (palmopt-plan/1 dict), one case per distinct crossing."""
    cases: list[Case] = []
    seen = set()
    mu_max = float(plan["mu_max"])
    q0 = np.array([plan["start"]["phi_left_deg"], plan["start"]["phi_right_deg"]], dtype=float)
    for step in plan["steps"]:
        q1 = np.array([step["waypoint"]["phi_left_deg"], step["waypoint"]["phi_right_deg"]], dtype=float)
        records = [r for r in step["transitions"]]
        for k, r in enumerate(records):
            if r["kind"] != "transition":
                continue
            key = (r["from"], r["to"], tuple(np.round(r["at_deg"], 4)))
            if key in seen:
                continue
            seen.add(key)
            cert = r["certificate"]
            x = np.asarray(r["at_deg"], dtype=float)
            x_mu = np.asarray(cert["release_span_deg"][1], dtype=float) if cert.get("release_span_deg") else x
            # the end: 1.5 deg past the release span, before the chain's next crossing, not past the waypoint
            end = _along(x_mu, q1, 1.5) if float(np.hypot(*(q1 - x_mu))) > 1.5 else q1
            later = [np.asarray(n["at_deg"], dtype=float) for n in records[k + 1:]
                     if n["start_state"] == r["start_state"]]
            if later and float((later[0] - x) @ (q1 - x)) < float((end - x) @ (q1 - x)):
                end = 0.5 * (x_mu + later[0]) if float(np.hypot(*(later[0] - x_mu))) > 0 else x_mu
            previous = [np.asarray(n["at_deg"], dtype=float) for n in records[:k] if n["start_state"] == r["start_state"]]
            placed = _placed(part, device, r["from"], x, q1, previous[-1] if previous else q0)
            if placed is None:
                continue
            a, state = placed
            mus = (0.0, mu_max / 2, mu_max) if mu_max > 0 else (0.0,)
            cases.append(Case(part.name, source, r["from"], r["to"], a, (float(x[0]), float(x[1])),
                              (float(end[0]), float(end[1])), ((float(x[0]), float(x[1])), (float(x_mu[0]), float(x_mu[1]))),
                              mu_max, cert.get("released_energy_j"), cert.get("barrier_j"), cert.get("energy_margin_j"),
                              state.theta_deg, (float(state.com[0]), float(state.com[1])), mus))
        q0 = q1
    return cases


def predicted_release(part: Part, device: Device, case: Case, mu: float) -> np.ndarray:
    """Where friction ``mu`` lets the old formation go on the case's motion: the frictionless
    crossing for mu = 0, else the bisected point past it where ``mu`` can no longer hold it."""
    x = np.asarray(case.crossing_deg, dtype=float)
    e = np.asarray(case.end_deg, dtype=float)
    if mu <= 0.0:
        return x
    if formation_held(part, device, case.from_label, e, mu).status == "feasible":
        return e  # held to the end of the motion
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if formation_held(part, device, case.from_label, x + mid * (e - x), mu).status == "feasible":
            lo = mid
        else:
            hi = mid
    return x + hi * (e - x)


def measure(part: Part, device: Device, region_map: dict, case: Case, mu: float, seed: int = 0) -> dict[str, Any]:
    """Re-enact one case at friction ``mu``; one row of the report.

    Three predictions are compared: where the part leaves its state (``predicted_release``; the
    certified span), the state at the end of the motion the certificate claims (the landing
    carried from the crossing to the end by the region map), and, for the overshoot rule, the
    state the low-energy model predicts for a release where the simulated part really departed.
    """
    a, e, x = (np.asarray(p, dtype=float) for p in (case.start_deg, case.end_deg, case.crossing_deg))
    line = e - a
    length = float(np.hypot(*line))

    def position(q: np.ndarray) -> float:  # degrees along the motion from its start
        return float((q - a) @ line) / length

    def past(q: np.ndarray) -> np.ndarray:  # a point just past q (and not before the crossing)
        q = q if position(q) > position(x) else x
        return _along(q, e, 1e-6) if float(np.hypot(*(e - q))) > 1e-6 else q

    release = predicted_release(part, device, case, mu)
    claim = walk(region_map, case.to_label, tuple(past(x)), tuple(e)).final_label
    s = sweep(part, device, mu, case.theta_deg, case.com, case.start_deg, case.end_deg, seed=seed)
    persisted = same_state(case.from_label, s.start_label)
    d = departure(s, case.from_label[0]) if persisted else None
    lo, hi = (position(np.asarray(p, dtype=float)) for p in case.release_span_deg)
    # the low-energy model's landing for a release where the part really left
    q_d = past(np.asarray(d.at_deg)) if d else past(release)
    landing_d, released_d, barrier_d = energy_at(part, device, case.from_label, q_d)
    expected_d = walk(region_map, landing_d, tuple(q_d), tuple(e)).final_label if landing_d else None
    rotation = None
    if d is not None and landing_d is not None:
        target = next((t for t in stable_states(part, device, device.configuration(*q_d)) if landing_d in t.identities), None)
        if target is not None:
            turn = math.degrees(wrap(d.direction * math.radians(target.theta_deg - s.trace_deg[d.index, 2])))
            rotation = turn - 360.0 if turn > 180.0 else turn  # signed: negative lies behind the departure
    row: dict[str, Any] = {
        "part": case.part, "source": case.source, "from": case.from_label, "to": case.to_label, "mu": mu,
        "certified_mu": case.certified_mu,
        "start_deg": list(case.start_deg), "crossing_deg": list(case.crossing_deg), "end_deg": list(case.end_deg),
        "release_span_deg": [list(p) for p in case.release_span_deg],
        "predicted_release_deg": [float(release[0]), float(release[1])],
        "start_persisted": persisted, "sim_start": s.start_label, "flags": ";".join(s.flags),
        "departed_deg": list(d.at_deg) if d else None,
        # left within 0.1 deg of the sweep's start: it may have left even before (the error is a bound)
        "departed_at_start": bool(d and position(np.asarray(d.at_deg)) < 0.1),
        "error_deg": (position(np.asarray(d.at_deg)) - position(release)) if d else None,
        "crossing_error_deg": (position(np.asarray(d.at_deg)) - position(x)) if d else None,
        "span_error_deg": (min(0.0, position(np.asarray(d.at_deg)) - lo) + max(0.0, position(np.asarray(d.at_deg)) - hi)) if d else None,
        "in_release_span": (lo - SPAN_TOL_DEG <= position(np.asarray(d.at_deg)) <= hi + SPAN_TOL_DEG) if d else None,
        "predicted_landing": claim, "landed": s.final_label,
        "landing_agrees": same_state(claim, s.final_label) and not s.flags,
        "landing_at_departure": landing_d, "expected_at_departure": expected_d,
        "released_energy_j": case.released_energy_j, "barrier_j": case.barrier_j,
        "energy_margin_j": case.energy_margin_j,
        "release_energy_margin_j": (barrier_d - released_d) if released_d is not None and barrier_d is not None else None,
        "normalised_margin": (case.energy_margin_j / (part.mass * GRAVITY * part.diameter)
                              if case.energy_margin_j is not None else None),
        "excursion_deg": d.excursion_deg if d else None,
        "landing_rotation_deg": rotation,
    }
    row["overshoot"] = (not s.flags) and detect_overshoot(expected_d, s.final_label, row["excursion_deg"], rotation)
    if row["overshoot"]:
        row["outcome"] = "agrees after overshoot" if row["landing_agrees"] else "overshoot"
    elif s.flags:
        row["outcome"] = s.flags[0]
    elif not persisted:
        row["outcome"] = "start state did not persist"
    elif row["landing_agrees"]:
        row["outcome"] = "agrees"
    elif d is None:
        row["outcome"] = "stayed" if same_state(case.from_label, s.final_label) else "wrong state"
    else:
        row["outcome"] = "wrong state"
    return row


# ----------------------------------------------------------------------------------------------
# states at sampled configurations


def sample_configurations(device: Device, count: int, seed: int = 0, lowest_deg: float = 5.0) -> list[tuple[float, float]]:
    """``count`` configurations, uniform over the joint limits with both palms steeper than ``lowest_deg``."""
    rng = np.random.default_rng(seed)
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg
    out = []
    while len(out) < count:
        q = (round(float(rng.uniform(max(l0, lowest_deg), l1)), 2), round(float(rng.uniform(max(r0, lowest_deg), r1)), 2))
        if 0.5 < 180.0 - q[0] - q[1] < 179.5 and device.contains(*q):
            out.append(q)
    return out


def state_check(part: Part, device: Device, q: tuple[float, float], mu: float, seed: int = 0) -> list[dict[str, Any]]:
    """Place every predicted state at ``q`` and let it settle at friction ``mu``."""
    rows = []
    for s in stable_states(part, device, device.configuration(*q)):
        world = World(part, device, q[0], q[1], mu)
        place(world, s.theta_deg, s.com, world.settings.perturbation_rad_s * (1 if (seed + len(rows)) % 2 else -1))
        watch = Watchdog(world)
        rested = settle(world, watch)
        label = None if watch.stopped else _label(world)
        theta = math.degrees(world.body.angle)
        rows.append({"part": part.name, "config_deg": list(q), "mu": mu, "state": s.label, "sim": label,
                     "persisted": same_state(s.label, label) and rested,
                     "theta_error_deg": float((theta - s.theta_deg + 180.0) % 360.0 - 180.0),
                     "stability_m_per_rad": s.stability, "rested": rested})
    return rows


# ----------------------------------------------------------------------------------------------
# the run


def _job(args: tuple) -> Any:
    kind = args[0]
    if kind == "states":
        _, part, device, q, mu = args
        return state_check(part, device, q, mu)
    _, part, device, region_map, case, mu = args
    return measure(part, device, region_map, case, mu)


def _pool(jobs: list[tuple], workers: int) -> list[Any]:
    if workers <= 1:
        return [_job(j) for j in jobs]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return pool.map(_job, jobs, chunksize=1)


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) < 1e-3 and v != 0 else f"{v:.{digits}f}"
    return str(v)


def _summary(rows: list[dict], key: Any) -> list[tuple]:
    groups: dict[Any, list[dict]] = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r)
    return sorted(groups.items(), key=lambda kv: str(kv[0]))


def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows as CSV; lists as JSON, None as an empty cell (read back by :func:`read_csv`)."""
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0].keys()) if rows else [])
        writer.writeheader()
        for r in rows:
            writer.writerow({k: json.dumps(v) if isinstance(v, (list, dict, bool)) else v for k, v in r.items()})


def read_csv(path: Path) -> list[dict]:
    """The rows :func:`write_csv` wrote.

    >>> import tempfile
    >>> p = Path(tempfile.mkdtemp()) / "x.csv"
    >>> write_csv(p, [{"a": [1.5, 2], "b": None, "c": "R:1-2", "d": True, "e": 0.25}])
    >>> read_csv(p)
    [{'a': [1.5, 2], 'b': None, 'c': 'R:1-2', 'd': True, 'e': 0.25}]
    """
    out = []
    with open(path, newline="") as fh:
        for raw in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in raw.items():
                if v == "":
                    row[k] = None
                else:
                    try:
                        row[k] = json.loads(v)
                    except json.JSONDecodeError:
                        row[k] = v
            out.append(row)
    return out


def margin_rule(rows: list[dict], key: str) -> dict[str, Any]:
    """Does the energy margin ``key`` separate overshooting crossings from the others? Returns the
    largest margin that overshot, the smallest that did not, and whether a threshold between them
    separates the two (crossings at mu = 0 and at mu > 0 are judged apart by the caller)."""
    judged = [r for r in rows if r.get(key) is not None and r["outcome"] not in ("start state did not persist",)
              and not r.get("flags")]
    over = [r[key] for r in judged if r["overshoot"]]
    rest = [r[key] for r in judged if not r["overshoot"]]
    return {"crossings": len(judged), "overshoots": len(over), "max_overshoot": max(over) if over else None,
            "min_other": min(rest) if rest else None,
            "separates": bool(over and rest and max(over) < min(rest)),
            "others_below_max_overshoot": sum(v <= max(over) for v in rest) if over else 0}


def write_report(state_rows: list[dict], rows: list[dict], args: argparse.Namespace, seconds: float,
                 plan_notes: list[str]) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    suffix = ".quick" if args.quick else ""
    if not getattr(args, "from_csv", False):
        write_csv(RESULTS / f"mech_vs_sim{suffix}.csv", rows)
        write_csv(RESULTS / f"mech_vs_sim{suffix}.states.csv", state_rows)
    overshoots = [r for r in rows if r["overshoot"]]
    keep = ("part", "source", "from", "to", "crossing_deg", "release_span_deg", "start_deg", "end_deg", "mu",
            "released_energy_j", "barrier_j", "energy_margin_j", "release_energy_margin_j", "normalised_margin",
            "excursion_deg", "landing_rotation_deg")
    doc = {"format": OVERSHOOT_FORMAT,
           "description": ("Certified transitions that overshoot in the pymunk simulation: released from 'from' at a "
                           "crossing of the certified motion (start_deg -> end_deg, palms at sweep_speed_deg_s), the part "
                           "rotated past the predicted landing 'to' and came to rest in 'landed'. Energies in joules: "
                           "energy_margin_j = barrier_j - released_energy_j of the planner's certificate (release at the "
                           "frictionless crossing); release_energy_margin_j at the predicted release point for this mu."),
           "generated_by": f"python benchmarks/mech_vs_sim.py{' --quick' if args.quick else ''}",
           "sweep_speed_deg_s": SWEEP_SPEED_DEG_S, "crossings_checked": len(rows),
           "overshoots": [{**{k: r[k] for k in keep}, "landed": r["landed"]} for r in overshoots]}
    overshoot_path = RESULTS / ("mech_vs_sim.quick.overshoot.json" if args.quick else "overshoot.json")
    overshoot_path.write_text(json.dumps(doc, indent=2) + "\n")

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")), "unknown")
    lines = ["# Mechanics against the simulator", "",
             f"Generated by `python benchmarks/mech_vs_sim.py{' --quick' if args.quick else ''} --workers {args.workers}` "
             f"in {seconds:.0f} s on {cpu}, {os.cpu_count()} cores (shared with other sessions; load average at the end "
             f"{load}), Python {platform.python_version()}.", "",
             "## a. Predicted states placed in the simulator", "",
             f"Each frictionless state `palmopt.stable_states` predicts at {args.configs} configurations per part (uniform "
             "over the joint limits, both palms steeper than 5 deg, seed 0) is placed exactly and left to settle "
             "(palms still, 0.4-6 s). *Persisted*: the simulator classifies the same state and the part came to rest.", "",
             "| part | mu | states placed | persisted | worst theta drift (deg) | median drift (deg) | not persisted (config: state -> sim) |",
             "|---|---|---|---|---|---|---|"]
    for (name, mu), group in _summary(state_rows, lambda r: (r["part"], r["mu"])):
        drift = np.abs([r["theta_error_deg"] for r in group if r["persisted"]])
        bad = [r for r in group if not r["persisted"]]
        note = "; ".join(f"({r['config_deg'][0]:g}, {r['config_deg'][1]:g}): {r['state']} -> {r['sim']}"
                         f" (stability {r['stability_m_per_rad'] * 1e3:.2g} mm/rad)" for r in bad[:4])
        note += f"; ... {len(bad) - 4} more" if len(bad) > 4 else ""
        lines.append(f"| {name} | {mu:g} | {len(group)} | {len(group) - len(bad)} | "
                     f"{_fmt(float(drift.max()) if len(drift) else None)} | {_fmt(float(np.median(drift)) if len(drift) else None)} | {note or '-'} |")
    lines += ["", "## b. Certified transitions re-enacted", "",
              f"The part is placed in the old state {'/'.join(f'{v:g}' for v in APPROACH_DEG)} deg (the first at which "
              f"the state exists) before the crossing on the certified motion, the palms are driven at "
              f"{SWEEP_SPEED_DEG_S:g} deg/s to the motion's end, and it settles there. *Departure*: the last moment the "
              f"part's orientation relative to its flush palm was within {ONSET_DEG:g} deg of its start, before it "
              f"changed by {DEPART_DEG:g} deg. *Error*: departure minus predicted release, degrees along the motion "
              "(positive: later than predicted); the prediction is the frictionless crossing at mu = 0 and the point "
              "where the simulated mu can no longer hold the formation (clarabel, bisected) for mu > 0. *In span*: the "
              f"departure lies in the certified release span [crossing, where mu_max lets go] ({SPAN_TOL_DEG:g} deg tolerance). "
              "*Landing agrees*: the settled state is the predicted one (the landing carried to the motion's end by "
              "the region map).", "",
              "Sources: `graph mu_max M`: the usable edges of `palmopt.transition_graph(part, device, M)`, each at the "
              "middle of its longest boundary piece; plan sources: the transitions of the plans of "
              "benchmarks/experiments.py.", "",
              "*From crossing*: departure minus the frictionless crossing (the two errors coincide at mu = 0).", "",
              "*At start*: crossings whose part left within 0.1 deg of the sweep's start (the old state's region "
              "ends there or friction dragged it out at once; their error is only a bound).", "",
              "| part | source | mu | crossings | left the state | at start | median error (deg) | worst abs error (deg) | median from crossing (deg) | range from crossing (deg) | in span | landing agrees | overshoot | other outcomes |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (name, source, mu), group in _summary(rows, lambda r: (r["part"], r["source"], r["mu"])):
        errors = [r["error_deg"] for r in group if r["error_deg"] is not None]
        from_x = [r["crossing_error_deg"] for r in group if r["crossing_error_deg"] is not None]
        spans = [r["in_release_span"] for r in group if r["in_release_span"] is not None]
        other: dict[str, int] = {}
        for r in group:
            if r["outcome"] not in ("agrees", "overshoot", "agrees after overshoot"):
                other[r["outcome"]] = other.get(r["outcome"], 0) + 1
        lines.append(f"| {name} | {source} | {mu:g} | {len(group)} | {len(errors)} | "
                     f"{sum(r['departed_at_start'] for r in group)} | "
                     f"{_fmt(float(np.median(errors)) if errors else None)} | {_fmt(float(np.max(np.abs(errors))) if errors else None)} | "
                     f"{_fmt(float(np.median(from_x)) if from_x else None)} | "
                     f"{f'{min(from_x):.2f} .. {max(from_x):.2f}' if from_x else '-'} | "
                     f"{sum(spans)}/{len(spans)} | {sum(r['landing_agrees'] for r in group)}/{len(group)} | "
                     f"{sum(r['overshoot'] for r in group)} | {', '.join(f'{k} {v}' for k, v in other.items()) or '-'} |")
    lines += ["", "## c. Dynamic overshoot against the energy margin", "",
              "Energy margin = barrier beyond the landing state - energy released, from the planner's certificate "
              "(release at the frictionless crossing), also normalised by m g diameter; `at release` is the same "
              "margin at the predicted release point for the simulated mu.", ""]
    with_margin = [r for r in rows if r["energy_margin_j"] is not None and r["outcome"] in ("agrees", "overshoot", "wrong state")]
    if with_margin:
        lines += ["| outcome | crossings | energy margin min (J) | median (J) | max (J) | normalised min | normalised max | margin at release min (J) | max (J) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for outcome, group in _summary(with_margin, lambda r: r["outcome"]):
            m = [r["energy_margin_j"] for r in group]
            nm = [r["normalised_margin"] for r in group]
            rm = [r["release_energy_margin_j"] for r in group if r["release_energy_margin_j"] is not None]
            lines.append(f"| {outcome} | {len(group)} | {_fmt(min(m))} | {_fmt(float(np.median(m)))} | {_fmt(max(m))} | "
                         f"{_fmt(min(nm))} | {_fmt(max(nm))} | {_fmt(min(rm) if rm else None)} | {_fmt(max(rm) if rm else None)} |")
    lines += ["", "### Does the energy margin predict overshoot?", "",
              "Per friction level, over the crossings that came to rest unflagged: the largest margin that overshot, "
              "the smallest that did not, and how many non-overshooting crossings had a margin at or below the "
              "largest overshooting one (0: a threshold between the two separates them).", "",
              "| mu | margin | crossings | overshoots | largest overshooting | smallest not overshooting | not overshooting at or below it |",
              "|---|---|---|---|---|---|---|"]
    for band, pick in (("0", lambda r: r["mu"] == 0), ("> 0", lambda r: r["mu"] > 0)):
        group = [r for r in rows if pick(r)]
        for key, what in (("energy_margin_j", "certificate (J)"), ("normalised_margin", "certificate / (m g d)"),
                          ("release_energy_margin_j", "at the departure point (J)")):
            rule = margin_rule(group, key)
            lines.append(f"| {band} | {what} | {rule['crossings']} | {rule['overshoots']} | {_fmt(rule['max_overshoot'])} | "
                         f"{_fmt(rule['min_other'])} | {rule['others_below_max_overshoot']} |")
    bins = (-math.inf, -0.2, -0.1, -0.05, -0.02, 0.0, 0.02, 0.05, 0.1, math.inf)
    names = [f"[{lo:g}, {hi:g})" for lo, hi in zip(bins, bins[1:])]
    lines += ["", "Overshoots / crossings by the certified energy margin normalised by m g diameter (crossings that "
              "came to rest unflagged from a persisted start):", "",
              "| part | mu | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    judged = [r for r in rows if r.get("normalised_margin") is not None and not r.get("flags") and r["start_persisted"]]
    for band, pick in (("0", lambda r: r["mu"] == 0), ("> 0", lambda r: r["mu"] > 0)):
        for name in sorted({r["part"] for r in judged}) + ["all"]:
            group = [r for r in judged if pick(r) and name in (r["part"], "all")]
            cells = []
            for lo, hi in zip(bins, bins[1:]):
                b = [r for r in group if lo <= r["normalised_margin"] < hi]
                cells.append(f"{sum(r['overshoot'] for r in b)}/{len(b)}" if b else "-")
            lines.append(f"| {name} | {band} | " + " | ".join(cells) + " |")
    neg = [r for r in with_margin if r["energy_margin_j"] < 0]
    lines += ["", f"Crossings with a negative certified energy margin: {len(neg)}, of which "
              f"{sum(r['overshoot'] for r in neg)} overshoot.", ""]
    if overshoots:
        lines += ["| part | source | from | to (predicted) | landed | crossing (deg) | mu | energy margin (J) | at release (J) | excursion / landing rotation (deg) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in overshoots:
            lines.append(f"| {r['part']} | {r['source']} | {r['from']} | {r['to']} | {r['landed']} | "
                         f"({r['crossing_deg'][0]:.2f}, {r['crossing_deg'][1]:.2f}) | {r['mu']:g} | {_fmt(r['energy_margin_j'])} | "
                         f"{_fmt(r['release_energy_margin_j'])} | {_fmt(r['excursion_deg'], 1)} / {_fmt(r['landing_rotation_deg'], 1)} |")
    else:
        lines.append("No crossing overshot.")
    others = [r for r in rows if r["outcome"] not in ("agrees", "overshoot", "agrees after overshoot")]
    if others:
        lines += ["", "### Other disagreements", "",
                  "| part | source | from | to | mu | outcome | sim start | landed | departed (deg) | predicted release (deg) | energy margin (J) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in others:
            dep = f"({r['departed_deg'][0]:.2f}, {r['departed_deg'][1]:.2f})" if r["departed_deg"] else "-"
            lines.append(f"| {r['part']} | {r['source']} | {r['from']} | {r['to']} | {r['mu']:g} | {r['outcome']} | {r['sim_start']} | "
                         f"{r['landed']} | {dep} | ({r['predicted_release_deg'][0]:.2f}, {r['predicted_release_deg'][1]:.2f}) | "
                         f"{_fmt(r['energy_margin_j'])} |")
    if plan_notes:
        lines += ["", "## Plans whose transitions were re-enacted", ""] + [f"- {n}" for n in plan_notes]
    lines += ["", f"The list of overshooting transitions: [{overshoot_path.name}]({overshoot_path.name}) "
              f"(format `{OVERSHOOT_FORMAT}`, described in the script's docstring); every row: [mech_vs_sim{suffix}.csv](mech_vs_sim{suffix}.csv)."]
    (RESULTS / f"mech_vs_sim{suffix}.md").write_text("\n".join(lines) + "\n")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer configurations and crossings, no unknown-start plans")
    parser.add_argument("--workers", type=int, default=2, help="processes (at most 2 on this machine)")
    parser.add_argument("--parts-dir", default=str(ROOT / "examples" / "parts"))
    parser.add_argument("--from-csv", action="store_true",
                        help="rewrite the report and overshoot list from the CSVs of the last run (no simulation)")
    args = parser.parse_args(argv)
    if not 1 <= args.workers <= 2:
        raise SystemExit(f"--workers must be 1 or 2, got {args.workers}")
    args.configs = 6 if args.quick else 36
    if args.from_csv:
        suffix = ".quick" if args.quick else ""
        rows = read_csv(RESULTS / f"mech_vs_sim{suffix}.csv")
        state_rows = read_csv(RESULTS / f"mech_vs_sim{suffix}.states.csv")
        notes = json.loads((RESULTS / f"mech_vs_sim{suffix}.notes.json").read_text())
        write_report(state_rows, rows, args, notes["seconds"], notes["plans"])
        return
    from experiments import find_plans, load_parts  # benchmarks/experiments.py

    t0 = time.perf_counter()
    device = Device()
    state_jobs, cross_jobs, notes = [], [], []
    for part in load_parts(args.parts_dir):
        region_map = regions(part, device, workers=args.workers)
        mus = (0.0, part.mu_max / 2, part.mu_max)
        for q in sample_configurations(device, args.configs):
            state_jobs += [("states", part, device, q, mu) for mu in mus]
        limit = 4 if args.quick else None
        cases = graph_cases(part, device, region_map, part.mu_max, limit) + graph_cases(part, device, region_map, 0.0, limit)
        for entry in find_plans(part, device, region_map, quick=args.quick):
            if entry.plan is None:
                continue
            found = plan_cases(part, device, entry.plan, f"plan: {entry.kind}")
            notes.append(f"{part.name}, {entry.kind}: {entry.describe()} ({len(found)} transitions)")
            cases += found
        cross_jobs += [("cross", part, device, region_map, c, mu) for c in cases for mu in c.mus]
        print(f"{part.name}: {len(cases)} crossings", flush=True)
    state_rows = [r for rows in _pool(state_jobs, args.workers) for r in rows]
    rows = _pool(cross_jobs, args.workers)
    seconds = time.perf_counter() - t0
    suffix = ".quick" if args.quick else ""
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"mech_vs_sim{suffix}.notes.json").write_text(json.dumps({"seconds": seconds, "plans": notes}, indent=2) + "\n")
    write_report(state_rows, rows, args, seconds, notes)
    print(f"{len(rows)} crossing runs, {sum(r['overshoot'] for r in rows)} overshoots, "
          f"{time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
