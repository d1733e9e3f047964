"""Every bad input raises FormulationError naming it."""

import numpy as np
import pytest

import formulations as fm

GOOD = dict(points=[(-0.5, 0), (0.5, 0)], normals=[(0, 1), (0, 1)], mu=0.3, center_of_mass=(0, 0.5),
            mass=1.0, inertia=0.2)


@pytest.mark.parametrize("change,match", [
    ({"points": [(0, 0, 0)]}, r"points must have shape \(k, 2\)"),
    ({"points": np.zeros((0, 2)), "normals": np.zeros((0, 2))}, "at least one contact, got 0"),
    ({"normals": [(0, 1)]}, r"normals must have shape \(2, 2\)"),
    ({"normals": [(0, 1), (0, 2)]}, "unit vectors; normal 1 has norm 2"),
    ({"points": [(np.nan, 0), (0.5, 0)]}, "points must be finite"),
    ({"mu": -0.1}, "mu must be >= 0"),
    ({"mu": [0.1, 0.2, 0.3]}, r"mu must have shape \(2\)"),
    ({"mu": float("nan")}, "mu must be finite"),
    ({"center_of_mass": (0, 0, 1)}, r"center_of_mass must have shape \(2\)"),
    ({"mass": 0.0}, "mass must be positive, got 0.0"),
    ({"inertia": 0.0}, "inertia must be positive, got 0.0"),
    ({"gravity": (0, 0)}, "load is zero"),
    ({"mass": "heavy"}, "mass must be numeric"),
])
def test_bad_formation_input_is_named(change, match):
    with pytest.raises(fm.FormulationError, match=match):
        fm.ContactFormation(**{**GOOD, **change})


def test_bad_arguments_are_named():
    f = fm.ContactFormation(**GOOD)
    with pytest.raises(fm.FormulationError, match="backend must be"):
        fm.equilibrium(f, backend="mosek")
    with pytest.raises(fm.FormulationError, match="form must be 'lp' or 'socp', got 'qp'"):
        fm.equilibrium(f, form="qp")
    with pytest.raises(fm.FormulationError, match="HIGHS solves LPs only"):
        fm.equilibrium(f, backend="cvxpy:HIGHS", form="socp")
    with pytest.raises(fm.FormulationError, match="mu must be >= 0"):
        fm.equilibrium(f, mu=-1.0)
    with pytest.raises(fm.FormulationError, match="mode must give one of"):
        fm.mode_consistency(f, ("stick",))
    with pytest.raises(fm.FormulationError, match="quantifier must be"):
        fm.mode_consistency(f, "ss", quantifier="most")
    with pytest.raises(fm.FormulationError, match=r"mu must be >= 0 \(an interval"):
        fm.mode_consistency(f, "ss", mu=(0.5, 0.1))
    with pytest.raises(fm.FormulationError, match="inertia is required"):
        fm.mode_consistency(fm.ContactFormation(**{**GOOD, "inertia": None}), "ss")
    with pytest.raises(fm.FormulationError, match="robust_margin: no closed form"):
        fm.robust_margin(f, backend="closed_form")
    with pytest.raises(fm.FormulationError, match=r"forces must have shape \(2, 2\)"):
        fm.check_forces(f, np.zeros(3))


def test_bad_batch_input_is_named():
    points, normals = np.zeros((3, 2, 2)), np.tile([0.0, 1.0], (3, 2, 1))
    points[:, 1, 0] = 1.0
    com = np.tile([0.5, 0.5], (3, 1))
    with pytest.raises(fm.FormulationError, match=r"normals must have shape \(3, 2, 2\)"):
        fm.equilibrium_batch(points, normals[:, :1], np.ones(3), com)
    bad = normals.copy(); bad[2, 1] = (0, 3)
    with pytest.raises(fm.FormulationError, match="instance 2 normal 1 has norm 3"):
        fm.equilibrium_batch(points, bad, np.ones(3), com)
    with pytest.raises(fm.FormulationError, match="mu must be >= 0"):
        fm.equilibrium_batch(points, normals, -np.ones(3), com)
    with pytest.raises(fm.FormulationError, match="mass must be positive"):
        fm.min_friction_batch(points, normals, com, mass=0.0)
    with pytest.raises(fm.FormulationError, match="center_of_mass must be finite"):
        fm.min_friction_batch(points, normals, com * np.nan)
