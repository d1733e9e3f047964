"""Instance sets for benchmarks/solvers.py: real palm formations, random formations, stress cases.

Palm formations are built from plain geometry here (no palmopt): a polygon with one hull edge flush
on one palm line through the hinge and its support vertex on the other palm (MECHANICS.md §2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import formulations as fm
from formulations.closed_form import margin_batch

HOUSE = 0.05 * np.array([(0, 0), (1, 0), (1, 1), (0.5, 1.5), (0, 1)], dtype=float)
MASS = 0.1


@dataclass(frozen=True)
class Instance:
    name: str
    formation: fm.ContactFormation
    truth: str | None = None          # construction label (stress set), else None


def centroid(polygon: np.ndarray) -> np.ndarray:
    x, y = polygon[:, 0], polygon[:, 1]
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    cross = x * ys - xs * y
    area = cross.sum() / 2
    return np.array([((x + xs) * cross).sum(), ((y + ys) * cross).sum()]) / (6 * area)


def palms(phi_left: float, phi_right: float):
    u = {"L": np.array([-np.cos(phi_left), np.sin(phi_left)]),
         "R": np.array([np.cos(phi_right), np.sin(phi_right)])}
    n = {"L": np.array([np.sin(phi_left), np.cos(phi_left)]),
         "R": np.array([-np.sin(phi_right), np.cos(phi_right)])}
    return u, n


def edge_flush_formation(polygon: np.ndarray, edge: int, palm: str, phi_left: float,
                         phi_right: float, mu: float) -> fm.ContactFormation | None:
    """The part with hull edge ``edge`` flush on ``palm`` and touching the other palm, or None."""
    u, n = palms(phi_left, phi_right)
    other = "R" if palm == "L" else "L"
    a, b = polygon[edge], polygon[(edge + 1) % len(polygon)]
    # rotate so that the edge direction (ccw polygon: interior on the left) maps to a palm direction
    # with the interior on the inward-normal side
    direction = (b - a) / np.linalg.norm(b - a)
    left_normal = np.array([-direction[1], direction[0]])
    target = -u[palm] if palm == "L" else u[palm]
    # choose the sign of the target direction so that left_normal maps onto n[palm]
    for sign in (1.0, -1.0):
        t = sign * u[palm]
        angle = np.arctan2(t[1], t[0]) - np.arctan2(direction[1], direction[0])
        R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        if R @ left_normal @ n[palm] > 0.99:
            break
    else:
        return None
    del target
    world = polygon @ R.T
    com = centroid(polygon) @ R.T
    # translation t: n_P . (a' + t) = 0 and min_v n_Q . (v + t) = 0
    support = int(np.argmin(world @ n[other]))
    A = np.array([n[palm], n[other]])
    rhs = -np.array([world[edge] @ n[palm], world[support] @ n[other]])
    shift = np.linalg.solve(A, rhs)
    world, com = world + shift, com + shift
    if np.min(world @ n[palm]) < -1e-9 or np.min(world @ n[other]) < -1e-9:
        return None
    ends = [edge, (edge + 1) % len(polygon)]
    if support in ends:
        return None
    points = [world[i] for i in ends] + [world[support]]
    if any(p @ u[palm] <= 0 for p in points[:2]) or points[2] @ u[other] <= 0:
        return None                                          # contact beyond the hinge
    normals = [n[palm], n[palm], n[other]]
    return fm.ContactFormation(points, normals, mu, com, MASS)


def rotate_gravity(formation: fm.ContactFormation, angle: float) -> fm.ContactFormation:
    c, s = np.cos(angle), np.sin(angle)
    g = np.array([[c, -s], [s, c]]) @ np.array([0.0, -9.81])
    return fm.ContactFormation(formation.points, formation.normals, formation.mu,
                               formation.center_of_mass, formation.mass, gravity=g)


def closed_margin(formation: fm.ContactFormation) -> float:
    g = formation.generators()
    return float(margin_batch(g.T[None], formation.normal_wrench_sum[None],
                              formation.load_scaled[None])[0][0])


def tipping_angle(formation: fm.ContactFormation, sign: float) -> float | None:
    """Gravity rotation (rad, direction ``sign``) at which the closed-form margin reaches 0."""
    lo, hi = 0.0, sign * 0.05
    while closed_margin(rotate_gravity(formation, hi)) > 0:
        hi *= 1.5
        if abs(hi) > np.pi:
            return None
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if closed_margin(rotate_gravity(formation, mid)) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def palm_set(count: int, rng: np.random.Generator) -> list[Instance]:
    """Stable edge-flush formations and the same with gravity rotated 2 % short of / past tipping."""
    stable: list[Instance] = []
    attempts = 0
    while len(stable) < count and attempts < 50 * count:
        attempts += 1
        phi_l, phi_r = np.radians(rng.uniform(15, 75, 2))
        mu = float(rng.choice([0.0, 0.2, 0.5]))
        f = edge_flush_formation(HOUSE, int(rng.integers(5)), str(rng.choice(["L", "R"])),
                                 phi_l, phi_r, mu)
        if f is None or closed_margin(f) <= 1e-4:
            continue
        stable.append(Instance("palm-stable", f))
    out = list(stable)
    for inst in stable[: count // 2]:
        angle = tipping_angle(inst.formation, float(rng.choice([-1.0, 1.0])))
        if angle is None:
            continue
        out.append(Instance("palm-tipping-past", rotate_gravity(inst.formation, 1.02 * angle)))
        out.append(Instance("palm-tipping-short", rotate_gravity(inst.formation, 0.98 * angle)))
    return out


def random_formation(rng: np.random.Generator, mu: float | None = None) -> fm.ContactFormation:
    k = int(rng.integers(2, 5))
    angles = rng.uniform(0, 2 * np.pi, k)
    mu = float(rng.choice([0.0, 0.2, 0.5, 1.0])) if mu is None else mu
    return fm.ContactFormation(rng.normal(size=(k, 2)) * 0.05, np.c_[np.cos(angles), np.sin(angles)],
                               mu, rng.normal(size=2) * 0.02, MASS)


def random_set(count: int, rng: np.random.Generator) -> list[Instance]:
    return [Instance("random", random_formation(rng)) for _ in range(count)]


def stress_set(count: int, rng: np.random.Generator, palm: list[Instance]) -> list[Instance]:
    """Formations at mu = mu_min (1 +- delta), delta in 1e-2 ... 1e-8, labelled by construction."""
    bases: list[fm.ContactFormation] = [i.formation for i in palm if i.name == "palm-stable"]
    while len(bases) < 4 * count:
        bases.append(random_formation(rng, 0.0))
    out: list[Instance] = []
    deltas = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
    for base in bases:
        if len(out) >= count:
            break
        mu_min = fm.min_friction(base, "closed_form")
        if mu_min.status != "feasible" or not (1e-3 < mu_min.value < 10):
            continue
        delta = deltas[len(out) // 2 % len(deltas)]
        for sign, truth in ((1.0, "feasible"), (-1.0, "infeasible")):
            out.append(Instance(f"stress-{delta:g}", base.with_mu(mu_min.value * (1 + sign * delta)),
                                truth))
    return out
