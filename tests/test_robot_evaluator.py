"""The one FK + pose Jacobian implementation, on every path and batch size, against truth
written here: a batched modified-DH 4x4 chain with the geometric Jacobian read off its frames
(Franka Panda), and central finite differences (random chains with prismatic joints).

Paths: ``pose_jacobian`` on one configuration (float kernel), on a batch of up to
``SMALL_BATCH`` (float kernel row by row) and above (numpy rows), the control loop's
``PoseEvaluator`` / ``ChainEvaluator`` and ``fk_jacobian`` (adapters over the same kernel).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.control import Chain, ChainEvaluator, fk_jacobian
from cgavs.io.robot_model import load_model
from cgavs.robot import forward, pose_jacobian
from cgavs.robot.evaluator import SMALL_BATCH, PoseEvaluator

ROOT = Path(__file__).resolve().parents[1]
BATCHES = [1, 5, SMALL_BATCH, SMALL_BATCH + 1, 10_000]

# Franka's published modified-DH table (a_{i-1}, d_i, alpha_{i-1}) and flange offset.
PANDA_MDH = [(0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2),
             (0.0825, 0.0, np.pi / 2), (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2),
             (0.088, 0.0, np.pi / 2)]
FLANGE_D = 0.107


def _craig(a: float, d: float, alpha: float, theta: np.ndarray) -> np.ndarray:
    """Batched Craig link ``Rx(alpha) Tx(a) Rz(theta) Tz(d)`` (N, 4, 4)."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    ct, st = np.cos(theta), np.sin(theta)
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 3] = ct, -st, a
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st * ca, ct * ca, -sa, -d * sa
    T[..., 2, 0], T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = st * sa, ct * sa, ca, d * ca
    T[..., 3, 3] = 1.0
    return T


def panda_dh_truth(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``p``, ``d`` (flange z axis) and the pose Jacobian of the DH chain, q (N, 7): joint
    ``i`` turns about the z axis ``z_i`` of frame ``i`` through its origin ``o_i``, so
    ``dp/dq_i = z_i x (p - o_i)`` and ``dd/dq_i = z_i x d``."""
    T = np.broadcast_to(np.eye(4), q.shape[:1] + (4, 4))
    z, o = [], []
    for (a, d, alpha), qi in zip(PANDA_MDH, q.T, strict=True):
        T = T @ _craig(a, d, alpha, qi)
        z.append(T[:, :3, 2])
        o.append(T[:, :3, 3])
    T = T @ _craig(0.0, FLANGE_D, 0.0, np.zeros(q.shape[0]))
    p, dd = T[:, :3, 3], T[:, :3, 2]
    Z, O = np.stack(z, 1), np.stack(o, 1)                      # (N, 7, 3)
    J = np.concatenate([np.cross(Z, p[:, None] - O), np.cross(Z, dd[:, None])], -1)
    return p, dd, J.transpose(0, 2, 1)


@pytest.fixture(scope="module")
def panda():
    return load_model(ROOT / "configs" / "robots" / "panda.yaml")


def _all_paths(model, q):
    """(label, p, d, J) of every entry point for q (B, n)."""
    B = q.shape[0]
    pj = pose_jacobian(model, q)
    out = [("pose_jacobian", pj.p, pj.d, pj.J)]
    out.append(("PoseEvaluator", *PoseEvaluator(model, B)(q)))
    chain = Chain.from_model(model)
    out.append(("ChainEvaluator", *ChainEvaluator(chain, B)(q)))
    out.append(("fk_jacobian", *fk_jacobian(chain, q)))
    if B == 1:
        one = pose_jacobian(model, q[0])
        out.append(("pose_jacobian (n,)", one.p[None], one.d[None], one.J[None]))
    return out


@pytest.mark.parametrize("B", BATCHES)
def test_panda_every_path_matches_dh_to_1e12(panda, B):
    q = np.random.default_rng(B).uniform(-2.5, 2.5, (B, 7))
    p, d, J = panda_dh_truth(q)
    for label, pp, dd, JJ in _all_paths(panda, q):
        assert pp.shape == (B, 3) and dd.shape == (B, 3) and JJ.shape == (B, 6, 7), label
        assert np.abs(pp - p).max() < 1e-12, label
        assert np.abs(dd - d).max() < 1e-12, label
        assert np.abs(JJ - J).max() < 1e-12, label


@pytest.mark.parametrize("B", BATCHES)
def test_prismatic_chains_match_finite_differences(B):
    rng = np.random.default_rng(100 + B)
    rev = np.ones(6, bool)
    rev[[1, 4]] = False
    chain = Chain.create(rev, rng.normal(size=(6, 3)), rng.normal(size=(6, 3)),
                         rng.normal(size=3), rng.normal(size=3))
    model = chain.model
    q = rng.normal(size=(B, 6))
    h = 1e-6
    num = np.empty((B, 6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        num[..., j] = (forward(model, q + e).x - forward(model, q - e).x) / (2 * h)
    x = forward(model, q).x
    for label, pp, dd, JJ in _all_paths(model, q):
        assert np.abs(np.concatenate([pp, dd], -1) - x).max() < 1e-12, label
        assert np.abs(JJ - num).max() < 1e-7, label
        assert np.abs(JJ[:, 3:, ~rev]).max() == 0.0, label   # a slide does not turn d


def test_evaluator_reuses_its_buffer_only_above_the_small_batch(panda):
    """Large batches return views of one buffer (copy before the next call); small ones are
    fresh arrays: documented behaviour the control loop relies on (it copies nothing)."""
    rng = np.random.default_rng(3)
    for B, shared in ((SMALL_BATCH, False), (SMALL_BATCH + 1, True)):
        ev = PoseEvaluator(panda, B)
        q1, q2 = rng.normal(size=(B, 7)), rng.normal(size=(B, 7))
        p1 = ev(q1)[0]
        first = p1.copy()
        p2 = ev(q2)[0]
        assert np.shares_memory(p1, p2) is shared
        if not shared:
            assert np.array_equal(p1, first)
        assert np.abs(p2 - panda_dh_truth(q2)[0]).max() < 1e-12
