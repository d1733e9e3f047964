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


def _row_by_row_lp(formation, mode, mu_lo, mu_hi, env):
    """The mode LP built row by row, as formulations.modes built it before its per-mode layouts
    (up to 9e9fefa): the reference the vectorised build must reproduce bit for bit."""
    from formulations.certificates import FORCE_CAP
    from formulations.formation import perpendicular
    columns = []
    for i, m in enumerate(mode):
        n, t = formation.normals[i], formation.tangents[i]
        if m == "stick":
            columns += [(i, n, "fn"), (i, t, "ft")]
        elif m in ("slide+", "slide-"):
            sign = -1.0 if m == "slide+" else 1.0
            columns.append((i, n + sign * mu_lo * t, "slide"))
            if mu_hi != mu_lo:
                columns.append((i, n + sign * mu_hi * t, "slide"))
    nv = len(columns) + 1
    e = nv - 1
    dirs = np.array([c[1] for c in columns]).reshape(-1, 2)
    arms = formation.arms[[c[0] for c in columns]] if columns else np.zeros((0, 2))
    torque = arms[:, 0] * dirs[:, 1] - arms[:, 1] * dirs[:, 0]
    f = formation
    rotation = f.mass * f.length_scale ** 2 / f.inertia
    turned = perpendicular(f.arms)
    load = -f.load_scaled
    r0 = load[:2][None] + rotation * load[2] * turned - env * f.mass / f.force_unit
    along = [(f.normals[i] @ r0[i], f.tangents[i] @ r0[i]) for i in range(f.k)]
    J = np.zeros((f.k, 2, nv))
    J[:, :, :e] = dirs.T[None] + rotation * turned[:, :, None] * torque[None, None]
    owned = [[] for _ in mode]
    for col, (i, _, _) in enumerate(columns):
        owned[i].append(col)
    eq_rows, eq_rhs, in_rows, in_rhs = [], [], [], []
    for i, m in enumerate(mode):
        n, t = f.normals[i], f.tangents[i]
        Jn, Jt = n @ J[i], t @ J[i]
        r0n, r0t = along[i]
        if m == "stick":
            eq_rows += [Jn, Jt]; eq_rhs += [-r0n, -r0t]
        elif m == "separate":
            row = -Jn; row[e] += 1.0
            in_rows.append(row); in_rhs.append(r0n)
        else:
            eq_rows.append(Jn); eq_rhs.append(-r0n)
            sign = 1.0 if m == "slide+" else -1.0
            row = -sign * Jt; row[e] += 1.0
            in_rows.append(row); in_rhs.append(sign * r0t)

    def row(entries, rhs=0.0):
        r = np.zeros(nv)
        for col, value in entries:
            r[col] = value
        in_rows.append(r); in_rhs.append(rhs)

    for m, idx in zip(mode, owned):
        if m == "stick":
            fn, ft = idx
            for sign in (1.0, -1.0):
                row([(fn, -mu_hi), (ft, -sign), (e, mu_hi)])
            row([(fn, -1.0), (e, 1.0)])
            row([(fn, 1.0)], FORCE_CAP)
        elif m in ("slide+", "slide-"):
            row([(c, -1.0) for c in idx] + [(e, 1.0)])
            row([(c, 1.0) for c in idx], FORCE_CAP)
            for c in idx:
                row([(c, -1.0)])
    row([(e, 1.0)], 1.0)
    objective = np.zeros(nv); objective[e] = 1.0
    return (objective, np.array(eq_rows).reshape(-1, nv), np.array(eq_rhs, dtype=float), np.array(in_rows),
            np.array(in_rhs, dtype=float)), columns


def _random_formations(count: int, seed: int) -> list:
    """Three contacts with random points, normals, centre of mass, load and inertia."""
    rng = np.random.default_rng(seed)
    found = []
    for _ in range(count):
        angles = rng.uniform(0, 2 * np.pi, 3)
        found.append(fm.ContactFormation(rng.uniform(-1, 1, (3, 2)), np.column_stack([np.cos(angles), np.sin(angles)]),
                                         0.3, rng.uniform(-0.5, 0.5, 2), rng.uniform(0.2, 2.0),
                                         inertia=rng.uniform(0.05, 0.5), external_wrench=rng.normal(0, 3, 3)))
    return found


def test_the_mode_lps_are_the_row_by_row_lps_bit_for_bit():
    # _mode_lp gathers a layout per mode and builds each LP with a few array operations (one
    # stacked matmul for every row); the matrices, right-hand sides, objective and force columns
    # must be the very bytes (signs of zeros included) of the row-by-row build
    import itertools

    from formulations.modes import CONTACT_MODES, _Context, _mode_lp
    wedged = fm.ContactFormation([(-0.5, 0), (0.5, 0), (0.5, 0.3)], [(0, 1), (0, 1), (-1, 0)], 0.3, (0.1, 0.4), 1.0,
                                 inertia=0.2, external_wrench=(3.0, 0, 0))
    checked = 0
    for formation in [wedged, box(0.3 * 9.81, 0.3)] + _random_formations(4, 11):
        env = np.zeros((formation.k, 2))
        env[0] = (0.4, -0.2)                                   # a moving palm under the first contact
        context = _Context(formation, env)
        for mode in itertools.product(CONTACT_MODES, repeat=formation.k):
            for lo, hi in ((0.0, 0.0), (0.3, 0.3), (0.0, 0.3), (0.075, 0.15), (0.1171875, 0.1171875)):
                lp, columns = _mode_lp(formation, mode, lo, hi, env, context)
                reference, reference_columns = _row_by_row_lp(formation, mode, lo, hi, env)
                for a, b in zip((lp.objective, lp.eq_matrix, lp.eq_rhs, lp.in_matrix, lp.in_rhs), reference):
                    assert a.shape == b.shape and a.tobytes() == b.tobytes(), (mode, lo, hi)
                assert [(c[0], c[2]) for c in columns] == [(c[0], c[2]) for c in reference_columns]
                assert all(a[1].tobytes() == b[1].tobytes() for a, b in zip(columns, reference_columns))
                checked += 1
    assert checked == (5 * 4 ** 3 + 4 ** 2) * 5


def _blocked_alone(formation, mode, env) -> bool:
    """kinematically_blocked as it was computed before its per-row sharing (9e9fefa), for one mode."""
    from formulations.formation import perpendicular
    scale = 1.0 + float(np.abs(env).max()) * formation.mass / formation.force_unit
    rows, rhs, strict, strict_rhs = [], [], [], []
    for i, m in enumerate(mode):
        n, t = formation.normals[i], formation.tangents[i]
        arm = perpendicular(formation.arms[i])
        Jn, Jt = np.concatenate([n, [n @ arm]]), np.concatenate([t, [t @ arm]])
        en, et = n @ env[i], t @ env[i]
        if m == "stick":
            rows += [Jn, Jt]; rhs += [en, et]
        elif m == "separate":
            strict.append(Jn); strict_rhs.append(en)
        else:
            sign = 1.0 if m == "slide+" else -1.0
            rows.append(Jn); rhs.append(en)
            strict.append(sign * Jt); strict_rhs.append(sign * et)
    if not strict:
        return False
    if rows:
        K, k = np.array(rows), np.array(rhs)
        q0, *_ = np.linalg.lstsq(K, k, rcond=None)
        if np.abs(K @ q0 - k).max() > 1e-9 * scale:
            return True
        _, sv, vt = np.linalg.svd(K)
        free = vt[int(np.sum(sv > 1e-10 * max(sv[0], 1e-300))):].T
    else:
        q0, free = np.zeros(3), np.eye(3)
    return any((free.shape[1] == 0 or np.abs(row @ free).max() <= 1e-10) and row @ q0 - value <= 1e-9 * scale
               for row, value in zip(strict, strict_rhs))


def test_the_shared_kinematic_tests_answer_as_each_mode_alone():
    # a _Context answers blocked() from the affine set per kinds and the strict test per (kinds,
    # contact, mode): every mode as the straightforward test of its own; a flush edge (two contacts
    # on one line) makes many modes blocked
    import itertools

    from formulations.modes import CONTACT_MODES, _Context
    flush = fm.ContactFormation([(-0.5, 0), (0.5, 0), (0.2, 0.6)], [(0, 1), (0, 1), (0, -1)], 0.3, (0.0, 0.3), 1.0,
                                inertia=0.2, external_wrench=(1.0, 0, 0))
    answers = []
    for formation in [flush] + _random_formations(3, 5):
        env = np.zeros((formation.k, 2))
        context = _Context(formation, env)
        for mode in itertools.product(CONTACT_MODES, repeat=formation.k):
            answers.append(context.blocked(mode))
            assert answers[-1] == _blocked_alone(formation, mode, env), mode
    assert 0 < sum(answers) < len(answers)
