"""Stereo image sources: folders of pairs, two globs, MCAP logs — one interface.

>>> with open_stereo_source("data/pairs") as source:          # doctest: +SKIP
...     for frame in source:
...         if frame.error:
...             print(frame.index, frame.error); continue
...         use(frame.left, frame.right)
...     print(source.description, source.stats)

``open_stereo_source(input)`` picks the reader from ``input``: a path ending in ``.mcap``
is a log (:mod:`cgavs.io.mcap_source`), a folder is a folder of pairs
(:mod:`cgavs.io.image_pairs` describes the layouts and how files are matched); with
``input=None``, ``left``/``right`` are two globs (or folders).

Frames are :class:`StereoFrame` (images as ``uint8`` BGR or grey arrays, see
:mod:`cgavs.io.images`; use :func:`to_grey` for board detection). A corrupt or truncated
image gives a frame with ``left``/``right`` ``None`` and ``error`` set (``'corrupt_left'``)
and the pass goes on; problems with the input as a whole (missing folder, no images,
unpairable names, unknown topic) raise :class:`cgavs.errors.InputError` when the source
is opened. A log that ends early raises :class:`SourceTruncated` (an ``InputError``) from
the iterator after the last good frame.

Folder stamps are ``index / fps`` with ``fps``, else ``index``; ``start``/``end`` (seconds,
inclusive start, exclusive end) then select frames by that stamp, the others count as
``dropped``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from cgavs.errors import InputError
from cgavs.io.image_pairs import ImagePairs, find_image_pairs
from cgavs.io.images import ImageDecodeError, read_image, to_bgr, to_grey
from cgavs.io.source_types import (
    SourceStats,
    SourceTruncated,
    StereoFrame,
    StereoSource,
    combine_errors,
)
from cgavs.text import counted

__all__ = [
    "FolderSource",
    "ImagePairs",
    "SourceStats",
    "SourceTruncated",
    "StereoFrame",
    "StereoSource",
    "find_image_pairs",
    "list_image_topics",
    "open_stereo_source",
    "read_all_frames",
    "to_bgr",
    "to_grey",
]


def _load(path: Path) -> tuple[object, str | None]:
    """Read one image: ``(array, None)`` or ``(None, reason)``."""
    try:
        return read_image(path), None
    except ImageDecodeError:
        return None, "corrupt"
    except OSError:
        return None, "unreadable"


class FolderSource(StereoSource):
    """Pairs of image files (see :func:`cgavs.io.image_pairs.find_image_pairs`).

    Images are read lazily, one pair per step, so memory does not grow with the folder. A pair's
    frame number (and its stamp, ``frame / fps``) is :meth:`ImagePairs.index`: images without a
    partner leave a gap, and :attr:`warning` names them.
    """

    def __init__(
        self,
        pairs: ImagePairs,
        *,
        fps: float | None = None,
        start: float | None = None,
        end: float | None = None,
    ) -> None:
        if fps is not None and not fps > 0:
            raise InputError(None, f"fps must be positive, got {fps}")
        super().__init__(pairs.description)
        self.pairs = pairs
        self.fps = fps
        self.start = start
        self.end = end
        self._selected = [i for i in range(len(pairs.pairs)) if self._in_range(self._stamp(i))]
        self._reset()

    def _stamp(self, k: int) -> float:
        index = self.pairs.index(k)
        return index / self.fps if self.fps else float(index)

    @property
    def warning(self) -> str | None:
        """A ``cgavs: warning:`` line when images have no partner: their frames are not in the
        results (the summary's ``unpaired`` counts are hidden by ``--quiet``)."""
        un_l, un_r = self.pairs.unmatched_left, self.pairs.unmatched_right
        if not (un_l or un_r):
            return None
        parts = [f"{counted(len(files), side + ' image')} without a {other} partner (e.g. "
                 f"{str(files[0])!r})" for files, side, other in ((un_l, "left", "right"),
                                                                  (un_r, "right", "left")) if files]
        return (" and ".join(parts) + ": not in the results; the other pairs keep the frame "
                "numbers of their names")

    def _in_range(self, stamp: float) -> bool:
        return (self.start is None or stamp >= self.start) and (
            self.end is None or stamp < self.end
        )

    def _reset(self) -> None:
        c = self._counters
        c.paired = c.decode_errors = 0
        c.stopped = None
        c.unpaired_left = len(self.pairs.unmatched_left)
        c.unpaired_right = len(self.pairs.unmatched_right)
        c.skipped_files = self.pairs.skipped_files
        c.dropped = 2 * (len(self.pairs.pairs) - len(self._selected))

    @property
    def length(self) -> int:
        return len(self._selected)

    def __iter__(self) -> Iterator[StereoFrame]:
        self._reset()
        for i in self._selected:
            left_path, right_path = self.pairs.pairs[i]
            left, left_err = _load(left_path)
            right, right_err = _load(right_path)
            self._counters.decode_errors += (left_err is not None) + (right_err is not None)
            self._counters.paired += 1
            yield StereoFrame(
                index=self.pairs.index(i),
                stamp=self._stamp(i),
                left=left,
                right=right,
                left_name=left_path.name,
                right_name=right_path.name,
                error=combine_errors(left_err, right_err),
                right_stamp=self._stamp(i),
                left_path=str(left_path),
                right_path=str(right_path),
            )


def is_mcap(path: str | Path) -> bool:
    """True for an input that :func:`open_stereo_source` opens as an MCAP log (``.mcap``)."""
    return str(path).lower().endswith(".mcap")


def mismatched_option(input: str | Path | None, *, left_topic: str | None = None,
                      right_topic: str | None = None, tolerance: float | None = None,
                      fps: float | None = None, pair_by: str | None = None) -> str | None:
    """The reason an option does not apply to this kind of input, or ``None``:
    ``left_topic``/``right_topic``, ``tolerance`` and ``pair_by`` apply to MCAP logs only,
    ``fps`` to image folders and globs only (MCAP stamps are message times). ``input`` None
    means globs."""
    if input is not None and is_mcap(input):
        return "--fps applies to image folders only (MCAP has log times)" if fps is not None else None
    if left_topic is not None or right_topic is not None:
        return "--left-topic/--right-topic apply to MCAP logs only"
    if tolerance is not None:
        return "--tolerance applies to MCAP logs only"
    if pair_by is not None:
        return "--pair-by applies to MCAP logs only"
    return None


def open_stereo_source(
    input: str | Path | None = None,
    *,
    left: str | None = None,
    right: str | None = None,
    left_topic: str | None = None,
    right_topic: str | None = None,
    start: float | None = None,
    end: float | None = None,
    fps: float | None = None,
    tolerance: float | None = None,
    pair_by: str | None = None,
) -> StereoSource:
    """Open a folder of pairs, two globs (``left``/``right``) or an ``.mcap`` log.

    ``left_topic``/``right_topic``, ``tolerance`` (seconds) and ``pair_by`` (``'log'``, the
    default, or ``'header'``: the time that pairs, selects and stamps MCAP messages, see
    :mod:`cgavs.io.mcap_source`) apply to MCAP logs only,
    ``fps`` to folders only (MCAP stamps are log times); giving them for the other kind
    of input is an :class:`InputError`, as is a missing input (the commands refuse those
    options earlier, as usage errors: :func:`cgavs.commands._common.check_source_options`).
    ``start``/``end`` are seconds (for MCAP see :mod:`cgavs.io.mcap_source`: relative to
    the log start, or absolute Unix time when >= 1e9).
    """
    if start is not None and end is not None and end <= start:
        raise InputError(input, f"end ({end}) must be after start ({start})")
    mismatch = mismatched_option(input, left_topic=left_topic, right_topic=right_topic,
                                 tolerance=tolerance, fps=fps, pair_by=pair_by)
    if input is not None and is_mcap(input):
        if left is not None or right is not None:
            raise InputError(input, "--left/--right globs cannot be combined with an MCAP log")
        if mismatch is not None:
            raise InputError(input, mismatch)
        from cgavs.io.mcap_source import McapStereoSource

        return McapStereoSource(
            input,
            left_topic=left_topic,
            right_topic=right_topic,
            start=start,
            end=end,
            tolerance=tolerance,
            pair_by=pair_by or "log",
        )
    if mismatch is not None:
        raise InputError(input if input is not None else left, mismatch)
    if input is not None and Path(input).is_file():
        raise InputError(input, "not a folder or an .mcap log")
    return FolderSource(find_image_pairs(input, left=left, right=right), fps=fps, start=start,
                        end=end)


def list_image_topics(path: str | Path) -> list[tuple[str, str, int | None]]:
    """The image topics of an MCAP log: ``(topic, schema name, message count or None)``."""
    from cgavs.io.mcap_source import list_image_topics as _list

    return _list(path)


def read_all_frames(source: StereoSource) -> list[StereoFrame]:
    """All frames of one pass, in a list (for small inputs such as calibration sets)."""
    return list(source)
