"""The pymunk world: two kinematic palms hinged at the origin and the part as one dynamic body.

Lengths are millimetres inside Chipmunk (it is tuned for O(1-1000) units) and metres outside;
masses kilograms, time seconds. Each palm is a kinematic box whose inner face is exactly the palm
line from the hinge to ``palm_length`` along u_L or u_R; its thickness lies outside the V. The
palms turn about the hinge only through their angular velocity (:meth:`World.step`), never by
setting their angle, so that contacts see the surface velocity. The part's body origin is its
centre of mass, its moment of inertia ``Part.inertia`` (about the centre of mass), its shape the
true outline in convex pieces. Friction is palm ``mu`` times part 1.0 (Chipmunk multiplies them);
elasticity is zero.

>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> square = Part.from_vertices([[0, 0], [0.02, 0], [0.02, 0.02], [0, 0.02]])
>>> w = World(square, Device(), 45.0, 30.0, mu=0.2)
>>> [round(a, 9) for a in w.palm_angles_deg()]
[45.0, 30.0]
>>> w.set_pose(0.0, (0.0, 0.05)); w.step(0.0, 0.0); round(float(w.pose()[1][1]), 6)  # falls 1 step
0.05
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from ..device import Device
from ..errors import SimulationError
from ..part import Part
from .classify import world_vertices
from .shapes import convex_pieces

#: Simulator length units per metre.
MM_PER_M = 1000.0
GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class SimSettings:
    """Numerical settings of the simulation (SI units, degrees for angles).

    The defaults follow the measured facts of MECHANICS section 6: dt = 1 ms, slop 1e-5 m, rest
    judged by pose change over a window, classification tolerances above slop and alignment error.
    """

    dt: float = 1.0 / 1000.0
    collision_slop_m: float = 1e-5
    iterations: int = 20
    palm_thickness_m: float = 0.01
    ramp_s: float = 0.25
    settle_min_s: float = 0.4
    settle_max_s: float = 6.0
    rest_window_s: float = 0.1
    rest_position_tol_m: float = 5e-6
    rest_angle_tol_deg: float = 0.01
    flush_angle_tol_deg: float = 1.0
    touch_distance_tol_m: float = 5e-4
    jam_impulse_factor: float = 200.0  # x the weight's impulse per step
    jam_duration_s: float = 0.05
    jam_depth_m: float = 1e-3
    perturbation_rad_s: float = 1e-3  # tiny spin given at every placement and waypoint

    def __post_init__(self) -> None:
        for name in ("dt", "collision_slop_m", "palm_thickness_m", "settle_max_s", "rest_window_s",
                     "touch_distance_tol_m", "jam_depth_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise SimulationError(f"setting {name} must be positive, got {value!r}")
        if self.settle_min_s > self.settle_max_s:
            raise SimulationError(f"settle_min_s {self.settle_min_s} exceeds settle_max_s {self.settle_max_s}")


class World:
    """A pymunk space holding the palms at a configuration and the part.

    Parameters
    ----------
    part, device
        What to simulate.
    phi_left_deg, phi_right_deg
        The palms' actual initial angles (commanded angle plus calibration error), degrees.
    mu
        Coulomb friction coefficient between part and palms, >= 0.
    settings
        Numerical settings.
    """

    def __init__(self, part: Part, device: Device, phi_left_deg: float, phi_right_deg: float, mu: float,
                 settings: SimSettings | None = None) -> None:
        if not (math.isfinite(mu) and mu >= 0.0):
            raise SimulationError(f"friction coefficient mu must be finite and >= 0, got {mu!r}")
        for name, value in (("phi_left", phi_left_deg), ("phi_right", phi_right_deg)):
            if not math.isfinite(value):
                raise SimulationError(f"{name} must be a finite angle in degrees, got {value!r}")
        self.part = part
        self.device = device
        self.mu = float(mu)
        self.settings = settings or SimSettings()
        s = self.settings
        self.time = 0.0
        self.steps = 0
        space = pymunk.Space()
        space.gravity = (0.0, -GRAVITY_M_S2 * MM_PER_M)
        space.collision_slop = s.collision_slop_m * MM_PER_M
        space.iterations = s.iterations
        self.space = space
        self.palms = {"L": self._palm("L", math.radians(phi_left_deg)), "R": self._palm("R", math.radians(phi_right_deg))}
        self.body = self._part_body()
        #: Weight impulse per step, the unit of contact impulses (kg mm / s).
        self.weight_impulse = part.mass * GRAVITY_M_S2 * MM_PER_M * s.dt

    # construction ---------------------------------------------------------------------------
    def _palm(self, palm: str, phi: float) -> pymunk.Body:
        length = self.device.palm_length * MM_PER_M
        h = self.settings.palm_thickness_m * MM_PER_M
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position = (0.0, 0.0)
        # the body's local +x runs along the palm (R) or against it (L); local +y is the inward normal.
        # Each box runs on past the hinge by its thickness, under the other palm: no box corner lies
        # at the hinge, where a part's vertex sits (a corner there confuses Chipmunk's contact
        # normals), and the extension stays outside the V for every opening below 180 deg.
        body.angle = phi if palm == "R" else -phi
        xs = (-h, length) if palm == "R" else (-length, h)
        box = pymunk.Poly(body, [(xs[0], -h), (xs[1], -h), (xs[1], 0.0), (xs[0], 0.0)], radius=0.0)
        box.friction = self.mu
        box.elasticity = 0.0
        self.space.add(body, box)
        return body

    def _part_body(self) -> pymunk.Body:
        part = self.part
        moment = part.inertia * MM_PER_M**2
        body = pymunk.Body(part.mass, moment, body_type=pymunk.Body.DYNAMIC)
        local = (part.vertices - part.center_of_mass) * MM_PER_M
        shapes = []
        for piece in convex_pieces(local.tolist()):
            poly = pymunk.Poly(body, piece, radius=0.0)
            poly.friction = 1.0
            poly.elasticity = 0.0
            shapes.append(poly)
        # pymunk recomputes mass and moment from shapes only when they carry a density; ours do not
        self.space.add(body, *shapes)
        if not math.isclose(body.mass, part.mass) or not math.isclose(body.moment, moment):
            raise SimulationError(f"pymunk changed the part's mass or inertia: {body.mass}, {body.moment}")
        return body

    # state ----------------------------------------------------------------------------------
    def palm_angles(self) -> tuple[float, float]:
        """The palms' actual angles (phi_L, phi_R), radians."""
        return (-self.palms["L"].angle, self.palms["R"].angle)

    def palm_angles_deg(self) -> tuple[float, float]:
        """The palms' actual angles (phi_L, phi_R), degrees."""
        left, right = self.palm_angles()
        return (math.degrees(left), math.degrees(right))

    def pose(self) -> tuple[float, np.ndarray]:
        """The part's (theta radians, world centre of mass in metres)."""
        p = self.body.position
        return (self.body.angle, np.array([p.x, p.y]) / MM_PER_M)

    def set_pose(self, theta: float, com: tuple[float, float] | np.ndarray, spin: float = 0.0) -> None:
        """Place the part at rest (except ``spin`` rad/s) with its centre of mass at ``com`` (metres)."""
        self.body.angle = float(theta)
        self.body.position = (float(com[0]) * MM_PER_M, float(com[1]) * MM_PER_M)
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = float(spin)
        self.space.reindex_shapes_for_body(self.body)

    def world_points(self) -> np.ndarray:
        """World positions (metres) of every part vertex."""
        theta, com = self.pose()
        return world_vertices(self.part, theta, com)

    # stepping -------------------------------------------------------------------------------
    def step(self, rate_left: float, rate_right: float) -> None:
        """Advance one time step with the palm angles changing at the given rates (rad/s of phi)."""
        self.palms["L"].angular_velocity = -rate_left
        self.palms["R"].angular_velocity = rate_right
        self.space.step(self.settings.dt)
        self.steps += 1
        self.time = self.steps * self.settings.dt

    def contact_load(self, with_depth: bool = True) -> tuple[float, float]:
        """(sum of the contact impulse magnitudes on the part in the last step / weight impulse,
        deepest penetration in metres, or 0 without ``with_depth``). A squeeze shows in the sum of
        magnitudes, not in the net impulse."""
        load = [0.0, 0.0]

        def visit(arbiter: pymunk.Arbiter) -> None:
            load[0] += arbiter.total_impulse.length
            if with_depth:
                for point in arbiter.contact_point_set.points:
                    load[1] = max(load[1], -point.distance)

        self.body.each_arbiter(visit)
        return (load[0] / self.weight_impulse, load[1] / MM_PER_M)
