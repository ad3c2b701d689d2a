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

Modules: the per-camera chains and their worker processes are in
:mod:`cgavs.pipelines.estimate_analysis`, the rows of a chunk (statuses, triangulation, plate
refits) in :mod:`cgavs.pipelines.estimate_rows`, the stereo-guided re-detection in
:mod:`cgavs.pipelines.redetect`; this module runs them over the source.
"""

from __future__ import annotations

import dataclasses
import os
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cgavs.errors import InputError
from cgavs.io.calibration import StereoCalibration, read_calibration
from cgavs.io.results import calibration_cameras, open_results
from cgavs.pipelines.estimate_analysis import Analyser, ChainAnalysis, SideResult, features_to_side
from cgavs.pipelines.estimate_rows import build_rows, rebuild_rows
from cgavs.pipelines.rig_check import BehindCheck, inconsistent_warning
from cgavs.text import counted, output_name
from cgavs.vision.stereo import StereoParams, StereoRig

#: Frames per chunk handed to the analysis (and to the workers with jobs >= 2).
CHUNK = 16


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
    pair_by: str | None = None,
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
                                lambda feat, cam: features_to_side(feat, want, cam))

    statuses: Counter[str] = Counter()
    grey = GreyCheck()  # grey images: one warning at the end
    behind = BehindCheck()  # x_Mref behind the cameras: the wrong rig (one warning at the end)
    truncated: SourceTruncated | None = None
    where = input if input is not None else left
    try:
        source = open_stereo_source(input, left=left, right=right, left_topic=left_topic,
                                    right_topic=right_topic, start=start, end=end, fps=fps,
                                    tolerance=tolerance, pair_by=pair_by)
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
        analysis = ChainAnalysis(analyser, calib, params, max(1, int(jobs)), overlay_writer is not None,
                             make_prior)
        try:
            image_w, image_h = (float(v) for v in calib.image_size)
            with open_results(output, fmt, image_size=tuple(calib.image_size),
                              cameras=calibration_cameras(calib)) as writer:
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
                            statuses[row["status"]] += 1
                            behind.add(row)
                        writer.write_many(rows)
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
    warnings = tuple(w for w in (*source_warnings, grey.warning(), behind.warning(str(calib_path)),
                                 inconsistent_warning(statuses, stereo.max_plane_ratio)) if w)
    summary = EstimateSummary(count, dict(statuses), description, stats, str(output),
                              truncated=str(truncated) if truncated is not None else None,
                              warnings=warnings)
    if truncated is not None:
        raise EstimateTruncated(getattr(truncated, "path", where),
                                f"{truncated.message}; kept the {counted(count, 'row')} before it in "
                                f"{output_name(output)}", summary)
    return summary


__all__ = ["EstimateSummary", "EstimateTruncated", "load_params", "run_estimate"]
