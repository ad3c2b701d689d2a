"""``cgavs estimate``: stereo images (folders, globs, MCAP) -> per-frame 2D features -> 3D references.

Per frame: each image goes through :func:`cgavs.vision.features.analyse_image` (HSV
segmentation, edges, fast reflectional symmetry; undistorted pixels) with the previous
frame's features of the *same camera* as the prior (theta window, component nearest the
previous centre); then :func:`cgavs.vision.stereo.triangulate` gives ``x_Mref``, ``L_Mref``
and ``L_Vref`` (eqs. 21-31). One row per frame goes to the results file (see
:mod:`cgavs.io.results`) as soon as its chunk is done, so memory does not grow with the log.

Statuses: ``ok``; per side ``<reason>_left`` / ``<reason>_right`` / ``<reason>_both``
(``corrupt``, ``unreadable`` from the source, ``no_object`` and the other non-ok statuses of
the analyser), joined with ``+`` when the sides differ (``no_object_left+corrupt_right``);
``degenerate_planes`` from the geometry. A failed side keeps its 2D columns empty; the other
side's 2D columns are still written; 3D columns are empty unless the status is ``ok``.

Priors and ``jobs``: the prior chain of each camera depends only on that camera's images, so
with ``jobs >= 2`` the left and right chains run in two worker processes (one per camera,
chunks in order) while the main process decodes, triangulates and writes. The features,
and so the output bytes, are the same for any ``jobs``. More than two jobs give no more
speed (there are two chains).

Fatal problems raise :class:`cgavs.errors.InputError` (one line): an image whose size does
not match the calibration, an empty input, and whatever the source and config readers
raise. A log that ends early (:class:`cgavs.io.sources.SourceTruncated`) keeps the rows
written so far: the results file is completed and then :class:`EstimateTruncated` is
raised saying how far it got.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cgavs.errors import InputError
from cgavs.io.calibration import CameraIntrinsics, StereoCalibration, read_calibration
from cgavs.io.results import open_results
from cgavs.pipelines.rig_check import BehindCheck
from cgavs.text import counted, output_name
from cgavs.vision.image_lines import fold_line
from cgavs.vision.stereo import StereoParams, StereoRig, triangulate

#: Frames per chunk handed to the analysis (and to the workers with jobs >= 2).
CHUNK = 16

Analyser = Callable[..., Any]


@dataclass(frozen=True)
class SideResult:
    """The compact, picklable per-image result: ``status`` ('ok' or a reason) and the 2D
    features (NaN when missing); ``outline`` the mask outline (K, 2) when overlays are on;
    ``face`` a thick plate's face outline (:attr:`cgavs.vision.features.ImageFeatures.face`)."""

    status: str
    theta: float = math.nan
    r: float = math.nan
    score: float = math.nan
    cx: float = math.nan
    cy: float = math.nan
    outline: np.ndarray | None = None
    face: np.ndarray | None = None


@dataclass(frozen=True)
class EstimateSummary:
    """What a run did: rows written, statuses counted, the source's counters."""

    rows: int
    statuses: dict[str, int]
    source: str
    source_stats: dict[str, Any] = field(default_factory=dict)
    output: str = ""
    truncated: str | None = None
    #: ``cgavs: warning:`` lines for the command to print (e.g. grey images, :class:`GreyCheck`)
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> int:
        return self.statuses.get("ok", 0)

    def line(self) -> str:
        """The closing summary: ``N pairs: K ok, M failed (reason: n, ...)``."""
        failed = {k: v for k, v in sorted(self.statuses.items()) if k != "ok"}
        text = f"{counted(self.rows, 'pair')}: {self.ok} ok, {sum(failed.values())} failed"
        if failed:
            text += " (" + ", ".join(f"{k}: {v}" for k, v in failed.items()) + ")"
        st = self.source_stats
        extras = [f"{k.replace('_', ' ')} {st[k]}"
                  for k in ("unpaired_left", "unpaired_right", "dropped", "ambiguous_pairs") if st.get(k)]
        if extras:
            text += "; " + ", ".join(extras)
        return text + f" -> {output_name(self.output)}"


class EstimateTruncated(InputError):
    """The input log ended early; the rows up to that point were written."""

    def __init__(self, path: Any, message: str, summary: EstimateSummary) -> None:
        self.summary = summary
        super().__init__(path, message)


# --------------------------------------------------------------------------------------------
# per-image analysis with the prior chain of one camera


def _features_to_side(feat: Any, want_outline: bool, camera: CameraIntrinsics) -> SideResult:
    def num(name: str) -> float:
        v = getattr(feat, name, None)
        try:
            v = float(v)
        except (TypeError, ValueError):
            return math.nan
        return v if math.isfinite(v) else math.nan

    outline = _outline(feat, camera) if want_outline else None
    theta, r = num("theta"), num("r")
    if math.isfinite(theta) and math.isfinite(r):
        t, rr = fold_line(theta, r)  # ARCHITECTURE.md: theta in [0, pi)
        theta, r = float(t), float(rr)
    face = getattr(feat, "face", None)
    return SideResult(str(feat.status), theta, r, num("score"), num("cx"), num("cy"), outline,
                      None if face is None else np.asarray(face, dtype=np.float64))


def _outline(feat: Any, camera: CameraIntrinsics) -> np.ndarray | None:
    """The largest outer contour of the analyser's mask (raw pixels, if it exposes one), moved to
    undistorted pixels like the 2D columns, as (K, 2) float64."""
    mask = getattr(feat, "mask", None)
    if mask is None:
        return None
    import cv2

    m = np.ascontiguousarray(np.asarray(mask) != 0, dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    pts = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
    if camera.dist.size and np.any(camera.dist != 0):
        pts = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera.K, camera.dist, P=camera.K).reshape(-1, 2)
    return pts


class SideChain:
    """Runs the analyser over the images of one camera in order, carrying the prior."""

    def __init__(self, analyser: Analyser, camera: CameraIntrinsics, params: Any, want_outline: bool,
                 make_prior: Callable[[Any], Any]) -> None:
        self.analyser, self.camera, self.params = analyser, camera, params
        self.want_outline = want_outline
        self.make_prior = make_prior
        self.prior: Any = None

    def run(self, images: Iterable[np.ndarray | None]) -> list[SideResult | None]:
        """``None`` for a missing image (it also resets the prior)."""
        out: list[SideResult | None] = []
        for img in images:
            if img is None:
                self.prior = None
                out.append(None)
                continue
            feat = self.analyser(img, self.camera, self.params, prior=self.prior)
            self.prior = self.make_prior(feat) if str(feat.status) == "ok" else None
            out.append(_features_to_side(feat, self.want_outline, self.camera))
        return out


_WORKER_CHAIN: SideChain | None = None


def _worker_init(analyser: Analyser, camera: CameraIntrinsics, params: Any, want_outline: bool,
                 make_prior: Callable[[Any], Any]) -> None:
    global _WORKER_CHAIN
    _WORKER_CHAIN = SideChain(analyser, camera, params, want_outline, make_prior)


def _worker_run(images: list[np.ndarray | None]) -> list[SideResult | None]:
    assert _WORKER_CHAIN is not None
    return _WORKER_CHAIN.run(images)


def _pack(images: list[np.ndarray | None], free: list) -> tuple[Any, list] | None:
    """The images of one chunk side copied into one shared-memory block: ``(block, descriptors)``
    (``(offset, shape, dtype)`` or None per image), or None when shared memory is not available.
    A block of ``free`` that is large enough is reused (a fresh one costs page faults: ~1 ms of
    system time per pair). Pickling a 640x480 BGR image through the worker's pipe cost ~2.3 ms of
    CPU (both ends); the copy into shared memory ~0.1 ms, and the worker reads it in place."""
    from multiprocessing import shared_memory

    total = sum(im.nbytes for im in images if im is not None)
    block = next((b for b in free if b.size >= total), None)
    if block is not None:
        free.remove(block)
    else:
        try:
            block = shared_memory.SharedMemory(create=True, size=max(total, 1))
        except (OSError, ValueError):  # no /dev/shm (or too small): pickle the arrays instead
            return None
    descs: list = []
    offset = 0
    try:
        for im in images:
            if im is None:
                descs.append(None)
                continue
            dst = np.ndarray(im.shape, im.dtype, buffer=block.buf, offset=offset)
            dst[...] = im
            del dst
            descs.append((offset, im.shape, im.dtype.str))
            offset += im.nbytes
    except BaseException:
        _release(block)
        raise
    return block, descs


def _release(block: Any) -> None:
    block.close()
    try:
        block.unlink()
    except FileNotFoundError:  # pragma: no cover - already gone
        pass


#: A worker's attached shared-memory blocks by name (the main process reuses its blocks).
_ATTACHED: dict[str, Any] = {}


def _attached(name: str) -> Any:
    from multiprocessing import shared_memory

    block = _ATTACHED.get(name)
    if block is None:
        while len(_ATTACHED) >= 8:  # blocks the main process has let go of
            old = _ATTACHED.pop(next(iter(_ATTACHED)))
            try:
                old.close()
            except BufferError:  # an analyser kept a view (e.g. in its prior): freed with it
                pass
        block = _ATTACHED[name] = shared_memory.SharedMemory(name=name)
    return block


def _worker_run_shared(name: str, descs: list) -> list[SideResult | None]:
    """:func:`_worker_run` on images read in place from the shared-memory block ``name``."""
    assert _WORKER_CHAIN is not None
    block = _attached(name)
    images: list = []
    for d in descs:
        if d is None:
            images.append(None)
            continue
        view = np.ndarray(d[1], np.dtype(d[2]), buffer=block.buf, offset=d[0])
        view.flags.writeable = False  # the analysis reads images, never writes them
        images.append(view)
    return _WORKER_CHAIN.run(images)


class _Analysis:
    """Left/right chains, in-process (jobs 1) or one worker process per camera (jobs >= 2)."""

    def __init__(self, analyser: Analyser, calib: StereoCalibration, params: Any, jobs: int,
                 want_outline: bool, make_prior: Callable[[Any], Any]) -> None:
        self.jobs = jobs
        self.blocks: set = set()  # shared-memory blocks of chunks in flight (jobs >= 2)
        self.free: list = []  # and those free for the next chunks
        if jobs <= 1:
            self.chains = (SideChain(analyser, calib.left, params, want_outline, make_prior),
                           SideChain(analyser, calib.right, params, want_outline, make_prior))
            self.pools = None
        else:
            import multiprocessing as mp

            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
            self.pools = tuple(
                ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_worker_init,
                                    initargs=(analyser, cam, params, want_outline, make_prior))
                for cam in (calib.left, calib.right))

    def submit(self, lefts: list, rights: list) -> Callable[[], tuple[list, list]]:
        if self.pools is None:
            res = (self.chains[0].run(lefts), self.chains[1].run(rights))
            return lambda: res
        futures: list[Future] = []
        blocks: list = []
        for pool, images in zip(self.pools, (lefts, rights), strict=True):
            packed = _pack(images, self.free)
            if packed is None:
                futures.append(pool.submit(_worker_run, images))
            else:
                blocks.append(packed[0])
                self.blocks.add(packed[0])
                futures.append(pool.submit(_worker_run_shared, packed[0].name, packed[1]))

        def get() -> tuple[list, list]:
            try:
                return futures[0].result(), futures[1].result()
            finally:
                for b in blocks:  # the next chunks reuse them (the worker has finished reading)
                    self.blocks.discard(b)
                    self.free.append(b)
        return get

    def close(self) -> None:
        if self.pools is not None:
            for p in self.pools:
                p.shutdown(wait=True, cancel_futures=True)
            for b in [*self.blocks, *self.free]:  # in flight (results never collected) or free
                _release(b)
            self.blocks.clear()
            self.free.clear()


# --------------------------------------------------------------------------------------------
# rows


def _side_errors(error: str | None) -> tuple[str | None, str | None]:
    """Split a source error (``corrupt_left``, ``corrupt_both``, ``a_left+b_right``) per side."""
    left = right = None
    for part in (error or "").split("+"):
        if not part:
            continue
        reason, _, side = part.rpartition("_")
        if side == "left":
            left = reason
        elif side == "right":
            right = reason
        elif side == "both":
            left = right = reason
        else:
            left = right = part
    return left, right


def _combine(left: str | None, right: str | None) -> str:
    if left is None and right is None:
        return "ok"
    if left == right:
        return f"{left}_both"
    parts = [f"{left}_left"] if left else []
    parts += [f"{right}_right"] if right else []
    return "+".join(parts)


def _feature_values(side: str, res: SideResult | None) -> dict[str, float | None]:
    def v(x: float) -> float | None:
        return None if res is None or not math.isfinite(x) else x

    if res is None:
        return {f"{side}_{k}": None for k in ("theta", "r", "score", "cx", "cy")}
    return {f"{side}_theta": v(res.theta), f"{side}_r": v(res.r), f"{side}_score": v(res.score),
            f"{side}_cx": v(res.cx), f"{side}_cy": v(res.cy)}


def geometry_values(ref: Any, i: int) -> dict[str, float | None]:
    """The 3D and diagnostic columns of frame ``i`` of :class:`StereoReferences` (None when NaN)."""

    def f(x: Any) -> float | None:
        x = float(x)
        return x if math.isfinite(x) else None

    deg = 180.0 / math.pi
    out = {
        "mass_x": f(ref.mass[i, 0]), "mass_y": f(ref.mass[i, 1]), "mass_z": f(ref.mass[i, 2]),
        "axis_dx": f(ref.axis[i, 0]), "axis_dy": f(ref.axis[i, 1]), "axis_dz": f(ref.axis[i, 2]),
        "view_dx": f(ref.view[i, 0]), "view_dy": f(ref.view[i, 1]), "view_dz": f(ref.view[i, 2]),
        "left_reproj_theta": f(ref.left_reproj[i, 0]), "left_reproj_r": f(ref.left_reproj[i, 1]),
        "right_reproj_theta": f(ref.right_reproj[i, 0]), "right_reproj_r": f(ref.right_reproj[i, 1]),
        "left_reproj_angle_deg": f(ref.left_angle[i] * deg), "left_reproj_offset_px": f(ref.left_offset[i]),
        "right_reproj_angle_deg": f(ref.right_angle[i] * deg),
        "right_reproj_offset_px": f(ref.right_offset[i]),
        "plane_angle_deg": f(ref.plane_angle[i] * deg), "baseline_angle_deg": f(ref.baseline_angle[i] * deg),
        "ray_gap": f(ref.ray_gap[i]),
        "mass_offset": f(ref.mass_offset[i]),
    }
    return out


def failed_geometry_values(ref: Any, i: int) -> dict[str, float | None]:
    """The diagnostics kept on a ``degenerate_planes`` / ``inconsistent_planes`` row."""
    g = geometry_values(ref, i)
    keep = ("plane_angle_deg", "baseline_angle_deg", "ray_gap")
    out = {k: g[k] for k in keep}
    out["plane_angle_deg"] = float(ref.plane_angle[i]) * 180.0 / math.pi
    return out


def _is_complete(res: SideResult | None) -> bool:
    return res is not None and res.status == "ok" and all(
        math.isfinite(v) for v in (res.theta, res.r, res.cx, res.cy))


def _plate_lines(lefts: list[SideResult | None], rights: list[SideResult | None], idx: np.ndarray, ref: Any,
                 ll: np.ndarray, rl: np.ndarray, lc: np.ndarray, rc: np.ndarray, rig: StereoRig,
                 stereo: StereoParams, plate: Any) -> tuple[Any, np.ndarray]:
    """The chunk's triangulation after :func:`cgavs.vision.plate.fit_plates` on the ``ok`` pairs
    whose two images both have a plate face; a pair keeps its refitted lines only if they
    triangulate ``ok`` (with the full consistency test) as well. ``lefts``/``rights`` get the
    refitted lines (in place). Returns the references and which rows of ``idx`` were refitted."""
    from cgavs.vision.plate import face_field, fit_plates

    cand = [k for k, i in enumerate(idx) if ref.status[k] == "ok"
            and lefts[i].face is not None and rights[i].face is not None]
    done = np.zeros(idx.size, dtype=bool)
    if not cand:
        return ref, done
    c = np.array(cand)
    fields = [(face_field(lefts[idx[k]].face), face_field(rights[idx[k]].face)) for k in cand]
    nl, nr, fitted = fit_plates(rig, fields, ll[c], rl[c], plate, stereo.min_plane_angle)
    if not fitted.any():
        return ref, done
    new_l, new_r = ll.copy(), rl.copy()
    new_l[c[fitted]], new_r[c[fitted]] = nl[fitted], nr[fitted]
    # one call for the chunk (a call costs ~2 ms whatever its size); a refit that does not
    # triangulate ok (rare) goes back to the detector's lines, which did
    new = triangulate(rig, new_l, new_r, lc, rc, min_plane_angle=stereo.min_plane_angle,
                      max_plane_ratio=stereo.max_plane_ratio)
    done[c[fitted]] = True
    bad = done & (new.status != "ok")
    if bad.any():
        done &= ~bad
        new_l[bad], new_r[bad] = ll[bad], rl[bad]
        new = triangulate(rig, new_l, new_r, lc, rc, min_plane_angle=stereo.min_plane_angle,
                          max_plane_ratio=stereo.max_plane_ratio)
    for k in np.flatnonzero(done):
        i = idx[k]
        lefts[i] = dataclasses.replace(lefts[i], theta=float(new_l[k, 0]), r=float(new_l[k, 1]))
        rights[i] = dataclasses.replace(rights[i], theta=float(new_r[k, 0]), r=float(new_r[k, 1]))
    return new, done


def build_rows(frames: list, lefts: list[SideResult | None], rights: list[SideResult | None],
               rig: StereoRig, stereo: StereoParams,
               redetected: dict[int, int] | None = None, plate: Any = None
               ) -> tuple[list[dict], Any, np.ndarray]:
    """Rows of one chunk; also the batched :class:`StereoReferences` and which frames it covers.

    ``redetected`` maps chunk positions to the camera re-detected (1 left, 2 right); ``plate``
    (:class:`cgavs.vision.plate.PlateParams`, or None: off) refits the lines of thick plates
    (:func:`_plate_lines`; the lists then hold the refitted lines)."""
    rows = []
    both = np.array([_is_complete(a) and _is_complete(b) for a, b in zip(lefts, rights, strict=True)],
                    dtype=bool)
    idx = np.flatnonzero(both)
    ref = None
    plated = np.zeros(idx.size, dtype=bool)
    if idx.size:
        ll = np.array([[lefts[i].theta, lefts[i].r] for i in idx])
        rl = np.array([[rights[i].theta, rights[i].r] for i in idx])
        lc = np.array([[lefts[i].cx, lefts[i].cy] for i in idx])
        rc = np.array([[rights[i].cx, rights[i].cy] for i in idx])
        ref = triangulate(rig, ll, rl, lc, rc, min_plane_angle=stereo.min_plane_angle,
                          max_plane_ratio=stereo.max_plane_ratio)
        if plate is not None and getattr(plate, "enabled", False):
            ref, plated = _plate_lines(lefts, rights, idx, ref, ll, rl, lc, rc, rig, stereo, plate)
    pos = {int(j): k for k, j in enumerate(idx)}
    for i, fr in enumerate(frames):
        err_l, err_r = _side_errors(fr.error)
        a, b = lefts[i], rights[i]
        rl_ = err_l or (None if a is None or a.status == "ok" else a.status)
        rr_ = err_r or (None if b is None or b.status == "ok" else b.status)
        if rl_ is None and a is None:
            rl_ = "missing"
        if rr_ is None and b is None:
            rr_ = "missing"
        status = _combine(rl_, rr_)
        row: dict[str, Any] = {"frame": int(fr.index), "stamp": float(fr.stamp)}
        row.update(_feature_values("left", a))
        row.update(_feature_values("right", b))
        if i in pos:
            k = pos[i]
            status = str(ref.status[k])
            row["redetected"] = float((redetected or {}).get(i, 0))
            row["plate"] = float(plated[k])
            if status == "ok":
                row.update(geometry_values(ref, k))
            else:
                row.update(failed_geometry_values(ref, k))
        elif status == "ok":  # analyser said ok but a number is missing
            status = "incomplete_features"
        row["status"] = status
        rows.append(row)
    return rows, ref, idx


def rebuild_rows(rows: list[dict], frames: list, lefts: list[SideResult | None],
                 rights: list[SideResult | None], rig: StereoRig, stereo: StereoParams,
                 redetected: dict[int, int], plate: Any = None) -> list[dict]:
    """``rows`` with the rows of the ``redetected`` chunk positions built again from the new
    ``lefts``/``rights`` (the others kept): the same rows as :func:`build_rows` of the whole
    chunk, since a row depends only on its own frame (triangulation is batch-exact). Plate
    refits (``plate``) are written back into ``lefts``/``rights``."""
    pos = sorted(redetected)
    sub_l, sub_r = [lefts[i] for i in pos], [rights[i] for i in pos]
    new, _ref, _idx = build_rows([frames[i] for i in pos], sub_l, sub_r,
                                 rig, stereo, {k: redetected[i] for k, i in enumerate(pos)}, plate)
    out = list(rows)
    for k, i in enumerate(pos):
        out[i] = new[k]
        lefts[i], rights[i] = sub_l[k], sub_r[k]
    return out


def is_grey(image: np.ndarray) -> bool:
    """No colour at all: a single-channel image, or B == G == R at every pixel (a sparse sample
    is compared first, so a colour image costs microseconds)."""
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
        return True
    for view in (image[::16, ::16], image):
        b, g, r = view[..., 0], view[..., 1], view[..., 2]
        if not (np.array_equal(b, g) and np.array_equal(g, r)):
            return False
    return True


class GreyCheck:
    """Watches each camera's images until one has colour; a camera whose images were all grey and
    gave ``no_object`` gets one warning line (:meth:`warning`): HSV colour segmentation cannot
    work on grey images. A black or grey frame among colour ones (lens cap) is not warned about."""

    def __init__(self) -> None:
        self.colour = {"left": False, "right": False}
        self.failed = {"left": 0, "right": 0}
        self.seen = {"left": 0, "right": 0}

    def add(self, side: str, image: np.ndarray | None, res: SideResult | None) -> None:
        if self.colour[side] or image is None or res is None:
            return
        if not is_grey(image):
            self.colour[side] = True
            return
        self.seen[side] += 1
        self.failed[side] += res.status == "no_object"

    def warning(self) -> str | None:
        sides = [s for s in ("left", "right") if not self.colour[s] and self.failed[s]]
        if not sides:
            return None
        which = " and ".join(sides)
        counts = ", ".join(f"{self.failed[s]} of {self.seen[s]} {s}" for s in sides)
        return (f"the {which} images carry no colour (grey): HSV colour segmentation cannot find the "
                f"object in them (no_object: {counts})")


# --------------------------------------------------------------------------------------------
# the run


def _check_size(frame: Any, calib: StereoCalibration, calib_path: Any) -> None:
    w, h = calib.image_size
    for img, name, path in ((frame.left, frame.left_name, getattr(frame, "left_path", None)),
                            (frame.right, frame.right_name, getattr(frame, "right_path", None))):
        if img is not None and (img.shape[1], img.shape[0]) != (w, h):
            # name the file: the image itself, or the log and the message in it (MCAP)
            where = f"{name}: " if path and Path(path).name != name else ""
            raise InputError(path or name, f"{where}image size {img.shape[1]}x{img.shape[0]} does "
                                           f"not match the calibration's {w}x{h} ({calib_path})")


def _chunks(frames: Iterator, size: int) -> Iterator[list]:
    buf: list = []
    for fr in frames:
        buf.append(fr)
        if len(buf) == size:
            yield buf
            buf = []
    if buf:
        yield buf


def default_analyser() -> Analyser:
    from cgavs.vision.features import analyse_image

    return analyse_image


def features_prior(feat: Any) -> Any:
    """The prior for the next frame of the same camera: its line angle and mass centre."""
    from cgavs.vision.features import Prior

    return Prior(theta=float(feat.theta), cx=float(feat.cx), cy=float(feat.cy), area=float(feat.area))


def same_prior(feat: Any) -> Any:
    """Prior = the previous features themselves (for analysers that take them as they are)."""
    return feat


def _check_distinct_cameras(source: Any, where: Any) -> None:
    """Refuse image pairs that are one file for both cameras (``--left`` and ``--right`` globs
    naming the same images): before, every row came out ``degenerate_planes`` with no hint."""
    pairs = getattr(getattr(source, "pairs", None), "pairs", None)
    if not pairs:
        return
    same = [a for a, b in pairs if os.path.realpath(a) == os.path.realpath(b)]
    if same:
        raise InputError(where, f"{counted(len(same), 'pair')} of {len(pairs)} use the same file for both "
                                f"cameras (e.g. {str(same[0])!r}): --left and --right must name each "
                                "camera's own images")


def load_params(config: str | os.PathLike[str] | None, overrides: dict[str, Any] | None) -> Any:
    from cgavs.io.estimate_config import load_estimate_config

    return load_estimate_config(config, overrides or {})


def run_estimate(
    input: str | os.PathLike[str] | None,
    calib: StereoCalibration | str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    params: Any = None,
    fmt: str | None = None,
    left: str | None = None,
    right: str | None = None,
    left_topic: str | None = None,
    right_topic: str | None = None,
    start: float | None = None,
    end: float | None = None,
    fps: float | None = None,
    tolerance: float | None = None,
    jobs: int = 1,
    overlay: str | os.PathLike[str] | None = None,
    stereo: StereoParams = StereoParams(),
    analyser: Analyser | None = None,
    make_prior: Callable[[Any], Any] | None = None,
    redetect: bool = True,
    search: Any = None,
    progress: Callable[[Iterable, int | None], Iterable] | None = None,
) -> EstimateSummary:
    """Run the whole estimate (see the module docstring); returns the summary.

    ``calib`` is a path or a :class:`StereoCalibration`; ``params`` the analyser's parameters
    (``load_params``, default: the defaults); ``analyser`` defaults to
    :func:`cgavs.vision.features.analyse_image` (with ``make_prior`` :func:`features_prior`; a
    custom analyser gets its own previous features unless ``make_prior`` says otherwise);
    ``progress(iterable, total)`` wraps the frame iterator (a progress bar); ``stereo`` the
    thresholds of the geometry (:class:`cgavs.vision.stereo.StereoParams`); ``redetect``
    re-searches the line of an ``inconsistent_planes`` frame guided by the other camera
    (:mod:`cgavs.pipelines.redetect`; with a custom analyser only when ``search`` is given).
    """
    calib_path = calib if not isinstance(calib, StereoCalibration) else "calibration"
    if not isinstance(calib, StereoCalibration):
        calib = read_calibration(calib)
    rig = StereoRig.from_calibration(calib)
    import cv2

    # the per-image work is small: OpenCV's thread pool cost more CPU than it saved (analyse_image
    # 14.3 -> 10.0 CPU ms per 640x480 image single-threaded); --jobs parallelises (fork inherits)
    cv2.setNumThreads(1)
    default = analyser is None
    if analyser is None:
        analyser, make_prior = default_analyser(), make_prior or features_prior
        if params is None:
            params = load_params(None, None)
    make_prior = make_prior or same_prior
    if params is not None and hasattr(params, "keep_mask"):
        params = dataclasses.replace(params, keep_mask=overlay is not None)  # masks cost time
    plate = getattr(params, "plate", None)  # thick plates' face refits (cgavs.vision.plate)
    from cgavs.io.sources import SourceTruncated, open_stereo_source
    from cgavs.vision.features import reuse_analyses

    overlay_writer = None
    if overlay is not None:
        from cgavs.io.overlay import OverlayWriter

        overlay_writer = OverlayWriter(overlay, calib)
    redetector = None
    if redetect and stereo.max_plane_ratio and (search is not None or default):
        from cgavs.pipelines.redetect import Redetector, features_search

        want = overlay_writer is not None
        redetector = Redetector(search or features_search(params), calib, rig, stereo,
                                lambda feat, cam: _features_to_side(feat, want, cam))

    statuses: Counter[str] = Counter()
    grey = GreyCheck()  # grey images: one warning at the end
    behind = BehindCheck()  # x_Mref behind the cameras: the wrong rig (one warning at the end)
    truncated: SourceTruncated | None = None
    where = input if input is not None else left
    try:
        source = open_stereo_source(input, left=left, right=right, left_topic=left_topic,
                                    right_topic=right_topic, start=start, end=end, fps=fps,
                                    tolerance=tolerance)
        _check_distinct_cameras(source, where)
    except BaseException:
        if overlay_writer is not None:
            overlay_writer.abort()
        raise
    with source:
        total = source.length_hint
        frames_iter: Iterable = iter(source)
        if progress is not None:
            frames_iter = progress(frames_iter, total)
        analysis = _Analysis(analyser, calib, params, max(1, int(jobs)), overlay_writer is not None,
                             make_prior)
        try:
            image_w, image_h = (float(v) for v in calib.image_size)
            with open_results(output, fmt, image_size=tuple(calib.image_size)) as writer:
                pending: deque = deque()

                def drain(limit: int) -> None:
                    while len(pending) > limit:
                        chunk, get = pending.popleft()
                        lefts, rights = get()
                        for fr, a, b in zip(chunk, lefts, rights, strict=True):
                            grey.add("left", fr.left, a)
                            grey.add("right", fr.right, b)
                        rows, ref, idx = build_rows(chunk, lefts, rights, rig, stereo, plate=plate)
                        if redetector is not None:
                            lefts, rights, which = redetector.apply(chunk, lefts, rights, rows, ref, idx)
                            if which:
                                rows = rebuild_rows(rows, chunk, lefts, rights, rig, stereo, which, plate)
                        for row in rows:
                            # the size the 2D columns were measured in (checked against the
                            # calibration by _check_size), so triangulate can check its calibration
                            row["image_w"], row["image_h"] = image_w, image_h
                            writer.write(row)
                            statuses[row["status"]] += 1
                            behind.add(row)
                        if overlay_writer is not None:
                            overlay_writer.write_chunk(chunk, lefts, rights, rows)

                def frames_checked() -> Iterator:
                    nonlocal truncated
                    try:
                        for fr in frames_iter:
                            _check_size(fr, calib, calib_path)
                            yield fr
                    except SourceTruncated as exc:
                        truncated = exc

                for chunk in _chunks(frames_checked(), CHUNK):
                    # the chunks' images are not modified: a re-detection's analyses of an image
                    # reuse the work of the first one (identical results, see reuse_analyses)
                    with reuse_analyses():
                        job = analysis.submit([f.left for f in chunk], [f.right for f in chunk])
                        pending.append((chunk, job))
                        drain(1 if analysis.jobs > 1 else 0)
                with reuse_analyses():
                    drain(0)
                if writer.count == 0 and truncated is not None:
                    # nothing before the damage: leave an earlier output as it was (the writer
                    # is aborted by the exception)
                    raise InputError(getattr(truncated, "path", where),
                                     f"{truncated.message}; nothing written, {output_name(output)} "
                                     "left as it was")
                if writer.count == 0 and truncated is None:
                    dropped = source.stats.dropped
                    if dropped and (start is not None or end is not None):
                        raise InputError(where, f"no stereo pairs between --start and --end "
                                                f"({dropped} images outside them) in "
                                                f"{source.description}")
                    raise InputError(where, f"no stereo pairs in {source.description}")
                count = writer.count
                if overlay_writer is not None:
                    # move the overlays into place before the results file: if that fails,
                    # the run fails with the earlier results file untouched
                    done, overlay_writer = overlay_writer, None
                    done.finish()
        except BaseException:
            if overlay_writer is not None:
                overlay_writer.abort()
            raise
        finally:
            analysis.close()
        stats = source.stats.as_dict()
        description = source.description
        # e.g. a damaged MCAP summary, ambiguous pairing (a duck-typed source may have neither)
        source_warnings = getattr(source, "warnings", (getattr(source, "warning", None),))
    warnings = tuple(w for w in (*source_warnings, grey.warning(), behind.warning(str(calib_path))) if w)
    summary = EstimateSummary(count, dict(statuses), description, stats, str(output),
                              truncated=str(truncated) if truncated is not None else None,
                              warnings=warnings)
    if truncated is not None:
        raise EstimateTruncated(getattr(truncated, "path", where),
                                f"{truncated.message}; kept the {counted(count, 'row')} before it in "
                                f"{output_name(output)}", summary)
    return summary


__all__ = ["EstimateSummary", "EstimateTruncated", "SideResult", "build_rows", "geometry_values",
           "load_params", "rebuild_rows", "run_estimate"]
