"""The ``palmopt`` command line: a thin layer over the library.

Every user mistake is printed as one line ``palmopt: error: ...`` on standard error with exit
code 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from .device import HOME_DEG, Device
from .errors import PalmoptError
from .part import Part
from .part_io import load_part
from .parts import default_part
from .states import State, stable_states

EXIT_USAGE = 2


class _OneLineParser(argparse.ArgumentParser):
    """argparse that reports a usage mistake in one line."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"palmopt: error: {message} (see 'palmopt {self.prog.split()[-1]} --help')\n")


def _part(path: str | None) -> Part:
    return default_part() if path is None else load_part(path)


def _states_table(part: Part, states: list[State], phi: tuple[float, float]) -> str:
    head = f"{part.name}: {len(states)} stable state(s) at phi_left = {phi[0]:g} deg, phi_right = {phi[1]:g} deg (frictionless)"
    rows = [("label", "formation", "kind", "theta deg", "com x m", "com y m", "potential J")]
    for s in states:
        rows.append((s.label, s.formation, s.kind, f"{s.theta_deg:.4f}", f"{s.com[0]:.5f}", f"{s.com[1]:.5f}", f"{s.potential:.6f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [head] + ["  ".join(c.ljust(w) if i < 3 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in rows]
    return "\n".join(lines)


def _cmd_states(args: argparse.Namespace) -> int:
    part = _part(args.part)
    device = Device()
    config = device.configuration(args.phi_left, args.phi_right)
    states = stable_states(part, device, config)
    if args.json:
        print(json.dumps({"part": part.name, "phi_left_deg": args.phi_left, "phi_right_deg": args.phi_right,
                          "states": [s.to_dict() for s in states]}, indent=2))
    else:
        print(_states_table(part, states, (args.phi_left, args.phi_right)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="palmopt", description="Sensorless two-palm parts orienting.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_OneLineParser)
    states = sub.add_parser("states", help="stable resting states of a part at a palm configuration")
    states.add_argument("part", nargs="?", metavar="PART.json", help="part file (default: the built-in house)")
    states.add_argument("--phi-left", type=float, default=HOME_DEG[0], metavar="A", help="left palm angle, degrees (default 45)")
    states.add_argument("--phi-right", type=float, default=HOME_DEG[1], metavar="B", help="right palm angle, degrees (default 45)")
    states.add_argument("--json", action="store_true", help="print JSON instead of a table")
    states.set_defaults(run=_cmd_states)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except PalmoptError as exc:
        print(f"palmopt: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
