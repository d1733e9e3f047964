"""The problem description: a planar rigid body touched at k point contacts.

A :class:`ContactFormation` holds plain arrays (points, inward unit normals, friction coefficients,
centre of mass, mass, inertia, load) and derives what every formulation needs: tangents, the
*scaled* wrench coordinates (force / W, torque / (W L)) with W the force unit (the weight) and L a
characteristic length, the cone-edge generators ``n_i + mu_i t_i`` and ``n_i - mu_i t_i`` and the
load to be balanced.

Conventions: the tangent of contact i is the normal turned +90 degrees, ``t_i = (-n_iy, n_ix)``.
A contact force is ``f_i = fn_i n_i + ft_i t_i``; the wrench of a force f applied at p about the
centre of mass c is ``(f_x, f_y, (p - c) x f)``.

>>> import numpy as np
>>> block = ContactFormation(points=[(-0.5, 0.0), (0.5, 0.0)], normals=[(0, 1), (0, 1)], mu=0.3,
...                          center_of_mass=(0.0, 0.5), mass=1.0)
>>> block.k, round(block.force_unit, 2), block.length_scale
(2, 9.81, 0.7071067811865476)
>>> block.load_scaled.round(3).tolist()   # the wrench the contacts must supply, in weights
[-0.0, 1.0, -0.0]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from formulations.errors import FormulationError

UNIT_NORMAL_TOLERANCE = 1e-6
RANK_TOLERANCE = 1e-10


def _array(name: str, value: object, shape: tuple[int | None, ...], free: str = "k") -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (None: any length, shown as ``free``), else a
    one-line FormulationError naming ``name``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise FormulationError(f"{name} must be numeric, got {value!r}") from None
    if array.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        wanted = "(" + ", ".join(free if s is None else str(s) for s in shape) + ")"
        raise FormulationError(f"{name} must have shape {wanted}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise FormulationError(f"{name} must be finite, got {array.tolist()}")
    return array


def _positive(name: str, value: object) -> float:
    number = float(_array(name, value, ()))
    if number <= 0.0:
        raise FormulationError(f"{name} must be positive, got {number}")
    return number


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the cross product of 2-vectors (broadcast over leading axes).

    >>> float(cross2(np.array([1.0, 0.0]), np.array([0.0, 1.0])))
    1.0
    """
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def perpendicular(v: np.ndarray) -> np.ndarray:
    """v turned +90 degrees: (x, y) -> (-y, x).

    >>> perpendicular(np.array([1.0, 0.0])).tolist()
    [-0.0, 1.0]
    """
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


class cached_property:  # noqa: N801 - a drop-in for functools.cached_property
    """functools.cached_property without its per-first-access lock (Python 3.11 takes one): the
    value is computed once and stored in the instance ``__dict__``, which then shadows this."""

    def __init__(self, func):
        self.func, self.__doc__, self.name = func, func.__doc__, func.__name__

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, instance, owner=None):
        if instance is None:
            return self
        value = instance.__dict__[self.name] = self.func(instance)
        return value


class PlainData(NamedTuple):
    """The scaled data of a formation as plain Python floats, per contact (no numpy per element).

    For the small-k hot paths (k <= 4 in practice), where numpy's call overhead dominates; the same
    formulas, in the same order of operations, as the numpy properties of :class:`ContactFormation`.
    """

    normals: list[list[float]]                    # n_i (the tangent is (-n_iy, n_ix))
    mu: list[float]
    normal_wrenches: list[tuple[float, float, float]]     # w(n_i), per contact
    tangent_wrenches: list[tuple[float, float, float]]    # w(t_i), per contact
    load: tuple[float, float, float]              # b, as ``load_scaled``
    force_unit: float


@dataclass(frozen=True, eq=False)
class ContactFormation:
    """A rigid body at rest on k point contacts, under gravity and an optional external wrench.

    Parameters
    ----------
    points : array_like, shape (k, 2)
        Contact points in the world frame (m). An edge contact is its two end vertices.
    normals : array_like, shape (k, 2)
        Inward unit normals: the direction in which each contact pushes the body.
    mu : float or array_like, shape (k,)
        Coulomb friction coefficient(s), >= 0.
    center_of_mass : array_like, shape (2,)
    mass : float
        Positive (kg).
    inertia : float, optional
        Moment of inertia about the centre of mass (kg m^2); needed only by mode analysis.
    gravity : array_like, shape (2,)
        Default (0, -9.81).
    external_wrench : array_like, shape (3,)
        Extra (f_x, f_y, torque about the centre of mass) applied to the body; default zero.
    length_scale : float, optional
        L, dividing torques; default the largest distance from the centre of mass to a contact.

    Raises
    ------
    FormulationError
        On wrong shapes, NaN, non-unit normals, mu < 0, zero contacts, non-positive mass or inertia,
        a zero load, or contacts that all coincide with the centre of mass.

    Examples
    --------
    >>> ContactFormation([(0, 0)], [(0, 2)], 0.5, (0, 1), 1.0)
    Traceback (most recent call last):
    ...
    formulations.errors.FormulationError: normals must be unit vectors; normal 0 has norm 2
    """

    points: np.ndarray
    normals: np.ndarray
    mu: np.ndarray
    center_of_mass: np.ndarray
    mass: float
    inertia: float | None = None
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, -9.81]))
    external_wrench: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length_scale: float | None = None

    def __post_init__(self) -> None:
        points = _array("points", self.points, (None, 2))
        if points.shape[0] == 0:
            raise FormulationError("points: a formation needs at least one contact, got 0")
        k = points.shape[0]
        normals = _array("normals", self.normals, (k, 2))
        norms = np.linalg.norm(normals, axis=1)
        bad = np.flatnonzero(np.abs(norms - 1.0) > UNIT_NORMAL_TOLERANCE)
        if bad.size:
            raise FormulationError(
                f"normals must be unit vectors; normal {bad[0]} has norm {norms[bad[0]]:.6g}")
        mu = np.asarray(self.mu, dtype=float) if np.ndim(self.mu) == 0 else self.mu
        mu = np.broadcast_to(_array("mu", mu, ()), (k,)).copy() if np.ndim(mu) == 0 \
            else _array("mu", mu, (k,))
        if np.any(mu < 0):
            raise FormulationError(f"mu must be >= 0, got {mu.tolist()}")
        com = _array("center_of_mass", self.center_of_mass, (2,))
        mass = _positive("mass", self.mass)
        inertia = None if self.inertia is None else _positive("inertia", self.inertia)
        gravity = _array("gravity", self.gravity, (2,))
        wrench = _array("external_wrench", self.external_wrench, (3,))
        radius = float(np.max(np.linalg.norm(points - com, axis=1)))
        if self.length_scale is None:
            if radius == 0.0:
                raise FormulationError("points: every contact coincides with the centre of mass; "
                                       "give length_scale")
            length = radius
        else:
            length = _positive("length_scale", self.length_scale)
        force = mass * gravity + wrench[:2]
        unit = float(np.linalg.norm(force)) or abs(float(wrench[2])) / length
        if unit == 0.0:
            raise FormulationError("gravity and external_wrench: the load is zero, nothing to balance")
        for name, value in (("points", points), ("normals", normals / norms[:, None]), ("mu", mu),
                            ("center_of_mass", com), ("mass", mass), ("inertia", inertia),
                            ("gravity", gravity), ("external_wrench", wrench),
                            ("length_scale", length)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_force_unit", unit)

    # --- derived quantities -------------------------------------------------------------------
    @property
    def k(self) -> int:
        """Number of contacts."""
        return int(self.points.shape[0])

    @property
    def force_unit(self) -> float:
        """W: the magnitude of the load force (the weight under gravity alone), in N."""
        return self._force_unit  # type: ignore[attr-defined]

    @cached_property
    def plain(self) -> PlainData:
        """:class:`PlainData`: normals, mu, w(n_i), w(t_i) and b as Python floats (cached).

        Bit for bit the numpy properties:

        >>> f = ContactFormation([(-0.5, 0), (0.4, 0.1)], [(0, 1), (0.6, 0.8)], [0.3, 0.5],
        ...                      (0.1, 0.5), 1.3, external_wrench=(0.2, 0.1, -0.3))
        >>> p = f.plain
        >>> (np.array_equal(np.array(p.normal_wrenches).T, f.normal_wrenches),
        ...  np.array_equal(np.array(p.tangent_wrenches).T, f.tangent_wrenches),
        ...  np.array_equal(p.load, f.load_scaled),
        ...  np.array_equal(np.array(f.plain_generators()).T, f.generators()))
        (True, True, True, True)
        """
        cx, cy = self.center_of_mass.tolist()
        length = self.length_scale
        normals = self.normals.tolist()
        normal_wrenches, tangent_wrenches = [], []
        for (px, py), (nx, ny) in zip(self.points.tolist(), normals):
            ax, ay = (px - cx) / length, (py - cy) / length
            normal_wrenches.append((nx, ny, ax * ny - ay * nx))
            tangent_wrenches.append((-ny, nx, ax * nx - ay * -ny))
        (gx, gy), (ex, ey, et) = self.gravity.tolist(), self.external_wrench.tolist()
        unit, mass = self.force_unit, self.mass
        load = (-(mass * gx + ex) / unit, -(mass * gy + ey) / unit, -(et / length) / unit)
        return PlainData(normals, self.mu.tolist(), normal_wrenches, tangent_wrenches, load, unit)

    def plain_generators(self, mu: list[float] | None = None) -> list[tuple[float, float, float]]:
        """:meth:`generators` as 2k plain (x, y, torque) tuples: n_i + mu_i t_i, n_i - mu_i t_i, ..."""
        if mu is None:
            return self.own_plain_generators
        plain = self.plain
        out = []
        for (a, b, c), (d, e, f), m in zip(plain.normal_wrenches, plain.tangent_wrenches, mu):
            out += [(a + m * d, b + m * e, c + m * f), (a - m * d, b - m * e, c - m * f)]
        return out

    @cached_property
    def own_plain_generators(self) -> list[tuple[float, float, float]]:
        """:meth:`plain_generators` at the formation's own mu (cached)."""
        return self.plain_generators(self.plain.mu)

    def plain_null_basis(self, mu: list[float] | None = None,
                         generators: list[tuple[float, float, float]] | None = None) -> np.ndarray:
        """:meth:`null_basis` from plain generators: no numpy unless clearly rank-deficient."""
        generators = self.plain_generators(mu) if generators is None else generators
        a = b = c = d = e = f = 0.0
        for x, y, z in generators:
            a += x * x; b += x * y; c += x * z; d += y * y; e += y * z; f += z * z
        if _clearly_full_rank(a, b, c, d, e, f):
            return _NO_NULL
        return self.null_basis(None if mu is None else np.array(mu))

    @cached_property
    def tangents(self) -> np.ndarray:
        """(k, 2) unit tangents, the normals turned +90 degrees."""
        return perpendicular(self.normals)

    @cached_property
    def arms(self) -> np.ndarray:
        """(k, 2) contact points relative to the centre of mass, in units of L."""
        return (self.points - self.center_of_mass) / self.length_scale

    def wrenches(self, directions: np.ndarray, arms: np.ndarray | None = None) -> np.ndarray:
        """Scaled wrenches (3, k) of unit forces ``directions`` (k, 2) applied at the contacts."""
        arms = self.arms if arms is None else arms
        out = np.empty((3, directions.shape[0]))
        out[:2] = directions.T
        out[2] = arms[:, 0] * directions[:, 1] - arms[:, 1] * directions[:, 0]
        return out

    @cached_property
    def normal_wrenches(self) -> np.ndarray:
        """(3, k) scaled wrenches of the unit normals."""
        return self.wrenches(self.normals)

    @cached_property
    def tangent_wrenches(self) -> np.ndarray:
        """(3, k) scaled wrenches of the unit tangents."""
        return self.wrenches(self.tangents)

    @cached_property
    def load_scaled(self) -> np.ndarray:
        """b (3,): the wrench the contacts must supply, ``-(m g + f_ext, tau_ext / L) / W``."""
        return np.array(self.plain.load)

    def generators(self, mu: float | np.ndarray | None = None) -> np.ndarray:
        """Scaled wrenches (3, 2k) of the cone edges: columns 2i, 2i+1 are n_i + mu_i t_i, n_i - mu_i t_i."""
        if mu is None or mu is self.mu:
            return self.own_generators
        mu = np.asarray(mu, dtype=float)
        out = np.empty((3, 2 * self.k))
        out[:, 0::2] = self.normal_wrenches + mu * self.tangent_wrenches
        out[:, 1::2] = self.normal_wrenches - mu * self.tangent_wrenches
        return out

    @cached_property
    def own_generators(self) -> np.ndarray:
        """:meth:`generators` at the formation's own mu (cached)."""
        return np.array(list(zip(*self.own_plain_generators)))

    @cached_property
    def own_null_basis(self) -> np.ndarray:
        """:meth:`null_basis` at the formation's own mu (cached)."""
        return null_basis(self.own_generators)

    @cached_property
    def normal_wrench_sum(self) -> np.ndarray:
        """d (3,): the scaled wrench of all unit normals together (the margin direction)."""
        return self.normal_wrenches.sum(axis=1)

    def null_basis(self, mu: float | np.ndarray | None = None) -> np.ndarray:
        """Orthonormal basis (3, 3 - rank) of the wrenches no contact force can produce."""
        if mu is None or mu is self.mu:
            return self.own_null_basis
        return null_basis(self.generators(mu))

    def with_mu(self, mu: float | np.ndarray) -> "ContactFormation":
        """The same formation with other friction coefficient(s)."""
        return ContactFormation(self.points, self.normals, mu, self.center_of_mass, self.mass,
                                self.inertia, self.gravity, self.external_wrench, self.length_scale)


_NO_NULL = np.zeros((3, 0))
_NO_NULL.flags.writeable = False


def _clearly_full_rank(a: float, b: float, c: float, d: float, e: float, f: float) -> bool:
    """Is the symmetric 3x3 Gram matrix [[a, b, c], [b, d, e], [c, e, f]] clearly non-singular?"""
    determinant = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d)
    return determinant > 1e3 * RANK_TOLERANCE * (a + d + f) ** 3


def null_basis(generators: np.ndarray) -> np.ndarray:
    """Orthonormal basis (3, 3 - r) of the complement of the span of ``generators`` (3, m).

    The rank r counts eigenvalues of ``G G^T`` above ``RANK_TOLERANCE`` times the largest.

    >>> null_basis(np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])).round(12).tolist()
    [[0.0], [0.0], [1.0]]
    """
    gram = generators @ generators.T
    (a, b, c), (_, d, e), (_, _, f) = gram.tolist()
    if _clearly_full_rank(a, b, c, d, e, f):   # no eigh
        return np.zeros((3, 0))
    values, vectors = np.linalg.eigh(gram)
    deficient = values <= RANK_TOLERANCE * max(values[-1], 1e-300)
    return vectors[:, deficient]
