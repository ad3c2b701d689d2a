"""The per-image half of ``cgavs estimate``: each camera's images through the analyser in order,
with the previous frame's features of the *same camera* as the prior (:class:`SideChain`), in
this process or in one worker process per camera (:class:`ChainAnalysis`, ``--jobs 2``: the
images go through shared memory, read in place by the worker), and the compact picklable
per-image result (:class:`SideResult`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from cgavs.io.calibration import CameraIntrinsics, StereoCalibration
from cgavs.vision.image_lines import fold_line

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


def features_to_side(feat: Any, want_outline: bool, camera: CameraIntrinsics) -> SideResult:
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
            out.append(features_to_side(feat, self.want_outline, self.camera))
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


class ChainAnalysis:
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
