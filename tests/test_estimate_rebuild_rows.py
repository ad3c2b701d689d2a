"""``rebuild_rows`` (after a re-detection, only the changed rows) against ``build_rows`` of the
whole chunk (the oracle: what ``estimate`` wrote before)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from cgavs.pipelines.estimate_analysis import SideResult
from cgavs.pipelines.estimate_rows import build_rows, rebuild_rows
from cgavs.vision.stereo import StereoParams, StereoRig

K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
R = np.eye(3)
T = np.array([-0.12, 0.0, 0.0])


def side(K, R, T, a, b, c, score=1.0):
    """SideResult of the 3D segment a-b with mass centre c in the camera ``X_c = R X + T``."""
    p = [K @ (R @ x + T) for x in (a, b, c)]
    (pa, pb, pc) = (q[:2] / q[2] for q in p)
    d = pb - pa
    n = np.array([d[1], -d[0]]) / np.hypot(*d)
    r = (pa[0] - 319.5) * n[0] + (pa[1] - 239.5) * n[1]
    theta = math.atan2(n[1], n[0])
    if theta < 0:
        theta, r = theta + math.pi, -r
    return SideResult("ok", theta, r, score, float(pc[0]), float(pc[1]))


def test_rebuild_rows_equals_build_rows_of_the_whole_chunk():
    rig = StereoRig((640, 480), K, K, R, T)
    rng = np.random.default_rng(3)
    frames, lefts, rights = [], [], []
    for i in range(7):
        c = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.5, 0.8)])
        d = np.array([rng.normal(0, 0.2), 1.0, rng.normal(0, 0.2)])
        a, b = c - 0.05 * d, c + 0.05 * d
        frames.append(SimpleNamespace(index=i, stamp=0.1 * i, error=None))
        lefts.append(side(K, np.eye(3), np.zeros(3), a, b, c))
        rights.append(side(K, R, T, a, b, c) if i != 4 else None)  # one incomplete pair
    wrong = [SideResult("ok", (s.theta + 0.7) % math.pi, s.r, s.score, s.cx, s.cy) for s in rights[:3]]
    first = [*wrong, *rights[3:]]
    rows, _ref, _idx = build_rows(frames, lefts, first, rig, StereoParams())
    assert {rows[i]["status"] for i in range(3)} == {"inconsistent_planes"}
    which = {0: 2, 2: 2}  # frames 0 and 2 re-detected in the right camera, frame 1 not
    fixed = [rights[0], wrong[1], rights[2], *rights[3:]]
    want, _ref, _idx = build_rows(frames, lefts, fixed, rig, StereoParams(), which)
    got = rebuild_rows(rows, frames, lefts, fixed, rig, StereoParams(), which)
    assert got == want
    assert got[0]["status"] == "ok" and got[0]["redetected"] == 2.0 and got[1] is rows[1]
