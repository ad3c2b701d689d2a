"""Joint stereo choice among the coarse candidates (cgavs.pipelines.redetect, joint step).

Truth: a known 3D symmetry axis projected into a known rig (pinhole projection of two points of
it); the detector is faked so that BOTH cameras' first lines are wrong and the true lines are
only among their costlier alternatives. The one-camera-at-a-time search cannot recover that (it
looks near the line predicted by the other, wrong, camera); the joint step must.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cgavs.io.calibration import CameraIntrinsics, StereoCalibration
from cgavs.pipelines.redetect import Redetector
from cgavs.vision.stereo import INCONSISTENT, StereoParams, StereoRig, triangulate

W, H = 640, 480
K = np.array([[600.0, 0, 320.0], [0, 600.0, 240.0], [0, 0, 1]])
R = np.eye(3)
T = np.array([-0.1, 0.0, 0.0])  # right camera 10 cm to the right of the left one
AXIS_P = np.array([0.03, -0.02, 0.65])
AXIS_D = np.array([0.15, -1.0, 0.25]) / np.linalg.norm([0.15, -1.0, 0.25])


def project(X: np.ndarray, side: str) -> np.ndarray:
    Xc = X if side == "left" else R @ X + T
    x = K @ Xc
    return x[:2] / x[2]


def true_line(side: str) -> tuple[float, float]:
    p, q = project(AXIS_P - 0.1 * AXIS_D, side), project(AXIS_P + 0.1 * AXIS_D, side)
    d = (q - p) / np.linalg.norm(q - p)
    n = np.array([-d[1], d[0]])
    theta = math.atan2(n[1], n[0])
    r = float((p - [(W - 1) / 2, (H - 1) / 2]) @ n)
    if theta < 0:
        theta, r = theta + math.pi, -r
    if theta >= math.pi:
        theta, r = theta - math.pi, -r
    return theta, r


def line_through(theta: float, c: np.ndarray) -> tuple[float, float]:
    return theta % math.pi, float((c - [(W - 1) / 2, (H - 1) / 2]) @ [math.cos(theta % math.pi),
                                                                     math.sin(theta % math.pi)])


@dataclass(frozen=True)
class Feat:
    status: str
    theta: float = math.nan
    r: float = math.nan
    score: float = math.nan
    cx: float = math.nan
    cy: float = math.nan
    cost: float = math.nan
    alternatives: tuple = ()


@dataclass(frozen=True)
class Side:
    status: str
    theta: float
    r: float
    score: float
    cx: float
    cy: float


@dataclass(frozen=True)
class Frame:
    left: np.ndarray
    right: np.ndarray


WRONG = {"left": math.radians(60), "right": math.radians(-55)}


def first(side: str) -> Feat:
    """The wrong first detection (cheapest cost), with the true line and another wrong one as
    costlier alternatives."""
    c = project(AXIS_P, side)
    t_true, r_true = true_line(side)
    wt, wr = line_through(t_true + WRONG[side], c)
    ot, orr = line_through(t_true + math.radians(90), c)
    return Feat("ok", wt, wr, 0.5, c[0], c[1], 1.0, ((wt, wr, 1.0), (ot, orr, 1.5),
                                                     (t_true + math.radians(1.0), r_true + 1.5, 2.0)))


class FakeSearch:
    """``analyse``: the wrong first detection with its alternatives; ``__call__`` (a theta
    window search): the true line if it lies in the window, else no_symmetry."""

    def __init__(self) -> None:
        self.calls = 0

    def _side(self, image: np.ndarray) -> str:
        return "left" if image[0, 0] == 0 else "right"

    def __call__(self, image, camera, theta, cx, cy, window_deg):  # noqa: ANN001
        self.calls += 1
        side = self._side(image)
        t, r = true_line(side)
        d = abs((t - theta + math.pi / 2) % math.pi - math.pi / 2)
        return Feat("ok", t, r, 0.9, cx, cy, 0.5) if math.degrees(d) <= window_deg else \
            Feat("no_symmetry", cx=cx, cy=cy)

    def analyse(self, image, camera, cx, cy):  # noqa: ANN001
        return first(self._side(image))


class NoJoint:
    """The same window search, without ``analyse`` (the one-camera search only)."""

    def __init__(self) -> None:
        self.inner = FakeSearch()

    def __call__(self, *a):  # noqa: ANN002
        return self.inner(*a)


def run(search) -> tuple[list, list, dict]:  # noqa: ANN001
    cam = CameraIntrinsics(K, np.zeros(5))
    calib = StereoCalibration((W, H), cam, cam, R, T)
    rig = StereoRig.from_calibration(calib)
    stereo = StereoParams()
    to_side = lambda f, _c: Side(f.status, f.theta, f.r, f.score, f.cx, f.cy)  # noqa: E731
    red = Redetector(search, calib, rig, stereo, to_side)
    fl, fr = to_side(first("left"), None), to_side(first("right"), None)
    ref = triangulate(rig, [[fl.theta, fl.r]], [[fr.theta, fr.r]], [[fl.cx, fl.cy]], [[fr.cx, fr.cy]],
                      min_plane_angle=stereo.min_plane_angle, max_plane_ratio=stereo.max_plane_ratio)
    assert ref.status[0] == INCONSISTENT  # the set-up: two wrong, mutually inconsistent lines
    frame = Frame(np.zeros((H, W), np.uint8), np.ones((H, W), np.uint8))
    return red.apply([frame], [fl], [fr], [{}], ref, np.array([0]))


def test_joint_step_recovers_two_wrong_lines():
    lefts, rights, which = run(FakeSearch())
    assert which == {0: 3}  # both cameras re-detected
    rig = StereoRig.from_calibration(StereoCalibration((W, H), CameraIntrinsics(K, np.zeros(5)),
                                                       CameraIntrinsics(K, np.zeros(5)), R, T))
    a, b = lefts[0], rights[0]
    tri = triangulate(rig, [[a.theta, a.r]], [[b.theta, b.r]], [[a.cx, a.cy]], [[b.cx, b.cy]])
    assert tri.status[0] == "ok"
    for side, res in (("left", a), ("right", b)):
        t, r = true_line(side)
        assert abs(res.theta - t) < 1e-9 and abs(res.r - r) < 1e-6
    axis = np.asarray(tri.axis[0])
    assert math.degrees(math.acos(min(1.0, abs(float(axis @ AXIS_D))))) < 1e-6


def test_one_camera_search_alone_cannot():
    lefts, rights, which = run(NoJoint())
    assert which == {}
    t, _ = true_line("left")
    assert abs((lefts[0].theta - t + math.pi / 2) % math.pi - math.pi / 2) > math.radians(10)
