"""Certifying a transition for every friction coefficient mu in [0, mu_max], through formulations.

A frictionless crossing says where the state's minimum of U vanishes. With friction the part may
stay in the old formation beyond that point, until friction up to mu can no longer hold it. For a
move from ``a`` to ``b`` whose crossing leaves state ``s`` at ``X``, the transition is *certified*
when

1. **the part must move**: at ``b`` the formation of ``s`` admits no static equilibrium with
   mu_max (clarabel, with a Farkas certificate checked by formulations). The *friction margin* is
   mu_min(b) - mu_max, with mu_min the exact least friction that could hold the formation there;
2. **wherever it lets go, it lands in the same state**: the release point lies between ``X``
   (mu = 0) and ``X_mu``, the first point where mu_max no longer holds it (a bisection screened by
   the vectorised closed form, clarabel confirming its bracket: :func:`release_fraction`); at
   sampled release points on that stretch the frictionless descent ends in the same state;
3. **both palms are steeper than atan(mu_max)** (plus the calibration error) wherever the part may
   be released, so that it slides down into contact with both palms again (MECHANICS.md section 2);
4. **the motion is the modelled one**: at those release points every contact mode consistent
   from rest for some mu in [0, mu_max] (formulations' mode enumeration, sound for exclusion)
   either sticks (the part is still held) or is the motion the low-energy model follows
   (:func:`is_modelled_motion`); a consistent pivot or lift-off from a palm makes the transition
   uncertified, because its landing is not predicted.

Two energy margins are reported. The *energy margin* (``energy_margin_j``: the barrier beyond the
landing state minus the energy released, no dissipation) is far too pessimistic: in the simulator
(benchmarks/results/mech_vs_sim.md) 259 crossings had a negative one and only 121 of them
overshot. The *impact energy margin* (``impact_energy_margin_j``, :mod:`palmopt.impact`) counts
the inelastic impacts on the way down: every breakpoint the descending part reaches (a new vertex
hits a palm) and the landing kink itself take kinetic energy away (Moreau's law, frictionless, the
least dissipative), and what is left after the landing impact is compared with the barrier. It is
computed just past where the old state really vanishes on the motion (and, with friction, at
every sampled release point; the least is kept), and ``overshoot_beyond`` names the state the
part would reach past the barrier.

``overshoot_risk`` is ``impact_energy_margin_j < OVERSHOOT_MARGIN_FRACTION m g d`` (d the part's
diameter). OVERSHOOT_MARGIN_FRACTION = 0.01 is chosen from the simulator
(benchmarks/overshoot_model.py, benchmarks/results/overshoot_model.md): of the re-enacted crossings,
every overshoot whose released energy exceeded its barrier (the dynamic overshoots this margin is
about) had an impact margin below 2e-5 m g d, so 0.01 m g d leaves a safety margin of 500 times
that. The few overshoots it misses (all of the nearly round 20-gon) released less energy than their
barrier: even without any dissipation they could not pass it, so no energy argument flags them
(the part left its landing state for another reason). Without an impact margin (no landing found,
or an impact the solver could not answer) the old rule applies (``energy_margin_j <
ENERGY_MARGIN_FRACTION m g d``). With ``ENFORCE_OVERSHOOT`` true (the default) a flagged
transition is not certified, so no plan relies on it (see docs/planning.md).

The landing state is stable at mu = 0 by construction (a frictionless minimum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

import formulations as fm
from formulations.friction import prepare_min_friction
from formulations.memo import MISSING, Memo, Missing

from .device import Device, Palm
from .errors import MechanicsError, PalmoptError
from .formation import flush_formation, flush_formation_arrays
from .impact import (ImpactDescent, impact_descent, release_curve, release_descent, release_find, release_maxima, released_into,
                     transition_impact)
from .part import Part
from .potential import GRAVITY, PotentialCurve, wrap
from .states import stable_states
from .walk import walk

RELEASE_SAMPLES = 4
QUICK_SPAN_SAMPLES = 24
# Measured in simulation (benchmarks/mech_vs_sim.py, benchmarks/results/mech_vs_sim.md): at mu = 0,
# crossings whose energy margin was below 0.1 m g d (d the part's diameter) overshot in 129 of 340
# cases, those at or above it in 0 of 47. The fallback rule when there is no impact margin.
ENERGY_MARGIN_FRACTION = 0.1
#: ``overshoot_risk`` below this impact energy margin, in m g d (benchmarks/results/overshoot_model.md).
OVERSHOOT_MARGIN_FRACTION = 0.01
#: Whether a transition flagged ``overshoot_risk`` is refused certification (issue 5: a transition
#: that may overshoot dynamically is not robust).
ENFORCE_OVERSHOOT = True
BISECTION_STEPS = 30
#: Closed-form margins (weights) farther than this beyond the decision band decide a screening step
#: without clarabel: the two compute the same LP optimum, clarabel to about 1e-8.
DECISIVE_MARGIN = 1e-4
#: Bisection steps evaluated per vectorised closed-form batch (2**n - 1 points).
BISECTION_ROUND = 5


@dataclass
class TransitionCertificate:
    """What a transition's certification found (see the module docstring)."""

    certified: bool
    reason: str = ""
    must_move_status: str = ""
    farkas_wrench: list[float] | None = None
    friction_margin: float | None = None
    release_span_deg: tuple[tuple[float, float], tuple[float, float]] | None = None
    landing: str | None = None
    modes: list[str] = field(default_factory=list)
    released_energy_j: float | None = None
    barrier_j: float | None = None
    end_deg: tuple[float, float] | None = None
    overshoot_risk: bool = False
    impact_energy_margin_j: float | None = None
    impact_kinetic_energy_j: float | None = None
    overshoot_beyond: str | None = None
    #: (label, mu_max) while the friction margin is still to be computed (:func:`add_friction_margin`)
    margin_due: tuple[str, float] | None = field(default=None, repr=False, compare=False)

    @property
    def energy_margin_j(self) -> float | None:
        if self.released_energy_j is None or self.barrier_j is None:
            return None
        return self.barrier_j - self.released_energy_j

    def to_dict(self) -> dict:
        return {
            "certified": self.certified,
            "reason": self.reason,
            "must_move": {"status": self.must_move_status, "farkas_wrench": self.farkas_wrench},
            "friction_margin": self.friction_margin,
            "release_span_deg": [list(p) for p in self.release_span_deg] if self.release_span_deg else None,
            "end_deg": list(self.end_deg) if self.end_deg else None,
            "landing": self.landing,
            "modes": self.modes,
            "released_energy_j": self.released_energy_j,
            "barrier_j": self.barrier_j,
            "energy_margin_j": self.energy_margin_j,
            "impact_energy_margin_j": self.impact_energy_margin_j,
            "impact_kinetic_energy_j": self.impact_kinetic_energy_j,
            "overshoot_beyond": self.overshoot_beyond,
            "overshoot_risk": self.overshoot_risk,
        }


def _palm_edge(label: str) -> tuple[Palm, tuple[int, int]]:
    palm, edge = label.split(":")
    i, j = edge.split("-")
    return palm, (int(i), int(j))  # type: ignore[return-value]


def formation_held(part: Part, device: Device, label: str, q: np.ndarray, mu: float) -> fm.Result:
    """Can friction ``mu`` hold the formation of flush state ``label`` at configuration ``q`` (degrees)?
    clarabel's answer with its checked certificate."""
    return _formation_and_hold(part, device, label, q, mu)[1]


def _formation_and_hold(part: Part, device: Device, label: str, q, mu: float) -> tuple[fm.ContactFormation, fm.Result]:
    """(the contact formation, friction ``mu``, of flush state ``label`` at configuration ``q``
    (degrees), clarabel's answer whether mu holds it)."""
    palm, edge = _palm_edge(label)
    formation = flush_formation(part, device.configuration(float(q[0]), float(q[1])), palm, edge).contact_formation(part, mu)
    return formation, fm.equilibrium(formation)


def held_margins(part: Part, label: str, qs: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """The closed form's (statuses, margins in weights) of holding flush state ``label``'s formation
    with friction ``mu`` at many configurations ``qs`` ((N, 2) degrees, each within the device), in
    one vectorised batch (:func:`formulations.equilibrium_batch`).

    >>> from palmopt.parts import default_part
    >>> status, margin = held_margins(default_part(), "L:1-2", np.array([[30.0, 50.0], [80.0, 40.0]]), 0.3)
    >>> status.tolist()
    ['feasible', 'infeasible']
    """
    palm, edge = _palm_edge(label)
    points, normals, com = flush_formation_arrays(part, np.asarray(qs, dtype=float).reshape(-1, 2), palm, edge)
    return fm.equilibrium_batch(points, normals, np.full(len(points), float(mu)), com, part.mass,
                                length_scale=part.diameter)


#: Levels of the closed-form bisection (from the deepest) whose bracket clarabel is asked to confirm
#: before it bisects on from there itself; level 0 is [0, 1] (clarabel does every step).
CONFIRM_LEVELS = (30, 27, 22, 14, 0)


def _bisect_statuses(lo: float, hi: float, steps: int, status_at) -> list[tuple[float, float]]:
    """``steps`` bisection steps on [lo, hi] (held at lo, not at hi): ``status_at(mid)`` says
    whether the formation is held ('feasible') at the fraction mid. Returns the bracket after
    every step."""
    brackets = []
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if status_at(mid) == "feasible":
            lo = mid
        else:
            hi = mid
        brackets.append((lo, hi))
    return brackets


def release_fraction(part: Part, device: Device, label: str, x: np.ndarray, b: np.ndarray, mu: float,
                     steps: int = BISECTION_STEPS, brackets: list[tuple[float, float]] | None = None) -> float:
    """The fraction h of the motion x -> b (degrees) where friction ``mu`` stops holding state
    ``label``'s formation: the end ``hi`` of a ``steps``-step bisection of [0, 1] that keeps the
    formation held (clarabel 'feasible') at ``lo`` and not held at ``hi``.

    The bisection first runs on the vectorised closed form (:func:`held_margins`, 2**BISECTION_ROUND - 1
    points per batch: every midpoint the next BISECTION_ROUND steps can visit; :func:`release_brackets`
    runs many such bisections side by side). Clarabel has the
    final word: it must find the formation held at the bracket's ``lo`` and not held at its ``hi``
    (wherever the bisection evaluated them), first for the final bracket, else for a coarser one of
    the same bisection (CONFIRM_LEVELS), from which clarabel bisects on by itself. The midpoints are
    dyadic fractions, so every bisection visits bit-identical configurations: with one crossing on
    the confirmed bracket, the result is the all-clarabel bisection's. ``brackets`` is the closed
    form's bisection of this motion if the caller has it (:func:`release_brackets`' answer).

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> h = release_fraction(default_part(), Device(), "L:1-2", np.array([60.0, 40.0]), np.array([80.0, 40.0]), 0.3)
    >>> 0.0 < h < 1.0
    True
    """
    x, b = np.asarray(x, dtype=float), np.asarray(b, dtype=float)
    brackets = release_brackets(part, label, [(x, b)], mu, steps)[0] if brackets is None else brackets
    seen: dict[float, str] = {}

    def clarabel_status(t: float) -> str:
        if t not in seen:
            seen[t] = formation_held(part, device, label, x + t * (b - x), mu).status
        return seen[t]

    for level in sorted({min(level, steps) for level in CONFIRM_LEVELS}, reverse=True):
        lo, hi = brackets[level]
        if (lo == 0.0 or clarabel_status(lo) == "feasible") and (hi == 1.0 or clarabel_status(hi) != "feasible"):
            return (_bisect_statuses(lo, hi, steps - level, clarabel_status)[-1] if level < steps else (lo, hi))[1]
    raise AssertionError("unreachable: level 0 is always confirmed")  # pragma: no cover


def release_brackets(part: Part, label: str, motions: list[tuple[np.ndarray, np.ndarray]], mu: float,
                     steps: int = BISECTION_STEPS) -> list[list[tuple[float, float]]]:
    """The closed form's bisection of :func:`release_fraction` on each motion (x, b) (degrees): the
    bracket [lo, hi] of [0, 1] before and after each of ``steps`` steps. The bisections run side by
    side, each round judging the next midpoints of all motions in one :func:`held_margins` call
    (row by row, so each bracket is the one a bisection of its own gives); fewer levels per round
    when many motions share it, since the batch's cost then grows with its points.

    >>> from palmopt.parts import default_part
    >>> motions = [(np.array([60.0, 40.0]), np.array([80.0, 40.0])), (np.array([55.0, 45.0]), np.array([80.0, 45.0]))]
    >>> both = release_brackets(default_part(), "L:1-2", motions, 0.3)
    >>> both == [release_brackets(default_part(), "L:1-2", [m], 0.3)[0] for m in motions], len(both[0])
    (True, 31)
    """
    out: list[list[tuple[float, float]] | None] = [None] * len(motions)
    pending = [(n, np.asarray(x, dtype=float), np.asarray(b, dtype=float), [(0.0, 1.0)]) for n, (x, b) in enumerate(motions)]
    levels = BISECTION_ROUND if len(pending) <= 1 else (3 if len(pending) <= 4 else 2)
    while pending:
        rounds, points = [], []
        for n, x, b, brackets in pending:
            lo, hi = brackets[-1]
            r = min(levels, steps + 1 - len(brackets))
            count = 2 ** r
            fractions = lo + (hi - lo) * np.arange(1, count) / count  # exact: lo and hi are dyadic
            rounds.append((r, fractions))
            points.append(x[None, :] + fractions[:, None] * (b - x)[None, :])
        status, _ = held_margins(part, label, np.concatenate(points) if len(points) > 1 else points[0], mu)
        status = status.tolist()
        start, still = 0, []
        for (n, x, b, brackets), (r, fractions) in zip(pending, rounds):
            lo, hi = brackets[-1]
            at = dict(zip(fractions.tolist(), status[start:start + len(fractions)]))
            start += len(fractions)
            brackets += _bisect_statuses(lo, hi, r, at.__getitem__)
            if len(brackets) <= steps:
                still.append((n, x, b, brackets))
            else:
                out[n] = brackets
        pending = still
    return out  # type: ignore[return-value]


def _held_closed_form(part: Part, device: Device, label: str, q: np.ndarray, mu: float) -> str:
    """The closed form's status ('feasible', 'infeasible' or 'uncertain') of holding ``label``'s
    formation at configuration ``q`` (degrees) with friction ``mu``."""
    return held_closed_form(part, device, label, [q], mu)[0]


#: Rows of one vectorised closed-form call of :func:`held_closed_form`: a larger batch is split (the
#: statuses are row by row), which bounds the memory of the call's (rows, 28, 6) intermediate arrays.
CLOSED_FORM_ROWS = 4096


def held_closed_form(part: Part, device: Device, label: str, qs, mu: float) -> list[str]:
    """:func:`_held_closed_form` at each configuration of ``qs`` (degrees), in vectorised calls
    of formulations' closed form on :func:`held_margins`' formation arrays (at most
    ``CLOSED_FORM_ROWS`` rows each; each status is the one a call of its own gives).

    >>> from palmopt.parts import default_part
    >>> held_closed_form(default_part(), Device(), "L:1-2", [(30.0, 50.0), (60.0, 60.0)], 0.0)  # a state there; not
    ['feasible', 'infeasible']
    """
    points = np.asarray(qs, dtype=float).reshape(-1, 2)
    if not len(points):
        return []
    _check_configurations(device, points)  # a configuration outside the device is the caller's error, said as such
    out: list[str] = []
    for start in range(0, len(points), CLOSED_FORM_ROWS):  # the same statuses as flush_formation's (54,000 compared)
        out += held_margins(part, label, points[start:start + CLOSED_FORM_ROWS], mu)[0].tolist()
    return out


def _check_configurations(device: Device, qs: np.ndarray) -> None:
    """Raise :meth:`Device.configuration`'s error for the first row of ``qs`` ((N, 2) degrees) it
    refuses (:meth:`Device.accepts`: its tests, on the whole array at once)."""
    ok = device.accepts(qs[:, 0], qs[:, 1])
    if not ok.all():
        device.configuration(*(float(v) for v in qs[int(np.argmin(ok))]))
        raise AssertionError("unreachable: Device.configuration refuses what its tests refuse")  # pragma: no cover


class QuickCheck(NamedTuple):
    """One transition crossing for :func:`quick_rejects`: state ``label`` crosses its boundary at
    ``crossing_deg`` and is relied on to have left by ``until_deg``; ``expected`` is the state it
    must land in (the release landings are checked only with it and a region map);
    ``held_at_until`` the closed form's status at ``until_deg`` with mu_max if the caller has it."""

    label: str
    crossing_deg: tuple[float, float]
    until_deg: tuple[float, float]
    expected: str | None = None
    held_at_until: str | None = None


def quick_reject(part: Part, device: Device, mu_max: float, label: str, crossing_deg: tuple[float, float],
                 until_deg: tuple[float, float], calibration_deg: float = 0.0, expected: str | None = None,
                 region_map: dict | None = None, held_at_until: str | None = None) -> str:
    """Necessary conditions of :func:`certify_transition`, cheap enough for the search (closed form
    only, no solver): the closed form says mu_max cannot hold the old formation at ``until_deg``;
    both palms are steep enough on the part of the release stretch where the closed form still
    holds the formation (sampled, so the stretch checked lies inside the true one); and, when
    ``expected`` and ``region_map`` are given, the descent from sampled release points on that
    stretch lands in ``expected``. Returns why the transition cannot be certified ("" if it may be).
    ``held_at_until`` is the closed form's status at ``until_deg`` if the caller has it
    (:func:`held_closed_form` at mu_max, computed for many transitions at once). The one-crossing
    case of :func:`quick_rejects`.
    """
    check = QuickCheck(label, crossing_deg, until_deg, expected, held_at_until)
    return quick_rejects(part, device, mu_max, [check], calibration_deg, region_map)[0]


def quick_rejects(part: Part, device: Device, mu_max: float, checks: list[QuickCheck], calibration_deg: float = 0.0,
                  region_map: dict | None = None) -> list[str]:
    """:func:`quick_reject` of each crossing of ``checks``, the closed-form tests of all of them
    batched: the holds at their ends one vectorised call per state, then their release stretches'
    ``QUICK_SPAN_SAMPLES`` samples one call per state (:func:`held_spans`); the release landings
    only for the crossings still unrefused. Each answer is the one a call of its own gives (the
    closed form works row by row).

    >>> from palmopt.parts import default_part
    >>> checks = [QuickCheck("L:1-2", (60.0, 40.0), (80.0, 40.0)), QuickCheck("L:1-2", (60.0, 12.0), (80.0, 12.0))]
    >>> quick_rejects(default_part(), Device(), 0.3, checks, 1.0)
    ['', 'a palm is flatter than atan(mu_max) + calibration = 17.7 deg where L:1-2 moves']
    """
    out = [""] * len(checks)
    if mu_max <= 0:
        return out
    steep = math.degrees(math.atan(mu_max)) + calibration_deg
    live = []
    for n, c in enumerate(checks):
        if min(c.crossing_deg) < steep:
            out[n] = f"a palm is flatter than atan(mu_max) + calibration = {steep:.3g} deg where {c.label} moves"
        else:
            live.append(n)
    held = _held_at_ends(part, device, mu_max, [checks[n] for n in live])
    moving = []
    for n, status in zip(live, held):
        if status != "infeasible":
            c = checks[n]
            out[n] = f"friction up to mu_max = {mu_max:g} may hold {c.label} at {tuple(round(v, 3) for v in c.until_deg)}"
        else:
            moving.append(n)
    spans = held_spans(part, device, mu_max, [(checks[n].label, checks[n].crossing_deg, checks[n].until_deg) for n in moving])
    landing = []
    for n, held_until in zip(moving, spans):
        c = checks[n]
        if min(held_until) < steep:
            out[n] = (f"a palm is flatter than atan(mu_max) + calibration = {steep:.3g} deg where {c.label} may be released "
                      f"(before {tuple(held_until.round(3))})")
        elif c.expected is not None and region_map is not None:
            landing.append((n, held_until))
    reasons = _release_reasons(part, device, [(checks[n], held_until) for n, held_until in landing], region_map) if landing else []
    for (n, _), why in zip(landing, reasons):
        out[n] = why
    return out


def _held_at_ends(part: Part, device: Device, mu_max: float, checks: list[QuickCheck]) -> list[str]:
    """Each check's ``held_at_until``, the closed form's status at its ``until_deg`` (one
    vectorised call per state for those that do not give it)."""
    held = [c.held_at_until for c in checks]
    missing: dict[str, list[int]] = {}
    for n, c in enumerate(checks):
        if c.held_at_until is None:
            missing.setdefault(c.label, []).append(n)
    for label, ns in missing.items():
        for n, status in zip(ns, held_closed_form(part, device, label, [checks[n].until_deg for n in ns], mu_max)):
            held[n] = status
    return held  # type: ignore[return-value]


#: The samples of :func:`held_spans` judged in stages, up to the first not held: [0, 1), [1, 8), [8, 24).
#: The cost of a call is mostly per row when a state's stretches are judged together, and most
#: stretches are let go early (a third at the first sample on the house's carries at mu 0.3).
SPAN_STAGES = (1, 8)


def held_spans(part: Part, device: Device, mu: float,
               stretches: list[tuple[str, tuple[float, float], tuple[float, float]]]) -> list[np.ndarray]:
    """Per release stretch (label, crossing x, until u) (degrees), the last of its
    ``QUICK_SPAN_SAMPLES`` samples ``x + t (u - x)`` (t = 1/QUICK_SPAN_SAMPLES, ..., 1) before the
    first where the closed form does not hold ``label``'s formation with friction ``mu`` (``x``
    if that is the first): the end of the stretch where it may still be held. The samples of all
    stretches of one state are judged in one vectorised call (:func:`held_closed_form`) per
    stage of ``SPAN_STAGES``, each stage for the stretches held at every sample before it.

    >>> from palmopt.parts import default_part
    >>> stretches = [("L:1-2", (60.0, 40.0), (80.0, 40.0)), ("L:1-2", (50.0, 45.0), (80.0, 45.0))]
    >>> [q.round(3).tolist() for q in held_spans(default_part(), Device(), 0.3, stretches)]
    [[79.167, 40.0], [76.25, 45.0]]
    """
    ts = np.linspace(0.0, 1.0, QUICK_SPAN_SAMPLES + 1)[1:]
    out: list[np.ndarray] = [np.empty(0)] * len(stretches)
    by_label: dict[str, list[int]] = {}
    for n, (label, _, _) in enumerate(stretches):
        by_label.setdefault(label, []).append(n)
    bounds = [0, *(k for k in SPAN_STAGES if k < len(ts)), len(ts)]
    for label, ns in by_label.items():
        x = np.array([stretches[n][1] for n in ns], dtype=float)
        u = np.array([stretches[n][2] for n in ns], dtype=float)
        samples = x[:, None, :] + ts[None, :, None] * (u - x)[:, None, :]  # (stretches, samples, 2)
        first_not = np.full(len(ns), len(ts))  # the first sample not held
        live = np.arange(len(ns))
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            if not len(live):
                break
            statuses = held_closed_form(part, device, label, samples[live, lo:hi].reshape(-1, 2), mu)
            held = np.array(statuses).reshape(len(live), hi - lo) == "feasible"
            let_go = ~held.all(axis=1)
            first_not[live[let_go]] = lo + np.argmin(held[let_go], axis=1)
            live = live[~let_go]
        for k, n in enumerate(ns):
            out[n] = samples[k, first_not[k] - 1] if first_not[k] else x[k]
    return out


def _release_reasons(part: Part, device: Device, stretches: list[tuple[QuickCheck, np.ndarray]], region_map: dict) -> list[str]:
    """Per (check, held_until): why a release of the check's state at one of ``RELEASE_SAMPLES``
    points from its crossing to ``held_until`` (each a millionth of a degree past, along the
    motion) does not land in its expected state ("" if every one does; the first failing
    sample's reason, from :func:`release_landing`). The samples the vectorised rule finds
    certainly landing right (:func:`palmopt.impact.released_into`, one call per state and expected
    state) are not asked."""
    ts = np.linspace(0.0, 1.0, RELEASE_SAMPLES)
    samples = []
    for check, held_until in stretches:
        x, u = np.asarray(check.crossing_deg, dtype=float), np.asarray(check.until_deg, dtype=float)
        step_past = 1e-6 * (u - x) / max(float(np.hypot(*(u - x))), 1e-12)
        samples.append((x, u, (x + step_past) + ts[:, None] * (held_until - x)))  # (the loop's floats: row by row)
    settled: list[np.ndarray] = [np.empty(0, dtype=bool)] * len(stretches)
    groups: dict[tuple[str, str], list[int]] = {}
    for n, (check, _) in enumerate(stretches):
        groups.setdefault((check.label, check.expected), []).append(n)  # type: ignore[arg-type]
    for (label, expected), ns in groups.items():
        fine = released_into(part, device, label, expected, np.concatenate([samples[n][2] for n in ns]))
        for k, n in enumerate(ns):
            settled[n] = fine[k * len(ts):(k + 1) * len(ts)]
    out = []
    for (check, _), (x, u, qs), fine in zip(stretches, samples, settled):
        why = ""
        for q, sure in zip(qs, fine.tolist()):
            if not sure:
                why = release_landing(part, device, check.label, check.expected, q, x, u, region_map)[1]  # type: ignore[arg-type]
                if why:
                    break
        out.append(why)
    return out


def release_landing(part: Part, device: Device, label: str, expected: str, q: np.ndarray, x: np.ndarray,
                    b: np.ndarray, region_map: dict | None) -> tuple[object, str, PotentialCurve, float]:
    """Where state ``label`` lands when friction lets it go at ``q`` on the motion that crossed its
    boundary at ``x`` towards ``b``: (the landing State, or None if it is not yet past the boundary;
    "" or why it does not land in ``expected``; the potential curve at ``q``; the old state's
    orientation there). A landing in another label counts as ``expected``
    when, carried to ``b``, both end in the same state (a formation change on the way)."""
    curve, theta, past, (target, kind, _) = _released(part, device, label, q)
    if not past:
        return None, "", curve, theta  # the region map's crossing is within its 0.01-degree tolerance: not past it yet
    if target is not None and region_map is not None and expected not in target.identities:
        ahead = _walk_end(region_map, target.label, (float(q[0]), float(q[1])), (float(b[0]), float(b[1])))
        nominal = _walk_end(region_map, expected, (float(x[0]), float(x[1])), (float(b[0]), float(b[1])))
        if ahead is not None and ahead == nominal:
            return target, "", curve, theta
    if target is None or expected not in target.identities:
        return target, f"released at {tuple(np.round(q, 3))} {label} ends in {target.label if target else kind}, not {expected}", curve, theta
    return target, "", curve, theta


def _released(part: Part, device: Device, label: str, q: np.ndarray):
    """(the potential curve at ``q``, the orientation of ``label``'s flush edge there, whether the
    state is gone there, and if so the frictionless descent from it: landing State, kind, why)."""
    palm, edge = _palm_edge(label)
    curve = release_curve(part, device.configuration(float(q[0]), float(q[1])))
    theta = next(bp.theta for bp in curve.breakpoints if bp.edge_on(palm) == edge)
    still = release_find(curve, device, frozenset({label}))
    if still is not None and still.on_palms:
        return curve, theta, False, (None, "", "")
    return curve, theta, True, release_descent(curve, device, theta)


#: Walks kept (their final labels): a certification walks the same nominal motion for every
#: release sample that lands under another label.
WALKS_KEPT = 64
_WALKS = Memo(WALKS_KEPT)


def _walk_end(region_map: dict, label: str, start: tuple[float, float], end: tuple[float, float]) -> str | None:
    """``walk(region_map, label, start, end).final_label``, once per region map, label and motion
    among the last ``WALKS_KEPT`` (a walk is a pure function of them)."""
    return _WALKS.lookup((id(region_map), label, start, end), lambda: walk(region_map, label, start, end).final_label,
                         region_map)


class Prepared(NamedTuple):
    """Answers for one :func:`certify_transition` that its caller computed in a batch with other
    transitions' (:func:`palmopt.graph.transition_graph`), each the very answer the certification
    would compute itself; a field left at its default (None, or MISSING for ``motion_impact``,
    whose None is an answer) is not prepared: the certification computes it.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> part, device, crossing, end = default_part(), Device(), (15.944, 20.925), (14.591, 17.16)
    >>> ready = Prepared(end=end_hold(part, device, "L:2-3", np.array(end), 0.0))
    >>> ready.motion_impact is MISSING, ready.brackets is None     # not prepared
    (True, True)
    >>> alone = certify_transition(part, device, 0.0, "L:2-3", "L:1-2", crossing, end)
    >>> certify_transition(part, device, 0.0, "L:2-3", "L:1-2", crossing, end, prepared=ready).to_dict() == alone.to_dict()
    True
    """

    #: :func:`end_hold`'s (formation, clarabel's must-move answer) at the end
    end: tuple[fm.ContactFormation, fm.Result] | None = None
    #: :func:`release_brackets`' closed-form bisection of the motion (with friction)
    brackets: list[tuple[float, float]] | None = None
    #: the impact descent released on the motion (:func:`palmopt.impact.transition_impact`; None
    #: without a release, a landing or an answer from the impact's solver); MISSING: not prepared
    motion_impact: ImpactDescent | None | Missing = MISSING


def is_modelled_motion(mode: tuple[str, ...], labels: tuple[str, ...], support: set[str]) -> bool:
    """Whether a contact mode is the motion the low-energy model follows.

    The support contacts (the flush edge's end that stays on its palm, and the vertex on the other
    palm) keep contact and slide; no contact sticks, except when the support vertex is the same
    vertex on both palms (in the hinge): then rolling about it, with both of its contacts sticking,
    is exactly the modelled rotation.

    >>> is_modelled_motion(("separate", "slide+", "slide-"), ("L:1", "L:2", "R:3"), {"L:2", "R:3"})
    True
    >>> is_modelled_motion(("separate", "stick", "separate"), ("L:1", "L:2", "R:3"), {"L:2", "R:3"})
    False
    >>> is_modelled_motion(("separate", "stick", "stick"), ("L:0", "L:1", "R:1"), {"L:1", "R:1"})
    True
    """
    hinge_vertex = len({lab.split(":")[1] for lab in support}) == 1
    sticking = {lab for m, lab in zip(mode, labels) if m == "stick"}
    if sticking and not (hinge_vertex and sticking == support):
        return False
    return all(not (lab in support and m == "separate") for m, lab in zip(mode, labels))


def certify_transition(part: Part, device: Device, mu_max: float, label: str, expected: str,
                       crossing_deg: tuple[float, float], end_deg: tuple[float, float],
                       calibration_deg: float = 0.0, region_map: dict | None = None,
                       friction_margin: bool = True, prepared: Prepared | None = None) -> TransitionCertificate:
    """Certify that state ``label``, crossing its boundary at ``crossing_deg`` on the way to
    ``end_deg``, ends in ``expected`` for every mu in [0, mu_max] (see the module docstring).

    With ``friction_margin`` false the certificate's ``friction_margin`` (a number reported, not
    a test: clarabel's root search for mu_min, most of a frictionless certification) is left for
    :func:`add_friction_margin`; every other field, and the verdict, are the same. ``prepared``
    holds answers the caller computed in a batch with other transitions (:class:`Prepared`), used
    in place of computing them again."""
    x, b = np.asarray(crossing_deg, dtype=float), np.asarray(end_deg, dtype=float)
    palm, edge = _palm_edge(label)
    cert = TransitionCertificate(False, end_deg=(float(b[0]), float(b[1])))
    # 1. must move by the end of the move (formation_held's program; the same formation gives mu_min)
    prepared = prepared if prepared is not None else Prepared()
    end_formation, at_end = prepared.end if prepared.end is not None else end_hold(part, device, label, b, mu_max)
    cert.must_move_status = at_end.status
    if not must_move(at_end):
        cert.reason = (f"friction up to mu_max = {mu_max:g} can hold {label} at {tuple(b.round(3))}" if at_end.status == "feasible"
                       else f"whether friction holds {label} at {tuple(b.round(3))} is uncertain")
        return cert
    if at_end.certificate is not None and at_end.certificate.wrench is not None:
        cert.farkas_wrench = [float(v) for v in at_end.certificate.wrench]
    if friction_margin:
        cert.friction_margin = _friction_margin(end_formation, mu_max)
    else:
        cert.margin_due = (label, mu_max)
    # 2. the release stretch [X, X_mu]
    if mu_max > 0:
        x_mu = x + release_fraction(part, device, label, x, b, mu_max, brackets=prepared.brackets) * (b - x)
    else:
        x_mu = x
    cert.release_span_deg = ((float(x[0]), float(x[1])), (float(x_mu[0]), float(x_mu[1])))
    steep = math.degrees(math.atan(mu_max)) + calibration_deg
    if mu_max > 0 and min(x[0], x[1], x_mu[0], x_mu[1]) < steep:
        cert.reason = (f"a palm is flatter than atan(mu_max) + calibration = {steep:.3g} deg where {label} may be released "
                       f"(between {tuple(x.round(3))} and {tuple(x_mu.round(3))}); the part could stop anywhere on it")
        return cert
    step_past = 1e-6 * (b - x) / max(float(np.hypot(*(b - x))), 1e-12)
    releases = [x + step_past + t * (x_mu - x) for t in np.linspace(0.0, 1.0, RELEASE_SAMPLES)] if mu_max > 0 else [x + step_past]
    modes_seen: set[str] = set()
    for q in releases:
        config = device.configuration(float(q[0]), float(q[1]))
        target, why, curve, theta = release_landing(part, device, label, expected, q, x, b, region_map)
        if why:
            cert.reason = why
            return cert
        if target is None:
            continue
        if expected not in target.identities:
            # released later, it landed where the expected state continues under another label
            nominal = _walk_end(region_map, expected, (float(x[0]), float(x[1])), (float(b[0]), float(b[1])))
            target = next((s for s in stable_states(part, device, device.configuration(*map(float, b)))
                           if s.label == nominal), target)
            expected = target.label
        if cert.landing is None:
            cert.landing = target.label
            before = part.mass * GRAVITY * curve.height(theta)
            cert.released_energy_j = float(before - target.potential)
            cert.barrier_j = _barrier(curve, target.theta, theta, part)
        if mu_max > 0:
            _keep_least_impact_margin(cert, _impact_at(part, device, config, label))
        # 3. the consistent modes from rest
        if mu_max > 0:
            f = flush_formation(part, config, palm, edge)
            analysis = fm.enumerate_modes(f.contact_formation(part, mu_max), mu=(0.0, mu_max))
            other = "R" if palm == "L" else "L"
            # the edge end that stays on the palm: i if the part descends towards larger theta
            k = next(n for n, bp in enumerate(curve.breakpoints) if bp.edge_on(palm) == edge)
            before, _ = curve.slopes_at_breakpoint(k)
            staying = edge[0] if before < 0 else edge[1]
            support = {lab for lab in f.labels if lab.startswith(other)} | {f"{palm}:{staying}"}
            for mode in analysis.possible + analysis.doubtful:
                modes_seen.add(" ".join(f"{lab}={m}" for lab, m in zip(f.labels, mode)))
                if all(m == "stick" for m in mode):
                    continue
                if not is_modelled_motion(mode, f.labels, support):
                    cert.modes = sorted(modes_seen)
                    cert.reason = (f"released at {tuple(np.round(q, 3))} friction admits the mode "
                                   f"{' '.join(f'{lab}={m}' for lab, m in zip(f.labels, mode))}, whose landing is not modelled")
                    return cert
    cert.modes = sorted(modes_seen)
    on_motion = prepared.motion_impact if prepared.motion_impact is not MISSING else _impact_on_motion(part, device, label, x, b)
    _keep_least_impact_margin(cert, on_motion)
    scale = part.mass * GRAVITY * part.diameter
    if cert.impact_energy_margin_j is not None:
        cert.overshoot_risk = cert.impact_energy_margin_j < OVERSHOOT_MARGIN_FRACTION * scale
    else:
        cert.overshoot_risk = cert.energy_margin_j is not None and cert.energy_margin_j < ENERGY_MARGIN_FRACTION * scale
    if ENFORCE_OVERSHOOT and cert.overshoot_risk:
        margin = cert.impact_energy_margin_j
        cert.reason = (f"{label} may overshoot its landing state {cert.landing}: impact energy margin "
                       + (f"{margin * 1000:.3g} mJ" if margin is not None else "unknown")
                       + f" < {OVERSHOOT_MARGIN_FRACTION:g} m g d = {OVERSHOOT_MARGIN_FRACTION * scale * 1000:.3g} mJ"
                       + (f" (past the barrier it reaches {cert.overshoot_beyond})" if cert.overshoot_beyond else ""))
        return cert
    cert.certified = True
    return cert


def _friction_margin(end_formation: fm.ContactFormation, mu_max: float) -> float | None:
    """mu_min - mu_max of the end formation (clarabel's :func:`formulations.min_friction`), None
    without a finite mu_min."""
    mu_min = fm.min_friction(end_formation)
    if mu_min.status == "feasible" and mu_min.value is not None and math.isfinite(mu_min.value):
        return float(mu_min.value) - mu_max
    return None


def add_friction_margin(part: Part, device: Device, cert: TransitionCertificate) -> TransitionCertificate:
    """``cert`` with the friction margin :func:`certify_transition` left out when asked to
    (``friction_margin=False``) computed now, as it would have been (the same end formation:
    :func:`end_hold`); ``cert`` itself when none is due."""
    if cert.margin_due is not None:
        label, mu_max = cert.margin_due
        cert.friction_margin = _friction_margin(end_hold(part, device, label, np.asarray(cert.end_deg), mu_max)[0], mu_max)
        cert.margin_due = None
    return cert


#: End formations kept (keyed on part, device, label, end and mu_max), with clarabel's answer
#: whether mu_max holds them. The graph hands its certifications the ones :func:`prepare_ends`
#: computes (:attr:`Prepared.end`), so this memo earns its keep through :func:`add_friction_margin`,
#: which asks again for the end formation of a certification made with ``friction_margin=False``
#: (the planner's).
END_FORMATIONS_KEPT = 256
_END_FORMATIONS = Memo(END_FORMATIONS_KEPT)


def end_hold(part: Part, device: Device, label: str, end: np.ndarray, mu_max: float) -> tuple[fm.ContactFormation, fm.Result]:
    """The contact formation (friction ``mu_max``) of flush state ``label`` at configuration ``end``
    (degrees), whose least friction the certificate reports, and clarabel's answer whether mu_max
    holds it (:func:`formation_held`'s program); the same objects for the same arguments while kept."""
    e0, e1 = float(end[0]), float(end[1])
    return _END_FORMATIONS.lookup((id(part), device, label, e0, e1, float(mu_max)),
                                  lambda: _formation_and_hold(part, device, label, (e0, e1), mu_max), part)


def prepare_ends(part: Part, device: Device, label: str, ends: list[np.ndarray], mu_max: float
                 ) -> list[tuple[fm.ContactFormation, fm.Result] | None]:
    """The end formations of state ``label``'s transitions ending at ``ends`` with clarabel's
    must-move answers (:func:`end_hold`, for :attr:`Prepared.end`); for those the part must leave
    (:func:`must_move`), their minimum friction's closed-form parts are prepared in one batch
    (:func:`formulations.friction.prepare_min_friction`). None for an end without a formation (a
    PalmoptError): its certification meets the error itself."""
    out: list[tuple[fm.ContactFormation, fm.Result] | None] = []
    for end in ends:
        try:
            out.append(end_hold(part, device, label, end, mu_max))
        except PalmoptError:
            out.append(None)
    formations = [pair[0] for pair in out if pair is not None and must_move(pair[1])]
    if formations:
        prepare_min_friction(formations)
    return out


def must_move(held: fm.Result) -> bool:
    """Whether clarabel's answer ``held`` (:func:`end_hold`'s) proves the formation cannot be held:
    the certification goes on past its must-move check.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> [must_move(end_hold(default_part(), Device(), "L:2-3", np.array([14.591, 17.16]), mu)[1]) for mu in (0.0, 0.3)]
    [True, False]
    """
    return held.status == "infeasible" and held.certificate_ok


def _impact_at(part: Part, device: Device, config, label: str) -> ImpactDescent | None:
    try:
        return impact_descent(part, device, config, label)
    except MechanicsError:
        return None


def _impact_on_motion(part: Part, device: Device, label: str, x: np.ndarray, b: np.ndarray) -> ImpactDescent | None:
    try:
        return transition_impact(part, device, label, (float(x[0]), float(x[1])), (float(b[0]), float(b[1])))
    except MechanicsError:
        return None


def _keep_least_impact_margin(cert: TransitionCertificate, descent: ImpactDescent | None) -> None:
    """Record ``descent``'s impact energy margin in ``cert`` if it is the least seen so far."""
    if descent is None or not math.isfinite(descent.impact_energy_margin_j):
        return
    if cert.impact_energy_margin_j is None or descent.impact_energy_margin_j < cert.impact_energy_margin_j:
        cert.impact_energy_margin_j = float(descent.impact_energy_margin_j)
        cert.impact_kinetic_energy_j = float(descent.kinetic_energy_j)
        cert.overshoot_beyond = descent.beyond


def _barrier(curve: PotentialCurve, landing_theta: float, from_theta: float, part: Part) -> float:
    """Height (J) of the next barrier beyond the landing state, in the direction the part arrives."""
    direction = 1.0 if wrap(landing_theta - from_theta) < math.pi else -1.0
    tops = release_maxima(curve)
    if not tops:
        return math.inf
    ahead = min(tops, key=lambda m: wrap(direction * (m.theta - landing_theta)))
    landing_height = curve.height(landing_theta)
    return float(part.mass * GRAVITY * (ahead.height - landing_height))
