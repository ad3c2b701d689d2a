"""The types every stereo image source yields: frames, counters, the source base class.

Import them from :mod:`cgavs.io.sources`; this module only exists so that the folder and
MCAP implementations can share them without importing each other.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from types import TracebackType

import numpy as np

from cgavs.errors import InputError

#: the largest |time| (s) a stamp, ``--start`` or ``--end`` may have: MCAP log times are uint64
#: nanoseconds (``2**64`` ns = 1.8e10 s); a value beyond has no nanosecond count
#: (``--start 1e300`` was 'unexpected OverflowError: cannot convert float infinity to integer')
MAX_TIME_S = 2.0 ** 64 / 1e9
#: the frame rates (``--fps``) of image folders and synthetic logs: stamps are ``frame / fps``
#: and become uint64 nanoseconds in MCAP, so a tiny rate gave ``inf`` stamps (``--fps 1e-310``,
#: exit 0) and anything below 1e-3 (a frame every 17 minutes) would leave the uint64 range after
#: ~18,000 frames
FPS_RANGE = (1e-3, 1e6)


@dataclass(frozen=True, eq=False)
class StereoFrame:
    """One left/right pair.

    ``index`` counts pairs from 0 in the order of the source (for folders: the pair's
    position in the sorted pair list, also when ``start``/``end`` skip some). ``stamp`` is
    seconds: ``index / fps`` (or ``index`` without fps) for folders, the left message's
    log time (Unix seconds) for MCAP logs. ``left``/``right`` are ``uint8`` BGR
    ``(H, W, 3)`` or grey ``(H, W)`` arrays (see :mod:`cgavs.io.images`), or ``None``
    when that side could not be decoded; then ``error`` holds a short reason such as
    ``'corrupt_left'``, ``'corrupt_both'`` or ``'unreadable_right'`` (the good side, if
    any, is still there). ``left_name``/``right_name`` name the file (or
    ``topic@log_time_ns`` for MCAP). ``right_stamp`` is the right image's own time.
    ``left_path``/``right_path`` are the file each image came from (the image file for
    folders and globs, the log for MCAP), for error messages that name the file.
    """

    index: int
    stamp: float
    left: np.ndarray | None
    right: np.ndarray | None
    left_name: str
    right_name: str
    error: str | None = None
    right_stamp: float | None = None
    left_path: str | None = None
    right_path: str | None = None

    @property
    def ok(self) -> bool:
        """True when both images are there and no error was recorded."""
        return self.error is None and self.left is not None and self.right is not None


@dataclass(frozen=True)
class SourceStats:
    """Counters of one pass over a source (a snapshot; see :attr:`StereoSource.stats`).

    - ``paired``: frames yielded so far (including frames with ``error`` set);
    - ``unpaired_left`` / ``unpaired_right``: images/messages without a partner (a file
      name on one side only; a message with no partner within the tolerance);
    - ``dropped``: images/messages outside ``start``/``end``;
    - ``decode_errors``: images that could not be decoded (each side counts once);
    - ``skipped_files``: non-image files ignored in the input folders;
    - ``ambiguous_pairs``: MCAP pairs whose left and right log times are more than a quarter of
      the frame period apart (:data:`cgavs.io.stamp_pairing.AMBIGUOUS_FRACTION`): jitter can
      give such an image the wrong partner; 0 for folders;
    - ``stopped``: why reading stopped early (truncated or corrupt log), else ``None``.
    """

    paired: int = 0
    unpaired_left: int = 0
    unpaired_right: int = 0
    dropped: int = 0
    decode_errors: int = 0
    skipped_files: int = 0
    stopped: str | None = None
    ambiguous_pairs: int = 0

    def as_dict(self) -> dict[str, int | str | None]:
        """The counters as a plain dict (for JSON summaries)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass
class _Counters:
    """Mutable counters behind :class:`SourceStats` (private)."""

    paired: int = 0
    unpaired_left: int = 0
    unpaired_right: int = 0
    dropped: int = 0
    decode_errors: int = 0
    skipped_files: int = 0
    stopped: str | None = None
    ambiguous_pairs: int = 0
    extra: dict[str, int] = field(default_factory=dict)

    def snapshot(self) -> SourceStats:
        return SourceStats(
            self.paired,
            self.unpaired_left,
            self.unpaired_right,
            self.dropped,
            self.decode_errors,
            self.skipped_files,
            self.stopped,
            self.ambiguous_pairs,
        )


class SourceTruncated(InputError):
    """A log that ends early or is corrupt part-way; raised by the iterator after the
    last good frame, so every frame yielded before it is valid.

    ``pairs`` is the number of frames yielded before the failure, ``stamp`` the last
    yielded frame's stamp (``None`` if none), ``offset`` the byte offset reached (if known).
    """

    def __init__(
        self, path: str, message: str, *, pairs: int, stamp: float | None, offset: int | None
    ) -> None:
        self.pairs = pairs
        self.stamp = stamp
        self.offset = offset
        super().__init__(path, message)


class StereoSource(ABC):
    """Iterable of :class:`StereoFrame`; also a context manager (closes open files).

    Iterating again starts a new pass (and resets :attr:`stats`). ``len()`` works when the
    number of pairs is known in advance (folders, globs); otherwise it raises
    ``TypeError`` and :attr:`length` is ``None`` (:attr:`length_hint` may still give an
    estimate for a progress bar).
    """

    def __init__(self, description: str) -> None:
        self._description = description
        self._counters = _Counters()

    @property
    def description(self) -> str:
        """One line saying what is being read (for summaries and logs)."""
        return self._description

    @property
    def stats(self) -> SourceStats:
        """Counters of the current (or last) pass."""
        return self._counters.snapshot()

    @property
    def length(self) -> int | None:
        """Number of frames a full pass yields, when known in advance."""
        return None

    @property
    def length_hint(self) -> int | None:
        """Best estimate of the number of frames (exact when :attr:`length` is known)."""
        return self.length

    @property
    def warning(self) -> str | None:
        """A line about the input as a whole for the user (no ``cgavs: warning:`` prefix), or
        ``None``; sources override it."""
        return None

    @property
    def warnings(self) -> tuple[str, ...]:
        """Every such line (:attr:`warning` here; the MCAP source adds its pairing check)."""
        return (self.warning,) if self.warning else ()

    def __len__(self) -> int:
        n = self.length
        if n is None:
            raise TypeError(f"the number of frames of {self._description} is not known")
        return n

    def __bool__(self) -> bool:
        return True

    @abstractmethod
    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the frames of one pass."""

    def close(self) -> None:
        """Release open files (a no-op for folder sources)."""
        self._closed = True

    def __enter__(self) -> StereoSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def combine_errors(left: str | None, right: str | None) -> str | None:
    """Merge per-side reasons: ``('corrupt', None) -> 'corrupt_left'``,
    ``('corrupt', 'corrupt') -> 'corrupt_both'``, mixed -> ``'corrupt_left+unreadable_right'``.
    """
    if left is None and right is None:
        return None
    if left == right:
        return f"{left}_both"
    parts = [f"{left}_left"] if left else []
    parts += [f"{right}_right"] if right else []
    return "+".join(parts)
