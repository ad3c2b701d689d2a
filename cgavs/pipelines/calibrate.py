"""``cgavs calibrate`` as a function: stereo images in, :class:`StereoCalibration` out.

Steps: read pairs through :func:`cgavs.io.sources.open_stereo_source` (folders, globs,
MCAP), check that every image has one size, detect the board in both images of each pair
(:func:`cgavs.vision.board.detect_board`, in ``jobs`` worker processes), keep the pairs
with the board in both cameras, solve (:mod:`cgavs.pipelines.calibrate_solve`) and put the
result and its report into the calibration file's ``extra`` keys.

Nothing is written here; the command writes the file (atomically) and the optional report.
A pair that cannot be used (unreadable image, no board, board in one camera only, too few
common ChArUco corners) is skipped with its reason; the whole run fails with one
:class:`InputError` line when no pair has a board, when fewer than ``min_pairs`` pairs are
usable, or when image sizes differ.

The motor written to the file maps right-camera coordinates to the left (world) frame,
``X_l = R^T (X_r - T)`` (the right camera's pose in the left frame), as the CGA coefficients
of :func:`cgavs.vision.stereo.camera_motor` (the motor triangulation uses).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cgavs.errors import InputError
from cgavs.io.calibration import CameraIntrinsics, StereoCalibration
from cgavs.io.source_types import SourceTruncated
from cgavs.pipelines.calibrate_solve import Solution, View, solve
from cgavs.text import counted
from cgavs.vision.board import BoardDetection, BoardSpec, align_pair, detect_board, to_grey

#: Fewest usable pairs a calibration is made from (``--min-pairs`` can raise it, not below 3).
MIN_PAIRS = 5
#: Automatic ``jobs``: start worker processes only for more serial work than this (s).
POOL_WORTH_S = 1.5


@dataclass(frozen=True)
class CalibrateOptions:
    """Solver and detection options (see :func:`cgavs.pipelines.calibrate_solve.solve`);
    ``jobs`` = detection worker processes, 0 = automatic."""

    dist_model: str = "5"
    min_pairs: int = MIN_PAIRS
    #: at most this many usable pairs are solved from (evenly spaced; 0: all), see
    #: :func:`spread_subset`
    max_pairs: int = 100
    outlier_factor: float = 3.0
    jobs: int = 0
    joint: bool = True
    max_rms: float = 2.0


@dataclass(frozen=True)
class PairDetection:
    """Detections of one stereo pair; ``skip`` is the reason it is not used ('' if used)."""

    index: int
    name: str
    left: BoardDetection | None
    right: BoardDetection | None
    skip: str = ""
    flipped: bool = False


@dataclass(frozen=True)
class DetectionSet:
    """:func:`detect_pairs` result: one :class:`PairDetection` per frame, the common image
    size (``None`` if no image was readable), one pair's grey images (for the report), and
    why reading stopped early (a truncated log), if it did."""

    pairs: tuple[PairDetection, ...]
    image_size: tuple[int, int] | None
    sample: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    stopped: str | None = None


@dataclass(frozen=True)
class CalibrationRun:
    """What a calibration produced: the calibration, the detections and the solution.

    ``skipped`` lists ``(pair name, reason)``; ``sample`` holds one used pair's images
    (grey) for the report's rectified view.
    """

    calibration: StereoCalibration
    solution: Solution
    detections: tuple[PairDetection, ...]
    skipped: tuple[tuple[str, str], ...]
    image_size: tuple[int, int]
    source: str
    sample: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def warnings(self) -> tuple[str, ...]:
        return tuple(self.calibration.extra["warnings"])

    def summary(self) -> str:
        """The one summary line of ``cgavs calibrate``."""
        s = self.solution.stereo
        n_used = len(self.solution.used)
        text = (f"calibrated {counted(n_used, 'pair')} ({len(self.solution.dropped)} dropped as outliers, "
                f"{len(self.skipped)} skipped): RMS left {s.rms_left:.3f} px, right "
                f"{s.rms_right:.3f} px, stereo {s.rms:.3f} px; baseline "
                f"{float(np.linalg.norm(s.T)):.6g}")
        return text


def pair_name(left_name: str, right_name: str) -> str:
    """Display name of a pair: ``left01.jpg|right01.jpg``."""
    return f"{left_name}|{right_name}"


def _detect_pair(job: tuple[np.ndarray, np.ndarray, BoardSpec]
                 ) -> tuple[BoardDetection, BoardDetection, bool]:
    """Worker: detect the board in both images and align the right view to the left."""
    left, right, spec = job
    a = detect_board(left, spec)
    b = detect_board(right, spec)
    b, flipped = align_pair(a, b, spec)
    return a, b, flipped


def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)


def _parallel_map(fn: Callable, jobs_iter: Iterable, jobs: int, chunk: int,
                  expected: int | None = None) -> Iterator:
    """``map(fn, jobs_iter)`` in order, in ``jobs`` processes, reading ``chunk`` items ahead.

    ``jobs == 0`` is automatic: the first item runs here and is timed; a pool of
    :func:`default_jobs` workers starts only when the rest (``expected`` items, unknown =
    many) would take over :data:`POOL_WORTH_S` seconds, since starting workers costs
    about half a second.
    """
    it = iter(jobs_iter)
    if jobs == 0:
        start = time.perf_counter()
        try:
            first = next(it)
        except StopIteration:
            return
        yield fn(first)
        took = time.perf_counter() - start
        remaining = None if expected is None else expected - 1
        jobs = default_jobs() if remaining is None or took * remaining > POOL_WORTH_S else 1
    if jobs <= 1:
        yield from map(fn, it)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    # Not "fork": a child forked after OpenCV has started its thread pool can deadlock.
    # A fork server starts clean, imports OpenCV once and forks the workers from there.
    # Workers that cannot start (e.g. a __main__ read from stdin cannot be re-imported)
    # break the pool; detection then goes on in this process rather than hang or fail.
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
    if "forkserver" in methods:
        ctx.set_forkserver_preload(["cgavs.vision.board"])
    pool: ProcessPoolExecutor | None = ProcessPoolExecutor(jobs, mp_context=ctx,
                                                           initializer=_init_worker)
    try:
        for batch in _batches(it, chunk):
            out = None
            if pool is not None:
                try:
                    out = list(pool.map(fn, batch))
                except BrokenProcessPool:
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool = None
            yield from out if out is not None else map(fn, batch)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def _batches(items: Iterator, n: int) -> Iterator[list]:
    """Lists of ``n`` consecutive items (the last one shorter)."""
    batch: list = []
    for item in items:
        batch.append(item)
        if len(batch) >= n:
            yield batch
            batch = []
    if batch:
        yield batch


def detect_pairs(frames: Iterable[Any], spec: BoardSpec, *, jobs: int = 1,
                 expected: int | None = None) -> DetectionSet:
    """Detect the board in every :class:`StereoFrame` of ``frames``.

    ``jobs``: worker processes (0 = automatic, see :func:`_parallel_map`); ``expected``:
    the number of frames if known. A source that stops early (:class:`SourceTruncated`, a
    truncated log) ends the pass; the frames before it count and ``stopped`` says why.
    Raises :class:`InputError` when image sizes differ.
    """
    size: tuple[int, int] | None = None
    first: str = ""
    bad: dict[int, tuple[str, str]] = {}
    sample: list = []
    stopped: list[str] = []
    order: list[tuple[int, str]] = []

    def frames_until_stop() -> Iterator[Any]:
        try:
            yield from frames
        except SourceTruncated as exc:
            stopped.append(exc.message)

    def jobs_of() -> Iterator[tuple]:
        nonlocal size, first
        for frame in frames_until_stop():
            name = pair_name(frame.left_name, frame.right_name)
            if not frame.ok:
                bad[frame.index] = (name, _read_problem(frame))
                continue
            for img, side in ((frame.left, "left"), (frame.right, "right")):
                s = (int(img.shape[1]), int(img.shape[0]))
                if size is None:
                    size, first = s, _image_file(frame, side)
                elif s != size:
                    raise InputError(_image_file(frame, side), f"image size {s[0]}x{s[1]} differs "
                                     f"from {size[0]}x{size[1]} of {first} (all images of a "
                                     "calibration must have one size)")
            left, right = to_grey(frame.left), to_grey(frame.right)
            if not sample:
                sample.append((left, right))
            order.append((frame.index, name))
            yield left, right, spec

    outputs = _parallel_map(_detect_pair, jobs_of(), jobs, chunk=4 * max(jobs, 2),
                            expected=expected)
    detected: dict[int, PairDetection] = {}
    for k, (a, b, flipped) in enumerate(outputs):
        index, name = order[k]
        detected[index] = PairDetection(index, name, a, b, _skip_reason(a, b, spec), flipped)
    for index, (name, reason) in bad.items():
        detected[index] = PairDetection(index, name, None, None, reason)
    results = tuple(detected[i] for i in sorted(detected))
    return DetectionSet(results, size, sample[0] if sample else None,
                        stopped[0] if stopped else None)


def _image_file(frame: Any, side: str) -> str:
    """The file one image of ``frame`` came from, as error messages name it: the image's own
    path (folders, globs), or ``log.mcap: topic@time`` (MCAP)."""
    name = getattr(frame, f"{side}_name")
    path = getattr(frame, f"{side}_path", None)
    if not path or Path(path).name == name:
        return path or name
    return f"{path}: {name}"


def _read_problem(frame: Any) -> str:
    sides = []
    if frame.left is None:
        sides.append(f"left image {frame.left_name} unreadable or corrupt")
    if frame.right is None:
        sides.append(f"right image {frame.right_name} unreadable or corrupt")
    return "; ".join(sides) or str(frame.error)


def _skip_reason(a: BoardDetection, b: BoardDetection, spec: BoardSpec) -> str:
    if not a.found and not b.found:
        return "no board in either image"
    if not a.found:
        return "board in the right image only"
    if not b.found:
        return "board in the left image only"
    common = np.intersect1d(a.ids, b.ids).size
    if common < spec.min_corners:
        return f"only {common} corners seen by both cameras (< {spec.min_corners})"
    return ""


def make_view(p: PairDetection, spec: BoardSpec) -> View:
    """A solver :class:`View` from a usable pair (the common corners by id)."""
    a, b = p.left, p.right
    common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
    return View(name=p.name, obj_left=spec.object_points(a.ids), img_left=a.corners,
                obj_right=spec.object_points(b.ids), img_right=b.corners,
                obj_common=spec.object_points(common), common_left=a.corners[ia],
                common_right=b.corners[ib])


def motor_coefficients(R: np.ndarray, T: np.ndarray) -> dict[str, Any]:
    """The file form of :func:`cgavs.vision.stereo.camera_motor` (right-camera points to the
    left frame, ``X_l = R^T (X_r - T)``): its even blades and coefficients."""
    from cgavs import cga
    from cgavs.vision.stereo import camera_motor

    values = np.asarray(camera_motor(R, T).values, float)
    even = [i for i, b in enumerate(cga.BLADES) if (len(b) - 1) % 2 == 0 or b == "1"]
    return {"maps": "right camera frame -> left camera frame: down(M up(x_r) ~M) = R^T (x_r - T)",
            "blades": [str(cga.BLADES[i]) for i in even],
            "coefficients": [float(values[i]) for i in even]}


def build_calibration(solution: Solution, size: tuple[int, int], spec: BoardSpec,
                      options: CalibrateOptions, detections: list[PairDetection],
                      skipped: list[tuple[str, str]], notes: tuple[str, ...] = ()
                      ) -> StereoCalibration:
    """The :class:`StereoCalibration` with the report in ``extra`` (ARCHITECTURE.md)."""
    s = solution.stereo
    R, T = s.R, s.T
    extra: dict[str, Any] = {
        "rms": s.rms,
        "rms_per_camera": {"left": s.rms_left, "right": s.rms_right},
        "rms_single_camera": {"left": solution.left.rms, "right": solution.right.rms},
        "rms_fixed_intrinsics": s.rms_fixed,
        "joint_refinement": s.joint,
        "dist_model": options.dist_model,
        "baseline": float(np.linalg.norm(T)),
        "right_centre": (-R.T @ T).tolist(),
        "motor": motor_coefficients(R, T),
        "per_view": [{"pair": v.name, "left": float(e[0]), "right": float(e[1])}
                     for v, e in zip(solution.used, s.per_view, strict=True)],
        "board": spec.to_dict(),
        "views": {
            "used": len(solution.used),
            "dropped": [{"pair": d.name, "reason": d.reason} for d in solution.dropped],
            "skipped": [{"pair": n, "reason": r} for n, r in skipped],
            "total": len(detections),
        },
        "warnings": [*notes, *solution.warnings],
    }
    return StereoCalibration(
        image_size=size,
        left=CameraIntrinsics(K=s.K_left, dist=s.dist_left),
        right=CameraIntrinsics(K=s.K_right, dist=s.dist_right),
        R=R, T=T, extra=extra)


#: a board square above this (m) is most likely given in millimetres (``--square 25``): a
#: warning, not an error (a big outdoor board is possible); ``--square 1``, a calibration in
#: square units (a board whose size is not known), stays quiet
MAX_PLAUSIBLE_SQUARE_M = 2.0


def spread_subset(items: Sequence, n: int) -> list:
    """``n`` of ``items`` evenly spaced over their order, the first and last included (the
    board's poses along a recording: neighbours in time are nearly the same view)."""
    if n >= len(items):
        return list(items)
    if n == 1:
        return [items[0]]
    idx = np.unique(np.round(np.linspace(0, len(items) - 1, n)).astype(int))
    return [items[i] for i in idx]


def calibrate_detections(detections: Sequence[PairDetection], size: tuple[int, int] | None,
                         spec: BoardSpec, options: CalibrateOptions, where: str | None = None,
                         stopped: str | None = None, notes: tuple[str, ...] = ()
                         ) -> tuple[StereoCalibration, Solution, list[tuple[str, str]]]:
    """Solve from detections; errors for no board at all or too few usable pairs.

    ``stopped``: why reading ended early (a truncated log), reported in the error or kept
    as a warning in the file; ``notes``: other warnings about the input for the file."""
    if not detections:
        # a log damaged before its first pair says so (as estimate does), not "no pairs"
        raise InputError(where, stopped if stopped else "no image pairs found")
    if size is None:
        raise InputError(where, f"none of the {len(detections)} pairs could be read")
    skipped = [(p.name, p.skip) for p in detections if p.skip]
    usable = [p for p in detections if not p.skip]
    if not any(p.left is not None and (p.left.found or p.right.found) for p in detections):
        if spec.kind == "chessboard":
            what, check = f"{spec.cols}x{spec.rows} chessboard", "--board, --cols/--rows"
        else:  # a board of another dictionary or marker size is never found either
            what = f"{spec.cols}x{spec.rows} ChArUco board"
            check = (f"--board, --cols/--rows (squares for ChArUco), --dictionary "
                     f"({spec.dictionary} used), --marker and --legacy (boards of OpenCV < 4.6 "
                     "with an even number of rows)")
        raise InputError(where, f"no {what} found in any of the {len(detections)} pairs "
                         f"(check {check})")
    if len(usable) < options.min_pairs:
        msg = (f"only {len(usable)} usable pairs of {len(detections)}, need at least "
               f"{options.min_pairs}")
        if skipped:
            more = f" (+{len(skipped) - 3} more)" if len(skipped) > 3 else ""
            msg += "; skipped " + "; ".join(f"{n}: {r}" for n, r in skipped[:3]) + more
        if stopped:
            msg += f"; {stopped}"
        raise InputError(where, msg)
    if 0 < options.max_pairs < len(usable):
        n_all = len(usable)
        usable = spread_subset(usable, options.max_pairs)
        notes = (*notes, f"solved from {len(usable)} of the {n_all} usable pairs, evenly spaced "
                         f"(--max-pairs {options.max_pairs}; 0 uses all: the solve grows with the cube "
                         "of the number of views)")
    views = [make_view(p, spec) for p in usable]
    solution = solve(views, size, dist_model=options.dist_model, min_pairs=options.min_pairs,
                     factor=options.outlier_factor, joint=options.joint,
                     max_rms=options.max_rms, where=where)
    baseline = float(np.linalg.norm(solution.stereo.T))
    if not baseline >= 0.01 * spec.square:
        # the same images for both cameras (or two copies of one camera): a rig of no baseline,
        # with which nothing can be triangulated
        raise InputError(where, f"the two cameras are {baseline:.3g} m apart (less than 1 % of a "
                                f"{spec.square:g} m board square): the left and right images show the "
                                "board from the same place (the same images for both cameras?)")
    if spec.square > MAX_PLAUSIBLE_SQUARE_M:
        notes = (*notes, f"a board square of {spec.square:g} m: --square is in metres (a 25 mm square is "
                         f"0.025); the baseline and every 3D result scale with it")
    if stopped:
        log = f"{where}: " if where else ""  # the warning line names the log, as an error would
        notes = (f"{log}{stopped}; calibrated from the {len(detections)} pairs before it", *notes)
    calib = build_calibration(solution, size, spec, options, detections, skipped, notes)
    return calib, solution, skipped


def calibrate(inputs: tuple[str, ...] | list[str], spec: BoardSpec, options: CalibrateOptions,
              *, left: str | None = None, right: str | None = None,
              left_topic: str | None = None, right_topic: str | None = None,
              pair_by: str | None = None,
              progress: Callable[[Iterable, int | None], Iterable] | None = None
              ) -> CalibrationRun:
    """Calibrate from one input (folder or MCAP) or two globs; see the module docstring.
    ``pair_by`` (MCAP only): ``'log'`` (default) or ``'header'``, see
    :func:`cgavs.io.sources.open_stereo_source`."""
    from cgavs.io.sources import open_stereo_source

    if len(inputs) > 1:
        raise InputError(inputs[1], "give one input (a folder of pairs or an MCAP log), or "
                         "--left/--right globs")
    source_input = inputs[0] if inputs else None
    if source_input is None and (left is None or right is None):
        raise InputError(None, "give an input folder or MCAP log, or both --left and --right")
    if options.min_pairs < 3:
        raise InputError(None, f"--min-pairs must be at least 3, got {options.min_pairs}")
    if 0 < options.max_pairs < options.min_pairs:
        raise InputError(None, f"--max-pairs {options.max_pairs} is below --min-pairs "
                               f"{options.min_pairs}")
    where = str(source_input) if source_input is not None else f"{left} + {right}"
    with open_stereo_source(source_input, left=left, right=right, left_topic=left_topic,
                            right_topic=right_topic, pair_by=pair_by) as source:
        where = source.description if source_input is None else where
        frames: Iterable = source
        if progress is not None:
            frames = progress(source, source.length_hint)
        found = detect_pairs(frames, spec, jobs=max(0, options.jobs),
                             expected=source.length_hint)
        stats = source.stats
        # an MCAP log's ambiguous stereo pairing (views of two instants), topics none of whose
        # messages decoded, messages out of order beyond the linear read's window, as estimate
        # warns; the source's other lines are reported here in calibrate's own words (unpaired
        # images, a log cut short)
        lines = (getattr(source, "pairing_warning", None), *getattr(source, "decode_warnings", ()),
                 getattr(source, "late_warning", None), *getattr(source, "stamp_warnings", ()))
        notes: tuple[str, ...] = tuple(w for w in lines if w)
    if stats.unpaired_left or stats.unpaired_right:
        notes = (*notes, f"{stats.unpaired_left} left and {stats.unpaired_right} right images had "
                         "no partner and were not used")
    calib, solution, skipped = calibrate_detections(found.pairs, found.image_size, spec, options,
                                                    where, found.stopped, notes)
    return CalibrationRun(calib, solution, found.pairs, tuple(skipped), found.image_size, where,
                          found.sample)


def default_jobs() -> int:
    """Worker processes for detection: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)
