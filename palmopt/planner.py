"""Robust sensorless plans: palm waypoints that bring every possible start state to one goal state.

The search runs over *beliefs*: the set of states the part may be in at a waypoint. From the
start configuration, the belief is every state the part can rest in there (or the one known
start state). A move is a straight line in the (phi_L, phi_R) plane to another candidate
waypoint; each state of the belief is carried along it through the region map
(:func:`palmopt.walk.walk`). A move is kept only if it is robust for every state of the belief:

* every crossing is a labelled transition or formation change, never a palm end, a joint limit
  or an uncertain piece;
* every crossing stays on its boundary piece when the whole motion is shifted by up to
  ``calibration_deg`` on each palm (clearance along the piece of at least calibration x sqrt 2,
  divided by the sine of the crossing angle);
* every waypoint lies at least ``calibration_deg`` x sqrt 2 inside the region of each state expected
  there (the corners of the calibration box stay inside);
* every transition is certified by :mod:`palmopt.certify` for every mu in [0, mu_max]: the part
  must move, wherever friction lets it go it lands in the same state, and no pivot or lift-off is
  consistent. Certification is lazy: a candidate plan's transitions are certified after the
  search finds it (every candidate of that depth, cheapest first); a move with an uncertified
  transition is excluded and the search repeated until its cheapest candidate passes. The
  transitions' friction checks (:func:`palmopt.certify.quick_rejects`; with friction) and the
  calibration-shifted motions are made only for the moves the search may keep: each level's
  nodes are checked before the next level is made (a level resting on a failing carry is made
  again without it), so the search is the one that checking every carry gives. (Without
  friction the check, that the part must move, is a closed-form lookup made for every carry.)

Moves are searched breadth first (fewest waypoints, then least palm motion: the sum over moves of
the larger palm excursion) with a beam of the most promising beliefs per depth, so the plan is the
shortest found by that search, not a proof of global optimality. A plan found is then re-run with
:func:`palmopt.continuation.follow`, which tracks U itself instead of the region map, from every
start state, nominally and with the waypoints shifted by (+-calibration, +-calibration); a plan
that fails any of these runs is never returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely

import formulations as fm

from .certify import QuickCheck, TransitionCertificate, add_friction_margin, certify_transition, held_closed_form, quick_rejects
from .continuation import follow
from .forked import checked_workers, forked_batches, paused_gc
from .friction_held import HeldConfiguration, friction_held_many, held_beside, held_labels
from .held_start import held_outcomes, release_modes_modelled
from .device import Configuration, Device
from .errors import NoPlanError, PalmoptError, PlanningError
from .part import Part
from .regions import Region, regions
from .states import State, stable_states
from .walk import Walk, piece_path, walks_from

DEFAULT_CALIBRATION_DEG = 1.0
DEFAULT_GRID_STEP_DEG = 10.0
DEFAULT_SPEED_DEG_S = 10.0
MAX_MOVES = 8
MAX_LEVEL_NODES = 3000
#: Both palms at least this steep at the start and at every waypoint. On a flatter palm a part dropped
#: in, or arriving from a move, slides for long without friction: at mu = 0 a simulated part on a
#: 1.41-degree palm was still sliding after a 6 s pause in 35 of 200 kite trials, and drops slid off
#: (docs/experiments.md as benchmarks/experiments.py wrote it at f6c74f8, before the rule); the
#: quasistatic model assumes it has settled.
MIN_PALM_DEG = 10.0
#: The steeper palm at least this steep at the start and at every waypoint: where both palms are
#: shallow a frictionless part slides to and fro along them (benchmarks/results/settling_map.md:
#: kicked with 0.02 m g d at mu = 0, every example part came to rest within 6 s wherever one palm
#: was at least 30 degrees steep; with both palms at 10-20 degrees up to 75 % of runs did not).
MIN_STEEPER_PALM_DEG = 30.0
#: A part dropped in at an unknown start must be caught well inside the palms: the disc of the
#: part's diameter, touching both palms, reaches at most this fraction of the palm length from the
#: hinge. (In an 11-degree V the kite's drops fell off the palm ends or jammed in simulation.)
DROP_CATCH_FRACTION = 0.5
MAX_FRICTION_STARTS = 16  # with friction: the start configurations with the fewest states and held configurations
MAX_CERTIFICATION_ROUNDS = 80
#: Candidate plans of one search checked before the search is run again with what the checks refused.
MAX_CANDIDATES_PER_ROUND = 1000


@dataclass(frozen=True)
class TransitionRecord:
    """One crossing made by one start state's chain during one move.

    ``start_label`` is the plan's start state whose chain this is; ``move_label`` the state it was
    in when the move began; ``certificate`` the friction certification (:mod:`palmopt.certify`).
    """

    start_label: str
    move_label: str
    from_label: str
    to_label: str
    kind: str
    at_deg: tuple[float, float]
    calibration_margin_deg: float
    certificate: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Step:
    """A waypoint, the states expected there, and the transitions made on the way to it.

    ``robust_margins`` holds, per expected state, formulations' robust SOCP margin of its contact
    formation resting at the waypoint with mu = 0 (``status``, ``value``: the largest disturbing
    force, as a fraction of the part's weight, with torque, that the frictionless contacts still
    balance; a lower bound; ``certificate_ok``).
    """

    waypoint_deg: tuple[float, float]
    expected: tuple[str, ...]
    transitions: tuple[TransitionRecord, ...]
    calibration_margin_deg: float
    robust_margins: dict[str, dict] = field(default_factory=dict)

    @property
    def weakest_robust_margin(self) -> float | None:
        values = [m["value"] for m in self.robust_margins.values() if m.get("value") is not None]
        return min(values) if values else None


@dataclass
class Plan:
    """A robust sensorless plan. See docs/plan-format.md for its JSON form."""

    part: Part
    device: Device
    mu_max: float
    calibration_deg: float
    speed_deg_s: float
    start_deg: tuple[float, float]
    start_states: list[State]
    steps: list[Step]
    goal: str
    final: State
    held_start: list[dict] = field(default_factory=list)  # friction-held start configurations (to_dict form)
    known_start: bool = False  # the start state was given: the plan claims nothing for a part dropped in

    @property
    def waypoints(self) -> list[tuple[float, float]]:
        return [s.waypoint_deg for s in self.steps]

    @property
    def weakest_calibration_margin_deg(self) -> float:
        return min((s.calibration_margin_deg for s in self.steps), default=math.inf)

    def weakest_margins(self) -> dict[str, float | None]:
        """The smallest of each margin over the plan (None where the plan has none of that kind):
        ``calibration_deg``, ``friction`` (mu_min - mu_max where the part must move),
        ``robust`` (the resting states' SOCP margin, fraction of the weight) and ``energy_j``
        (barrier beyond the landing state minus the energy released)."""
        certs = [r.certificate for st in self.steps for r in st.transitions if r.certificate]

        def least(values):
            values = [v for v in values if v is not None and math.isfinite(v)]
            return min(values) if values else None

        return {
            "calibration_deg": least(st.calibration_margin_deg for st in self.steps),
            "friction": least(c.get("friction_margin") for c in certs),
            "robust": least(st.weakest_robust_margin for st in self.steps),
            "energy_j": least(c.get("energy_margin_j") for c in certs),
        }

    def to_json(self) -> str:
        """The plan file's text (``palmopt-plan/1``, docs/plan-format.md)."""
        import json

        from .plan_io import plan_to_dict

        return json.dumps(plan_to_dict(self), indent=2)

    @classmethod
    def from_json(cls, text: str) -> "Plan":
        """Read a plan from the text of a plan file."""
        import json

        from .plan_io import plan_from_dict

        return plan_from_dict(json.loads(text))


class _Move:
    """One move of a belief: ``final`` maps each state at its start to the state at its end,
    ``margin`` is the least calibration margin; ``records`` (one per crossing, then any
    ``extra``) are built from the carries only when asked for (the search makes far more moves
    than it ever reports)."""

    __slots__ = ("final", "margin", "_carried", "_extra", "_records")

    def __init__(self, final: dict[str, str], margin: float, carried: tuple[tuple[str, tuple, float], ...] = (),
                 extra: tuple[TransitionRecord, ...] = (), records: tuple[TransitionRecord, ...] | None = None) -> None:
        self.final, self.margin = final, margin
        self._carried, self._extra, self._records = carried, extra, records

    @property
    def records(self) -> tuple[TransitionRecord, ...]:
        if self._records is None:
            self._records = tuple(TransitionRecord(label, label, c.from_label, c.to_label or "", c.piece.kind, c.at, m)
                                  for label, crossings, m in self._carried for c in crossings) + self._extra
        return self._records

    def with_extra(self, extra: tuple[TransitionRecord, ...]) -> "_Move":
        """The same move with more records after the crossings' (the first move's releases)."""
        return _Move(self.final, self.margin, self._carried, self._extra + extra)


_UNCHECKED = object()  # a first move whose friction-held start configurations are not analysed yet


class _Search:
    """The move oracle over one region map, memoised per (state, from, to)."""

    def __init__(self, part: Part, device: Device, region_map: dict[str, Region], mu_max: float, calibration: float) -> None:
        self.part, self.device, self.region_map = part, device, region_map
        self.mu_max, self.calibration = mu_max, calibration
        self.cache: dict[tuple[str, tuple[float, float], tuple[float, float]], tuple[str | None, tuple, float, str]] = {}
        self.rejections: dict[str, int] = {}
        self.uncertified: dict[tuple[str, tuple[float, float], tuple[float, float]], str] = {}
        self.certificates: dict[tuple, TransitionCertificate] = {}
        self.held_cache: dict[tuple, tuple[frozenset[str] | None, str]] = {}
        self.held_carries: dict[tuple, list[tuple[str, tuple[float, float], tuple[float, float]]]] = {}
        self.uncertified_first: dict[tuple[tuple[float, float], tuple[float, float]], str] = {}
        self.beside: dict[tuple[str, tuple[float, float]], list[str]] = {}  # held wedges beside a state at a waypoint
        self.moves: dict[tuple[tuple[float, float], tuple[float, float]], dict[frozenset[str], tuple[_Move | None, str]]] = {}
        self.waypoints: list[tuple[float, float]] = []  # the candidate waypoints (set by _setup)
        self.waypoint_set: frozenset[tuple[float, float]] = frozenset()
        self.depths: dict[tuple[str, tuple[float, float]], float] = {}
        self.held_statuses: dict[tuple[str, tuple[float, float]], str] = {}  # at mu_max, see held_status
        self.quick: dict[QuickCheck, str] = {}  # quick_rejects' answers (see _transition_reasons)
        # successor_arrays() per waypoint and belief, and the rows of carries they are made of
        self.rows: dict[tuple[float, float], dict[frozenset[str], tuple[np.ndarray, np.ndarray]]] = {}
        self.row_arrays: dict[tuple[str, tuple[float, float]], tuple[np.ndarray, np.ndarray]] = {}
        self.bits: dict[str, int] = {}  # state label -> its bit in the beliefs' masks (see successor_arrays)
        self.names: list[str] = []  # the labels in bit order
        self.words = 1  # uint64 words per mask
        self.waypoint_index: dict[tuple[float, float], int] = {}
        self.causes: dict[str, int] = {"": 0}  # rejection cause -> id in the rows
        # (label, from) whose carries to every other waypoint are known (in ``cache``, or refused in ``uncertified``)
        self.filled: set[tuple[str, tuple[float, float]]] = set()
        self.seen_arrays: tuple | None = None  # the beliefs known at each waypoint before a level, as arrays (_reached_before)
        # per (waypoint, belief): the targets whose refused move is counted in ``rejections`` (each once)
        self.counted: dict[tuple[tuple[float, float], frozenset[str]], np.ndarray] = {}
        self.claimed: list[tuple[frozenset[str], tuple[float, float], tuple[float, float]]] = []  # moves of the last search's nodes
        self.unshifted: set[tuple[str, tuple[float, float], tuple[float, float]]] = set()  # shifted copies not walked yet
        # carries whose walks passed and crossed something, their transitions' friction checks not made yet
        # (:meth:`check_friction`; made for the moves the search claims, or when a carry is asked for)
        self.unchecked: set[tuple[str, tuple[float, float], tuple[float, float]]] = set()
        # True: check every carry's transitions as soon as it is walked (the reference the lazy checks must agree with).
        # Without friction the check is one closed-form lookup per transition: checked lazily, the four 5-vertex parts'
        # plans were no faster (benchmarks/plan_time.py --stage --mu 0 --repeat 3, with --friction-checks lazy)
        self.eager_friction = mu_max <= 0
        # moves (belief, from, to) of search nodes whose carries' friction checks and shifted copies were made and
        # held: a move refused later is taken out of the successor rows, so it is never claimed again (_breadth_first)
        self.checks_held: set[tuple[frozenset[str], tuple[float, float], tuple[float, float]]] = set()
        # per (waypoint, belief): the targets whose move's carries were friction-checked (_checked_pool)
        self.checked_moves: dict[tuple[tuple[float, float], frozenset[str]], np.ndarray] = {}
        self.followed: dict[tuple, str | None] = {}  # (label, a, b) -> None if follow agrees with the walk, else why not
        # what the last search found (for the reason given when there is no plan)
        self.smallest: tuple[frozenset[str], list[tuple[float, float]]] = (frozenset(), [])
        self.exhaustive = False
        self.depth_reached = 0
        self.waypoint_count = 0

    def depth(self, label: str, q: tuple[float, float]) -> float:
        """Signed depth of ``q`` in the region of ``label`` (degrees; memoised: ``q`` is a waypoint)."""
        key = (label, q)
        if key not in self.depths:
            region = self.region_map.get(label)
            self.depths[key] = -math.inf if region is None else region.depth(*q)
        return self.depths[key]

    def carry(self, label: str, a: tuple[float, float], b: tuple[float, float]) -> tuple[str | None, tuple, float, str]:
        """(final label or None, crossings, calibration margin, reason) for one state on one move.

        From a candidate waypoint, the motions of ``label`` to every other waypoint are computed at
        once (the search asks for nearly all of them, and :func:`palmopt.walk.walks_from` shares
        work between them); the friction checks of this carry's transitions are made now if they
        were not (:meth:`check_friction`), so the verdict is the full one."""
        key = (label, a, b)
        if key not in self.uncertified:
            if key not in self.cache:
                self._fill([(label, a)] if a in self.waypoint_set and b in self.waypoint_set else [], [key])
            if key in self.unchecked:
                self.check_friction([key])
        if key in self.uncertified:
            return None, (), 0.0, f"{label}: {self.uncertified[key]}"
        return self.cache[key]

    def _fill(self, rows: list[tuple[str, tuple[float, float]]], keys: list = ()) -> None:
        """Compute the carries of ``rows`` ((label, from): to every other waypoint) and ``keys``
        ((label, from, to)) not known yet, all in one :func:`_carries` call."""
        todo = list(dict.fromkeys([(label, a, q) for label, a in rows for q in self.waypoints if q != a] + list(keys)))
        todo = [k for k in todo if k not in self.cache and k not in self.uncertified]
        for key, result in zip(todo, self._carries(todo) if todo else ()):
            self.cache[key] = result
        self.filled.update(rows)

    def fill_rows(self, nodes) -> None:
        """Compute at once the rows of carries (label, from a node's waypoint to every other) that
        expanding ``nodes`` ((waypoint, belief) pairs: a level of the search) needs and that are
        not known yet: one batch shares the vectorised walks best."""
        need: list[tuple[str, tuple[float, float]]] = []
        for q, belief in nodes:
            # rows known are skipped here, not left to _fill's check of each carry: without this the
            # l-bracket's plan stage took 2.0 CPU s, not 1.0 (benchmarks/plan_time.py --stage)
            known = self.rows.get(q)
            if known is None or belief not in known:
                need += [(label, q) for label in sorted(belief) if (label, q) not in self.row_arrays]
        if need:
            self._fill(list(dict.fromkeys(need)))

    def _carries(self, keys: list[tuple[str, tuple[float, float], tuple[float, float]]]) -> list[tuple[str | None, tuple, float, str]]:
        """The carries ``keys`` ((label, from, to)) on their nominal motions, walked together
        (:func:`palmopt.walk.walks_from`), and tested in this process (the friction checks are
        batched and memoised: forked workers lost more to their lost memos than they gained,
        benchmarks/results/mu0_speed.md). Only the walks' own tests are made now
        (:meth:`_walk_verdicts`): the friction checks of the transitions crossed
        (:meth:`check_friction`) and the motions shifted by the corners of the calibration box
        (:meth:`check_shifts`) are made later, only for the moves the search keeps or a carry
        asked for: the search makes far more carries than it keeps (house, mu 0.3: 40,016 carries,
        plan_time.md). The keys still to be checked are kept in ``unchecked``
        and ``unshifted``. With ``eager_friction`` (the default without friction) the friction
        checks are made now, for every carry."""
        nominal = walks_from(self.region_map, keys)
        if self.eager_friction:
            results = self._verdicts(keys, nominal)
        else:
            results = self._walk_verdicts(keys, nominal)
            self.unchecked.update(key for key, r in zip(keys, results) if r[0] is not None and r[1])
        if self.calibration > 0:
            self.unshifted.update(key for key, r in zip(keys, results) if r[0] is not None)
        return results

    def check_friction(self, keys) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
        """Make the friction checks of the transitions of those carries ``keys`` ((label, from, to))
        not checked yet (:meth:`_friction_verdicts`, batched over them): a carry refused gets the
        verdict checking it when it was walked gives, and its moves leave the successor rows
        (:meth:`_take_out`), as a blacklisted carry's do. Returns the carries refused now."""
        todo = [key for key in dict.fromkeys(keys) if key in self.unchecked]
        if not todo:
            return []
        self.unchecked.difference_update(todo)
        refused = []
        for key, verdict in zip(todo, self._with_friction(todo, [self.cache[key] for key in todo])):
            if verdict[0] is None:
                self.cache[key] = verdict
                self.unshifted.discard(key)
                refused.append((key, verdict[3].split(": ", 1)[-1].split(" (")[0]))
        self._take_out(refused)
        return [key for key, _ in refused]

    def _verdicts(self, keys: list, nominal: list[Walk]) -> list[tuple[str | None, tuple, float, str]]:
        """Every test but the shifted walks' of each carry ``keys`` on its nominal walk: those of
        the walk itself (:meth:`_walk_verdicts`), then the friction checks of its transitions
        (:meth:`_friction_verdicts`, batched over all carries; only for the carries the walk's tests
        pass, the others' are never looked at)."""
        return self._with_friction(keys, self._walk_verdicts(keys, nominal))

    def _with_friction(self, keys: list, verdicts: list) -> list[tuple[str | None, tuple, float, str]]:
        """The walks' ``verdicts`` of carries ``keys`` after the friction checks of the transitions
        they cross (:meth:`_friction_verdicts`; only for the carries the walk's tests pass, the
        others' are never looked at): the closed-form held statuses first (:meth:`_judge_held`)."""
        transitions = [_transition_untils(verdict[1], b) if verdict[0] is not None and verdict[1] else []
                       for (_, _, b), verdict in zip(keys, verdicts)]
        self._judge_held(transitions)
        return self._friction_verdicts(keys, transitions, verdicts)

    def _friction_verdicts(self, keys: list, transitions: list, verdicts: list) -> list[tuple[str | None, tuple, float, str]]:
        """The carries' ``verdicts`` after the checks of their ``transitions`` (per carry, its walk's
        transition crossings with the point each is relied on until), each carry's in order up
        to its first refusal (:meth:`_transition_reasons`): in rounds, the k-th transition of every
        carry still unrefused in round k, all of a round's screened by one
        :func:`palmopt.certify.quick_rejects` call. The same checks, and so the same verdicts, as
        one carry and one transition at a time. (Without friction, where quick_rejects passes
        everything, the check is certification's first test in closed form: the part must move by
        ``until``, else it is refused there, after a search that relied on it; a memoised lookup,
        each carry's transitions looked at in turn.)"""
        if self.mu_max <= 0:
            statuses = self.held_statuses
            for n, (todo, verdict) in enumerate(zip(transitions, verdicts)):
                if verdict[0] is not None:
                    for c, until in todo:
                        if statuses[(c.from_label, until)] != "infeasible":
                            verdicts[n] = (None, (), verdict[2], f"{keys[n][0]}: {_may_hold(c.from_label, until)}")
                            break
            return verdicts
        pending = {n: list(todo) for n, (todo, verdict) in enumerate(zip(transitions, verdicts)) if verdict[0] is not None}
        while pending:
            firsts = {n: todo[0] for n, todo in pending.items() if todo}
            reasons = self._transition_reasons(list(firsts.values()))
            for (n, _), why in zip(firsts.items(), reasons):
                if why:
                    verdicts[n] = (None, (), verdicts[n][2], f"{keys[n][0]}: {why}")
                    del pending[n]
                else:
                    pending[n].pop(0)
            pending = {n: todo for n, todo in pending.items() if todo}
        return verdicts

    def _transition_reasons(self, crossings: list) -> list[str]:
        """Why each transition crossing (crossing, until) cannot be relied on with friction ("" if it
        may be): :func:`palmopt.certify.quick_rejects`, memoised per crossing (a pure function of
        it). (Without friction, where quick_rejects passes everything, :meth:`_friction_verdicts`
        applies certification's first test in closed form itself.)"""
        checks = [QuickCheck(c.from_label, c.at, until, c.to_label, self.held_status(c.from_label, until)) for c, until in crossings]
        todo = list(dict.fromkeys(check for check in checks if check not in self.quick))
        for check, why in zip(todo, quick_rejects(self.part, self.device, self.mu_max, todo, self.calibration, self.region_map)):
            self.quick[check] = why
        return [self.quick[check] for check in checks]

    def check_shifts(self, keys) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
        """Make the friction checks of those carries ``keys`` ((label, from, to)) not made yet
        (:meth:`check_friction`), then walk the calibration-shifted copies of those not walked yet
        that passed (but for those :meth:`_not_clear` lets pass); a copy that ends elsewhere or
        crosses other transitions blacklists its carry. Returns the keys refused (now or before)."""
        self.check_friction(keys)
        d = self.calibration
        corners = ((d, d), (d, -d), (-d, d), (-d, -d))
        todo: dict[str, list] = {}
        for key in dict.fromkeys(keys):
            if key in self.unshifted:
                todo.setdefault(key[0], []).append(key)
        batch = []
        for label, group in todo.items():
            walked = self._not_clear(label, group, d * math.sqrt(2.0))
            self.unshifted.difference_update(group)
            batch += walked
        motions = [(label, (a[0] + dl, a[1] + dr), (b[0] + dl, b[1] + dr)) for label, a, b in batch for dl, dr in corners]
        shifted = walks_from(self.region_map, motions)
        for n, key in enumerate(batch):
            final, crossings = self.cache[key][0], self.cache[key][1]
            chain = [(c.from_label, c.to_label) for c in crossings]
            for (dl, dr), moved in zip(corners, shifted[n * len(corners):(n + 1) * len(corners)]):
                if moved.final_label != final or [(c.from_label, c.to_label) for c in moved.crossings] != chain:
                    self.blacklist(*key, f"a calibration-shifted motion ends elsewhere "
                                         f"(by ({dl:+g}, {dr:+g}) in {moved.final_label or moved.outcome})")
                    break
        return [key for key in keys if key in self.uncertified or self.cache[key][0] is None]

    def _not_clear(self, label: str, keys: list, reach: float) -> list:
        """Those carries ``keys`` of ``label`` whose shifted motions must be walked: all but the
        motions that cross nothing and pass farther than ``reach`` (the corner shifts' length) from
        every boundary chord of the region, whose shifted copies cannot meet the boundary either
        and so stay in the state, as the nominal motion does."""
        quiet = [k for k in keys if not self.cache[k][1]]
        if not quiet:
            return keys
        lines, tree = self.region_map[label].segments
        if not len(lines):
            return keys
        motions = shapely.linestrings([[a, b] for _, a, b in quiet])
        near = tree.query(motions, predicate="dwithin", distance=reach * (1.0 + 1e-9) + 1e-9)
        touched = {quiet[i] for i in near[0].tolist()}
        return [k for k in keys if self.cache[k][1] or k in touched]

    def _walk_verdicts(self, keys: list, nominal: list[Walk]) -> list[tuple[str | None, tuple, float, str]]:
        """The tests of each carry ``keys`` on its nominal walk but its transitions' friction checks
        and the shifted motions': it must rest in a state, cross only transitions and formation
        changes (with friction, no formation change where a palm is flatter than atan(mu_max) +
        calibration), and keep the calibration margin at its end and along each crossed piece (the
        clearance along the piece times the sine of the angle between the motion and the boundary
        there, :func:`_crossing_sine_array`, computed for the walks that pass the other tests)."""
        steep = math.degrees(math.atan(self.mu_max)) + self.calibration
        friction = self.mu_max > 0
        root2 = math.sqrt(2.0)
        depth, calibration = self.depth, self.calibration
        out: list[tuple[str | None, tuple, float, str] | None] = []
        for (label, _, b), w in zip(keys, nominal):
            if w.outcome != "resting" or w.final_label is None:
                out.append((None, (), 0.0, f"{label}: {w.outcome} ({w.reason})"))
                continue
            why = ""
            for c in w.crossings:
                kind = c.piece.kind
                if kind != "transition" and kind != "formation change":
                    why = f"{label}: crosses a {kind} piece"
                    break
                if kind == "formation change" and friction and min(c.at) < steep:
                    # the part turns relative to a palm there: on a palm flatter than atan(mu_max) friction may stop it
                    # (an L-bracket plan failed 127 of 200 simulated trials so: docs/experiments.md, benchmarks/experiments.py)
                    why = f"{label}: a formation change where a palm is flatter than atan(mu_max) + calibration = {steep:.3g} deg"
                    break
            out.append((None, (), 0.0, why) if why else None)
        todo = [n for n, v in enumerate(out) if v is None]
        walked = [nominal[n] for n in todo]
        sine, counts = _crossing_sine_array([keys[n] for n in todo], walked, self.region_map)
        # margins are per-palm errors tolerated: a box of half-width e fits in a disc of radius e sqrt 2
        ends = [depth(w.final_label, keys[n][2]) for n, w in zip(todo, walked)]  # type: ignore[arg-type]
        margins = _margins(np.array(ends, dtype=float) / root2, sine, counts, walked, root2)
        for n, w, margin in zip(todo, walked, margins):
            if margin < calibration:
                out[n] = (None, (), margin, f"{keys[n][0]}: calibration margin below {calibration:g} deg ({margin:.3g} deg)")
            else:
                out[n] = (w.final_label, tuple(w.crossings), margin, "")
        return out  # type: ignore[return-value]

    def _judge_held(self, transitions: list) -> None:
        """The closed form's status of holding the old formation with mu_max where each transition
        crossing of ``transitions`` (lists of (crossing, until)) is relied on until
        (:meth:`held_status`), for those not judged yet: one vectorised call per state."""
        need: dict[str, dict[tuple[float, float], None]] = {}
        for todo in transitions:
            for c, until in todo:
                if (c.from_label, until) not in self.held_statuses:
                    need.setdefault(c.from_label, {})[until] = None
        for label, points in need.items():
            qs = list(points)
            for q, status in zip(qs, held_closed_form(self.part, self.device, label, qs, self.mu_max)):
                self.held_statuses[(label, q)] = status

    def held_status(self, label: str, q: tuple[float, float]) -> str:
        """The closed form's status ('feasible', 'infeasible', 'uncertain') of friction mu_max
        holding the formation of ``label`` at ``q`` (memoised: ``q`` is mostly a grid waypoint)."""
        key = (label, q)
        if key not in self.held_statuses:
            self.held_statuses[key] = held_closed_form(self.part, self.device, label, [q], self.mu_max)[0]
        return self.held_statuses[key]

    def known_held_move(self, labels: tuple[str, ...], a: tuple[float, float], b: tuple[float, float]):
        """:meth:`held_move` if it has been computed for this first move of the friction-held start
        configurations ``labels`` (their labels), else ``_UNCHECKED``."""
        if (a, b) in self.uncertified_first:
            return None
        if all((label, a, b) in self.held_cache for label in labels):
            return self._held_result(labels, a, b)
        return _UNCHECKED

    def held_move(self, held: tuple[HeldConfiguration, ...], a: tuple[float, float], b: tuple[float, float]
                  ) -> tuple[frozenset[str], tuple[TransitionRecord, ...]] | None:
        """The states the friction-held start configurations can be in after the first move a -> b
        (:func:`palmopt.held_start.held_outcomes`), with one record per (held, outcome); None if
        some held configuration is not certainly released into modelled states."""
        if (a, b) in self.uncertified_first:
            return None
        for h in held:
            key = (h.label, a, b)
            if key not in self.held_cache:
                used: list[tuple[str, tuple[float, float], tuple[float, float]]] = []

                def carry(label: str, c: tuple[float, float], e: tuple[float, float]) -> str | None:
                    used.append((label, c, e))
                    final = self.carry(label, c, e)[0]
                    return None if final is None or self.check_shifts([(label, c, e)]) else final

                self.held_cache[key] = held_outcomes(self.part, self.device, self.mu_max, h, a, b, self.calibration, carry)
                self.held_carries[key] = used
            if self.held_cache[key][0] is None:
                break  # the move is refused: the others need not be known
        return self._held_result(tuple(h.label for h in held), a, b)

    def _held_result(self, labels: tuple[str, ...], a: tuple[float, float], b: tuple[float, float]
                     ) -> tuple[frozenset[str], tuple[TransitionRecord, ...]] | None:
        """:meth:`held_move` from the outcomes known (``held_cache``) of the held configurations
        ``labels``, in order up to the first refused (which refuses the move from now on)."""
        states: set[str] = set()
        records = []
        for label in labels:
            outcome, why = self.held_cache[(label, a, b)]
            if outcome is None:
                cause = why.split(" at (")[0].split(" released")[0]
                self.rejections[cause] = self.rejections.get(cause, 0) + 1
                self.uncertified_first[(a, b)] = why
                return None
            states |= outcome
            records += [TransitionRecord(label, label, label, t, "released", a, 0.0) for t in sorted(outcome)]
        return frozenset(states), tuple(records)

    def blacklist(self, label: str, a: tuple[float, float], b: tuple[float, float], reason: str) -> None:
        """Refuse the move a -> b for state ``label`` from now on (a failed certification)."""
        self.uncertified[(label, a, b)] = reason
        self.cache.pop((label, a, b), None)
        self.unshifted.discard((label, a, b))
        self.unchecked.discard((label, a, b))
        self._take_out([((label, a, b), reason.split(" (")[0])])

    def _take_out(self, refused: list[tuple[tuple[str, tuple[float, float], tuple[float, float]], str]]) -> None:
        """Take the carries ``refused`` ((label, from, to), cause) out of the successor rows and the
        moves known: each belief's move refused now counts the cause of the first of them it
        rests on, once (:meth:`_count`). All at once: the rows of each belief at a waypoint are
        cut once (the friction checks refuse thousands of carries: house, mu 0.3)."""
        by_from: dict[tuple[float, float], list[tuple[str, int, str]]] = {}
        for (label, a, b), cause in refused:
            self.moves.pop((a, b), None)  # every belief's move a -> b is evaluated again
            j = self.waypoint_index.get(b)
            if j is None:
                self.rows.pop(a, None)
                self.row_arrays.pop((label, a), None)
                continue
            row = self.row_arrays.get((label, a))
            if row is not None:
                row[0][j], row[1][j] = -1, self._cause(cause)
            by_from.setdefault(a, []).append((label, j, cause))
        for a, cut in by_from.items():
            beliefs = self.rows.get(a)
            for belief, (js, words) in list(beliefs.items()) if beliefs else ():
                hits = [(j, cause) for label, j, cause in cut if label in belief]
                if not hits:
                    continue
                cut_at = np.zeros(len(self.waypoints), dtype=bool)
                cut_at[[j for j, _ in hits]] = True
                gone = cut_at[js]
                if not gone.any():
                    continue
                present = set(js[gone].tolist())  # those moves of the belief are refused now
                for j, cause in hits:
                    if j in present:
                        present.discard(j)
                        self._count(a, belief, self.waypoints[j], cause)
                beliefs[belief] = (js[~gone], words[~gone])

    def successor_arrays(self, belief: frozenset[str], a: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """The robust moves of a belief from ``a``: the indices (into ``waypoints``, in order) of
        the waypoints they lead to and the beliefs they lead to as bit masks (:meth:`mask_of`), an
        array of shape (moves, words) (cached; :meth:`blacklist` and :meth:`check_friction` take
        refused moves out). Each move refused counts its cause: that of the first state, in label
        order, whose carry is known to fail (the friction checks are made later, for the moves the
        search claims: a move refused by them counts when they are made)."""
        row = self.rows.setdefault(a, {})
        got = row.get(belief)
        if got is None:
            fins, causes = zip(*(self._row(label, a) for label in sorted(belief)))
            finals = np.stack(fins)
            refused = finals < 0
            ok = ~refused.any(axis=0)
            k = self.waypoint_index.get(a)
            if k is not None:
                ok[k] = False
            failing = ~ok
            if k is not None:
                failing[k] = False
            counted = self.counted.get((a, belief))
            if counted is not None:
                failing &= ~counted
            if failing.any():
                first = refused.argmax(axis=0)
                counts = np.bincount(np.stack(causes)[first, np.arange(len(ok))][failing])
                names = list(self.causes)
                for cid in np.flatnonzero(counts).tolist():  # ascending, as np.unique gave them
                    self.rejections[names[cid]] = self.rejections.get(names[cid], 0) + int(counts[cid])
                self.counted[(a, belief)] = failing if counted is None else counted | failing
            js = np.flatnonzero(ok)
            got = row[belief] = (js, _bit_words(finals[:, js], self.words))
        return got

    def _row(self, label: str, a: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """The carries of ``label`` from ``a`` to every waypoint as arrays: the bit of the final
        state (-1 where the carry is refused, or at ``a``) and the id of the refusal's cause."""
        key = (label, a)
        got = self.row_arrays.get(key)
        if got is None:
            if key not in self.filled:
                self._fill([(label, a)])
            cache, bits, cause = self.cache, self.bits, self._cause
            finals, causes = [-1] * len(self.waypoints), [0] * len(self.waypoints)
            for j, q in enumerate(self.waypoints):
                if q == a:
                    continue
                carried = cache.get((label, a, q))  # not there: refused by a check (_fill computes every other)
                if carried is None:
                    causes[j] = cause(self.uncertified[(label, a, q)].split(" (")[0])
                elif carried[0] is None:
                    causes[j] = cause(carried[3].split(": ", 1)[-1].split(" (")[0])
                else:
                    finals[j] = bits[carried[0]]
            got = self.row_arrays[key] = (np.array(finals, dtype=np.int64), np.array(causes, dtype=np.int64))
        return got

    def _cause(self, text: str) -> int:
        return self.causes.setdefault(text, len(self.causes))

    def use_labels(self, labels) -> None:
        """Give every state label a bit for the beliefs' masks (the region map's and ``labels``)."""
        known = set(self.bits)
        new = sorted((set(self.region_map) | set(labels)) - known)
        for label in new:
            self.bits[label] = len(self.bits)
        self.words = max(1, -(-len(self.bits) // 64))
        self.names = sorted(self.bits, key=self.bits.get)
        if new and known:
            self.rows.clear()  # the masks have more words now
        self.beliefs: dict[int, frozenset[str]] = {}
        self.waypoint_index = {q: j for j, q in enumerate(self.waypoints)}

    def mask_of(self, belief) -> int:
        """A belief (labels) as a bit mask (a Python int)."""
        return sum(1 << self.bits[label] for label in belief)

    def belief_of(self, mask: int) -> frozenset[str]:
        """The labels of a bit mask (memoised)."""
        got = self.beliefs.get(mask)
        if got is None:
            got = self.beliefs[mask] = frozenset(self.names[k] for k in range(mask.bit_length()) if mask >> k & 1)
        return got

    def move(self, belief: frozenset[str], a: tuple[float, float], b: tuple[float, float]) -> _Move | None:
        """The move a -> b of a belief (None if some state's carry is not robust), cached per
        (a, b) across searches: the lazy certification rounds re-run the search."""
        known = self.moves.setdefault((a, b), {})
        if belief not in known:
            known[belief] = self._move(belief, a, b)
        result, cause = known[belief]
        if cause:
            self._count(a, belief, b, cause)
        return result

    def _count(self, a: tuple[float, float], belief: frozenset[str], b: tuple[float, float], cause: str) -> None:
        """Count a refused move of a belief in ``rejections``, once per (belief, move)."""
        j = self.waypoint_index.get(b)
        counted = self.counted.setdefault((a, belief), np.zeros(len(self.waypoints), dtype=bool))
        if j is None or not counted[j]:
            self.rejections[cause] = self.rejections.get(cause, 0) + 1
            if j is not None:
                counted[j] = True

    def _move(self, belief: frozenset[str], a: tuple[float, float], b: tuple[float, float]) -> tuple[_Move | None, str]:
        finals: dict[str, str] = {}
        carried = []
        margin = math.inf
        for label in sorted(belief):
            final, crossings, m, why = self.carry(label, a, b)
            if final is None:
                return None, why.split(": ", 1)[-1].split(" (")[0]
            finals[label] = final
            margin = min(margin, m)
            carried.append((label, crossings, m))
        return _Move(finals, margin, tuple(carried)), ""


def _may_hold(label: str, until: tuple[float, float]) -> str:
    """Why a frictionless transition out of ``label`` cannot be relied on until ``until``."""
    return f"friction up to mu_max = 0 may hold {label} at {tuple(round(v, 3) for v in until)}"


def _margins(ends: np.ndarray, sine: np.ndarray, counts: list[int], walked: list[Walk], root2: float) -> list[float]:
    """Per walk, its calibration margin: the least of ``ends`` (its end's depth over sqrt 2) and of
    each crossing's clearance along its piece times its ``sine`` over sqrt 2 (``counts`` crossings
    per walk, in order), as the loop ``margin = min(margin, clearance * sine / sqrt 2)`` gives it.
    The least of doubles is one of them whatever the order, so the arrays' minimum is the loop's
    but where a zero (whose sign the loop's order decides) or a NaN (which it skips but at the
    start) is involved: those walks take the loop.

    >>> w = Walk("L:0-1", [], "L:0-1")
    >>> _margins(np.array([2.0, 0.0]), np.empty(0), [0, 0], [w, w], 2 ** 0.5)
    [2.0, 0.0]
    """
    values = np.fromiter((c.piece_clearance_deg for w in walked for c in w.crossings), dtype=float, count=len(sine))
    with np.errstate(invalid="ignore"):  # (inf times 0 is NaN, as in the loop)
        values = values * sine / root2
    margins = ends.copy()
    some = np.flatnonzero(np.asarray(counts) > 0)
    first = np.cumsum(counts) - counts  # per walk, its first crossing's index in ``values``
    if len(some):
        margins[some] = np.minimum(ends[some], np.minimum.reduceat(values, first[some]))
    odd = (margins == 0.0) | np.isnan(ends)
    if np.isnan(values).any():
        odd[np.repeat(np.arange(len(counts)), counts)[np.isnan(values)]] = True
    out = margins.tolist()
    for n in np.flatnonzero(odd).tolist():  # the loop itself
        k = int(first[n])
        margin = float(ends[n])
        for value in values[k:k + counts[n]].tolist():
            margin = min(margin, value)
        out[n] = margin
    return out


def _crossing_sine_array(keys: list[tuple[str, tuple[float, float], tuple[float, float]]], nominal: list[Walk],
                         region_map: dict[str, Region]) -> tuple[np.ndarray, list[int]]:
    """|sin| of the angle between each motion ``(label, from, to)`` of ``keys`` and the boundary at
    each crossing of its walk ``nominal`` (of ``region_map``), the walks' crossings in order as one
    array, with the count per walk (0 for walks not resting). The boundary's direction is the chord
    from 1e-3 before to 1e-3 after the crossing along its piece (:func:`_piece_tangents`), as
    ``shapely.line_interpolate_point`` gives the points, to the bit (tests/test_planner_sines.py)."""
    counts = [len(w.crossings) if w.outcome == "resting" and w.final_label is not None else 0 for w in nominal]
    total = sum(counts)
    if not total:
        return np.empty(0), counts
    crossings = [c for w, n in zip(nominal, counts) if n for c in w.crossings]
    p, q = _piece_tangents(crossings, region_map)
    tangent = q - p
    norm = np.hypot(tangent[:, 0], tangent[:, 1])
    motion = np.array([(b[0] - a[0], b[1] - a[1]) for (_, a, b), n in zip(keys, counts) if n], dtype=float)
    motion /= np.maximum(np.hypot(motion[:, 0], motion[:, 1]), 1e-12)[:, None]
    direction = np.repeat(motion, [n for n in counts if n], axis=0)
    safe = np.where(norm == 0.0, 1.0, norm)[:, None]
    tangent = tangent / safe
    return np.where(norm == 0.0, 1.0, np.abs(tangent[:, 0] * direction[:, 1] - tangent[:, 1] * direction[:, 0])), counts


def _piece_tangents(crossings: list, region_map: dict[str, Region]) -> tuple[np.ndarray, np.ndarray]:
    """The points 1e-3 before and after each of ``crossings`` along its piece (rows of (x, y)):
    ``line_interpolate_point(line, max(0, s - 1e-3))`` and ``(line, min(length, s + 1e-3))`` with
    ``s`` the crossing's ``piece_along_deg`` (``line_locate_point``, which the walk measured), on the
    piece's chords as the walk measures them (:func:`palmopt.walk.piece_path`)."""
    along_at = np.fromiter((c.piece_along_deg for c in crossings), dtype=float, count=len(crossings))
    before, after = np.empty((len(crossings), 2)), np.empty((len(crossings), 2))
    ids = np.fromiter((id(c.piece) for c in crossings), dtype=np.int64, count=len(crossings))
    order = np.argsort(ids, kind="stable")
    cuts = np.flatnonzero(np.diff(ids[order])) + 1
    for rows in np.split(order, cuts):
        c = crossings[rows[0]]
        xy, lengths, along = piece_path(region_map[c.from_label], c.piece)
        s = along_at[rows]
        before[rows] = _points_along(xy, lengths, along, np.maximum(0.0, s - 1e-3))
        after[rows] = _points_along(xy, lengths, along, np.minimum(along[-1], s + 1e-3))
    return before, after


def _points_along(xy: np.ndarray, lengths: np.ndarray, along: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The points at lengths ``t`` along a polyline (vertices ``xy``, chord ``lengths``, ``along`` it
    at each vertex): ``shapely.line_interpolate_point`` in GEOS's arithmetic, the first chord whose
    end lies farther along than the length asked, the point at that fraction of it
    (``LengthLocationMap::getLocationForward``, ``LinearLocation::pointAlongSegmentByFraction``)."""
    x0, y0, x1, y1 = xy[:-1, 0], xy[:-1, 1], xy[1:, 0], xy[1:, 1]
    out = np.empty((len(t), 2))
    i = np.searchsorted(along[1:], t, side="right")  # the first chord ending beyond t
    past = i >= len(lengths)
    i = np.minimum(i, len(lengths) - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = (t - along[i]) / lengths[i]
    for axis, (c0, c1) in enumerate(((x0, x1), (y0, y1))):
        v = np.where(frac <= 0.0, c0[i], np.where(frac >= 1.0, c1[i], (c1[i] - c0[i]) * frac + c0[i]))
        out[:, axis] = np.where(t <= 0.0, xy[0, axis], np.where(past, xy[-1, axis], v))
    return out


def palms_settle(q: tuple[float, float], min_palm_deg: float | None = None, min_steeper_deg: float | None = None) -> bool:
    """Whether a frictionless part comes to rest at configuration ``q`` (degrees): both palms at
    least ``min_palm_deg`` (default :data:`MIN_PALM_DEG`) and one at least ``min_steeper_deg``
    (default :data:`MIN_STEEPER_PALM_DEG`) steep.

    >>> palms_settle((10.0, 30.0)), palms_settle((20.0, 20.0)), palms_settle((5.0, 60.0))
    (True, False, False)
    """
    floor = MIN_PALM_DEG if min_palm_deg is None else min_palm_deg
    steeper = MIN_STEEPER_PALM_DEG if min_steeper_deg is None else min_steeper_deg
    return min(q) >= floor and max(q) >= steeper


def candidate_waypoints(device: Device, calibration: float, step: float,
                        min_palm_deg: float | None = None, min_steeper_deg: float | None = None) -> list[tuple[float, float]]:
    """Grid waypoints (and the extremes) at least calibration x sqrt 2 inside the joint limits
    where a frictionless part settles (:func:`palms_settle` with ``min_palm_deg`` and
    ``min_steeper_deg``).

    Palms flatter than atan(mu_max) but steeper than ``min_palm_deg`` are allowed at waypoints: a
    state at rest there is a frictionless equilibrium; what friction may do on a flat palm matters
    only where the part moves, and :mod:`palmopt.certify` requires both palms to be steeper there.

    >>> from palmopt.device import Device
    >>> grid = candidate_waypoints(Device(), 1.0, 10.0)
    >>> min(min(q) for q in grid), max(max(q) for q in grid), len(grid)
    (10.0, 88.585786, 77)
    """
    edge = calibration * math.sqrt(2.0)
    (l0, l1), (r0, r1) = device.left_limits_deg, device.right_limits_deg

    def axis(lo: float, hi: float) -> list[float]:
        # the grid, plus the extremes the calibration allows (forcing a part out often needs them)
        inner = [float(x) for x in np.arange(lo, hi + 1e-9, step) if lo + edge <= x <= hi - edge]
        return sorted(set(inner + [round(lo + edge, 6), round(hi - edge, 6)])) if hi - lo > 2 * edge else [0.5 * (lo + hi)]

    xs, ys = axis(l0, l1), axis(r0, r1)
    out = []
    for x in xs:
        for y in ys:
            if (palms_settle((x, y), min_palm_deg, min_steeper_deg) and device.contains(float(x), float(y))
                    and edge < 180.0 - x - y < 180.0 - edge):
                out.append((float(x), float(y)))
    return out


def _forcing_waypoints(part: Part, device: Device, mu: float, region_map: dict[str, Region], calibration: float,
                       grid: list[tuple[float, float]], graph=None, workers: int = 1) -> list[tuple[float, float]]:
    """Waypoints just past where friction must let go, one per certified edge of the transition
    graph (``graph`` if given, else built): with friction a fixed grid rarely lands far enough
    beyond a boundary."""
    from .graph import transition_graph

    g = graph if graph is not None else transition_graph(part, device, mu, region_map, calibration_deg=calibration, workers=workers)
    edge = calibration * math.sqrt(2.0)
    extra = []
    for _, _, data in g.edges(data=True):
        cert = data.get("certificate")
        if data.get("usable") and cert and cert.get("end_deg"):
            q = (round(cert["end_deg"][0], 3), round(cert["end_deg"][1], 3))
            if (palms_settle(q) and device.contains(q[0] - edge, q[1] - edge) and device.contains(q[0] + edge, q[1] + edge)
                    and q not in grid):
                extra.append(q)
    return sorted(set(extra))


def checked_request(part: Part, mu_max: float | None, calibration_deg: float) -> float:
    """The friction bound of a planning request (the part's own if None), after checking it and
    the calibration; a bad value is a one-line :class:`PlanningError`."""
    mu = part.mu_max if mu_max is None else mu_max
    if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not 0.0 <= mu <= 2.0 or not math.isfinite(mu):
        raise PlanningError(f"mu_max must be a number in [0, 2], got {mu_max!r}")
    if isinstance(calibration_deg, bool) or not isinstance(calibration_deg, (int, float)) or not 0.0 <= calibration_deg <= 10.0:
        raise PlanningError(f"calibration_deg must be in [0, 10] degrees, got {calibration_deg!r}")
    return float(mu)


def min_start_palm_deg(mu_max: float, calibration_deg: float) -> float:
    """The least slope of both palms at a start configuration, degrees: MIN_PALM_DEG, and steeper
    than atan(mu_max) + calibration so that no friction holds a dropped part on one palm.

    >>> min_start_palm_deg(0.0, 1.0), round(min_start_palm_deg(0.3, 1.0), 3)
    (10.0, 17.699)
    """
    return max(MIN_PALM_DEG, math.degrees(math.atan(mu_max)) + calibration_deg)


def drop_reach(part: Part, device: Device, q: tuple[float, float]) -> float:
    """How far from the hinge a part dropped in at configuration ``q`` may rest, as a fraction of
    the palm length: the far side of the disc of the part's diameter touching both palms.

    An unknown start needs at most :data:`DROP_CATCH_FRACTION`.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> round(drop_reach(default_part(), Device(), (45.0, 45.0)), 3), round(drop_reach(default_part(), Device(), (85.0, 85.0)), 3)
    (0.254, 1.315)
    """
    opening = math.radians(180.0 - q[0] - q[1])
    r = 0.5 * part.diameter
    return (r / math.sin(0.5 * opening) + r) / device.palm_length if opening > 0 else math.inf


def _robust_start(search: _Search, part: Part, device: Device, q: tuple[float, float]) -> list[State]:
    """The states at a start configuration if every one lies calibration x sqrt 2 inside its region
    and both palms are steeper than :func:`min_start_palm_deg` (a part dropped in slides promptly
    into contact with both palms); else []."""
    if min(q) < min_start_palm_deg(search.mu_max, search.calibration):
        return []
    states = stable_states(part, device, device.configuration(*q))
    return states if states and all(search.depth(s.label, q) >= search.calibration * math.sqrt(2.0) for s in states) else []


def plan(part: Part, goal: str | None = None, start: str | None = None, mu_max: float | None = None,
         calibration_deg: float = DEFAULT_CALIBRATION_DEG, device: Device | None = None,
         start_deg: tuple[float, float] | None = None, speed_deg_s: float = DEFAULT_SPEED_DEG_S,
         grid_step_deg: float = DEFAULT_GRID_STEP_DEG, region_map: dict[str, Region] | None = None,
         graph=None, workers: int = 1) -> Plan:
    """The shortest robust plan found from a known or an unknown start state to a goal state.

    Parameters
    ----------
    part
        The part.
    goal
        Goal state label (e.g. ``"L:0-1"``). Default: whichever state the search reaches first from
        the start belief (fewest waypoints, then least palm motion).
    start
        Known start state label at the start configuration; default: unknown (every state there).
    mu_max
        Upper bound on friction; default the part's ``mu_max``.
    calibration_deg
        Palm calibration error each waypoint and crossing must tolerate, degrees (0 ... 10).
    device
        Default: ``Device()``.
    start_deg
        Start configuration (phi_left, phi_right) in degrees; default the home configuration
        (45, 45) if every state there is robust, else the nearest grid waypoint where it is.
    speed_deg_s
        The palm speed the plan assumes (recorded for execution).
    grid_step_deg
        Spacing of the candidate waypoint grid.
    region_map
        Precomputed :func:`palmopt.regions.regions` of the part (recomputed if omitted).
    graph
        Precomputed :func:`palmopt.graph.transition_graph` of the part on ``region_map`` with the
        same ``mu_max`` and ``calibration_deg`` (built when needed, with friction, if omitted).
    workers
        Processes (forked) for the region map and the transition graph when the plan builds them,
        and with friction for the friction-held configurations at the candidate start
        configurations; the same plan with any number.

    Raises
    ------
    PlanningError
        Bad request (unknown label, out-of-range values).
    NoPlanError
        No robust plan was found; the message says why.

    Examples
    --------
    The house from an unknown start, frictionless (about 2 s):

    >>> from palmopt.parts import default_part
    >>> p = plan(default_part(), mu_max=0.0, calibration_deg=1.0)
    >>> p.goal, p.start_deg, p.waypoints
    ('R:4-0', (40.0, 40.0), [(10.0, 30.0), (60.0, 60.0), (30.0, 10.0), (10.0, 30.0)])
    """
    device = device or Device()
    mu = checked_request(part, mu_max, calibration_deg)
    if not isinstance(speed_deg_s, (int, float)) or not 0.0 < speed_deg_s <= 180.0:
        raise PlanningError(f"speed_deg_s must be in (0, 180] deg/s, got {speed_deg_s!r}")
    if graph is not None:
        built = (graph.graph.get("part"), graph.graph.get("mu_max"), graph.graph.get("calibration_deg"))
        if built != (part.name, float(mu), float(calibration_deg)):
            raise PlanningError(f"graph was built for (part, mu_max, calibration_deg) = {built}, this plan asks for "
                                f"{(part.name, float(mu), float(calibration_deg))}")
        if region_map is None or any(graph.nodes.get(label, {}).get("region") is not r for label, r in region_map.items()):
            raise PlanningError("graph must come with the region_map it was built on (pass both)")
    checked_workers(workers)
    ctx = _setup(part, device, float(mu), float(calibration_deg), float(speed_deg_s), grid_step_deg, region_map, start_deg, start,
                 graph, workers)
    if goal is not None and goal not in ctx.region_map:
        raise PlanningError(f"unknown goal state {goal!r}; the part's states are {', '.join(sorted(ctx.region_map))}")
    return _solve(ctx, goal)


@dataclass
class _Context:
    """Everything a search needs, shared by the plans to several goals (see palmopt.analyze)."""

    part: Part
    device: Device
    mu: float
    calibration: float
    speed: float
    region_map: dict[str, Region]
    search: _Search
    waypoints: list[tuple[float, float]]
    starts: list[tuple[tuple[float, float], list[State]]]   # candidate start configurations, nearest home first
    held: dict[tuple[float, float], tuple[HeldConfiguration, ...]] = field(default_factory=dict)  # friction-held there (found)
    known_start: bool = False
    held_labels: dict[tuple[float, float], tuple[str, ...]] = field(default_factory=dict)  # their labels, at every start
    sampled: dict = field(default_factory=dict)  # friction_held_many's samples at the starts whose held ones are not found

    def held_at(self, q: tuple[float, float]) -> tuple[HeldConfiguration, ...]:
        """The friction-held configurations at start configuration ``q`` (found now if they were
        only labelled: the search needs their labels only, a candidate plan from ``q`` all of them)."""
        if q not in self.held:
            if not self.held_labels.get(q):
                return ()
            found = _friction_held_at(self.part, self.device, [q], self.mu, 1, self.sampled)[0]
            if tuple(h.label for h in found) != self.held_labels[q]:
                raise AssertionError(f"friction_held found {[h.label for h in found]} at {q}, held_labels {self.held_labels[q]}")
            self.held[q] = found
        return self.held[q]


def _setup(part: Part, device: Device, mu: float, calibration_deg: float, speed_deg_s: float, grid_step_deg: float,
           region_map: dict[str, Region] | None, start_deg: tuple[float, float] | None, start: str | None,
           graph=None, workers: int = 1) -> _Context:
    """The region map, candidate waypoints, start configuration and start belief of a request."""
    region_map = region_map if region_map is not None else regions(part, device, workers=workers)
    search = _Search(part, device, region_map, mu, calibration_deg)
    waypoints = candidate_waypoints(device, calibration_deg, grid_step_deg)
    if mu > 0:
        waypoints = waypoints + _forcing_waypoints(part, device, mu, region_map, calibration_deg, waypoints, graph, workers)
    search.waypoint_count = len(waypoints)
    search.waypoints, search.waypoint_set = waypoints, frozenset(waypoints)
    if not waypoints:
        raise NoPlanError(f"no candidate waypoint: the joint limits leave no room for calibration_deg = {calibration_deg:g} "
                          f"with both palms at least {MIN_PALM_DEG:g} and one at least {MIN_STEEPER_PALM_DEG:g} degrees steep")
    if start_deg is None:
        # the start configuration is part of the plan: every candidate where the part can be dropped in
        home = (45.0, 45.0)
        options = [home] + sorted((q for q in waypoints if q != home), key=lambda q: (abs(q[0] - 45) + abs(q[1] - 45), q))
        catches = (lambda q: True) if start is not None else (lambda q: drop_reach(part, device, q) <= DROP_CATCH_FRACTION)
        candidates = [(q, _robust_start(search, part, device, q)) for q in options if device.contains(*q) and catches(q)]
        starts = [(q, states) for q, states in candidates if states]
        if not starts:
            raise NoPlanError("no start configuration where every state lies calibration_deg inside its region")
    else:
        q0 = (float(start_deg[0]), float(start_deg[1]))
        device.configuration(*q0)
        floor = min_start_palm_deg(mu, calibration_deg)
        if min(q0) < floor:
            raise PlanningError(f"start configuration {q0} has a palm flatter than {floor:.3g} degrees (the least start slope "
                                f"at mu_max {mu:g}, calibration {calibration_deg:g}); choose steeper palms")
        if not palms_settle(q0, min_palm_deg=0.0):
            raise PlanningError(f"start configuration {q0} has no palm at least {MIN_STEEPER_PALM_DEG:g} degrees steep: "
                                f"a part without friction slides to and fro between two shallow palms; choose a steeper one")
        reach = drop_reach(part, device, q0)
        if start is None and reach > DROP_CATCH_FRACTION:
            raise PlanningError(f"start configuration {q0} is too narrow a V for a part dropped in: it may rest "
                                f"{reach:.2f} palm lengths from the hinge (at most {DROP_CATCH_FRACTION:g}); "
                                f"open the palms or give the start state")
        states = _robust_start(search, part, device, q0)
        if not states:
            bad = [s.label for s in stable_states(part, device, device.configuration(*q0)) if search.depth(s.label, q0) < calibration_deg * math.sqrt(2.0)]
            raise NoPlanError(f"start configuration {q0} is within calibration_deg of a region boundary for {', '.join(bad) or 'every state'}; choose another")
        starts = [(q0, states)]
    if start is not None:
        known = [(q, [s for s in states if s.label == start]) for q, states in starts]
        known = [(q, states) for q, states in known if states]
        if not known:
            where = f"at {starts[0][0]}" if len(starts) == 1 else f"at any of the {len(starts)} candidate start configurations"
            labels = sorted({s.label for _, states in starts for s in states})
            raise PlanningError(f"unknown start state {start!r} {where}; the states there are {', '.join(labels)}")
        starts = known
    held: dict[tuple[float, float], tuple[HeldConfiguration, ...]] = {}
    labels: dict[tuple[float, float], tuple[str, ...]] = {}
    sampled: dict = {}
    if mu > 0 and start is None:
        # an unknown start includes every configuration friction can hold there; the fewest first
        if start_deg is None:
            starts, labels, held, sampled = _fewest_held(part, device, starts, mu, workers)
        else:
            held = dict(zip([q for q, _ in starts], _friction_held_at(part, device, [q for q, _ in starts], mu, workers)))
            labels = {q: tuple(h.label for h in found) for q, found in held.items()}
    return _Context(part, device, mu, calibration_deg, speed_deg_s, region_map, search, waypoints, starts, held, start is not None,
                    labels, sampled)


def _fewest_held(part: Part, device: Device, starts: list[tuple[tuple[float, float], list[State]]], mu: float, workers: int
                 ) -> tuple[list[tuple[tuple[float, float], list[State]]], dict[tuple[float, float], tuple[str, ...]],
                            dict[tuple[float, float], tuple[HeldConfiguration, ...]], dict]:
    """The ``MAX_FRICTION_STARTS`` candidate start configurations with the fewest states and
    friction-held configurations (then nearest home, then in the order given), in that order, as
    sorting them all by (states + held, home distance) gives; the labels of the held
    configurations at each (in :func:`palmopt.friction_held.friction_held_many`'s order); those
    found in full; and the samples kept for finding the others (:meth:`_Context.held_at`). The held
    configurations are labelled without refining their ends where that is sure
    (:func:`palmopt.friction_held.held_labels`), found in full elsewhere (in forked batches when
    ``workers`` > 1); at the start configurations kept they are found in full only when a candidate
    plan starts there (house, mu 0.3: never, its proof needs only their labels)."""
    qs = [q for q, _ in starts]
    sampled: dict = {}  # (in this process only: with workers > 1 each keeps its own, lost with it)
    labels = forked_batches(lambda batch: held_labels(part, device, [device.configuration(*q) for q in batch], mu, sampled),
                            qs, workers)
    held: dict[tuple[float, float], tuple[HeldConfiguration, ...]] = {}
    unsure = [n for n, found in enumerate(labels) if found is None]
    for n, found in zip(unsure, _friction_held_at(part, device, [qs[n] for n in unsure], mu, workers, sampled) if unsure else ()):
        held[qs[n]], labels[n] = found, tuple(h.label for h in found)
    home = [abs(q[0] - 45) + abs(q[1] - 45) for q in qs]
    kept = sorted(range(len(starts)), key=lambda n: (len(starts[n][1]) + len(labels[n]), home[n], n))[:MAX_FRICTION_STARTS]
    return ([starts[n] for n in kept], {qs[n]: labels[n] for n in kept}, {qs[n]: held[qs[n]] for n in kept if qs[n] in held},
            {device.configuration(*qs[n]): sampled[device.configuration(*qs[n])] for n in kept
             if device.configuration(*qs[n]) in sampled})


def _friction_held_at(part: Part, device: Device, configurations: list[tuple[float, float]], mu: float,
                      workers: int, sampled: dict | None = None) -> list[tuple[HeldConfiguration, ...]]:
    """:func:`palmopt.friction_held.friction_held` at each configuration (degrees), each process's
    share in one :func:`~palmopt.friction_held.friction_held_many` batch, in ``workers`` forked
    processes when there are several (each answer is that of its configuration alone); ``sampled``
    is friction_held_many's (what :func:`~palmopt.friction_held.held_labels` kept)."""
    return forked_batches(lambda batch: [tuple(h) for h in friction_held_many(part, device, [device.configuration(*q) for q in batch],
                                                                              mu, sampled)],
                          configurations, workers)


def _solve(ctx: _Context, goal: str | None) -> Plan:
    """The shortest robust plan of a prepared request to ``goal`` (None: the first single state),
    with the cyclic garbage collector paused: the search makes several hundred thousand small
    objects (nodes, keys, walks) and holds most of them to the end, which the collector would
    traverse again and again (house, mu 0: ~0.15 of 2.2 CPU s); there are next to no cycles to find."""
    with paused_gc():
        return _solve_collected(ctx, goal)


def _solve_collected(ctx: _Context, goal: str | None) -> Plan:
    part, device, search = ctx.part, ctx.device, ctx.search
    for q0, states in ctx.starts:  # already there: the empty plan (nearest home first)
        labels = {s.label for s in states}
        if len(labels) == 1 and (goal is None or goal in labels):
            (only,) = labels
            return Plan(part, device, ctx.mu, ctx.calibration, ctx.speed, q0, states, [], only, _final_state(part, device, q0, only),
                        known_start=ctx.known_start)
    beliefs = [(q0, frozenset(s.label for s in states)) for q0, states in ctx.starts]
    search.rejections, search.counted = {}, {}  # the reasons given are this request's (analyze shares one search across goals)
    accepted = None
    for _round in range(MAX_CERTIFICATION_ROUNDS):
        found = _breadth_first(search, beliefs, ctx.waypoints, goal, ctx.held_labels)
        if not found:
            raise NoPlanError(_why_not(search, beliefs, goal))
        # Check the cheapest candidates in order: the first that passes is the plan if it is the
        # search's cheapest; otherwise the failures found on the way (blacklisted) make the next
        # search skip the candidates before it, and that search confirms it (its checks are cached).
        accepted = None
        for k, (q0, path, moves) in enumerate(found[:MAX_CANDIDATES_PER_ROUND]):
            if k and not _still_open(search, ctx, q0, path, moves):
                continue  # uses a move that failed a check this round
            labels = ctx.held_labels.get(q0, ())
            if labels and search.known_held_move(labels, q0, path[0]) is _UNCHECKED:
                search.held_move(ctx.held_at(q0), q0, path[0])  # now known: the next search uses what it found
                continue
            held = ctx.held_at(q0)
            start_states = next(states for q, states in ctx.starts if q == q0)
            if (_shifts_hold(search, q0, path, moves) and _certify_moves(search, q0, path, moves, held) and _no_wedge_beside(search, q0, path, moves)
                    and _quasistatic_agrees(search, start_states, q0, path)):
                accepted = k, q0, path, moves, start_states
                break
        if accepted is not None and accepted[0] == 0:
            break
    else:
        raise NoPlanError(_why_not(search, beliefs, goal) + f"; {MAX_CERTIFICATION_ROUNDS} searches found only candidate plans "
                          "with uncertified transitions")
    _, q0, path, moves, start_states = accepted
    belief0 = frozenset(s.label for s in start_states)
    moves = [_with_certificates(search, mv, a, b) for mv, a, b in zip(moves, [q0] + path[:-1], path)]
    held = ctx.held_at(q0)
    steps, final_label = _steps(search, belief0, q0, path, moves, held)
    plan_ = Plan(part, device, ctx.mu, ctx.calibration, ctx.speed, q0, start_states, steps,
                 final_label, _final_state(part, device, path[-1], final_label), [h.to_dict() for h in held], ctx.known_start)
    failures = verify_quasistatic(plan_)
    if failures:
        raise NoPlanError("the plan found failed its quasistatic re-run: " + "; ".join(failures[:3]))
    return plan_


def resting_robust_margin(part: Part, device: Device, label: str, q: tuple[float, float]) -> dict:
    """formulations' robust SOCP margin of flush state ``label`` resting at ``q`` (degrees), mu = 0.

    The disturbance is a force at the centre of mass (a fraction of the weight) and a torque of
    the same fraction times the part's diameter; the value is a lower bound (affine recourse).
    """
    from .certify import _palm_edge
    from .formation import flush_formation

    palm, edge = _palm_edge(label)
    f = flush_formation(part, device.configuration(*q), palm, edge)
    r = fm.robust_margin(f.contact_formation(part, 0.0), torque=True)
    # rounded: the solver's last digits differ between processes, and plan files should not
    value = None if r.value is None or not math.isfinite(r.value) else round(float(r.value), 9)
    return {"status": r.status, "value": value, "certificate_ok": bool(r.certificate_ok)}


def _breadth_first(search: _Search, starts: list[tuple[tuple[float, float], frozenset[str]]], waypoints, goal,
                   held: dict[tuple[float, float], tuple[str, ...]] | None = None):
    """Breadth-first over (waypoint, belief) from every start (configuration, belief); returns the
    candidate plans of the first depth that reaches the goal, cheapest first, as (start
    configuration, path of waypoints, moves); [] if none.

    A node (q, B) is pruned when a belief B' contained in B was already reached at q (whatever
    works for B works for B'), so the search is exhaustive over the waypoint set within MAX_MOVES
    unless a level exceeds MAX_LEVEL_NODES (then the smallest beliefs are kept and the search is
    marked not exhaustive). Parents are expanded cheapest first, and among the goal nodes of the
    first depth that has any the least palm motion wins. The moves of every node are kept in
    ``search.claimed``. Before a level is used, the friction checks of the carries of every child
    that may claim are made in one batch (:func:`_checked_pool`; the children refused leave the
    pool), then the calibration-shifted walks of the claims (:meth:`_Search.check_shifts`): one that
    claims on a carry failing them is taken out with every move on that carry and the level's claims
    made again (a child that claims nothing never needed the checks: which children claim depends
    only on the claims before them). A level's children are made as arrays
    (:meth:`_Search.successor_arrays`); only the first child of each (waypoint, belief) is looked
    at one by one. ``held`` gives, per start configuration, the labels of the friction-held
    configurations there: a first move from it must release each (:meth:`_Search.known_held_move`).
    """
    search.use_labels(label for _, belief in starts for label in belief)
    wx = np.array([q[0] for q in waypoints], dtype=float)
    wy = np.array([q[1] for q in waypoints], dtype=float)
    # a node: (palm motion so far, waypoint, belief, parent node or None at a start, records the first move
    # adds for what friction holds at the start (or None), start)
    level = []
    seen: dict[tuple[float, float], list[int]] = {}  # masks of the beliefs reached at each waypoint (minimal ones)
    for q0, belief0 in starts:
        known = seen.setdefault(q0, [])
        m = search.mask_of(belief0)
        if not any((m & k) == k for k in known):
            known[:] = [k for k in known if (m & k) != m] + [m]
            level.append((0.0, q0, belief0, None, None, q0))
    search.smallest = min(((b, [q]) for q, b in starts), key=lambda e: len(e[0]))
    search.exhaustive = True
    search.depth_reached = 0
    search.claimed = []
    home_of: dict[tuple[float, float], float] = {q0: abs(q0[0] - 45.0) + abs(q0[1] - 45.0) for q0, _ in starts}
    goal_bit = search.bits.get(goal) if goal is not None else None
    for depth in range(1, MAX_MOVES + 1):
        pool = _children(search, level, waypoints, wx, wy, home_of, held, seen)
        if pool is None:
            search.depth_reached = depth
            return []
        pool = _checked_pool(search, pool, level, waypoints)
        while True:  # a level whose nodes rest on a carry failing its friction checks or shifted walks is made again without it
            trial = {q: list(masks) for q, masks in seen.items()}
            claimed, goals = _claim(search, level, _first_children(pool, len(waypoints)), trial, waypoints, goal_bit, goal is None)
            # the moves (belief, from, to) claimed whose carries' friction checks and shifted walks are not known to hold yet
            fresh = [move for move in ((node[2], node[1], entry[1]) for entry, node, _ in claimed) if move not in search.checks_held]
            failed = set(search.check_shifts([(label, a, b) for belief, a, b in fresh for label in sorted(belief)]))
            search.checks_held.update(move for move in fresh if not any((label, move[1], move[2]) in failed for label in move[0]))
            if not failed:
                break
            pool = _without(search, pool, level, failed)
        seen = trial
        for entry, node, _ in claimed:
            search.claimed.append((node[2], node[1], entry[1]))
            if len(entry[2]) < len(search.smallest[0]):
                q0, path, _ = _unwind(search, entry)
                search.smallest = (entry[2], [q0] + path)
        search.depth_reached = depth
        if goals:
            search.exhaustive = False  # stopped at the first goal: says nothing about other paths
            return [_unwind(search, entry) for entry in goals]  # cheapest first: children are claimed in cost order
        if not claimed:
            return []
        claimed.sort(key=lambda c: (len(c[0][2]), c[0][0], c[2]))  # the smallest beliefs first, then the cheapest
        if len(claimed) > MAX_LEVEL_NODES:
            search.exhaustive = False
            claimed = claimed[:MAX_LEVEL_NODES]
        level = [c[0] for c in claimed]
    search.exhaustive = False
    return []


def _children(search: _Search, level: list, waypoints, wx: np.ndarray, wy: np.ndarray, home_of: dict,
              held: dict | None, seen: dict):
    """The children of a level of the search as arrays (one per robust move of each node): parent
    index, waypoint index, belief mask words, palm motion so far, home distance of the start, the
    positions of those that may claim their (waypoint, belief), and the extra records of first moves
    that release friction-held start configurations; None if there are none. With one-word masks a
    child whose belief contains one ``seen`` (reached before this level) at its waypoint is left out
    of the positions: it cannot claim it (that belief, or one contained in it, is still among the
    waypoint's known ones when the child comes, :func:`_claim`), and all children of one (waypoint,
    belief) go together, so :func:`_first_children` picks the same from the others."""
    counts, targets, masks, extras = [], [], [], {}
    search.fill_rows((node[1], node[2]) for node in level)
    successors = search.successor_arrays
    for n, node in enumerate(level):
        q, belief, parent = node[1], node[2], node[3]
        js, words = successors(belief, q)
        if parent is None and held and held.get(q):  # the first move must release what friction holds
            keep, words = [], words.copy()
            for t, j in enumerate(js.tolist()):
                released = search.known_held_move(held[q], q, waypoints[j])
                if released is None:
                    continue
                if released is not _UNCHECKED:  # else optimistic: checked when a plan uses it (see _solve)
                    words[t] |= _bit_words(np.array([[search.bits[x] for x in released[0]]]).T, search.words)[0]
                    extras[(n, j)] = released[1]
                keep.append(t)
            js, words = js[keep], words[keep]
        counts.append(len(js))
        targets.append(js)
        masks.append(words)
    if not level or not sum(counts):
        return None
    parent_of = np.repeat(np.arange(len(level)), counts)
    target = np.concatenate(targets)
    mask = np.concatenate(masks)
    at = np.array([node[1] for node in level], dtype=float)
    cost = (np.array([node[0] for node in level])[parent_of]
            + np.maximum(np.abs(wx[target] - at[parent_of, 0]), np.abs(wy[target] - at[parent_of, 1])))
    home = np.array([home_of[node[5]] for node in level])[parent_of]
    index = np.arange(len(cost))
    if search.words == 1:
        index = np.flatnonzero(~_reached_before(search, seen, waypoints, target, mask[:, 0]))
    return parent_of, target, mask, cost, home, index, extras


def _first_children(pool, count: int):
    """The children of a pool (:func:`_children`) in the order they claim their (waypoint, belief),
    only the first of each (waypoint, belief) (the others cannot claim it): (parent index, waypoint
    index, belief mask words, palm motion so far, generation order, extra records)."""
    parent_of, target, mask, cost, home, index, extras = pool
    order = index[np.lexsort((index, home[index], cost[index]))]  # the cheapest path to each (waypoint, belief) claims it
    chosen = order[np.sort(_first_of_each(target[order], mask[order], count))]
    return parent_of[chosen], target[chosen], mask[chosen], cost[chosen], chosen, extras


def _checked_pool(search: _Search, pool, level: list, waypoints) -> tuple:
    """The pool of a level's children (:func:`_children`) after the friction checks
    (:meth:`_Search.check_friction`) of the carries of every child that may claim (the pool's
    positions) and was not checked before, all in one batch, without the children refused
    (:func:`_without`). Checking only the claims made would take a round of checks per refused
    claim, and the next child of a refused claim's (waypoint, belief) is often refused too (house,
    mu 0.3: 72 rounds, not 5, as measured for e7e60b3's commit message, not in a results file). The moves of a (waypoint, belief) checked are remembered in
    ``search.checked_moves``: the searches of later certification rounds check only new ones."""
    parent_of, target, _, _, _, index, _ = pool
    if search.eager_friction or not len(index):
        return pool
    parents, targets = parent_of[index], target[index]
    order = np.argsort(parents, kind="stable")
    keys: list[tuple[str, tuple[float, float], tuple[float, float]]] = []
    marks = []
    for rows in np.split(order, np.flatnonzero(np.diff(parents[order])) + 1):
        node = level[int(parents[rows[0]])]
        a, belief = node[1], node[2]
        done = search.checked_moves.get((a, belief))
        if done is None:
            done = search.checked_moves[(a, belief)] = np.zeros(len(waypoints), dtype=bool)
        js = targets[rows]
        js = js[~done[js]]
        if len(js):
            labels = sorted(belief)
            keys += [(label, a, waypoints[j]) for j in js.tolist() for label in labels]
            marks.append((done, js))
    if not keys:
        return pool
    refused = search.check_friction(keys)
    for done, js in marks:
        done[js] = True
    return _without(search, pool, level, refused) if refused else pool


def _without(search: _Search, pool, level: list, refused) -> tuple:
    """The pool of a level's children (:func:`_children`) without the moves whose carries
    ``refused`` ((label, from, to), just blacklisted) took out of the successor rows: those of every
    node at ``from`` whose belief holds ``label``, to ``to``. The children made again from the rows
    are these, in the same order (positions keep their order, so the claims do too)."""
    parent_of, target, mask, cost, home, index, extras = pool
    at: dict[tuple[float, float], list[int]] = {}
    for n, node in enumerate(level):
        at.setdefault(node[1], []).append(n)
    count = len(search.waypoints)
    gone = [n * count + search.waypoint_index[b] for label, a, b in refused for n in at.get(a, ()) if label in level[n][2]]
    keep = ~np.isin(parent_of[index] * count + target[index], np.array(gone, dtype=np.int64))
    return parent_of, target, mask, cost, home, index[keep], extras


def _claim(search: _Search, level: list, children, seen: dict, waypoints, goal_bit: int | None, any_goal: bool):
    """The children (:func:`_children`) that claim their (waypoint, belief), in order, as
    (node, parent node, generation order), and those of them that are goal nodes; updates ``seen``."""
    parent_of, target, mask, cost, generated, extras = children
    masks_int = (mask[:, 0].tolist() if search.words == 1 else
                 [int.from_bytes(w.astype("<u8").tobytes(), "little") for w in mask])
    claimed, goals = [], []
    for j, n, m, motion, order in zip(target.tolist(), parent_of.tolist(), masks_int, cost.tolist(), generated.tolist()):
        q2 = waypoints[j]
        known = seen.setdefault(q2, [])
        if any((m & b) == b for b in known):
            continue
        known[:] = [b for b in known if (m & b) != m] + [m]
        node = level[n]
        entry = (motion, q2, search.belief_of(m), node, extras.get((n, j)), node[5])
        claimed.append((entry, node, order))
        if len(entry[2]) == 1 and (any_goal or (goal_bit is not None and m == 1 << goal_bit)):
            goals.append(entry)
    return claimed, goals


def _reached_before(search: _Search, seen: dict, waypoints, target: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per child (its waypoint's index ``target``, its belief as a one-word ``mask``), whether some
    belief ``seen`` at its waypoint is contained in its own: all children against all the masks of
    their waypoints at once (the masks as arrays memoised in ``search.seen_arrays`` for this ``seen``)."""
    memo = search.seen_arrays
    if memo is None or memo[0] is not seen:  # a search's ``seen`` is never changed once made (trials are copies)
        count = np.zeros(len(waypoints), dtype=np.int64)
        known: list[int] = []
        for j, q in enumerate(waypoints):
            masks = seen.get(q)
            if masks:
                count[j] = len(masks)
                known += masks
        values = np.array(known, dtype=np.uint64)
        first = np.cumsum(count) - count
        memo = search.seen_arrays = (seen, values, first, count)
    _, values, first, count = memo
    if not len(values):
        return np.zeros(len(target), dtype=bool)
    per_child = count[target]
    pairs = int(per_child.sum())
    if not pairs:
        return np.zeros(len(target), dtype=bool)
    child = np.repeat(np.arange(len(target)), per_child)
    starts = np.cumsum(per_child) - per_child
    k = values[np.arange(pairs) - np.repeat(starts, per_child) + np.repeat(first[target], per_child)]
    inside = (mask[child] & k) == k
    out = np.zeros(len(target), dtype=bool)
    has = per_child > 0
    out[has] = np.logical_or.reduceat(inside, starts[has])
    return out


def _first_of_each(target: np.ndarray, mask: np.ndarray, count: int) -> np.ndarray:
    """Indices of the first row of each distinct (target, mask) pair (``mask``: uint64 words)."""
    if mask.shape[1] == 1 and count < 256 and not (mask[:, 0] >> np.uint64(55)).any():
        keys = (mask[:, 0] << np.uint64(8)) | target.astype(np.uint64)  # one integer per pair
        return np.unique(keys, return_index=True)[1]
    return np.unique(np.column_stack([target.astype(np.uint64), mask]), axis=0, return_index=True)[1]


def _bit_words(bits: np.ndarray, words: int) -> np.ndarray:
    """Bit masks (shape (columns, words), uint64) with, per column of ``bits`` (labels' bit
    indices, one row per label), those bits set."""
    out = np.zeros((bits.shape[1], words), dtype=np.uint64)
    for w in range(words):
        inside = (bits >> 6) == w
        values = np.where(inside, np.left_shift(np.uint64(1), (bits & 63).astype(np.uint64)), np.uint64(0))
        out[:, w] = np.bitwise_or.reduce(values, axis=0) if len(bits) else 0
    return out


def _unwind(search: _Search, node) -> tuple[tuple[float, float], list[tuple[float, float]], list[_Move]]:
    """(start configuration, waypoints, moves) of a search node, from its chain of parents."""
    path, moves = [], []
    while node[3] is not None:
        parent = node[3]
        mv = search.move(parent[2], parent[1], node[1])
        path.append(node[1])
        moves.append(mv.with_extra(node[4]) if node[4] else mv)
        node = parent
    return node[1], path[::-1], moves[::-1]


def _still_open(search: _Search, ctx: "_Context", q0: tuple[float, float], path: list[tuple[float, float]],
                moves: list[_Move]) -> bool:
    """Whether a candidate plan of the last search is still made of moves no check has refused
    since: each move still robust for the belief it starts from (the keys of its ``final``), the
    first still releasing what friction holds at ``q0``."""
    labels = ctx.held_labels.get(q0, ())
    if labels and path and search.known_held_move(labels, q0, path[0]) is None:
        return False
    for a, b, mv in zip([q0] + path[:-1], path, moves):
        now = search.move(frozenset(mv.final), a, b)
        if now is None or now.final != mv.final:
            return False
    return True


def _shifts_hold(search: _Search, q0: tuple[float, float], path: list[tuple[float, float]], moves: list[_Move]) -> bool:
    """Whether every carry of a candidate plan also holds for its calibration-shifted motions
    (:meth:`_Search.check_shifts`, which blacklists those that do not)."""
    keys = [(label, a, b) for a, b, mv in zip([q0] + path[:-1], path, moves) for label in mv.final]
    return not search.check_shifts(keys)


def _certify_moves(search: _Search, q0, path, moves, held: tuple[HeldConfiguration, ...] = ()) -> bool:
    """Certify every transition of a candidate plan, and the release of every friction-held start
    configuration on its first move (contact modes, and the transitions of the states they land in
    on the way); blacklist the moves that fail. True if all pass."""
    ok = True
    for a, b, mv in zip([q0] + path[:-1], path, moves):
        for r, until in _until([r for r in mv.records if r.kind != "released"], b):
            if r.kind != "transition":
                continue
            cert = _certificate(search, r.from_label, r.to_label, r.at_deg, until)
            if not cert.certified:
                search.blacklist(r.move_label, a, b, cert.reason)
                ok = False
    if held and path:
        why = ""
        for h in held:
            why = release_modes_modelled(search.part, search.device, search.mu_max, h, q0, path[0])
            for label, c, e in search.held_carries.get((h.label, q0, path[0]), []):
                final, crossings, _, _ = search.carry(label, c, e)
                for cr, until in _until(list(crossings), e):
                    if why or cr.piece.kind != "transition":
                        continue
                    cert = _certificate(search, cr.from_label, cr.to_label or "", cr.at, until)
                    if not cert.certified:
                        why = f"{h.label} released lands in {label}: {cert.reason}"
            if why:
                break
        if why:
            search.uncertified_first[(q0, path[0])] = why
            ok = False
    return ok


def _no_wedge_beside(search: _Search, q0: tuple[float, float], path: list[tuple[float, float]], moves: list[_Move]) -> bool:
    """With friction, no waypoint of a candidate plan may have a friction-held wedge beside a state
    the plan expects there (:func:`palmopt.friction_held.held_beside`): the part could stay wedged
    instead of turning into the state. Blacklist the moves into such a waypoint; True if none."""
    if search.mu_max <= 0:
        return True
    ok = True
    for a, b, mv in zip([q0] + path[:-1], path, moves):
        for label, final in mv.final.items():
            key = (final, b)
            if key not in search.beside:
                search.beside[key] = held_beside(search.part, search.device, search.device.configuration(*b), search.mu_max, final)
            if search.beside[key]:
                search.blacklist(label, a, b, f"friction may hold the part wedged ({', '.join(search.beside[key])}) beside {final} at {b}")
                ok = False
    return ok


def _quasistatic_agrees(search: _Search, start_states: list[State], q0: tuple[float, float],
                        path: list[tuple[float, float]]) -> bool:
    """Follow every frictionless start state along a candidate plan with :func:`follow` (the
    potential itself, not the region map), move by move, nominally and shifted by the corners of
    the calibration box; blacklist the first move where it ends elsewhere than the region map's
    walk says. True if every move agrees (then :func:`verify_quasistatic` passes too)."""
    d = search.calibration
    shifts = [(0.0, 0.0)] + ([(sl * d, sr * d) for sl in (-1, 1) for sr in (-1, 1)] if d > 0 else [])
    device = search.device
    for s in start_states:
        label: str | None = s.label
        for a, b in zip([q0] + path[:-1], path):
            planned = search.carry(label, a, b)[0]  # type: ignore[arg-type]
            key = (label, a, b)
            if key not in search.followed:  # a move that agreed once agrees again: moves recur across candidates
                search.followed[key] = None
                for dl, dr in shifts:
                    try:
                        run = follow(search.part, device, label, [device.configuration(a[0] + dl, a[1] + dr),  # type: ignore[arg-type]
                                                                  device.configuration(b[0] + dl, b[1] + dr)])
                        got = run.final.label if run.outcome == "resting" and run.final else run.outcome
                        agrees = run.outcome == "resting" and run.final is not None and planned in run.final.identities
                    except PalmoptError as exc:
                        got, agrees = str(exc), False
                    if not agrees:
                        search.followed[key] = (f"the quasistatic re-run shifted by ({dl:+g}, {dr:+g}) ends in {got}, "
                                                f"the region map says {planned}")
                        break
            if search.followed[key] is not None:
                search.blacklist(label, a, b, search.followed[key])  # type: ignore[arg-type]
                return False
            label = planned
    return True


def _certificate(search: _Search, from_label: str, to_label: str, at, until) -> TransitionCertificate:
    key = (from_label, tuple(at), until)
    if key not in search.certificates:
        # the friction margin is a number the plan reports, not a test: computed for the plan's own transitions
        # only (:func:`_with_certificates`; most of a frictionless certification's time is its root search)
        search.certificates[key] = certify_transition(search.part, search.device, search.mu_max, from_label, to_label,
                                                      tuple(at), until, search.calibration, search.region_map,
                                                      friction_margin=False)
    return search.certificates[key]


def _at(record) -> tuple[float, float]:
    return record.at_deg if hasattr(record, "at_deg") else record.at


def _transition_untils(crossings, b) -> list:
    """The transition crossings of one walk (``crossings``, in order, to ``b``) with the point each
    is relied on until (:func:`_until` for one chain, the same numbers: the next crossing backed
    off by a millionth of the stretch, or ``b``)."""
    out = []
    last = len(crossings) - 1
    for k, c in enumerate(crossings):
        if c.piece.kind != "transition":
            continue
        if k == last:
            out.append((c, tuple(b)))
        else:
            (x0, x1), (y0, y1) = c.at, crossings[k + 1].at
            out.append((c, (float(y0 - 1e-6 * (y0 - x0)), float(y1 - 1e-6 * (y1 - x1)))))
    return out


def _until(records, b):
    """Each record with the point its landing state is relied on until: the chain's next crossing
    (backed off by a millionth of the stretch) or the end of the move."""
    out = []
    chain = lambda r: getattr(r, "move_label", None)  # noqa: E731  (crossings of one walk: one chain)
    for k, r in enumerate(records):
        nxt = next((n for n in records[k + 1:] if chain(n) == chain(r)), None)
        if nxt is None:
            out.append((r, tuple(b)))
        else:
            x, y = np.asarray(_at(r)), np.asarray(_at(nxt))
            out.append((r, tuple(float(v) for v in (y - 1e-6 * (y - x)))))
    return out


def _with_certificates(search: _Search, mv: _Move, a, b) -> _Move:
    records = tuple(
        TransitionRecord(r.start_label, r.move_label, r.from_label, r.to_label, r.kind, r.at_deg, r.calibration_margin_deg,
                         add_friction_margin(search.part, search.device, search.certificates[(r.from_label, r.at_deg, until)]).to_dict()
                         if r.kind == "transition" else {})
        for r, until in _until(mv.records, b))
    return _Move(mv.final, mv.margin, records=records)


def _why_not(search: _Search, starts: list[tuple[tuple[float, float], frozenset[str]]], goal: str | None) -> str:
    target = f"goal {goal}" if goal else "a single state"
    reasons = ", ".join(f"{k} ({v})" for k, v in sorted(search.rejections.items(), key=lambda kv: -kv[1])[:3])
    if search.exhaustive:
        scope = (f"the search over all {search.waypoint_count} candidate waypoints is exhaustive: after {search.depth_reached} "
                 f"move(s) no robust move leads to a belief not already reached")
    else:
        scope = f"the search went {search.depth_reached} move(s) deep (limit {MAX_MOVES} moves, {MAX_LEVEL_NODES} beliefs per move)"
    smallest, path = search.smallest
    closest = (f"; the smallest set of states reached is {{{', '.join(sorted(smallest))}}}"
               + (f" from the start ({path[0][0]:g}, {path[0][1]:g})" if path else "")
               + (f" after waypoints {', '.join(f'({a:g}, {b:g})' for a, b in path[1:])}" if len(path) > 1 else "")
               if smallest else "")
    if len(starts) == 1:
        (q0, belief0), = starts
        origin = f"the start states {', '.join(sorted(belief0))} at ({q0[0]:g}, {q0[1]:g})"
    else:
        origin = f"the start states at any of {len(starts)} candidate start configurations"
    return f"no robust plan brings {origin} to {target}: {scope}{closest}" + (f"; moves the search checked were rejected for: {reasons}" if reasons else "")


def _steps(search: _Search, belief0, q0, path, moves, held: tuple[HeldConfiguration, ...] = ()) -> tuple[list[Step], str]:
    """The plan's steps: per waypoint the states expected there (over every start state and every
    friction-held start configuration) and the transitions on the way."""
    steps = []
    # start state -> the states it may be in now (sorted: plan files do not depend on the hash seed)
    current: dict[str, set[str]] = {label: {label} for label in sorted(belief0)}
    for k, (q2, mv) in enumerate(zip(path, moves)):
        records = []
        for start_label, now in current.items():
            for r in mv.records:
                if r.kind != "released" and r.start_label in now:
                    records.append(TransitionRecord(start_label, r.move_label, r.from_label, r.to_label, r.kind, r.at_deg,
                                                    r.calibration_margin_deg, r.certificate))
        current = {s: {mv.final[x] for x in now} for s, now in current.items()}
        if k == 0:
            for h in held:
                records += [r for r in mv.records if r.kind == "released" and r.start_label == h.label]
                current[h.label] = {r.to_label for r in mv.records if r.kind == "released" and r.start_label == h.label}
        expected = tuple(sorted(set().union(*current.values())))
        margins = {label: resting_robust_margin(search.part, search.device, label, q2) for label in expected}
        steps.append(Step(q2, expected, tuple(records), mv.margin, margins))
    finals = set().union(*current.values())
    assert len(finals) == 1
    return steps, finals.pop()


def _final_state(part: Part, device: Device, q: tuple[float, float], label: str) -> State:
    return next(s for s in stable_states(part, device, device.configuration(*q)) if label in s.identities)


def verify_quasistatic(p: Plan) -> list[str]:
    """Re-run a plan with :func:`follow` from every start state, nominally and with the waypoints
    shifted by (+-calibration, +-calibration); returns what failed (empty when all runs end in the goal)."""
    failures = []
    d = p.calibration_deg
    shifts = [(0.0, 0.0)] + ([(sl * d, sr * d) for sl in (-1, 1) for sr in (-1, 1)] if d > 0 else [])
    for dl, dr in shifts:
        try:
            path = [p.device.configuration(p.start_deg[0] + dl, p.start_deg[1] + dr)] + [
                p.device.configuration(x + dl, y + dr) for x, y in p.waypoints]
        except Exception as exc:  # a shifted waypoint outside the device
            failures.append(f"shift ({dl:+g}, {dr:+g}): {exc}")
            continue
        for s in p.start_states:
            try:
                run = follow(p.part, p.device, s.label, path)
            except Exception as exc:
                failures.append(f"{s.label} shifted ({dl:+g}, {dr:+g}): {exc}")
                continue
            if run.outcome != "resting" or p.goal not in run.final.identities:
                got = run.final.label if run.final else run.outcome
                failures.append(f"{s.label} shifted ({dl:+g}, {dr:+g}) ends in {got}, not {p.goal}")
    return failures
