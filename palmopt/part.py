"""The part: a planar polygon with a centre of mass, a mass and an upper bound on friction.

A part is given in its own frame. Its outline may run either way round and may be non-convex;
contact with the palms uses the convex hull, and every label uses the outline's own vertex
indices (``Part.vertices[i]`` is vertex ``i`` of the file). Construction validates everything and
raises :class:`~palmopt.errors.PartError` naming the problem and the offending value.

>>> part = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.04], [0.02, 0.06], [0, 0.04]], name="house")
>>> part.hull.tolist(), round(part.mass, 3)
([0, 1, 2, 3, 4], 0.1)
>>> Part.from_vertices([[0, 0], [1, 0]])
Traceback (most recent call last):
    ...
palmopt.errors.PartError: a part needs at least 3 distinct vertices, got 2
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import shapely
import shapely.validation
from numpy.typing import ArrayLike, NDArray

from .errors import PartError
from .geometry import (
    FloatArray,
    centroid,
    convex_hull_indices,
    point_in_convex_polygon,
    polar_moment_about_centroid,
    signed_area,
)

#: Limits on what counts as a sensible part (SI units).
MAX_VERTICES = 1000
MAX_COORDINATE_M = 10.0
MIN_DIAMETER_M = 1e-3
MIN_AREA_M2 = 1e-7
MIN_AREA_FRACTION = 1e-4  # of the squared diameter: slivers below this are rejected
MAX_MASS_KG = 1000.0
MAX_MU = 10.0
DEFAULT_MASS_KG = 0.1
DEFAULT_MU_MAX = 0.3


def _finite_float(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PartError(f"{what} must be a number, got {value!r}")
    x = float(value)
    if not np.isfinite(x):
        raise PartError(f"{what} must be finite, got {value!r}")
    return x


def _point_array(value: object, what: str) -> FloatArray:
    """A list of [x, y] pairs as an (n, 2) float array, with a precise error otherwise."""
    if isinstance(value, np.ndarray):
        rows: Sequence[object] = list(value)
    elif isinstance(value, (list, tuple)):
        rows = value
    else:
        raise PartError(f"{what} must be a list of [x, y] pairs, got {type(value).__name__}")
    out = np.empty((len(rows), 2))
    for i, row in enumerate(rows):
        if isinstance(row, np.ndarray):
            row = row.tolist()
        if not isinstance(row, (list, tuple)) or len(row) != 2:
            raise PartError(f"{what}[{i}] must be an [x, y] pair, got {row!r}")
        out[i, 0] = _finite_float(row[0], f"{what}[{i}][0]")
        out[i, 1] = _finite_float(row[1], f"{what}[{i}][1]")
    return out


def _check_outline(v: FloatArray) -> None:
    n = len(v)
    if n > MAX_VERTICES:
        raise PartError(f"a part may have at most {MAX_VERTICES} vertices, got {n}")
    distinct = np.unique(v, axis=0) if n else v
    if len(distinct) < 3:
        raise PartError(f"a part needs at least 3 distinct vertices, got {len(distinct)}")
    for i in range(n):
        for j in range(i + 1, n):
            if np.array_equal(v[i], v[j]):
                raise PartError(f"vertex {j} {v[j].tolist()} repeats vertex {i}; give each vertex once")
    big = np.abs(v).max()
    if big > MAX_COORDINATE_M:
        raise PartError(f"vertex coordinates must be within +-{MAX_COORDINATE_M} m, got {big:g} m")
    diameter = float(np.max(np.linalg.norm(v[:, None, :] - v[None, :, :], axis=-1)))
    if diameter < MIN_DIAMETER_M:
        raise PartError(f"the part's diameter must be at least {MIN_DIAMETER_M} m, got {diameter:.3g} m")
    limit = max(MIN_AREA_M2, MIN_AREA_FRACTION * diameter**2)
    limit_text = f"the limit is {limit:.3g} m^2, the larger of {MIN_AREA_M2} m^2 and {MIN_AREA_FRACTION} x diameter^2"
    hull_area = abs(signed_area(v[convex_hull_indices(v)])) if len(convex_hull_indices(v)) >= 3 else 0.0
    if hull_area < limit:  # all but collinear: judged before simplicity, which it would also fail
        raise PartError(f"the part's area is zero or tiny: {hull_area:.3g} m^2 ({limit_text})")
    ring = shapely.LinearRing(v)
    if not ring.is_simple:
        where = shapely.validation.explain_validity(shapely.Polygon(v))
        raise PartError(f"the outline intersects itself ({where})")
    area = abs(signed_area(v))
    if area < limit:
        raise PartError(f"the part's area is zero or tiny: {area:.3g} m^2 ({limit_text})")


@dataclass(frozen=True, eq=False)
class Part:
    """A planar polygonal part in its own frame (metres, kilograms).

    Use :meth:`from_vertices` to build one; the constructor expects validated arrays.

    Attributes
    ----------
    vertices : (n, 2) array
        The outline exactly as given (either orientation); indices are the file's.
    center_of_mass : (2,) array
        Strictly inside the convex hull.
    mass : float
        kg, positive. It scales forces, not outcomes.
    mu_max : float
        Upper bound on the unknown Coulomb friction coefficient between part and palms.
    inertia : float
        Moment of inertia about the centre of mass, kg m^2.
    name : str
    hull : (h,) int array
        Indices of the strict convex hull's corners, counter-clockwise.
    """

    vertices: FloatArray
    center_of_mass: FloatArray
    mass: float
    mu_max: float
    inertia: float
    name: str = "part"
    hull: NDArray[np.int64] = field(default=None, repr=False)  # type: ignore[assignment]

    @classmethod
    def from_vertices(
        cls,
        vertices: ArrayLike,
        center_of_mass: ArrayLike | None = None,
        mass: float = DEFAULT_MASS_KG,
        mu_max: float = DEFAULT_MU_MAX,
        inertia: float | None = None,
        name: str = "part",
    ) -> "Part":
        """Validate and build a part.

        Parameters
        ----------
        vertices
            Outline as [x, y] pairs in metres, either orientation, convex or not.
        center_of_mass
            Default: the area centroid.
        mass
            kg, default 0.1.
        mu_max
            Upper bound on friction, default 0.3.
        inertia
            kg m^2 about the centre of mass. Default: the uniform-density polygon's moment about
            its centroid plus ``mass * d**2`` for a centre of mass at distance d from the centroid.
        name
            A short name used in reports.

        Examples
        --------
        >>> p = Part.from_vertices([[0, 0], [0, 0.02], [0.02, 0.02], [0.02, 0]])  # clockwise is fine
        >>> p.center_of_mass.tolist(), p.hull.tolist()
        ([0.01, 0.01], [0, 3, 2, 1])
        """
        v = _point_array(vertices, "vertices")
        _check_outline(v)
        if not isinstance(name, str) or not name.strip():
            raise PartError(f"name must be a non-empty string, got {name!r}")
        hull = convex_hull_indices(v)
        area_centroid = centroid(v)
        if center_of_mass is None:
            com = area_centroid
        else:
            com = _point_array([center_of_mass], "center_of_mass")[0]
        diameter = float(np.max(np.linalg.norm(v[:, None, :] - v[None, :, :], axis=-1)))
        inside = point_in_convex_polygon(com, v[hull])
        if inside <= 1e-9 * diameter:
            raise PartError(
                f"center_of_mass {com.tolist()} must lie strictly inside the convex hull of the vertices"
            )
        m = _finite_float(mass, "mass")
        if not 0.0 < m <= MAX_MASS_KG:
            raise PartError(f"mass must be in (0, {MAX_MASS_KG}] kg, got {mass!r}")
        mu = _finite_float(mu_max, "mu_max")
        if not 0.0 <= mu <= MAX_MU:
            raise PartError(f"mu_max must be in [0, {MAX_MU}], got {mu_max!r}")
        if inertia is None:
            area = abs(signed_area(v))
            inertia_value = m / area * polar_moment_about_centroid(v) + m * float(
                np.sum((com - area_centroid) ** 2)
            )
        else:
            inertia_value = _finite_float(inertia, "inertia")
            if inertia_value <= 0.0:
                raise PartError(f"inertia must be positive (kg m^2 about the centre of mass), got {inertia!r}")
        v.setflags(write=False)
        com.setflags(write=False)
        hull.setflags(write=False)
        return cls(v, com, m, mu, inertia_value, name.strip(), hull)

    # Derived geometry -------------------------------------------------------------------------
    @property
    def hull_points(self) -> FloatArray:
        """The convex hull's corners (part frame), counter-clockwise."""
        return self.vertices[self.hull]

    @property
    def is_convex(self) -> bool:
        """Whether every outline vertex is a corner of the convex hull."""
        return len(self.hull) == len(self.vertices)

    @property
    def area(self) -> float:
        """Area of the outline, m^2."""
        return abs(signed_area(self.vertices))

    @functools.cached_property
    def diameter(self) -> float:
        """Largest distance between two vertices, m."""
        v = self.vertices
        return float(np.max(np.linalg.norm(v[:, None, :] - v[None, :, :], axis=-1)))

    def hull_edges(self) -> list[tuple[int, int]]:
        """Hull edges as (i, j) vertex-index pairs, counter-clockwise (i -> j).

        >>> Part.from_vertices([[0, 0], [1, 0], [0, 1]]).hull_edges()
        [(0, 1), (1, 2), (2, 0)]
        """
        h = self.hull.tolist()
        return [(h[k], h[(k + 1) % len(h)]) for k in range(len(h))]

    def mirrored(self) -> "Part":
        """The part reflected through its frame's y axis, keeping every vertex index.

        >>> Part.from_vertices([[0, 0], [1, 0], [0, 1]]).mirrored().vertices.tolist()
        [[-0.0, 0.0], [-1.0, 0.0], [-0.0, 1.0]]
        """
        flip = np.array([-1.0, 1.0])
        return Part.from_vertices(
            self.vertices * flip,
            self.center_of_mass * flip,
            self.mass,
            self.mu_max,
            self.inertia,
            f"{self.name} (mirrored)",
        )

    def with_mu_max(self, mu_max: float) -> "Part":
        """The same part with another friction bound."""
        return Part.from_vertices(
            self.vertices, self.center_of_mass, self.mass, mu_max, self.inertia, self.name
        )
