"""The re-detection's mass-centre rule is unit-free: a rig calibrated in mm decides as in m."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from cgavs.pipelines.redetect import MAX_MASS_OFFSET, Redetector


def _tri(depth: float, offset: float) -> SimpleNamespace:
    return SimpleNamespace(mass_raw=np.array([[0.0, 0.0, depth]]), mass_offset=np.array([offset]))


def _agrees(tri, limit=MAX_MASS_OFFSET) -> bool:
    # only the limit matters for this rule; the other fields are not used by it
    r = Redetector(search=None, calib=None, rig=None, stereo=None, to_side=None, max_mass_offset=limit)
    return r._mass_agrees(tri)


def test_same_decision_in_metres_and_millimetres():
    for depth, offset in [(0.6, 0.03), (0.6, 0.06), (0.5, 0.034), (0.8, 0.05), (0.8, 0.06)]:
        in_m = _agrees(_tri(depth, offset))
        in_mm = _agrees(_tri(depth * 1000, offset * 1000))
        assert in_m == in_mm, (depth, offset)


def test_limit_scales_with_distance():
    assert _agrees(_tri(0.6, 0.03))          # 30 mm at 0.6 m: a plausible centroid shift
    assert not _agrees(_tri(0.6, 0.06))      # 60 mm at 0.6 m: another axis
    assert _agrees(_tri(1.2, 0.06))          # the same 60 mm twice as far away
    assert _agrees(_tri(0.6, 1.0), limit=None)
