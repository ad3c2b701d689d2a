"""Control core: kinematics fast path, DLS inverse, expressions, references, disturbances.

Truths used: closed-form planar-arm kinematics, central finite differences, numpy's SVD
pseudo-inverse, the paper's eqs. (16)-(19) written literally with cgavs.cga
(cgavs.robot.cga_kinematics; the fast path is cgavs.robot's generated kernel, which
control.chain only adapts), closed-form derivatives of eq. (43).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.control import (
    Chain,
    ChainEvaluator,
    ControllerParams,
    Disturbance,
    ExpressionError,
    align_signs,
    compile_expression,
    dls_pinv,
    expression_reference,
    fk_jacobian,
    paper_reference,
    sampled_reference,
    stability_check,
    time_grid,
)

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

RNG = np.random.default_rng(7)


def random_chain(n: int, prismatic: bool) -> Chain:
    rev = np.ones(n, bool)
    if prismatic:
        rev[[1, n - 2]] = False
    return Chain.create(rev, RNG.normal(size=(n, 3)), RNG.normal(size=(n, 3)),
                        RNG.normal(size=3), RNG.normal(size=3))


def planar_2r(l1: float, l2: float) -> Chain:
    """Planar 2R arm in the xy plane, joints about +z at the origin and at (l1, 0, 0); the
    end effector at (l1 + l2, 0, 0) with its line along +x (the second link)."""
    return Chain.create([True, True], [[0, 0, 0], [l1, 0, 0]], [[0, 0, 1], [0, 0, 1]],
                        [l1 + l2, 0, 0], [1, 0, 0])


def test_planar_arm_closed_form():
    l1, l2 = 0.4, 0.3
    q = RNG.uniform(-3, 3, size=(50, 2))
    p, d, J = fk_jacobian(planar_2r(l1, l2), q)
    a, b = q[:, 0], q[:, 0] + q[:, 1]
    np.testing.assert_allclose(p[:, 0], l1 * np.cos(a) + l2 * np.cos(b), atol=1e-12)
    np.testing.assert_allclose(p[:, 1], l1 * np.sin(a) + l2 * np.sin(b), atol=1e-12)
    np.testing.assert_allclose(p[:, 2], 0, atol=1e-12)
    np.testing.assert_allclose(d, np.stack([np.cos(b), np.sin(b), 0 * b], -1), atol=1e-12)
    # closed-form Jacobian of the planar arm
    np.testing.assert_allclose(J[:, 0, 0], -p[:, 1], atol=1e-12)
    np.testing.assert_allclose(J[:, 0, 1], -l2 * np.sin(b), atol=1e-12)
    np.testing.assert_allclose(J[:, 3, 1], -np.sin(b), atol=1e-12)
    np.testing.assert_allclose(J[:, 4, 0], np.cos(b), atol=1e-12)


@pytest.mark.parametrize("prismatic", [False, True])
def test_jacobian_finite_differences(prismatic):
    chain = random_chain(7, prismatic)
    q = RNG.normal(size=(4, 7))
    _, _, J = fk_jacobian(chain, q)
    h = 1e-6
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        p1, d1, _ = fk_jacobian(chain, q + e)
        p0, d0, _ = fk_jacobian(chain, q - e)
        num = np.concatenate([p1 - p0, d1 - d0], -1) / (2 * h)
        np.testing.assert_allclose(J[..., j], num, atol=1e-6)


def test_chain_matches_the_literal_cga_equations():
    from cgavs import cga
    from cgavs.io.robot_model import load_model
    from cgavs.robot import cga_kinematics as ck

    for name in ("panda", "arm7", "ptu"):
        model = load_model(CONFIGS / "robots" / f"{name}.yaml")
        chain = Chain.from_model(model)
        q = RNG.uniform(-1, 1, size=(20, model.n))
        p, d, J = fk_jacobian(chain, q)
        M = cga.motor_multivector(ck.prefix_motors(model, q)[..., -1, :])
        np.testing.assert_allclose(p, cga.down(M * ck.ee_point(model) * ~M), atol=1e-12)
        np.testing.assert_allclose(d, cga.line_plucker(M * ck.ee_line(model) * ~M).direction,
                                   atol=1e-12)
        np.testing.assert_allclose(J, ck.pose_jacobian_cga(model, q), atol=1e-12)
        pe, de, Je = ChainEvaluator(chain, 20)(q)
        np.testing.assert_allclose(pe, p, atol=1e-14)
        np.testing.assert_allclose(de, d, atol=1e-14)
        np.testing.assert_allclose(Je, J, atol=1e-14)


def test_evaluator_batch_equals_single():
    chain = random_chain(6, True)
    q = RNG.normal(size=(5, 6))
    pb, db, Jb = ChainEvaluator(chain, 5)(q)
    for b in range(5):
        p, d, J = ChainEvaluator(chain, 1)(q[b:b + 1])
        np.testing.assert_allclose(pb[b], p[0], atol=1e-14)
        np.testing.assert_allclose(Jb[b], J[0], atol=1e-14)


def test_zero_axis_rejected():
    with pytest.raises(ValueError, match="zero-length axis"):
        Chain.create([True], [[0, 0, 0]], [[0, 0, 0]], [1, 0, 0], [1, 0, 0])


@pytest.mark.parametrize("shape", [(6, 7), (3, 7), (3, 2), (6, 2)])
def test_dls_pinv_matches_svd(shape):
    J = RNG.normal(size=(8, *shape))
    np.testing.assert_allclose(dls_pinv(J, 1e-14), np.linalg.pinv(J), atol=1e-6)
    # the damped inverse shrinks small singular values: s / (s^2 + mu^2)
    U, S, Vt = np.linalg.svd(J[0], full_matrices=False)
    mu2 = 0.3
    expect = Vt.T @ np.diag(S / (S ** 2 + mu2)) @ U.T
    np.testing.assert_allclose(dls_pinv(J[0], mu2), expect, atol=1e-12)


def test_eq35_shapes_compose_for_seven_joints():
    """u = -J+ K sign(s): n = 7 from a 6-vector s (K J+ of eq. 35 would be 6x6 @ 7x6)."""
    J = RNG.normal(size=(6, 7))
    K = np.diag(np.full(6, 7.5))
    with pytest.raises(ValueError):
        K @ np.linalg.pinv(J)
    s = RNG.normal(size=6)
    u = -dls_pinv(J, 1e-12) @ K @ np.sign(s)
    assert u.shape == (7,)
    np.testing.assert_allclose(J @ u, -7.5 * np.sign(s), atol=1e-6)


def test_stability_and_discretisation_bounds():
    ref = paper_reference(time_grid(10.0, 0.001))
    chk = stability_check(ControllerParams(epsilon=50.0), ref.xdot, np.zeros(6), 0.001)
    assert chk["satisfied"] and chk["xdot_ref_max"] == pytest.approx(0.2, abs=1e-6)
    assert chk["margin"] == pytest.approx(7.3, abs=1e-6)
    assert chk["discretisation"]["epsilon_max"] == pytest.approx(2 / (7.5 * 0.001))
    assert not chk["warnings"]
    bad = stability_check(ControllerParams(epsilon=300.0), ref.xdot, np.full(6, 3.5), 0.001)
    assert not bad["satisfied"] and not bad["discretisation"]["satisfied"]
    assert len(bad["warnings"]) == 2


def test_expressions_evaluate_and_refuse():
    t = np.linspace(0, 3, 7)
    f = compile_expression("-0.3 + 0.1*cos(2*t) + 2**-1 - abs(-t)%1 + max(t, 1)")
    np.testing.assert_allclose(f(t), -0.3 + 0.1 * np.cos(2 * t) + 0.5 - np.abs(-t) % 1
                               + np.maximum(t, 1))
    np.testing.assert_allclose(compile_expression(0.25)(t), 0.25)
    for bad, msg in [("__import__('os')", "not allowed"), ("t.real", "Attribute"),
                     ("open", "unknown name"), ("sin(t", "syntax"), ("'a'", "only numbers"),
                     ("sin(t, t)", "argument"), ("[t]", "List"), ("sin(x=t)", "keyword"),
                     ("lambda: 1", "Lambda"), ("t if t else 1", "IfExp")]:
        with pytest.raises(ExpressionError, match=msg):
            compile_expression(bad)


def test_paper_reference_rate_is_its_derivative():
    t = time_grid(3.0, 0.01)
    ref = paper_reference(t)
    num = np.gradient(ref.x, t, axis=0)
    np.testing.assert_allclose(ref.xdot[1:-1], num[1:-1], atol=2e-4)
    np.testing.assert_allclose(ref.x[0], [-0.2, 0.15, 0.25, 0, 1, 0])


def test_expression_reference_equals_paper():
    t = time_grid(2.0, 0.01)
    ref = expression_reference(t, ["-0.3 + 0.1*cos(2*t)", "0.15", 0.25], ["0", "2", "0"])
    paper = paper_reference(t)
    np.testing.assert_allclose(ref.x, paper.x, atol=1e-12)
    np.testing.assert_allclose(ref.xdot, paper.xdot, atol=1e-6)


def test_sampled_reference_interpolates_and_aligns_signs():
    stamps = np.array([0.0, 1.0, 2.0])
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 2, 0]], float)
    dirs = np.array([[0, 0, 1], [0, 0, -1], [0, 1, 1] / np.sqrt(2)])   # middle flipped
    t = np.array([-1.0, 0.5, 1.5, 3.0])
    ref = sampled_reference(t, stamps, pts, dirs)
    np.testing.assert_allclose(ref.x[:, :3], [[0, 0, 0], [0.5, 0, 0], [1, 1, 0], [1, 2, 0]])
    np.testing.assert_allclose(ref.x[1, 3:], [0, 0, 1])   # not the mean of +z and -z
    np.testing.assert_allclose(np.linalg.norm(ref.x[:, 3:], axis=1), 1)
    np.testing.assert_allclose(ref.xdot[:, :3], [[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 0]])
    a = align_signs(np.array([[1, 0, 0], [-1, 0.1, 0], [1, 0.2, 0], [1, 0.3, 0]]))
    assert np.all(a[:, 0] > 0)


def test_disturbance_kinds():
    t = time_grid(2.0, 0.001)
    assert not Disturbance().sample(t).any()
    amp = [0.1, 0.2, 0.0, 0.0, 0.0, 0.3]
    r1 = Disturbance("random", amp, seed=3).sample(t)
    r2 = Disturbance("random", amp, seed=3).sample(t[::2])
    np.testing.assert_array_equal(r1[::2], r2)           # same seed, coarser grid: same values
    assert np.all(np.abs(r1) <= np.array(amp) + 1e-15)
    assert np.abs(r1[:, 5]).max() > 0.25                 # actually uses its bound
    assert Disturbance("random", amp).bound == pytest.approx(np.linalg.norm(amp))
    s = Disturbance("sinusoidal", 0.5, frequency=2.0).sample(np.array([0.125]))
    np.testing.assert_allclose(s, 0.5)
    with pytest.raises(ValueError):
        Disturbance("wind")
