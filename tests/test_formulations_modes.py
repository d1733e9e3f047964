"""Mode analysis (d): a box that must slide, one that must tip, one that sticks."""

import numpy as np
import pytest

import formulations as fm


def box(push: float, mu: float, half_width: float = 0.5, height: float = 0.5) -> fm.ContactFormation:
    """A 1 kg box on a floor (two corner contacts), pushed along +x at its centre of mass."""
    inertia = ((2 * half_width) ** 2 + (2 * height) ** 2) / 12
    return fm.ContactFormation([(-half_width, 0), (half_width, 0)], [(0, 1), (0, 1)], mu,
                               (0, height), 1.0, inertia=inertia, external_wrench=(push, 0, 0))


def test_a_gently_pushed_box_sticks():
    analysis = fm.enumerate_modes(box(push=0.2 * 9.81, mu=0.5))
    assert analysis.possible == (("stick", "stick"),) and analysis.outcome == "stick"


def test_a_low_wide_box_pushed_past_friction_must_slide():
    # push 0.4 W > mu W = 0.3 W; tipping needs push > W half_width / height = 2 W
    formation = box(push=0.4 * 9.81, mu=0.3, height=0.25)
    analysis = fm.enumerate_modes(formation)
    assert analysis.possible == (("slide-", "slide-"),) and analysis.outcome == "slide"
    r = fm.mode_consistency(formation, ("slide-", "slide-"))
    forces = r.certificate.forces
    # sliding: each force on the cone edge opposing slip (t = -x, slip along +x)
    assert np.allclose(forces[:, 0], -0.3 * forces[:, 1])
    assert forces[:, 1].sum() == pytest.approx(9.81)
    # the body accelerates at (push - mu W) / m
    assert fm.check_mode_witness(formation, ("slide-", "slide-"), 0.3, forces)


def test_a_tall_narrow_box_with_high_friction_must_tip_about_its_front_corner():
    # push 0.3 W at height 1 over half-width 0.1: the push's moment 0.3 W exceeds the weight's 0.1 W
    formation = box(push=0.3 * 9.81, mu=0.9, half_width=0.1, height=1.0)
    analysis = fm.enumerate_modes(formation)
    assert analysis.outcome == "pivot"
    assert ("separate", "stick") in analysis.possible      # the rear corner lifts, the front sticks


def test_for_every_mu_up_to_mu_max_the_pushed_box_must_move_and_never_stick():
    formation = box(push=0.4 * 9.81, mu=0.0, height=0.25)
    stick = fm.mode_consistency(formation, ("stick", "stick"), mu=(0.0, 0.35))
    assert stick.status == "infeasible"                     # no mu <= 0.35 holds it
    held = fm.mode_consistency(formation, ("stick", "stick"), mu=(0.0, 0.45))
    assert held.status == "feasible"                         # mu in (0.4, 0.45] would
    slide_all = fm.mode_consistency(formation, ("slide-", "slide-"), mu=(0.0, 0.45), quantifier="all")
    assert slide_all.status == "infeasible"                  # fails for mu > 0.4 (exact sample)


def test_interval_relaxation_never_claims_impossible_when_a_common_mu_works():
    rng = np.random.default_rng(7)
    for _ in range(6):
        push = rng.uniform(0.1, 0.8) * 9.81
        formation = box(push=push, mu=0.0, half_width=0.3, height=rng.uniform(0.2, 0.6))
        for mu in (0.1, 0.3, 0.6):
            exact = fm.enumerate_modes(formation, mu=mu).possible
            for mode in exact:
                some = fm.mode_consistency(formation, mode, mu=(0.05, 0.7))
                assert some.status != "infeasible", (mode, mu)


def test_a_forged_mode_witness_is_rejected():
    formation = box(push=0.4 * 9.81, mu=0.3, height=0.25)
    r = fm.mode_consistency(formation, ("slide-", "slide-"))
    forged = r.certificate.forces.copy()
    forged[:, 0] *= 0.5                                       # less friction than Coulomb says
    assert not fm.check_mode_witness(formation, ("slide-", "slide-"), 0.3, forged)
    assert not fm.check_mode_witness(formation, ("stick", "stick"), 0.3, r.certificate.forces)


def test_clarabel_and_cvxpy_agree_on_mode_sets():
    for formation in (box(0.2 * 9.81, 0.5), box(0.4 * 9.81, 0.3, height=0.25)):
        assert fm.enumerate_modes(formation).possible == \
            fm.enumerate_modes(formation, backend="cvxpy").possible


def test_enumeration_shares_its_formation_context_without_changing_an_answer():
    # enumerate_modes computes the kinematic tests and load terms once per formation (_Context);
    # every mode's status and eps must be those of a mode_consistency call of its own, and the
    # shared context must build the very LP a fresh one builds
    import itertools

    from formulations.modes import CONTACT_MODES, _Context, _mode_lp, kinematically_blocked
    rng = np.random.default_rng(3)
    wedged = fm.ContactFormation([(-0.5, 0), (0.5, 0), (0.5, 0.3)], [(0, 1), (0, 1), (-1, 0)], 0.3, (0.1, 0.4), 1.0,
                                 inertia=0.2, external_wrench=(3.0, 0, 0))    # on a floor, against a wall
    for formation in [wedged] + [box(push=rng.uniform(0.1, 0.6) * 9.81, mu=0.3, height=rng.uniform(0.2, 0.6))
                                 for _ in range(2)]:
        analysis = fm.enumerate_modes(formation, mu=(0.0, 0.3))
        env = np.zeros((formation.k, 2))
        shared = _Context(formation, env)
        for mode in itertools.product(CONTACT_MODES, repeat=formation.k):
            alone = _mode_lp(formation, mode, 0.0, 0.3, env)[0]
            with_context = _mode_lp(formation, mode, 0.0, 0.3, env, shared)[0]
            for a, b in zip((alone.objective, alone.eq_matrix, alone.eq_rhs, alone.in_matrix, alone.in_rhs),
                            (with_context.objective, with_context.eq_matrix, with_context.eq_rhs,
                             with_context.in_matrix, with_context.in_rhs)):
                assert a.shape == b.shape and a.tobytes() == b.tobytes()
            assert shared.blocked(mode) == kinematically_blocked(formation, mode)
        for mode in analysis.possible:
            assert fm.mode_consistency(formation, mode, mu=(0.0, 0.3)).status == "feasible"
        for mode in analysis.doubtful:
            assert fm.mode_consistency(formation, mode, mu=(0.0, 0.3)).status == "uncertain"


def test_a_bad_environment_acceleration_is_refused_by_the_enumeration_as_by_one_mode():
    # enumerate_modes checks env_acceleration once (formulations.modes._checked_env), with the
    # error mode_consistency gives; a valid one gives every mode the answer of a call of its own
    formation = box(push=0.3 * 9.81, mu=0.3)
    for bad in (np.zeros((3, 2)), np.full((2, 2), np.nan)):
        for call in (lambda: fm.enumerate_modes(formation, env_acceleration=bad),
                     lambda: fm.mode_consistency(formation, "ss", env_acceleration=bad)):
            with pytest.raises(fm.FormulationError, match=r"env_acceleration must be a finite \(2, 2\) array"):
                call()
    env = np.array([[1.5, -0.5], [1.5, -0.5]])          # the floor accelerates under the box
    analysis = fm.enumerate_modes(formation, mu=(0.0, 0.3), env_acceleration=env)
    assert analysis.possible
    for mode in analysis.possible:
        assert fm.mode_consistency(formation, mode, mu=(0.0, 0.3), env_acceleration=env).status == "feasible"
