"""``cgavs synth`` pipelines: rig, calibration board views and symmetric-object scenes, to files.

Scenes folder layout::

    OUT_DIR/left/0000.png ...      (or .jpg with fmt="jpg")
    OUT_DIR/right/0000.png ...
    OUT_DIR/truth.json             list, one object per frame (see cgavs.synth.scene)
    OUT_DIR/rig.yaml               the rig the frames were rendered with
    OUT_DIR/scenes.mcap            with mcap=True: left raw Image, right JPEG CompressedImage

Frame ``i`` uses the random stream ``default_rng([seed, i])`` only, so a frame does not
depend on the count and the same seed gives the same bytes (``motion="smooth"``: the sequence's
scene and path have streams of their own, frame ``i`` draws only its sensor noise and stamps).
In the MCAP log frame ``i`` has left stamp ``t0 + i / fps`` and right stamp a few milliseconds
later (1-6 ms, seeded; when 6 ms is more than :data:`RIGHT_OFFSET_MAX_FRACTION` of the frame
period, the same draw scaled down to at most that fraction, so a right message is always far
nearer to its own left message than to the next one); the right image of one frame (the
middle one) is left out (``mcap_dropped`` in its truth).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable

import cv2
import numpy as np

from cgavs.errors import GeometryError, InputError
from cgavs.io.atomic import atomic_dir
from cgavs.io.calibration import StereoCalibration, read_calibration, write_calibration
from cgavs.synth.motion import random_path, scene_at
from cgavs.synth.render import NoiseBank
from cgavs.synth.rig import random_rig
from cgavs.synth.scene import HUES, random_scene, render_scene, rig_cameras, scene_truth, view_visibility

MCAP_T0_NS = 1_700_000_000_000_000_000
LEFT_TOPIC = "/stereo/left/image_raw"
RIGHT_TOPIC = "/stereo/right/image_raw/compressed"
#: the right message's delay after the left one is at most this fraction of the frame period
#: ``1 / fps`` (the 1-6 ms draw, scaled by ``cap / 6 ms`` when the cap is below 6 ms): readers
#: pair within half a period (``estimate``'s default tolerance), and a fixed 1-6 ms crossed
#: frames at 100 fps. Up to 16.7 fps the cap is at least 6 ms, so the logs are the same bytes
#: as before it.
RIGHT_OFFSET_MAX_FRACTION = 0.1
#: ``motion`` values of :func:`synth_scenes`
MOTIONS = ("none", "smooth")
#: the largest image side (px) the renderers take: views are rendered in row blocks (about 5
#: bytes a pixel for a view's image and masks, plus a block), but a side of 16384 px is already
#: minutes a frame; a rig of 1,000,000 x 1,000,000 px was 'unexpected MemoryError'
MAX_IMAGE_SIDE = 16384


def _rig(rig: str | os.PathLike[str] | StereoCalibration) -> StereoCalibration:
    """The rig (read from its YAML unless given), refused when its images are larger than
    :data:`MAX_IMAGE_SIDE` on a side (an ``InputError`` naming the file)."""
    calib = rig if isinstance(rig, StereoCalibration) else read_calibration(rig)
    w, h = calib.image_size
    if max(w, h) > MAX_IMAGE_SIDE:
        raise InputError(None if isinstance(rig, StereoCalibration) else rig,
                         f"image_size: {w}x{h} px is larger than synth renders "
                         f"(at most {MAX_IMAGE_SIDE} px a side)")
    return calib
#: random streams of a smooth sequence's scene and path (frame streams are ``[seed, i]``)
SEQUENCE_STREAM, PATH_STREAM = 0x5E0, 0x5E1


def synth_rig(output: str | os.PathLike[str], *, seed: int = 0, width: int = 640,
              height: int = 480) -> StereoCalibration:
    """Write a random plausible rig (calibration YAML) to ``output`` (``-``: stdout); returns it."""
    calib = random_rig(seed, width, height)
    write_calibration(output, calib)
    return calib


def encode_image(image: np.ndarray, fmt: str) -> bytes:
    """PNG (compression 3) or JPEG (quality 92) bytes of a BGR image."""
    if fmt == "png":
        ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    elif fmt in ("jpg", "jpeg"):
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 92])
    else:
        raise ValueError(f"unknown image format {fmt!r}")
    if not ok:
        raise ValueError(f"could not encode the image as {fmt}")
    return buf.tobytes()


def _placed(rig: str | os.PathLike[str] | StereoCalibration, what: str, draw: Callable):
    """``draw()`` (a random scene or board pose); a :class:`GeometryError` (nothing could be
    placed in view of both cameras: the rig's fault) becomes an :class:`InputError` naming
    the rig file and ``what`` was being drawn."""
    try:
        return draw()
    except GeometryError as exc:
        raise InputError(None if isinstance(rig, StereoCalibration) else rig, f"{what}: {exc}") from None


def synth_scenes(out_dir: str | os.PathLike[str], rig: str | os.PathLike[str] | StereoCalibration,
                 *, count: int = 20, seed: int = 0, mcap: bool = False, fmt: str = "png",
                 fps: float = 10.0, occlusion_prob: float = 0.3, colour: str | None = "red",
                 motion: str = "none", progress: Callable | None = None) -> list[dict]:
    """Render ``count`` stereo frames into ``out_dir`` (atomically); returns the truth list.

    ``colour`` is the object colour of every frame (a name of
    :data:`cgavs.synth.scene.HUES`), ``None`` for a random colour per frame (with
    ``motion="smooth"``: per sequence). ``motion``: ``"none"``, an independent random scene
    per frame; ``"smooth"``, one scene whose object moves smoothly
    (:mod:`cgavs.synth.motion`; the scene from ``default_rng([seed, SEQUENCE_STREAM])``, the
    path from ``default_rng([seed, PATH_STREAM])``), a sequence for tracking.
    """
    calib = _rig(rig)
    if count < 1:
        raise InputError(None, f"--count must be at least 1, got {count}")
    if motion not in MOTIONS:
        raise InputError(None, f"unknown motion {motion!r} (expected one of {', '.join(MOTIONS)})")
    if colour is not None and colour not in HUES:
        raise InputError(None, f"unknown colour {colour!r} (expected one of {', '.join(HUES)} or random)")
    cams = rig_cameras(calib)
    noise = NoiseBank(calib.image_size, seed)
    ext = "jpg" if fmt in ("jpg", "jpeg") else "png"
    dropped = count // 2 if (mcap and count >= 3) else None
    # the right message's largest delay (ns; int() floors: never above the fraction, and
    # --fps <= 1e6 keeps it >= 100 ns, so a scaled delay is >= 16 ns)
    max_delay_ns = max(6, int(RIGHT_OFFSET_MAX_FRACTION * 1e9 / fps))
    truth: list[dict] = []
    frames = range(count) if progress is None else progress(range(count))
    # an earlier run with --mcap left scenes.mcap: a rerun without it replaces the folder too
    with atomic_dir(out_dir, replaces=("scenes.mcap",)) as tmp, contextlib.ExitStack() as stack:
        (tmp / "left").mkdir()
        (tmp / "right").mkdir()
        if mcap:
            from cgavs.io.mcap_write import open_image_mcap

            writer = stack.enter_context(open_image_mcap(tmp / "scenes.mcap"))
            writer.add_metadata("cgavs.synth", {"seed": str(seed), "count": str(count),
                                                "left_topic": LEFT_TOPIC, "right_topic": RIGHT_TOPIC})
        base = path = None
        if motion == "smooth":
            base = _placed(rig, "the sequence", lambda: random_scene(
                calib, cams, np.random.default_rng([int(seed), SEQUENCE_STREAM]), occlusion_prob,
                colour=colour))
            path = random_path(np.random.default_rng([int(seed), PATH_STREAM]))
        for i in frames:
            rng = np.random.default_rng([int(seed), int(i)])
            if base is None:
                scene = _placed(rig, f"frame {i}", lambda rng=rng: random_scene(
                    calib, cams, rng, occlusion_prob, colour=colour))
            else:
                scene = scene_at(base, path, i / fps, cams, noise_seed=int(rng.integers(2**31 - 2)))
            left, right = render_scene(scene, cams, noise)
            name = f"{i:04d}.{ext}"
            (tmp / "left" / name).write_bytes(encode_image(left.image, ext))
            (tmp / "right" / name).write_bytes(encode_image(right.image, ext))
            rec = {"frame": i, "stamp": i / fps, "left_image": f"left/{name}",
                   "right_image": f"right/{name}"}
            rec.update(scene_truth(scene, cams))
            rec["left_visible"] = view_visibility(left)
            rec["right_visible"] = view_visibility(right)
            if mcap:
                t_left = MCAP_T0_NS + int(round(i * 1e9 / fps))
                delay = int(rng.integers(1_000_000, 6_000_000))  # drawn at any fps: same streams
                if max_delay_ns < 6_000_000:  # a short period: the draw scaled to [cap / 6, cap)
                    delay = delay * max_delay_ns // 6_000_000
                t_right = t_left + delay
                writer.write_raw(LEFT_TOPIC, t_left, left.image, "left_camera")
                if i != dropped:
                    writer.write_compressed(RIGHT_TOPIC, t_right, right.image, "right_camera")
                rec["mcap_left_stamp"] = t_left / 1e9
                rec["mcap_right_stamp"] = t_right / 1e9
                rec["mcap_dropped"] = i == dropped
            truth.append(rec)
        stack.close()
        (tmp / "truth.json").write_text(json.dumps(truth, indent=1) + "\n", encoding="utf-8")
        write_calibration(tmp / "rig.yaml", calib)
    return truth


def synth_calibration(out_dir: str | os.PathLike[str],
                      rig: str | os.PathLike[str] | StereoCalibration, *, board: str = "chessboard",
                      views: int = 15, seed: int = 0, cols: int = 9, rows: int = 6,
                      square: float = 0.025, fmt: str = "png", partial_fraction: float = 0.2,
                      supersample: int = 3, progress: Callable | None = None) -> dict:
    """Render ``views`` stereo board views into ``out_dir`` with ``truth.yaml`` (atomically).

    ``truth.yaml``: ``rig`` (the calibration mapping), ``board`` (type, cols, rows, square,
    ChArUco marker/dictionary), ``object_points`` (inner corners in the board frame, see
    :mod:`cgavs.synth.board`), and ``views``: per view the image names, the board pose
    ``R``, ``t`` (``X_left = R X_board + t``), ``partial`` and the truth corners in
    distorted pixels for each camera (``null`` for corners outside the image).
    """
    import yaml

    from cgavs.io.atomic import atomic_write_text
    from cgavs.io.calibration import calibration_to_dict
    from cgavs.synth.board import (
        BoardSpec,
        board_texture,
        object_points,
        project_corners,
        random_board_pose,
        render_board_view,
    )
    from cgavs.synth.render import Effects, Lighting

    calib = _rig(rig)
    if board not in ("chessboard", "charuco"):
        raise InputError(None, f"unknown board {board!r} (expected chessboard or charuco)")
    if views < 1:
        raise InputError(None, f"--views must be at least 1, got {views}")
    spec = BoardSpec(kind=board, cols=cols, rows=rows, square=square,
                     marker=round(0.72 * square, 6))
    tex = board_texture(spec)
    cams = rig_cameras(calib, ss=supersample)
    noise = NoiseBank(calib.image_size, seed + 1)
    ext = "jpg" if fmt in ("jpg", "jpeg") else "png"
    w, h = calib.image_size
    n_partial = int(round(partial_fraction * views))
    partial_views = set(np.random.default_rng([int(seed), 0xCA1]).choice(views, n_partial, replace=False)
                        .tolist()) if n_partial else set()
    records = []
    items = range(views) if progress is None else progress(range(views))
    with atomic_dir(out_dir) as tmp:
        (tmp / "left").mkdir()
        (tmp / "right").mkdir()
        for i in items:
            rng = np.random.default_rng([int(seed), int(i), 0xB0A])
            partial = i in partial_views
            R, t = _placed(rig, f"view {i}", lambda rng=rng, partial=partial: random_board_pose(
                rng, cams, spec, partial=partial))
            ldir = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.8, -0.1), -1.0])
            light = Lighting(ldir / np.linalg.norm(ldir), rng.uniform(0.45, 0.6), rng.uniform(0.35, 0.5),
                             (rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4)), rng.uniform(0.0, 0.3))
            rec: dict = {"index": i, "partial": partial, "R": R.tolist(), "t": t.tolist()}
            name = f"{i:04d}.{ext}"
            for side, cam in zip(("left", "right"), cams, strict=True):
                fx = Effects(rng.uniform(0.4, 0.9), rng.uniform(1.0, 2.5), int(rng.integers(2**31 - 1)))
                img = render_board_view(cam, spec, tex, R, t, light, fx,
                                        wall=float(rng.uniform(0.3, 0.5)), noise=noise)
                (tmp / side / name).write_bytes(encode_image(img, ext))
                px = project_corners(cam, spec, R, t)
                inside = (px[:, 0] >= 0) & (px[:, 0] <= w - 1) & (px[:, 1] >= 0) & (px[:, 1] <= h - 1)
                rec[f"{side}_image"] = f"{side}/{name}"
                rec[f"{side}_corners"] = [p.tolist() if ok else None
                                          for p, ok in zip(px, inside, strict=True)]
                rec[f"{side}_visible"] = int(inside.sum())
            records.append(rec)
        truth = {"rig": calibration_to_dict(calib), "board": spec.to_dict(),
                 "object_points": object_points(spec).tolist(), "views": records}
        atomic_write_text(tmp / "truth.yaml", yaml.safe_dump(truth, sort_keys=False,
                                                            default_flow_style=None, width=120))
        write_calibration(tmp / "rig.yaml", calib)
    return truth
