"""Vectorised numpy closed forms for equilibrium (margin) and minimum friction: oracle and batch path.

Margin by ray shooting. With cone-edge generators g_j (scaled wrenches of n_i +- mu_i t_i), the
friction cones' wrench cone C = cone{g_j}, the normal-wrench sum d = sum_i w(n_i) and the required
load wrench b, the margin LP ``max m : b - m d in C`` (see :mod:`formulations.equilibrium`) has the
optimum ``m* = min_f (y_f . b) / (y_f . d)`` over the facet normals y_f of C. Facet normals are
cross products of two generators (or of a generator and a vector normal to span C when C is flat)
that leave every generator on one side; any such supporting plane gives a valid bound, the true
facets give the minimum. When C spans fewer than 3 dimensions the part of b outside span C,
``|N^T b|_inf``, caps the margin from above by its negative (rank-deficient formations are never
robust). Everything is capped at ``MARGIN_CAP``.

Minimum friction. C(mu) grows with mu, so mu_min is where b enters C(mu): b lies on a facet plane
through two generators, ``det[b, g_a(mu), g_b(mu)] = 0``, a quadratic in mu, or on a single
generator ray; or C(mu) turns into the whole wrench space (force closure) where three cone edges
become coplanar, a cubic in mu. mu_min is the smallest non-negative candidate root c (or 0) with
closed-form margin at ``c (1 + 1e-9)`` >= -ROOT_TOLERANCE: exact to 1e-9 relative, no bisection.

>>> import numpy as np
>>> pts = np.array([[[-0.5, 0.0], [0.5, 0.0]]])            # a block on a 20 degree incline ...
>>> s, c = np.sin(np.radians(20)), np.cos(np.radians(20))
>>> nrm = np.array([[[0.0, 1.0], [0.0, 1.0]]])
>>> g = np.array([9.81 * s, -9.81 * c])                    # ... is gravity rotated by 20 degrees
>>> status, margin = equilibrium_batch(pts, nrm, np.array([0.5]), np.array([[0.0, 0.2]]), gravity=g)
>>> status.tolist()
['feasible']
>>> mu_min = min_friction_batch(pts, nrm, np.array([[0.0, 0.2]]), gravity=g)[0]
>>> bool(abs(mu_min - np.tan(np.radians(20))) < 1e-12)
True
"""

from __future__ import annotations

from functools import lru_cache
from itertools import combinations

import numpy as np

from formulations.errors import FormulationError
from formulations.formation import RANK_TOLERANCE, UNIT_NORMAL_TOLERANCE, cross2, perpendicular

MARGIN_CAP = 1.0
VALIDITY_TOLERANCE = 1e-13
ROOT_TOLERANCE = 1e-9
ROOT_OFFSET = 1e-9
DEFAULT_BAND = 1e-6
MU_LIMIT = 1e6            # friction coefficients above this count as "no mu suffices"


@lru_cache(maxsize=None)
def _combinations(count: int, size: int) -> tuple[np.ndarray, ...]:
    """The index arrays of every ``size``-subset of ``range(count)`` (read-only, computed once)."""
    arrays = tuple(np.array(list(combinations(range(count), size))).T)
    for a in arrays:
        a.flags.writeable = False
    return arrays


def _pairs(count: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = _combinations(count, 2)
    return a, b


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross products of 3-vectors along the last axis (cheaper than np.cross for small stacks)."""
    out = np.empty(np.broadcast_shapes(u.shape, v.shape))
    out[..., 0] = u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]
    out[..., 1] = u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]
    out[..., 2] = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return out


def _squares(v: np.ndarray) -> np.ndarray:
    """``(v * v).sum(axis=-1)`` of 3-vectors, to the bit (numpy adds the three squares in order),
    without a reduction over a short axis."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return x * x + y * y + z * z


def _pair_normals(pool: np.ndarray, ia: np.ndarray, ib: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(``_cross(pool[:, ia], pool[:, ib])`` (N, P, 3), C-ordered, and the rows' norms
    ``sqrt(_squares(...))``): the same numbers, computed on the components' (N, P) planes."""
    planes = np.moveaxis(pool, 2, 0)                              # (3, N, M) views
    ux, uy, uz = (c[:, ia] for c in planes)
    vx, vy, vz = (c[:, ib] for c in planes)
    ys = np.empty(ux.shape + (3,))
    x, y, z = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    ys[..., 0], ys[..., 1], ys[..., 2] = x, y, z
    return ys, np.sqrt(x * x + y * y + z * z)


def _extremes(products: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(products.min(axis=-1), products.max(axis=-1))`` (exact either way) by elementwise minima
    and maxima over the last axis' columns: a reduction over a short last axis is slower."""
    low, high = products[..., 0].copy(), products[..., 0].copy()
    for j in range(1, products.shape[-1]):
        column = products[..., j]
        np.minimum(low, column, out=low)
        np.maximum(high, column, out=high)
    return low, high


def margin_batch(generators: np.ndarray, d: np.ndarray, b: np.ndarray,
                 cap: float = MARGIN_CAP) -> tuple[np.ndarray, np.ndarray]:
    """Exact margins m* (N,) and separating wrenches y (N, 3) for N instances.

    Parameters
    ----------
    generators : (N, M, 3) cone-edge wrenches; d : (N, 3); b : (N, 3); cap : float

    Returns
    -------
    margin : (N,) the LP optimum ``max m : b - m d in C`` (capped); y : (N, 3) the unit facet normal
    (or null direction) attaining it, with ``y . g_j >= 0`` for all j.

    Examples
    --------
    >>> g = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]])       # the positive orthant
    >>> margin_batch(g, np.array([[1.0, 1, 1]]), np.array([[0.5, 2.0, 3.0]]))[0].tolist()
    [0.5]
    """
    count, size = generators.shape[0], generators.shape[1]
    gram = np.swapaxes(generators, 1, 2) @ generators
    values, vectors = np.linalg.eigh(gram)
    deficient = values <= RANK_TOLERANCE * np.maximum(values[:, -1:], 1e-300)
    vectors_t = np.swapaxes(vectors, 1, 2)                        # (N, 3 eigvecs, 3)
    pool = np.concatenate([generators, vectors_t[:, :2]], axis=1)  # gens + two least eigvecs
    ia, ib = _pairs(size + 2)
    ys, norms = _pair_normals(pool, ia, ib)
    pool_norms = np.sqrt(_squares(pool))
    usable = norms > 1e-12 * pool_norms[:, ia] * pool_norms[:, ib]
    ys = ys / np.where(usable, norms, 1.0)[..., None]
    unit_generators = generators / np.sqrt(_squares(generators))[..., None]
    products = ys @ np.swapaxes(unit_generators, 1, 2)
    low, high = _extremes(products)
    sign = np.where(low >= -VALIDITY_TOLERANCE, 1.0, np.where(high <= VALIDITY_TOLERANCE, -1.0, 0.0))
    ys = ys * sign[..., None]
    yd = (ys @ d[:, :, None])[..., 0]
    yb = (ys @ b[:, :, None])[..., 0]
    use = usable & (sign != 0) & (yd > 1e-12 * np.linalg.norm(d, axis=1)[:, None])
    ratio = np.where(use, yb / np.where(use, yd, 1.0), np.inf)
    best = np.argmin(ratio, axis=1)
    rows = np.arange(count)
    ray = ratio[rows, best]
    outside = np.abs(np.einsum("nec,nc->ne", vectors_t, b)) * deficient
    worst_null = np.argmax(outside, axis=1)
    flat = np.where(deficient.any(axis=1), -outside[rows, worst_null], np.inf)
    margin = np.minimum(np.minimum(ray, flat), cap)
    null_y = vectors_t[rows, worst_null]
    null_y = null_y * -np.sign(np.einsum("nc,nc->n", null_y, b) + 1e-300)[:, None]
    y = np.where((flat < ray)[:, None], null_y, ys[rows, best])
    return margin, y


def classify(margin: np.ndarray, band: float = DEFAULT_BAND) -> np.ndarray:
    """Statuses from margins: feasible above ``band``, infeasible below ``-band``, else uncertain.

    >>> classify(np.array([0.1, -0.1, 1e-9])).tolist()
    ['feasible', 'infeasible', 'uncertain']
    """
    return np.where(margin > band, "feasible", np.where(margin < -band, "infeasible", "uncertain"))


def _batch_geometry(points, normals, com, mass, gravity, external_wrench, length_scale):
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    if points.ndim != 3 or points.shape[2] != 2 or points.shape[1] == 0:
        raise FormulationError(f"points must have shape (N, k, 2) with k >= 1, got {points.shape}")
    count, k = points.shape[:2]
    if normals.shape != points.shape:
        raise FormulationError(f"normals must have shape {points.shape}, got {normals.shape}")
    com = np.asarray(com, float)
    if com.shape != (count, 2):
        raise FormulationError(f"center_of_mass must have shape ({count}, 2), got {com.shape}")
    for name, array in (("points", points), ("normals", normals), ("center_of_mass", com)):
        if not np.all(np.isfinite(array)):
            raise FormulationError(f"{name} must be finite; instance "
                                   f"{np.argwhere(~np.isfinite(array))[0][0]} is not")
    norms = np.linalg.norm(normals, axis=2)
    if np.any(np.abs(norms - 1) > UNIT_NORMAL_TOLERANCE):
        n, i = np.argwhere(np.abs(norms - 1) > UNIT_NORMAL_TOLERANCE)[0]
        raise FormulationError(f"normals must be unit vectors; instance {n} normal {i} "
                               f"has norm {norms[n, i]:.6g}")
    mass = np.broadcast_to(np.asarray(mass, float), (count,))
    if np.any(~(mass > 0)):
        raise FormulationError(f"mass must be positive, got {mass[~(mass > 0)][0]}")
    wrench = np.broadcast_to(np.asarray(external_wrench, float), (count, 3))
    force = mass[:, None] * np.broadcast_to(np.asarray(gravity, float), (count, 2)) + wrench[:, :2]
    unit = np.linalg.norm(force, axis=1)
    if np.any(unit == 0):
        raise FormulationError("gravity and external_wrench: the load force is zero for instance "
                               f"{int(np.argmax(unit == 0))}")
    arms = points - com[:, None, :]
    scale = np.linalg.norm(arms, axis=2).max(axis=1) if length_scale is None \
        else np.broadcast_to(np.asarray(length_scale, float), (count,))
    if np.any(~(scale > 0)):
        raise FormulationError("points: contacts coincide with the centre of mass; give length_scale")
    arms = arms / scale[:, None, None]
    b = -np.concatenate([force, wrench[:, 2:] / scale[:, None]], axis=1) / unit[:, None]
    return normals / norms[..., None], arms, b


def _wrench(arms: np.ndarray, directions: np.ndarray) -> np.ndarray:
    return np.concatenate([directions, cross2(arms, directions)[..., None]], axis=-1)


def _generators(normals, arms, mu):
    tangents = perpendicular(normals)
    mu = np.asarray(mu, float)
    mu = mu[:, None] if mu.ndim == 1 else mu
    if np.any(~(mu >= 0)):
        raise FormulationError(f"mu must be >= 0 and finite, got {mu[~(mu >= 0)][0]}")
    edges = np.stack([normals + mu[..., None] * tangents, normals - mu[..., None] * tangents], axis=2)
    edges = edges.reshape(normals.shape[0], -1, 2)
    arms2 = np.repeat(arms, 2, axis=1)
    return _wrench(arms2, edges), _wrench(arms, normals).sum(axis=1)


def equilibrium_batch(points: np.ndarray, normals: np.ndarray, mu: np.ndarray, center_of_mass: np.ndarray,
                      mass: float | np.ndarray = 1.0, gravity=(0.0, -9.81),
                      external_wrench=(0.0, 0.0, 0.0), length_scale=None,
                      band: float = DEFAULT_BAND) -> tuple[np.ndarray, np.ndarray]:
    """Statuses (N,) and margins (N,) in weights for N formations with k contacts each.

    ``mu`` is (N,) or (N, k). Same margin, cap and band as the solver backends.

    Examples
    --------
    >>> pts = np.array([[[-0.5, 0.0], [0.5, 0.0]], [[-0.5, 0.0], [0.5, 0.0]]])
    >>> nrm = np.tile([0.0, 1.0], (2, 2, 1))
    >>> status, m = equilibrium_batch(pts, nrm, np.array([0.3, 0.3]), np.array([[0, 0.5], [0.9, 0.5]]))
    >>> status.tolist(), m.round(3).tolist()
    (['feasible', 'infeasible'], [0.5, -0.4])
    """
    normals, arms, b = _batch_geometry(points, normals, center_of_mass, mass, gravity,
                                       external_wrench, length_scale)
    generators, d = _generators(normals, arms, mu)
    margin, _ = margin_batch(generators, d, b)
    return classify(margin, band), margin


def candidate_mus(normals: np.ndarray, arms: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, C) candidate friction coefficients: 0, facet-quadratic roots and single-ray roots."""
    wn = _wrench(arms, normals)                      # (N, k, 3)
    wt = _wrench(arms, perpendicular(normals))
    count, k = wn.shape[:2]
    base = np.repeat(wn, 2, axis=1)
    tang = np.repeat(wt, 2, axis=1) * np.tile([1.0, -1.0], k)[None, :, None]
    ia, ib = _pairs(2 * k)

    def det(u, v):
        return np.einsum("nc,npc->np", b, _cross(u, v))

    c0 = det(base[:, ia], base[:, ib])
    c1 = det(base[:, ia], tang[:, ib]) + det(tang[:, ia], base[:, ib])
    c2 = det(tang[:, ia], tang[:, ib])
    scale = np.maximum(np.maximum(abs(c0), abs(c1)), abs(c2))
    live = scale > 1e-14
    disc = c1 ** 2 - 4 * c2 * c0
    sq = np.sqrt(np.maximum(disc, 0.0))
    quadratic = np.abs(c2) > 1e-13 * scale
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf/nan candidates are dropped below
        # numerically stable roots: q = -(c1 + sign(c1) sq) / 2, roots q / c2 and c0 / q
        q = -0.5 * (c1 + np.where(c1 >= 0, 1.0, -1.0) * sq)
        r1 = np.where(quadratic, q / c2, -c0 / c1)
        r2 = np.where(quadratic, c0 / q, np.nan)
    good = live & (disc >= -1e-14 * scale ** 2)
    roots = np.concatenate([np.where(good, r1, np.nan), np.where(good & quadratic, r2, np.nan)], 1)
    cn, ct = _cross(b[:, None, :], base), _cross(b[:, None, :], tang)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ray = -np.einsum("npc,npc->np", cn, ct) / np.einsum("npc,npc->np", ct, ct)
    candidates = np.concatenate([np.zeros((count, 1)), roots, ray, _flattening_mus(base, tang),
                                 _antipodal_mus(normals, arms)], axis=1)
    usable = np.isfinite(candidates) & (candidates >= 0) & (candidates <= MU_LIMIT)
    return np.where(usable, candidates, np.inf)


def _antipodal_mus(normals: np.ndarray, arms: np.ndarray) -> np.ndarray:
    """(N, k(k-1)) mus at which a cone edge of contact i is parallel to the segment to contact j.

    Two contacts squeeze the body (force closure) once the segment joining them enters both cones.
    """
    i, j = np.array([(a, b) for a in range(normals.shape[1]) for b in range(normals.shape[1])
                     if a != b]).T.reshape(2, -1) if normals.shape[1] > 1 else (np.zeros(0, int),) * 2
    segment = arms[:, j] - arms[:, i]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf or nan: no such mu (filtered by the caller)
        mu = np.abs(cross2(normals[:, i], segment) / cross2(perpendicular(normals[:, i]), segment))
    return mu


def _flattening_mus(base: np.ndarray, tang: np.ndarray) -> np.ndarray:
    """(N, 3T) real roots of det[g_a(mu), g_b(mu), g_c(mu)] = 0 over generator triples.

    There three cone edges become coplanar: the cone can turn into the whole wrench space (force
    closure) without b ever touching a facet, so these are candidates too.
    """
    count, size = base.shape[:2]
    if size < 3:
        return np.zeros((count, 0))
    ia, ib, ic = _combinations(size, 3)
    parts = (base[:, ia], base[:, ib], base[:, ic]), (tang[:, ia], tang[:, ib], tang[:, ic])

    def det(u, v, w):
        return np.einsum("npc,npc->np", u, _cross(v, w))

    coefficients = np.zeros((4,) + ia.shape)[:, None].repeat(count, axis=1)
    for mask in range(8):
        pick = [(mask >> j) & 1 for j in range(3)]
        coefficients[sum(pick)] += det(*(parts[p][j] for j, p in enumerate(pick)))
    c0, c1, c2, c3 = coefficients
    scale = np.abs(coefficients).max(axis=0)
    cubic = np.abs(c3) > 1e-12 * scale
    lead = np.where(cubic, c3, 1.0)
    companion = np.zeros(c0.shape + (3, 3))
    companion[..., 1, 0] = companion[..., 2, 1] = 1.0
    companion[..., 0, 2], companion[..., 1, 2], companion[..., 2, 2] = -c0 / lead, -c1 / lead, -c2 / lead
    roots = np.linalg.eigvals(companion)
    real = np.abs(roots.imag) <= 1e-6 * np.maximum(1.0, np.abs(roots.real))   # double roots
    keep = real & cubic[..., None] & (scale[..., None] > 1e-14)
    return np.where(keep, roots.real, np.nan).reshape(count, -1)


def min_friction_batch(points: np.ndarray, normals: np.ndarray, center_of_mass: np.ndarray,
                       mass: float | np.ndarray = 1.0, gravity=(0.0, -9.81),
                       external_wrench=(0.0, 0.0, 0.0), length_scale=None) -> np.ndarray:
    """Exact minimum common friction coefficient (N,) for equilibrium; ``inf`` if none suffices.

    Examples
    --------
    >>> pts = np.array([[[-0.5, 0.0], [0.5, 0.0]]])
    >>> min_friction_batch(pts, np.tile([0.0, 1.0], (1, 2, 1)), np.array([[0.0, 0.5]])).tolist()
    [0.0]
    """
    normals, arms, b = _batch_geometry(points, normals, center_of_mass, mass, gravity,
                                       external_wrench, length_scale)
    return min_friction_arrays(normals, arms, b)


def min_friction_arrays(normals: np.ndarray, arms: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`min_friction_batch` on prepared arrays: unit normals (N, k, 2), arms / L, scaled b.

    >>> min_friction_arrays(np.array([[[0.0, 1.0]]]), np.array([[[0.0, -1.0]]]),
    ...                     np.array([[0.0, 1.0, 0.0]])).tolist()
    [0.0]
    """
    return least_feasible_mus(normals, arms, b, candidate_mus(normals, arms, b))


def least_feasible_mus(normals: np.ndarray, arms: np.ndarray, b: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """:func:`min_friction_arrays` from its :func:`candidate_mus` ``candidates`` (N, C): the smallest
    candidate whose closed-form margin at ``c (1 + ROOT_OFFSET)`` is >= -ROOT_TOLERANCE, else inf.

    >>> n, a, b = np.array([[[0.0, 1.0]]]), np.array([[[0.0, -1.0]]]), np.array([[0.0, 1.0, 0.0]])
    >>> least_feasible_mus(n, a, b, candidate_mus(n, a, b)).tolist()
    [0.0]
    """
    count, many = candidates.shape
    order = np.argsort(candidates, axis=1)
    candidates = np.take_along_axis(candidates, order, axis=1)
    finite = np.isfinite(candidates)
    mus = np.where(finite, candidates * (1 + ROOT_OFFSET), 0.0).reshape(-1)
    rep = np.repeat(np.arange(count), many)
    generators, d = _generators(normals[rep], arms[rep], mus)
    margin, _ = margin_batch(generators, d, b[rep])
    feasible = (margin.reshape(count, many) >= -ROOT_TOLERANCE) & finite
    first = np.argmax(feasible, axis=1)
    return np.where(feasible.any(axis=1), candidates[np.arange(count), first], np.inf)
