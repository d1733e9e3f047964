"""``palmopt verify PLAN.json [--trials N] [--seed S] [--workers W]``: the Monte Carlo judge on the
command line, ready for palmopt.cli to mount as a subcommand::

    from .sim.cli_verify import configure_verify_parser
    configure_verify_parser(sub.add_parser("verify", help="execute a plan in the physics simulation"))

It prints the success table, writes every failing trial (seed and parameters, and the one command
that replays it) to a JSON file, and returns exit code 1 when the success rate is below
``--threshold`` (0 otherwise). ``--replay SPEC`` runs one trial from its JSON spec. On a terminal a
progress bar counts the finished trials. Ctrl-C keeps what is finished: the table and the failures
file of the finished trials, ``interrupted: N of M trials done`` on standard error, exit code 130.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from ..errors import SimulationError
from ..progress import progress
from .verify import DEFAULT_THRESHOLD, VerifyInterrupted, VerifyReport, run_trial, verify

EXIT_BELOW_THRESHOLD = 1
EXIT_INTERRUPTED = 130
MAX_PLAN_BYTES = 50_000_000


def load_plan(path: str | Path) -> dict[str, Any]:
    """Read a plan file as JSON; every problem is a one-line SimulationError.

    >>> load_plan("/nonexistent/plan.json")
    Traceback (most recent call last):
        ...
    palmopt.errors.SimulationError: cannot read plan file '/nonexistent/plan.json': No such file or directory
    """
    p = Path(path)
    try:
        if p.stat().st_size > MAX_PLAN_BYTES:
            raise SimulationError(f"plan file '{p}' is larger than {MAX_PLAN_BYTES} bytes")
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SimulationError(f"cannot read plan file '{p}': {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise SimulationError(f"plan file '{p}' is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SimulationError(f"plan file '{p}' is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    if not isinstance(data, dict):
        raise SimulationError(f"plan file '{p}' must hold a JSON object, got {type(data).__name__}")
    return data


def configure_verify_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``verify`` arguments to ``parser`` and set ``run=run_verify``."""
    parser.add_argument("plan", metavar="PLAN.json", help="plan file (palmopt-plan/1)")
    parser.add_argument("--trials", type=int, default=100, metavar="N", help="number of trials (default 100)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed of every trial (default 0)")
    parser.add_argument("--workers", type=int, default=1, metavar="W", help="processes (default 1)")
    parser.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD, metavar="P",
                        help=f"least success rate in [0, 1] for exit code 0 (default {DEFAULT_THRESHOLD:g})")
    parser.add_argument("--no-drops", action="store_true", help="only the claimed start states, no random drops")
    parser.add_argument("--failures", metavar="PATH", help="where to write the failing trials (default PLAN.failures.json)")
    parser.add_argument("--replay", metavar="SPEC", help="run the one trial given as JSON (from the failures file)")
    parser.set_defaults(run=run_verify)


def run_verify(args: argparse.Namespace) -> int:
    """Run ``palmopt verify`` for parsed arguments; returns the exit code."""
    plan = load_plan(args.plan)
    if args.replay is not None:
        try:
            spec = json.loads(args.replay)
        except json.JSONDecodeError as exc:
            raise SimulationError(f"--replay must be a trial spec as JSON: {exc.msg}") from None
        record = run_trial(plan, spec)
        print(json.dumps(record.to_dict(), indent=2))
        return 0 if record.success else EXIT_BELOW_THRESHOLD
    if not 0.0 <= args.threshold <= 1.0:
        raise SimulationError(f"--threshold must be in [0, 1], got {args.threshold}")
    known = bool(plan.get("start", {}).get("known", False)) if isinstance(plan.get("start"), dict) else False
    if known and not args.no_drops:
        print("the plan is for a known start state: no random drops")
    interrupted = False
    # a bar per finished trial on a terminal (standard error), silent when piped (palmopt.progress)
    with progress(total=args.trials, desc="trials", unit="trial") as bar:
        try:
            report = verify(plan, args.trials, args.seed, workers=args.workers,
                            include_drops=not args.no_drops and not known, on_trial=bar.callback)
        except VerifyInterrupted as stop:  # Ctrl-C: keep the trials that finished
            report, interrupted = stop.report, True
    print(report.table())
    _write_failures(args, report, interrupted)
    if interrupted:
        print(f"palmopt verify: interrupted: {len(report.trials)} of {args.trials} trials done", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0 if report.success_rate >= args.threshold else EXIT_BELOW_THRESHOLD


def _write_failures(args: argparse.Namespace, report: VerifyReport, interrupted: bool) -> None:
    """The failures file: every failing trial of ``report`` with the command that replays it."""
    failures_path = Path(args.failures) if args.failures else Path(args.plan).with_suffix(".failures.json")
    failures = [{**f.to_dict(), "command": f"palmopt verify {shlex.quote(str(args.plan))} --replay "
                 + shlex.quote(json.dumps(f.spec.to_dict()))} for f in report.failures]
    failures_path.write_text(json.dumps({"plan": str(args.plan), "seed": args.seed, "trials": args.trials,
                                         "trials_done": len(report.trials), "interrupted": interrupted,
                                         "successes": report.successes, "failures": failures}, indent=2) + "\n")
    print(f"{len(failures)} failing trial(s) written to {failures_path}")
