"""Frictionless stable resting states of a part at one palm configuration.

The local minima of U(theta) (:mod:`palmopt.potential`) are the states:

* at a breakpoint, a kink minimum: a hull edge lies flush on a palm (kind ``edge_left`` or
  ``edge_right``), or an edge on each palm (``both``);
* never inside a piece: with both palms through the hinge the height on a piece is a sinusoid
  without constant term, whose minimum lies below the hinge (see :func:`minima`). Vertex-vertex
  formations are the maxima between states (:func:`maxima`) and, with friction, friction-held
  configurations (kind ``vertex_vertex``).

Labels use the part file's vertex indices. A *formation* says exactly what touches:
``"L:2-3|R:0"`` is hull edge 2-3 flush on the left palm and vertex 0 on the right one. A *state
label* identifies the equivalence region: while an edge is flush on a palm the vertex on the other
palm may change without the state changing, so the label keeps only the edge (``"L:2-3"``).
Vertex-vertex states are labelled ``"L:3|R:0"``, double flush ``"L:2-3|R:3-4"``.

>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> square = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
>>> [(s.label, s.kind, round(s.theta_deg, 6)) for s in stable_states(square, Device(), Device().home())]
[('L:3-0|R:0-1', 'both', 45.0), ('L:2-3|R:3-0', 'both', 135.0), ('L:1-2|R:2-3', 'both', -135.0), ('L:0-1|R:1-2', 'both', -45.0)]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .device import PALMS, Configuration, Device, Palm
from .geometry import FloatArray, rotation
from .part import Part
from .potential import GRAVITY, PotentialCurve, wrap, wrap_signed

StateKind = Literal["edge_left", "edge_right", "both", "vertex_vertex"]
#: Slopes of the centre-of-mass height below this fraction of the part's diameter count as zero.
SLOPE_TOLERANCE = 1e-12


@dataclass(frozen=True)
class Contact:
    """A part vertex touching a palm: world point, distance along the palm, inward normal."""

    palm: Palm
    vertex: int
    point: FloatArray
    distance: float
    normal: FloatArray


@dataclass(frozen=True)
class State:
    """A stable resting state of the part at one configuration.

    Attributes
    ----------
    label : str
        Identity of the state's equivalence region (see the module docstring).
    formation : str
        What touches what, exactly.
    kind : str
        ``edge_left``, ``edge_right``, ``both`` or ``vertex_vertex``.
    theta : float
        The part's rotation, radians; ``theta_deg`` in (-180, 180].
    position : (2,) array
        Translation t: a part point v is at t + R(theta) v.
    com : (2,) array
        World position of the centre of mass.
    potential : float
        m g y_com, joules.
    contacts : tuple of Contact
        Every touching hull vertex (both ends of a flush edge).
    identities : frozenset of str
        The region labels this state belongs to (two for a double flush).
    stability : float
        How far from vanishing: the smaller |dy_com/dtheta| on the two sides of the kink
        (metres per radian); zero where the state vanishes.
    on_palms : bool
        Whether every contact lies within the palm length.
    config : Configuration
    """

    label: str
    formation: str
    kind: StateKind
    theta: float
    position: FloatArray
    com: FloatArray
    potential: float
    contacts: tuple[Contact, ...]
    identities: frozenset[str]
    stability: float
    on_palms: bool
    config: Configuration

    @property
    def theta_deg(self) -> float:
        return math.degrees(wrap_signed(self.theta))

    def relative_orientation_deg(self, palm: Palm) -> float:
        """The part's rotation in the palm's frame, degrees in (-180, 180].

        Constant while an edge stays flush on that palm: theta + phi_L on the left palm,
        theta - phi_R on the right one.
        """
        rel = self.theta + self.config.phi_left if palm == "L" else self.theta - self.config.phi_right
        return math.degrees(wrap_signed(rel))

    def to_dict(self) -> dict[str, object]:
        """The JSON form used by ``palmopt states --json``."""
        return {
            "label": self.label,
            "formation": self.formation,
            "kind": self.kind,
            "theta_deg": self.theta_deg,
            "com": [float(self.com[0]), float(self.com[1])],
            "potential_j": self.potential,
            "relative_orientation_deg": {p: self.relative_orientation_deg(p) for p in PALMS},
            "friction_held": False,
        }


def _side(palm: Palm, edge: tuple[int, int] | None, vertex: int) -> str:
    return f"{palm}:{edge[0]}-{edge[1]}" if edge is not None else f"{palm}:{vertex}"


def _contacts(curve: PotentialCurve, theta: float, position: FloatArray, vertices: dict[Palm, tuple[int, ...]]) -> tuple[Contact, ...]:
    out = []
    rot = rotation(theta)
    for palm in PALMS:
        u = curve.config.palm_direction(palm)
        n = curve.config.palm_normal(palm)
        for k in vertices[palm]:
            p = position + rot @ curve.part.vertices[k]
            out.append(Contact(palm, k, p, float(u @ p), n))
    return tuple(out)


def _make_state(curve: PotentialCurve, device: Device, theta: float, edges: dict[Palm, tuple[int, int] | None],
                support: dict[Palm, int], stability: float) -> State:
    position, com = curve.pose(theta)
    touching = {p: (edges[p] if edges[p] is not None else (support[p],)) for p in PALMS}
    contacts = _contacts(curve, theta, position, touching)  # type: ignore[arg-type]
    formation = "|".join(_side(p, edges[p], support[p]) for p in PALMS)
    flush = [p for p in PALMS if edges[p] is not None]
    kind: StateKind
    if len(flush) == 2:
        kind, label = "both", formation
        identities = frozenset(_side(p, edges[p], 0) for p in PALMS)
    else:  # every frictionless minimum is a kink at a flush edge (see minima)
        kind = "edge_left" if flush[0] == "L" else "edge_right"
        label = _side(flush[0], edges[flush[0]], 0)
        identities = frozenset({label})
    slack = 1e-9 * curve.part.diameter  # a vertex exactly at the hinge is on both palms
    on_palms = all(-slack <= c.distance <= device.palm_length + slack for c in contacts)
    return State(label, formation, kind, theta, position, com, curve.part.mass * GRAVITY * float(com[1]),
                 contacts, identities, stability, on_palms, curve.config)


def is_kink_minimum(before, after, diameter: float):
    """Whether one-sided slopes (m/rad) make a kink a minimum; works on numbers and arrays.

    Slopes within ``SLOPE_TOLERANCE * diameter`` of zero count as zero, and one zero side still
    makes a minimum (the state is on its region's boundary): the one rule for every caller.
    """
    tol = SLOPE_TOLERANCE * diameter
    return (before <= tol) & (after >= -tol) & ((before < -tol) | (after > tol))


def kink_state(curve: PotentialCurve, device: Device, k: int) -> State | None:
    """The state at breakpoint ``k`` if U has a minimum there, else None."""
    before, after = curve.slopes_at_breakpoint(k)
    if not is_kink_minimum(before, after, curve.part.diameter):
        return None
    b = curve.breakpoints[k]
    edges = {p: b.edge_on(p) for p in PALMS}
    piece = curve.pieces[k]
    support = {"L": piece.support[0], "R": piece.support[1]}
    return _make_state(curve, device, b.theta, edges, support, min(-before, after))


def minima(curve: PotentialCurve, device: Device) -> list[State]:
    """Every local minimum of U at the curve's configuration, on the palms or not.

    Every minimum is a kink at a breakpoint (an edge flush): inside a piece the centre-of-mass
    height is ``rho cos(theta - theta0)`` with no constant term (the V is a cone with its apex at
    the hinge), so its only critical point where the part is above the hinge is a maximum. Sorted
    by theta in [0, 2 pi).
    """
    found = (kink_state(curve, device, k) for k in range(len(curve.breakpoints)))
    return [s for s in found if s is not None]


def find_state(curve: PotentialCurve, device: Device, identities: frozenset[str]) -> State | None:
    """The minimum at the curve's configuration belonging to one of ``identities``, if any.

    Only the breakpoints of the named flush edges are examined, so this is cheap.
    """
    for k, b in enumerate(curve.breakpoints):
        if any(_side(p, e, 0) in identities for p, e in b.edges):
            state = kink_state(curve, device, k)
            if state is not None and state.identities & identities:
                return state
    return None


@dataclass(frozen=True)
class Barrier:
    """A local maximum of U: the top of the barrier between two neighbouring states.

    ``formation`` is ``"L:3|R:0"`` for a smooth maximum inside a piece (the two contact normals
    and the vertical through the centre of mass are concurrent there), or an edge-flush
    formation for a kink maximum.
    """

    theta: float
    formation: str
    smooth: bool
    height: float


def maxima(curve: PotentialCurve) -> list[Barrier]:
    """Every local maximum of U at the curve's configuration, sorted by theta in [0, 2 pi)."""
    tol = SLOPE_TOLERANCE * curve.part.diameter
    found: list[Barrier] = []
    for k, b in enumerate(curve.breakpoints):
        before, after = curve.slopes_at_breakpoint(k)
        if before >= -tol and after <= tol and (before > tol or after < -tol):
            piece = curve.pieces[k]
            formation = "|".join(_side(p, b.edge_on(p), piece.support[i]) for i, p in enumerate(PALMS))
            found.append(Barrier(b.theta, formation, False, piece.height(b.theta)))
        piece = curve.pieces[k]
        if piece.slope(piece.start) > tol and piece.slope(piece.end) < -tol:
            theta = piece.start + wrap(math.atan2(piece.beta, piece.alpha) - piece.start)
            formation = f"L:{piece.support[0]}|R:{piece.support[1]}"
            found.append(Barrier(theta % (2 * math.pi), formation, True, piece.height(theta)))
    found.sort(key=lambda m: m.theta)
    return found


def stable_states(part: Part, device: Device, config: Configuration) -> list[State]:
    """All frictionless stable resting states at ``config`` whose contacts lie on the palms.

    Parameters
    ----------
    part, device
        The part and the device (palm length, joint limits).
    config
        A configuration from :meth:`Device.configuration`.

    Returns
    -------
    list of State, sorted by theta in [0, 360) degrees.
    """
    return [s for s in minima(PotentialCurve(part, config), device) if s.on_palms]
