"""Monte Carlo verification of a plan: execute it many times under the uncertainty it claims to
survive, and count how often the part ends where the plan says.

Every trial draws, from its own seed: the friction coefficient (the first trials of every start take
mu = 0 and mu = mu_max, later ones uniform in [0, mu_max]; or cycled from ``mu_values``), constant
per-palm calibration errors uniform within +-calibration_deg, and a speed scale uniform in
[0.9, 1.1]. Starts cycle through every start state the plan claims, plus random drops at the start
configuration. A trial succeeds when the final label equals ``plan["final"]["label"]`` and no
flag (fell_out, jammed, not_at_rest) is raised. A trial is fully described by its
:class:`TrialSpec`; :func:`run_trial` replays it alone.

>>> from palmopt.sim.plan import one_waypoint_plan
>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> sq = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]], mu_max=0.1)
>>> plan = one_waypoint_plan(sq, Device(), (45, 45), [("L:3-0|R:0-1", 45.0, (0.0, 0.014142))], (40, 50), "L:3-0|R:0-1")
>>> report = verify(plan, trials=2, seed=1, include_drops=False)
>>> [(t.spec.mu, t.success) for t in report.trials]
[(0.0, True), (0.1, True)]
"""

from __future__ import annotations

import multiprocessing
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from ..errors import SimulationError
from .execute import DROP, ExecutionResult, execute
from .plan import read_plan

SPEED_VARIATION = 0.10
#: Trials below this success rate make ``palmopt verify`` exit non-zero.
DEFAULT_THRESHOLD = 1.0


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial; ``start`` is a start-state index or -1 for a drop."""

    index: int
    seed: int
    start: int
    start_label: str
    mu: float
    calibration_offsets_deg: tuple[float, float]
    speed_scale: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "TrialSpec":
        try:
            offsets = tuple(float(x) for x in data["calibration_offsets_deg"])
            return cls(int(data["index"]), int(data["seed"]), int(data["start"]), str(data["start_label"]),
                       float(data["mu"]), (offsets[0], offsets[1]), float(data["speed_scale"]))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise SimulationError(f"a trial needs index, seed, start, start_label, mu, calibration_offsets_deg and speed_scale: {exc!r}") from None


@dataclass(frozen=True)
class TrialRecord:
    """One trial: its spec, the simulated outcome, and whether it met the plan's claim."""

    spec: TrialSpec
    success: bool
    start_label_sim: str | None
    final_label: str | None
    flags: tuple[str, ...]
    labels: tuple[str | None, ...]
    first_unexpected: int | None  # 1-based waypoint whose label the plan's steps did not expect
    sim_time_s: float
    wall_time_s: float = field(compare=False)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["spec"] = self.spec.to_dict()
        return out


@dataclass(frozen=True)
class Tally:
    """Successes out of trials for one group (a start, or a band of mu)."""

    group: str
    trials: int
    successes: int

    @property
    def rate(self) -> float:
        return self.successes / self.trials if self.trials else float("nan")


@dataclass(frozen=True)
class VerifyReport:
    """All trials of a verification, with tallies per start and per mu band."""

    expected_label: str
    seed: int
    trials: tuple[TrialRecord, ...]
    by_start: tuple[Tally, ...]
    by_mu: tuple[Tally, ...]

    @property
    def successes(self) -> int:
        return sum(t.success for t in self.trials)

    @property
    def success_rate(self) -> float:
        return self.successes / len(self.trials) if self.trials else float("nan")

    @property
    def failures(self) -> list[TrialRecord]:
        return [t for t in self.trials if not t.success]

    def table(self) -> str:
        """The success table (per start, per mu band) as plain text."""
        rate = f" ({100.0 * self.success_rate:.1f}%)" if self.trials else ""
        lines = [f"expected final state {self.expected_label}: {self.successes}/{len(self.trials)} trials succeeded"
                 f"{rate}, seed {self.seed}"]
        for title, tallies in (("start", self.by_start), ("mu band", self.by_mu)):
            width = max([len(title)] + [len(t.group) for t in tallies])
            lines.append(f"  {title:<{width}}  trials  success")
            lines += [f"  {t.group:<{width}}  {t.trials:>6}  {100.0 * t.rate:6.1f}%" for t in tallies]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"expected_label": self.expected_label, "seed": self.seed, "successes": self.successes,
                "trials": [t.to_dict() for t in self.trials],
                "by_start": [asdict(t) for t in self.by_start], "by_mu": [asdict(t) for t in self.by_mu]}


def trial_specs(plan: Mapping[str, Any], trials: int, seed: int, mu_values: Sequence[float] | None = None,
                include_drops: bool = True) -> list[TrialSpec]:
    """The parameters of every trial, derived from ``seed`` alone (not from the number of workers)."""
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise SimulationError(f"trials must be a positive integer, got {trials!r}")
    view = read_plan(plan)
    starts = [(k, s.label) for k, s in enumerate(view.start_states)] + ([(-1, DROP)] if include_drops else [])
    if not starts:
        raise SimulationError("the plan claims no start state and drops are off: nothing to verify")
    if mu_values is not None and (len(mu_values) == 0 or any(not 0.0 <= m for m in mu_values)):
        raise SimulationError(f"mu_values must be a non-empty list of non-negative numbers, got {mu_values!r}")
    children = np.random.SeedSequence(seed).spawn(trials)
    specs = []
    for k, child in enumerate(children):
        rng = np.random.default_rng(child)
        block = k // len(starts)
        if mu_values is not None:
            mu = float(mu_values[block % len(mu_values)])
        else:
            mu = 0.0 if block == 0 else view.mu_max if block == 1 else float(rng.uniform(0.0, view.mu_max))
        offsets = rng.uniform(-view.calibration_deg, view.calibration_deg, size=2)
        scale = float(rng.uniform(1.0 - SPEED_VARIATION, 1.0 + SPEED_VARIATION))
        start, label = starts[k % len(starts)]
        specs.append(TrialSpec(k, int(child.generate_state(1)[0]), start, label, mu,
                               (float(offsets[0]), float(offsets[1])), scale))
    return specs


def run_trial(plan: Mapping[str, Any], spec: TrialSpec | Mapping[str, Any]) -> TrialRecord:
    """Execute one trial (replays it exactly from its spec)."""
    if not isinstance(spec, TrialSpec):
        spec = TrialSpec.from_dict(spec)
    view = read_plan(plan)
    if spec.start >= len(view.start_states):
        raise SimulationError(f"trial start {spec.start} is not one of the plan's {len(view.start_states)} start states")
    start: Any = DROP if spec.start < 0 else plan["start"]["states"][spec.start]
    result: ExecutionResult = execute(view.part, view.device, plan, spec.mu, start, spec.calibration_offsets_deg,
                                      spec.speed_scale, spec.seed)
    unexpected = None
    if view.expected is not None:
        unexpected = next((k + 1 for k, (label, allowed) in enumerate(zip(result.labels, view.expected))
                           if label not in allowed), None)
    return TrialRecord(spec, result.ok(view.final_label), result.start_label, result.final_label,
                       tuple(result.flags), tuple(result.labels), unexpected, result.sim_time_s, result.wall_time_s)


class VerifyInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`verify`: ``report`` holds the trials that had finished, ``total`` is
    the number asked for. A ``KeyboardInterrupt``, so callers that do not look inside still stop."""

    def __init__(self, report: "VerifyReport", total: int) -> None:
        super().__init__(f"interrupted: {len(report.trials)} of {total} trials done")
        self.report = report
        self.total = total


def _run_packed(args: tuple[Mapping[str, Any], TrialSpec]) -> TrialRecord:
    return run_trial(*args)


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it terminates the pool


def _serial(plan: Mapping[str, Any], specs: Sequence[TrialSpec]) -> Iterator[TrialRecord]:
    for s in specs:
        yield run_trial(plan, s)


def _pool(plan: Mapping[str, Any], specs: Sequence[TrialSpec], processes: int) -> Iterator[TrialRecord]:
    """Run trials in a spawn-context pool (safe where fork is not), yielding each as it finishes;
    the workers ignore Ctrl-C, and leaving the generator early terminates them."""
    with multiprocessing.get_context("spawn").Pool(processes, initializer=_ignore_sigint) as pool:
        yield from pool.imap_unordered(_run_packed, [(plan, s) for s in specs], chunksize=1)


def mu_band(mu: float, mu_max: float, mu_values: Sequence[float] | None = None) -> str:
    """The mu band a trial is tallied in: the exact value for given ``mu_values``, else the ends
    0 and mu_max and the thirds between them.

    >>> [mu_band(m, 0.3) for m in (0.0, 0.05, 0.15, 0.29, 0.3)]
    ['mu=0', '0<mu<0.1', '0.1<=mu<0.2', '0.2<=mu<0.3', 'mu=0.3']
    """
    if mu_values is not None:
        return f"mu={mu:g}"
    if mu == 0.0:
        return "mu=0"
    if mu >= mu_max:
        return f"mu={mu_max:g}"
    third = int(3 * mu / mu_max)
    lo, hi = third * mu_max / 3, (third + 1) * mu_max / 3
    return f"0<mu<{hi:g}" if third == 0 else f"{lo:g}<=mu<{hi:g}"


def _tally(records: Sequence[TrialRecord], key: Any) -> tuple[Tally, ...]:
    groups: dict[str, list[bool]] = {}
    for r in records:
        groups.setdefault(key(r), []).append(r.success)
    return tuple(Tally(g, len(v), sum(v)) for g, v in groups.items())


def verify(plan: Mapping[str, Any], trials: int, seed: int, workers: int = 1, mu_values: Sequence[float] | None = None,
           include_drops: bool = True, on_trial: Callable[[TrialRecord], None] | None = None) -> VerifyReport:
    """Monte Carlo verification of ``plan`` (see the module docstring).

    Parameters
    ----------
    plan
        A ``palmopt-plan/1`` dict.
    trials
        Number of trials.
    seed
        Seeds every trial; the report does not depend on ``workers``.
    workers
        Processes; above 1 a spawn-context multiprocessing pool is used.
    mu_values
        Friction coefficients to cycle through instead of the default draw.
    include_drops
        Whether random drops join the claimed start states.
    on_trial
        Called in this process with each trial as it finishes (in the order they finish when
        ``workers`` > 1), e.g. a progress bar's ``callback`` (:mod:`palmopt.progress`).

    Raises
    ------
    VerifyInterrupted
        On Ctrl-C: a ``KeyboardInterrupt`` whose ``report`` holds the trials that had finished (a
        pool's workers are terminated; an unfinished trial is dropped).
    """
    specs = trial_specs(plan, trials, seed, mu_values, include_drops)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SimulationError(f"workers must be a positive integer, got {workers!r}")
    view = read_plan(plan)
    runner = _serial(plan, specs) if workers == 1 else _pool(plan, specs, min(workers, len(specs)))
    records: list[TrialRecord] = []
    try:
        for record in runner:
            records.append(record)
            if on_trial is not None:
                on_trial(record)
    except KeyboardInterrupt:
        runner.close()  # terminates the pool now
        raise VerifyInterrupted(_report(view, seed, records, mu_values), len(specs)) from None
    finally:
        runner.close()
    return _report(view, seed, records, mu_values)


def _report(view: Any, seed: int, records: Sequence[TrialRecord], mu_values: Sequence[float] | None) -> VerifyReport:
    """The report of the trials in ``records``, put in spec order."""
    records = sorted(records, key=lambda r: r.spec.index)
    ordered = sorted(records, key=lambda r: r.spec.mu)  # bands in increasing mu
    by_mu = _tally(ordered, lambda r: mu_band(r.spec.mu, view.mu_max, mu_values))
    return VerifyReport(view.final_label, seed, tuple(records), _tally(records, lambda r: r.spec.start_label), by_mu)
