"""Driving the palms and waiting for rest, with the watchdogs that end a run: the part fell out of
the palms, or the palms jam it (kinematic palms are infinitely strong, so a jam shows as huge
contact impulses or deep penetration).

>>> from palmopt.part import Part
>>> from palmopt.device import Device
>>> from palmopt.sim.world import World
>>> w = World(Part.from_vertices([[0, 0], [0.02, 0], [0.02, 0.02], [0, 0.02]]), Device(), 40.0, 40.0, mu=0.0)
>>> w.set_pose(0.3, (0.0, 0.03)); watch = Watchdog(w)
>>> move(w, watch, (45.0, 35.0), speed_deg_s=50.0), [round(a, 12) for a in w.palm_angles_deg()]
(True, [45.0, 35.0])
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .motion import RampProfile
from .world import MM_PER_M, World


class Watchdog:
    """Checks every ``STRIDE`` steps: ``fell_out`` (the part left the palms) and ``jammed`` (contact
    impulses above ``jam_impulse_factor`` weights for ``jam_duration_s``, or, while they are that
    high, a penetration deeper than ``jam_depth_m``)."""

    STRIDE = 5

    def __init__(self, world: World) -> None:
        self.world = world
        s = world.settings
        self.jam_checks_needed = max(1, round(s.jam_duration_s / (s.dt * self.STRIDE)))
        self.over_checks = 0
        self.fell_out = False
        self.jammed = False
        self.peak_load = 0.0
        self.peak_depth_m = 0.0
        diameter = world.part.diameter
        self._floor = -diameter  # no point of a part inside the V lies below the hinge
        self._reach = world.device.palm_length + diameter

    @property
    def stopped(self) -> bool:
        return self.fell_out or self.jammed

    def check(self) -> bool:
        """Look at the last step (every STRIDE-th call); True when the run must stop."""
        world = self.world
        if world.steps % self.STRIDE:
            return self.stopped
        p = world.body.position
        x, y = p.x / MM_PER_M, p.y / MM_PER_M
        if y < self._floor or math.hypot(x, y) > self._reach:
            self.fell_out = True
        factor = world.settings.jam_impulse_factor
        load, _ = world.contact_load(with_depth=False)
        self.peak_load = max(self.peak_load, load)
        if load > factor:
            self.over_checks += 1
            depth = world.contact_load(with_depth=True)[1]
            self.peak_depth_m = max(self.peak_depth_m, depth)
            if self.over_checks >= self.jam_checks_needed or depth > world.settings.jam_depth_m:
                self.jammed = True
        else:
            self.over_checks = 0
        return self.stopped


def move(world: World, watch: Watchdog, target_deg: tuple[float, float], speed_deg_s: float) -> bool:
    """Drive both palms along the straight line to ``target_deg`` (actual angles, degrees).

    The farther palm cruises at ``speed_deg_s``; both arrive together, exactly on the target (each
    step's angular velocity is chosen to land on the profile). Returns False if the watchdog
    stopped the run.
    """
    start = world.palm_angles()
    goal = (math.radians(target_deg[0]), math.radians(target_deg[1]))
    delta = (goal[0] - start[0], goal[1] - start[1])
    distance = math.degrees(max(abs(delta[0]), abs(delta[1])))
    profile = RampProfile(distance, speed_deg_s, world.settings.ramp_s)
    dt = world.settings.dt
    n = max(1, math.ceil(profile.duration / dt - 1e-9))
    for k in range(1, n + 1):
        f = profile.fraction(k * dt) if k < n else 1.0
        now = world.palm_angles()
        world.step((start[0] + f * delta[0] - now[0]) / dt, (start[1] + f * delta[1] - now[1]) / dt)
        if watch.check():
            world.palms["L"].angular_velocity = world.palms["R"].angular_velocity = 0.0
            return False
    world.palms["L"].angular_velocity = world.palms["R"].angular_velocity = 0.0
    return True


def settle(world: World, watch: Watchdog, max_s: float | None = None) -> bool:
    """Hold the palms still until the part rests; True if it came to rest within ``max_s``.

    Rest is judged by pose change, not velocity: over the last ``rest_window_s`` the centre of mass
    moved less than ``rest_position_tol_m`` and the orientation less than ``rest_angle_tol_deg``,
    after at least ``settle_min_s``.
    """
    s = world.settings
    limit = s.settle_max_s if max_s is None else max_s
    stride = 10
    window = max(2, round(s.rest_window_s / s.dt / stride) + 1)
    recent: deque[tuple[float, np.ndarray]] = deque(maxlen=window)
    angle_tol = math.radians(s.rest_angle_tol_deg)
    steps = round(limit / s.dt)
    for k in range(1, steps + 1):
        world.step(0.0, 0.0)
        if watch.check():
            return False
        if k % stride:
            continue
        recent.append(world.pose())
        if k * s.dt < s.settle_min_s or len(recent) < window:
            continue
        theta, com = recent[-1]
        if all(abs(theta - a) <= angle_tol and float(np.hypot(*(com - c))) <= s.rest_position_tol_m for a, c in recent):
            return True
    return False
