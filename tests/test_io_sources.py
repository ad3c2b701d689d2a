"""Folder and glob stereo sources: layouts, pairing rules, bad input, decoding."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cgavs.errors import InputError
from cgavs.io.image_pairs import find_image_pairs, natural_key, pair_key
from cgavs.io.images import ImageDecodeError, decode_image_bytes, to_bgr, to_grey
from cgavs.io.sources import StereoFrame, open_stereo_source

DATA = Path(__file__).parent / "data" / "io_sources"


def _image(seed: int, shape=(24, 32, 3)) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=shape, dtype=np.uint8)


def _write(path: Path, image: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)
    return path


def _lr_folder(root: Path, names_left, names_right, shape=(24, 32, 3)) -> dict[str, np.ndarray]:
    truth = {}
    for i, name in enumerate(names_left):
        img = _image(i, shape)
        _write(root / "left" / name, img)
        truth["L" + name] = img
    for i, name in enumerate(names_right):
        img = _image(100 + i, shape)
        _write(root / "right" / name, img)
        truth["R" + name] = img
    return truth


def test_left_right_subfolders_pair_by_name_and_decode_losslessly(tmp_path):
    names = ["img2.png", "img10.png", "img1.png"]
    truth = _lr_folder(tmp_path, names, names)
    with open_stereo_source(tmp_path) as src:
        assert len(src) == 3
        frames = list(src)
    assert [f.left_name for f in frames] == ["img1.png", "img2.png", "img10.png"]  # natural order
    for f in frames:
        assert isinstance(f, StereoFrame) and f.ok
        np.testing.assert_array_equal(f.left, truth["L" + f.left_name])
        np.testing.assert_array_equal(f.right, truth["R" + f.right_name])
        assert f.left.dtype == np.uint8 and f.left.shape == (24, 32, 3)
    assert [f.index for f in frames] == [0, 1, 2]
    assert [f.stamp for f in frames] == [0.0, 1.0, 2.0]
    stats = src.stats
    assert stats.paired == 3 and stats.unpaired_left == 0 and stats.decode_errors == 0
    assert "3 image pairs" in src.description


def test_fps_sets_stamps_and_start_end_select(tmp_path):
    names = [f"{i:03d}.png" for i in range(6)]
    _lr_folder(tmp_path, names, names)
    src = open_stereo_source(tmp_path, fps=10.0, start=0.2, end=0.5)
    frames = list(src)
    assert [f.index for f in frames] == [2, 3, 4]
    assert [f.stamp for f in frames] == pytest.approx([0.2, 0.3, 0.4])
    assert len(src) == 3 and src.stats.dropped == 6  # 3 pairs outside, both sides counted


def test_left_right_word_removed_and_missing_partner_counted(tmp_path):
    _lr_folder(tmp_path, ["left01.png", "left02.png", "left03.png"], ["right01.png", "right03.png"])
    src = open_stereo_source(tmp_path)
    pairs = [(f.left_name, f.right_name) for f in src]
    assert pairs == [("left01.png", "right01.png"), ("left03.png", "right03.png")]
    assert src.stats.unpaired_left == 1 and src.stats.unpaired_right == 0
    assert "1 left and 0 right without partner" in src.description


def test_a_missing_image_leaves_a_gap_in_the_frame_numbers_and_is_named(tmp_path):
    """Before: with left/0001.png missing, 0002 became frame 1 (stamp 0.1) and every later frame
    shifted; evaluate then scored it against the truth of 0001. Now the numbers follow the names
    (the scenes' truth and an MCAP log of them number the same way) and a warning names the
    partnerless image (the summary's unpaired counts are hidden by --quiet)."""
    names = [f"{i:04d}.png" for i in range(5)]
    _lr_folder(tmp_path, [n for n in names if n != "0001.png"], [n for n in names if n != "0003.png"])
    src = open_stereo_source(tmp_path, fps=10.0, start=0.15)
    frames = list(src)
    assert [(f.index, f.left_name) for f in frames] == [(2, "0002.png"), (4, "0004.png")]
    assert [f.stamp for f in frames] == pytest.approx([0.2, 0.4])
    assert src.warning == (
        f"1 left image without a right partner (e.g. {str(tmp_path / 'left' / '0003.png')!r}) and "
        f"1 right image without a left partner (e.g. {str(tmp_path / 'right' / '0001.png')!r}): not in "
        "the results; the other pairs keep the frame numbers of their names")
    complete = tmp_path / "complete"
    _lr_folder(complete, names, names)
    assert open_stereo_source(complete).warning is None


def test_different_names_same_count_pair_by_order(tmp_path):
    _lr_folder(tmp_path, ["a1.png", "a2.png"], ["b_7.png", "b_9.png"])
    listing = find_image_pairs(tmp_path)
    assert listing.matched_by == "order"
    assert [(a.name, b.name) for a, b in listing.pairs] == [("a1.png", "b_7.png"), ("a2.png", "b_9.png")]


def test_different_names_different_counts_is_an_error(tmp_path):
    _lr_folder(tmp_path, ["a1.png", "a2.png"], ["b1.png"])
    with pytest.raises(InputError, match="cannot be paired"):
        open_stereo_source(tmp_path)


def test_flat_folder_of_left_right_files(tmp_path):
    for i in (1, 2, 11):
        _write(tmp_path / f"left{i:02d}.jpg", _image(i))
        _write(tmp_path / f"right{i:02d}.jpg", _image(50 + i))
    (tmp_path / "notes.txt").write_text("not an image")
    src = open_stereo_source(tmp_path)
    assert [(f.left_name, f.right_name) for f in src] == [
        ("left01.jpg", "right01.jpg"), ("left02.jpg", "right02.jpg"), ("left11.jpg", "right11.jpg")]
    assert src.stats.skipped_files == 1


def test_globs(tmp_path):
    for i in range(3):
        _write(tmp_path / "cam0" / f"{i:04d}.png", _image(i))
        _write(tmp_path / "cam1" / f"{i:04d}.png", _image(10 + i))
    _write(tmp_path / "cam1" / "0099.jpg", _image(99))  # not matched by the *.png glob
    src = open_stereo_source(left=str(tmp_path / "cam0/*.png"), right=str(tmp_path / "cam1/*.png"))
    frames = list(src)
    assert len(frames) == 3 and all(f.ok for f in frames)
    np.testing.assert_array_equal(frames[2].right, _image(12))


def test_real_opencv_pairs_copied_into_tests():
    src = open_stereo_source(DATA)
    frames = list(src)
    assert [(f.left_name, f.right_name) for f in frames] == [
        ("left01.jpg", "right01.jpg"), ("left02.jpg", "right02.jpg")]
    for f in frames:  # OpenCV's sample pairs are 640x480 grey JPEGs
        assert f.ok and f.left.shape == (480, 640) and f.right.dtype == np.uint8
        assert to_bgr(f.left).shape == (480, 640, 3)
        ref = cv2.imread(str(DATA / f.left_name), cv2.IMREAD_GRAYSCALE)
        np.testing.assert_array_equal(f.left, ref)


@pytest.mark.parametrize(
    "setup, message",
    [
        (lambda p: None, "no such file or folder"),
        (lambda p: p.mkdir(), "empty folder"),
        (lambda p: (p.mkdir(), (p / "a.txt").write_text("x")), "no image files"),
        (lambda p: (p / "left").mkdir(parents=True) or (p / "right").mkdir(), "empty folder"),
        (lambda p: _write(p / "img01.png", _image(0)), "left/ and right/"),
    ],
)
def test_bad_folders_raise_one_line_input_error(tmp_path, setup, message):
    target = tmp_path / "in"
    setup(target)
    with pytest.raises(InputError, match=message) as info:
        open_stereo_source(target)
    assert "\n" not in str(info.value) and str(tmp_path) in str(info.value)


def test_bad_arguments(tmp_path):
    with pytest.raises(InputError, match="both --left and --right"):
        open_stereo_source(left="x/*.png")
    with pytest.raises(InputError, match="no files match"):
        open_stereo_source(left=str(tmp_path / "none/*.png"), right=str(tmp_path / "none/*.png"))
    _lr_folder(tmp_path, ["a.png"], ["a.png"])
    with pytest.raises(InputError, match="MCAP logs only"):
        open_stereo_source(tmp_path, left_topic="/left")
    with pytest.raises(InputError, match="fps must be positive"):
        open_stereo_source(tmp_path, fps=0)
    with pytest.raises(InputError, match="not a folder"):
        open_stereo_source(tmp_path / "left" / "a.png")


def test_corrupt_and_truncated_images_give_frames_with_error(tmp_path):
    names = ["0.png", "1.jpg", "2.png", "3.png"]
    _lr_folder(tmp_path, names, names)
    jpg = (tmp_path / "left" / "1.jpg").read_bytes()
    (tmp_path / "left" / "1.jpg").write_bytes(jpg[: len(jpg) // 2])  # truncated JPEG
    (tmp_path / "right" / "2.png").write_bytes(b"garbage, not a png")
    (tmp_path / "left" / "3.png").write_bytes(b"")
    (tmp_path / "right" / "3.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    frames = list(src := open_stereo_source(tmp_path))
    assert [f.error for f in frames] == [None, "corrupt_left", "corrupt_right", "corrupt_both"]
    assert frames[1].left is None and frames[1].right is not None
    assert src.stats.decode_errors == 4 and src.stats.paired == 4


def test_decoding_16bit_alpha_and_truncated_png():
    img16 = (np.arange(12, dtype=np.uint16).reshape(3, 4) * 5000)
    ok, buf = cv2.imencode(".png", img16)
    out = decode_image_bytes(buf.tobytes())
    np.testing.assert_array_equal(out, (img16 // 256).astype(np.uint8))
    assert decode_image_bytes(buf.tobytes(), keep_depth=True).dtype == np.uint16
    bgra = _image(3, (5, 6, 4))
    ok, buf = cv2.imencode(".png", bgra)
    np.testing.assert_array_equal(decode_image_bytes(buf.tobytes()), bgra[:, :, :3])
    with pytest.raises(ImageDecodeError, match="truncated PNG"):
        decode_image_bytes(buf.tobytes()[:-20])
    assert to_grey(_image(1, (4, 4, 3))).shape == (4, 4)


def test_keys_and_natural_order():
    assert pair_key(Path("left01.jpg")) == "01" == pair_key(Path("RIGHT01.png"))
    assert pair_key(Path("img_left_7.png")) == "img__7"
    assert sorted(["a10", "a2", "a1"], key=natural_key) == ["a1", "a2", "a10"]
