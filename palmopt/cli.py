"""The ``palmopt`` command line: a thin layer over the library.

Every user mistake is printed as one line ``palmopt: error: ...`` on standard error with exit
code 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING, Sequence

from .device import HOME_DEG, Device
from .errors import DeviceError, NoPlanError, PalmoptError, PlanningError
from .part import Part
from .part_io import load_part
from .parts import default_part
from .states import State, stable_states

if TYPE_CHECKING:
    from .regions import BoundaryPiece, Region

EXIT_USAGE = 2
EXIT_NO_PLAN = 3


class _OneLineParser(argparse.ArgumentParser):
    """argparse that reports a usage mistake in one line."""

    def error(self, message: str) -> None:  # type: ignore[override]
        words = self.prog.split()
        command = f"palmopt {words[-1]}" if len(words) > 1 else "palmopt"
        self.exit(EXIT_USAGE, f"palmopt: error: {message} (see '{command} --help')\n")


def _part(path: str | None) -> Part:
    return default_part() if path is None else load_part(path)


def _device(args: argparse.Namespace) -> Device:
    """The device: the default one, or both palms with the --joint-limits given."""
    if getattr(args, "joint_limits", None) is None:
        return Device()
    lo, hi = args.joint_limits
    try:
        return Device(left_limits_deg=(lo, hi), right_limits_deg=(lo, hi))
    except DeviceError as exc:
        raise DeviceError(f"--joint-limits {lo:g} {hi:g}: {str(exc).replace('left joint limits', 'joint limits')}") from None


def _add_robustness_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mu-max", type=float, metavar="M", help="friction bound (default: the part's mu_max)")
    parser.add_argument("--calibration-deg", type=float, default=1.0, metavar="D", help="palm calibration error, degrees (default 1)")


def _add_device_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--joint-limits", type=float, nargs=2, metavar=("LO", "HI"),
                        help="joint limits of both palms, degrees (default 0 90)")


def _add_start_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--start-deg", type=float, nargs=2, metavar=("PHI_L", "PHI_R"),
                        help="start configuration, degrees (default: chosen by the planner)")


def _start_deg(args: argparse.Namespace, device: Device) -> tuple[float, float] | None:
    """The --start-deg configuration, checked against the device before any planning work."""
    if getattr(args, "start_deg", None) is None:
        return None
    left, right = args.start_deg
    try:
        device.configuration(left, right)
    except DeviceError as exc:
        raise DeviceError(f"--start-deg {left:g} {right:g}: {exc}") from None
    return (left, right)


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
    device = _device(args)
    config = device.configuration(args.phi_left, args.phi_right)
    states = stable_states(part, device, config)
    held = []
    if args.mu_max is not None:
        from .friction_held import friction_held

        if not 0.0 <= args.mu_max <= 2.0:
            raise PlanningError(f"--mu-max must be in [0, 2], got {args.mu_max:g}")
        held = friction_held(part, device, config, args.mu_max)
    if args.json:
        print(json.dumps({"part": part.name, "phi_left_deg": args.phi_left, "phi_right_deg": args.phi_right,
                          "states": [s.to_dict() for s in states] + [h.to_dict() for h in held]}, indent=2))
    else:
        print(_states_table(part, states, (args.phi_left, args.phi_right)))
        if args.mu_max is not None:
            print(f"friction-held with mu <= {args.mu_max:g}: {len(held)} configuration(s)")
            for h in held:
                lo, hi = h.theta_range_deg
                span = f"theta {lo:.3f} .. {hi:.3f} deg" if hi > lo else f"theta {h.theta_deg:.3f} deg"
                print(f"  {h.label:<12} {h.kind:<14} {span}")
    return 0


def _add_workers_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=1, metavar="W",
                   help="processes for the region map, the transition graph and the friction-held start "
                        "configurations (default 1; the same plan with any number)")


def _cmd_plan(args: argparse.Namespace) -> int:
    from .plan_io import save_plan
    from .planner import plan

    part = _part(args.part)
    device = _device(args)
    p = plan(part, goal=args.goal, start=args.start, mu_max=args.mu_max, calibration_deg=args.calibration_deg,
             device=device, start_deg=_start_deg(args, device), workers=args.workers)
    out = args.json or f"{part.name}.plan.json"
    save_plan(p, out)
    print(f"{part.name}: plan to {p.goal} from {'start state ' + args.start if args.start else 'an unknown start'} "
          f"at ({p.start_deg[0]:g}, {p.start_deg[1]:g}) deg; mu_max {p.mu_max:g}, calibration {p.calibration_deg:g} deg")
    print(f"start states: {', '.join(s.label for s in p.start_states)}")
    rows = [("step", "phi_left", "phi_right", "expected state(s)", "calibration margin", "friction margin",
             "robust margin", "impact margin")]
    risky = False
    for k, s in enumerate(p.steps, 1):
        fm = [r.certificate.get("friction_margin") for r in s.transitions if r.certificate.get("friction_margin") is not None]
        em = [r.certificate.get("impact_energy_margin_j") for r in s.transitions
              if r.certificate.get("impact_energy_margin_j") is not None]
        flag = any(r.certificate.get("overshoot_risk") for r in s.transitions)
        risky |= flag
        robust = s.weakest_robust_margin
        rows.append((str(k), f"{s.waypoint_deg[0]:g}", f"{s.waypoint_deg[1]:g}", ", ".join(s.expected),
                     f"{s.calibration_margin_deg:.2f} deg", f"{min(fm):.3f}" if fm else "-",
                     f"{robust:.3f}" if robust is not None else "-",
                     (f"{min(em) * 1000:.2f} mJ" + (" !" if flag else "")) if em else "-"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    if p.held_start:
        print(f"friction-held at the start, released by the first move: {', '.join(h['label'] for h in p.held_start)}")
    if risky:
        print("! impact energy margin below 0.01 m g d: the part may overshoot its landing state (benchmarks/results/overshoot_model.md)")
    print(f"wrote {out}")
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from .analyze import analyze

    device = _device(args)
    report = analyze(_part(args.part), mu_max=args.mu_max, calibration_deg=args.calibration_deg, device=device,
                     start_deg=_start_deg(args, device), workers=args.workers)
    print(json.dumps(report.to_dict(), indent=2) if args.json else report.table())
    return 0


#: Boundary pieces shorter than this (degrees) are left out of the printed regions table (not the data).
SHORTEST_PRINTED_PIECE_DEG = 1e-6


def _deg_length(x: float) -> str:
    """A boundary length for the table: 3 decimals, or 2 significant digits below 0.1 deg, so that
    a short piece never prints as zero."""
    return f"{x:.3f}" if x >= 0.1 else f"{x:.2g}"


def _deg_area(a: float) -> str:
    return f"{a:.1f}" if a >= 0.1 else f"{a:.2g}"


def _point_pair(a: Sequence[float], b: Sequence[float], length: float) -> tuple[str, str]:
    """The ends of a piece: 2 decimals, more for a short piece (one digit below its length), and
    more still (up to 7) until the two ends read differently."""
    fine = 2 if length >= 0.1 else min(7, max(2, math.ceil(-math.log10(max(length, 1e-7))) + 1))
    for digits in range(fine, 8):
        pa, pb = (f"({x:.{digits}f}, {y:.{digits}f})" for x, y in (a, b))
        if pa != pb:
            break
    return pa, pb


def _piece_row(piece: "BoundaryPiece", indent: str) -> str:
    line = piece.line
    if line.is_ring:  # the whole ring has one outcome: say where the loop is, not twice the same point
        c = line.centroid if line.length > 0 else line.interpolate(0)
        where = f"loop around ({c.x:.2f}, {c.y:.2f})"
    else:
        pa, pb = _point_pair(line.coords[0], line.coords[-1], line.length)
        where = f"from {pa} to {pb}"
    return f"{indent}{piece.outcome:<16} {_deg_length(line.length):>8} deg  {where}"


def _regions_table(region_map: "dict[str, Region]") -> str:
    """The ``palmopt regions`` table: per region its area and boundary pieces, the pieces grouped
    by polygon part and ring (outer boundary, holes) when the region has more than one ring.

    A piece whose ring has a single outcome is printed as a loop around the ring's centre; pieces
    shorter than ``SHORTEST_PRINTED_PIECE_DEG`` are left out and counted.
    """
    import shapely

    lines: list[str] = []
    for label, r in region_map.items():
        polygons = sorted(shapely.get_parts(r.geometry), key=lambda g: -g.area)
        rings = [[poly.exterior, *poly.interiors] for poly in polygons]
        flat = [ring for poly_rings in rings for ring in poly_rings]
        # each piece runs along one ring (the pieces are cut ring by ring): the nearest to its middle
        owner: list[list["BoundaryPiece"]] = [[] for _ in flat]
        for piece in r.pieces:
            mid = piece.line.interpolate(0.5, normalized=True)
            owner[min(range(len(flat)), key=lambda k: flat[k].distance(mid))].append(piece)
        total = sum(p.line.length for p in r.pieces)
        parts = f", {len(polygons)} parts" if len(polygons) > 1 else ""
        lines.append(f"{label}: area {r.geometry.area:.1f} deg^2{parts}, {len(r.pieces)} boundary piece(s), "
                     f"{_deg_length(total)} deg")
        short = [p for p in r.pieces if p.line.length < SHORTEST_PRINTED_PIECE_DEG]
        nested = len(flat) > 1
        k = 0
        for n, poly_rings in enumerate(rings, 1):
            if len(polygons) > 1:
                holes = len(poly_rings) - 1
                lines.append(f"  part {n}: area {_deg_area(polygons[n - 1].area)} deg^2" + (f", {holes} hole(s)" if holes else ""))
            for h in range(len(poly_rings)):
                shown = [p for p in owner[k] if p.line.length >= SHORTEST_PRINTED_PIECE_DEG]
                k += 1
                if nested:
                    lines.append(f"    {'outer boundary' if h == 0 else f'hole {h}'}")
                lines += [_piece_row(p, "      " if nested else "    ") for p in shown]
        if short:
            lines.append(f"    ({len(short)} piece(s) shorter than {SHORTEST_PRINTED_PIECE_DEG:g} deg not shown, "
                         f"{sum(p.line.length for p in short):.2g} deg in all)")
    return "\n".join(lines)


def _cmd_regions(args: argparse.Namespace) -> int:
    from .progress import regions_with_bar

    part = _part(args.part)
    device = _device(args)
    print(_regions_table(regions_with_bar(part, device)))  # the bar is drawn on a terminal only (palmopt.progress)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="palmopt", description="Sensorless two-palm parts orienting.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_OneLineParser)
    states = sub.add_parser("states", help="stable resting states of a part at a palm configuration")
    states.add_argument("part", nargs="?", metavar="PART.json", help="part file (default: the built-in house)")
    states.add_argument("--phi-left", type=float, default=HOME_DEG[0], metavar="A", help="left palm angle, degrees (default 45)")
    states.add_argument("--phi-right", type=float, default=HOME_DEG[1], metavar="B", help="right palm angle, degrees (default 45)")
    states.add_argument("--mu-max", type=float, metavar="M", help="also list the configurations friction up to M can hold")
    states.add_argument("--json", action="store_true", help="print JSON instead of a table")
    _add_device_options(states)
    states.set_defaults(run=_cmd_states)
    planp = sub.add_parser("plan", help="a robust sensorless plan to a goal state")
    planp.add_argument("part", nargs="?", metavar="PART.json", help="part file (default: the built-in house)")
    planp.add_argument("--goal", metavar="LABEL", help="goal state (default: the first the search reaches)")
    planp.add_argument("--start", metavar="LABEL", help="known start state (default: unknown)")
    _add_start_option(planp)
    _add_robustness_options(planp)
    planp.add_argument("--json", metavar="PLAN.json", help="where to write the plan (default: NAME.plan.json)")
    _add_workers_option(planp)
    _add_device_options(planp)
    planp.set_defaults(run=_cmd_plan)
    analyzep = sub.add_parser("analyze", help="which states a robust sensorless plan can reach from an unknown start, and why not")
    analyzep.add_argument("part", nargs="?", metavar="PART.json", help="part file (default: the built-in house)")
    _add_robustness_options(analyzep)
    _add_start_option(analyzep)
    analyzep.add_argument("--json", action="store_true", help="print JSON instead of a table")
    _add_workers_option(analyzep)
    _add_device_options(analyzep)
    analyzep.set_defaults(run=_cmd_analyze)
    regionsp = sub.add_parser("regions", help="the equivalence regions and their boundary pieces")
    regionsp.add_argument("part", nargs="?", metavar="PART.json", help="part file (default: the built-in house)")
    _add_device_options(regionsp)
    regionsp.set_defaults(run=_cmd_regions)
    for name, help_text, configure in _mounted_commands():
        configure(sub.add_parser(name, help=help_text))
    return parser


def _mounted_commands():
    """Subcommands that live in their own modules: (name, help, configure(parser)).

    Each module's ``configure_*_parser`` adds its arguments and ``set_defaults(run=...)``; the
    ``run`` function takes the parsed arguments and returns the exit code.
    """
    from .cli_batch import configure_batch_parser
    from .cli_import import configure_import_parser
    from .cli_show import configure_show_parser
    from .sim.cli_verify import configure_verify_parser

    return [
        ("verify", "execute a plan in the physics simulation (Monte Carlo)", configure_verify_parser),
        ("import", "a part file from an SVG or DXF outline", configure_import_parser),
        ("batch", "plan every part file of a folder into a resumable JSON Lines file", configure_batch_parser),
        ("show", "draw a picture of a part or a plan: potential, regions, graph, storyboard, animation", configure_show_parser),
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except NoPlanError as exc:
        print(f"palmopt: no robust plan: {exc}", file=sys.stderr)
        return EXIT_NO_PLAN
    except PalmoptError as exc:
        print(f"palmopt: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("palmopt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `palmopt states | head`: the reader is gone, stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
