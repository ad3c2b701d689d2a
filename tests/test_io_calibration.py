"""Calibration YAML: exact round trip, hand-typed minimal files, one-line validation errors."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from cgavs.errors import InputError
from cgavs.io.calibration import (
    CameraIntrinsics,
    StereoCalibration,
    read_calibration,
    write_calibration,
)


def _rig(seed: int = 0) -> StereoCalibration:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=3) * 0.05
    # Rodrigues by hand (independent of OpenCV)
    th = np.linalg.norm(a)
    k = a / th
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R = np.eye(3) + np.sin(th) * Kx + (1 - np.cos(th)) * Kx @ Kx
    K = np.array([[600 + rng.random(), 0, 320.123456789], [0, 601.5, 239.87654321], [0, 0, 1]])
    return StereoCalibration(
        image_size=(640, 480),
        left=CameraIntrinsics(K, rng.normal(size=5) * 0.1),
        right=CameraIntrinsics(K * [[1.001], [1], [1]], rng.normal(size=5) * 0.1),
        R=R, T=np.array([-0.1 + rng.random() * 1e-3, 1e-3 / 3, 2e-3 / 7]),
        extra={"rms": 0.123456789012345, "per_view": [0.1, 0.2], "board": {"cols": 9}},
    )


def test_round_trip_is_exact(tmp_path):
    rig = _rig()
    path = tmp_path / "calib.yaml"
    write_calibration(path, rig)
    back = read_calibration(path)
    assert back.image_size == rig.image_size
    for a, b in [(back.left.K, rig.left.K), (back.right.dist, rig.right.dist), (back.R, rig.R),
                 (back.T, rig.T)]:
        assert np.array_equal(a, b)
    assert back.extra == rig.extra
    # writing what was read gives the same bytes
    path2 = tmp_path / "again.yaml"
    write_calibration(path2, back)
    assert path.read_bytes() == path2.read_bytes()


def test_derived_right_centre():
    rig = _rig(1)
    c = rig.right_centre
    # the right camera centre maps to the origin of the right frame: R c + T = 0
    assert np.allclose(rig.R @ c + rig.T, 0, atol=1e-15)
    assert rig.baseline == pytest.approx(np.linalg.norm(c))


def test_hand_typed_minimal_file(tmp_path):
    path = tmp_path / "hand.yaml"
    path.write_text("image_size: [640, 480]\n"
                    "left: {K: [[500, 0, 320], [0, 500, 240], [0, 0, 1]], dist: []}\n"
                    "right: {K: [[500, 0, 320], [0, 500, 240], [0, 0, 1]], dist: [0, 0, 0, 0, 0]}\n"
                    "R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nT: [-0.1, 0, 0]\n")
    calib = read_calibration(path)
    assert calib.baseline == pytest.approx(0.1)
    assert calib.left.dist.size == 0


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.pop("T"), "T: missing required key"),
    (lambda d: d["left"].pop("K"), "left.K: missing required key"),
    (lambda d: d.__setitem__("image_size", [640]), "image_size"),
    (lambda d: d.__setitem__("R", [[1, 0], [0, 1]]), "R: expected shape"),
    (lambda d: d.__setitem__("R", [[2, 0, 0], [0, 1, 0], [0, 0, 1]]), "not a rotation"),
    (lambda d: d["right"].__setitem__("dist", [0.1, 0.2, 0.3]), "right.dist"),
    (lambda d: d["right"].__setitem__("K", "abc"), "right.K"),
    (lambda d: d["left"]["dist"].__setitem__(2, float("inf")), "left.dist[2]: not a finite number"),
    (lambda d: d["left"]["K"][0].__setitem__(0, True), "left.K: expected numbers, got true/false"),
    (lambda d: d["right"]["dist"].__setitem__(0, False), "right.dist: expected a list of numbers"),
    # before: accepted; triangulate printed numpy overflow warnings and meaningless 3D (exit 0)
    (lambda d: d["left"]["K"][0].__setitem__(0, 1e-300), "left.K: nearly singular (condition number"),
    (lambda d: d["right"]["K"][1].__setitem__(1, 1e300), "right.K: nearly singular"),
    (lambda d: d["left"]["K"][0].__setitem__(1, 1e15), "left.K: nearly singular"),
    (lambda d: d.__setitem__("T", [1e300, 0.0, 0.0]), "T: baseline component 1e+300 is larger than 1e+09"),
    # before: accepted; synth scenes then died with 'unexpected MemoryError'
    (lambda d: d.__setitem__("image_size", [10**12, 10**12]),
     "image_size: 1000000000000x1000000000000 px: a side above 100000 px is not a camera image"),
    (lambda d: d.__setitem__("image_size", [640, 100001]), "image_size: 640x100001 px: a side above 100000"),
])
def test_bad_files_are_one_line_errors(tmp_path, mutate, message):
    good = tmp_path / "good.yaml"
    write_calibration(good, _rig())
    data = yaml.safe_load(good.read_text())
    mutate(data)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as info:
        read_calibration(bad)
    assert message in str(info.value)
    assert str(bad) in str(info.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_calibration(tmp_path / "nope.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("image_size: [640, 480\nleft: {")
    with pytest.raises(InputError, match="invalid YAML"):
        read_calibration(broken)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(InputError, match="expected a YAML mapping"):
        read_calibration(listy)
