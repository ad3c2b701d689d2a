"""Streaming left/right pairing by timestamp, in memory bounded by the tolerance window.

Rule (greedy, like an approximate-time synchroniser with one partner per message): take
the earliest waiting message ``a`` of either side and the earliest waiting message ``b``
of the other side (``t_a <= t_b``).

- ``t_b - t_a > tol``: ``a`` can have no partner (every later message of the other side is
  at least as late as ``b``) -> ``a`` is unpaired.
- else, if the next message ``a2`` of ``a``'s side is strictly closer to ``b``,
  ``a`` is unpaired (``b`` goes to ``a2`` or later); otherwise ``(a, b)`` is a pair.

Ties are decided by time order, never by chance: a gap equal to the tolerance pairs; a ``b``
as far from ``a2`` as from ``a`` goes to ``a``, the earlier one; messages of both sides at the
same time take the left one as ``a``. So with the right camera exactly half a period late
(left ``0, P, 2P``, right ``P/2, 3P/2``) every right message pairs with the left message
*before* it, and with it exactly half a period early (right ``0, P``, left ``P/2, 3P/2``) every
left message pairs with the right one before it: the first message of the stream sets the
chain. Both are pairs of images half a frame apart; :func:`ambiguous_offset` tells.

A decision is taken only when the messages it depends on are known: a side's future
messages are assumed no earlier than the latest time seen on that side (per-topic time
order, which holds for the log times of recorded logs; capture stamps read from the messages
are put back in order first by :func:`reorder_sides`) or, when ``ordered`` is true (input in global
log-time order, as the indexed MCAP reader gives), than the latest time seen at all. Each
side waits in a queue of at most ``max_queue`` items; on overflow the oldest is declared
unpaired, which bounds memory even when one camera stops sending.

Ambiguity. With the right camera offset by ``d`` from the left one (``0 <= d <= P/2``, ``P``
the frame period) a right message's own partner is ``d`` away and the other left neighbour
``P - d``; the margin ``P - 2d`` shrinks to zero at ``d = P/2``, where stamp jitter of
``(P - 2d)/2`` swaps partners and any partner is an image half a frame away in time (a moving
object gives a wrong 3D line). :func:`ambiguous_offset` flags offsets above
:data:`AMBIGUOUS_FRACTION` of the period.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")

LEFT, RIGHT = 0, 1

#: offsets ``d`` above this fraction of the frame period ``P`` make the pairing ambiguous. At
#: ``d <= P/4`` the wrong neighbour (``P - d``) is at least three times as far as the partner
#: and a swap needs jitter of at least ``(P - 2d)/2 >= P/4`` (a quarter frame, far more than
#: any recorder's); it is also the midpoint between synchronised cameras (``d = 0``) and a tie
#: (``d = P/2``). Normal logs are far below it: a few ms at 10-30 fps is 0.01-0.2 P, and
#: ``cgavs synth scenes`` logs are at most 0.1 P (``RIGHT_OFFSET_MAX_FRACTION``).
AMBIGUOUS_FRACTION = 0.25


@dataclass(frozen=True)
class Paired(Generic[T]):
    """A matched pair (``left``, ``right`` are the items given to :func:`pair_stream`)."""

    left_time: int
    left: T
    right_time: int
    right: T


@dataclass(frozen=True)
class Unpaired(Generic[T]):
    """A message that found no partner; ``side`` is :data:`LEFT` or :data:`RIGHT`."""

    side: int
    time: int
    item: T


def median_period(times: Iterable[int]) -> float | None:
    """Median difference of consecutive (sorted) times, or ``None`` with fewer than two."""
    t = np.sort(np.fromiter(times, dtype=np.int64))
    if t.size < 2:
        return None
    return float(np.median(np.diff(t)))


def nearest_offsets(left_times: Iterable[int], right_times: Iterable[int]) -> np.ndarray:
    """Distance from each right time to the nearest left time (``int64``, same unit), for the
    right times within the span of the left ones (a right message before the first or after
    the last left one has only one neighbour: not a measure of the offset); empty when no
    right time is in that span."""
    left = np.sort(np.fromiter(left_times, dtype=np.int64))
    right = np.fromiter(right_times, dtype=np.int64)
    if left.size == 0:
        return np.empty(0, dtype=np.int64)
    right = right[(right >= left[0]) & (right <= left[-1])]
    after = np.searchsorted(left, right).clip(0, left.size - 1)  # first left >= right
    before = (after - 1).clip(0)
    return np.minimum(np.abs(left[after] - right), np.abs(right - left[before]))


def ambiguous_offset(left_times: Iterable[int], right_times: Iterable[int],
                     period: float | None) -> float | None:
    """The median of :func:`nearest_offsets` when it exceeds :data:`AMBIGUOUS_FRACTION` of
    ``period`` (pairing by time is then ambiguous, see the module docstring), else ``None``
    (also without a period or without a right time inside the left times' span)."""
    if period is None or not period > 0:
        return None
    offsets = nearest_offsets(left_times, right_times)
    if offsets.size == 0:
        return None
    median = float(np.median(offsets))
    return median if median > AMBIGUOUS_FRACTION * period else None


class _Pairer(Generic[T]):
    def __init__(self, tolerance: float, ordered: bool, max_queue: int) -> None:
        self.tol = tolerance
        self.ordered = ordered
        self.max_queue = max_queue
        self.queues: tuple[deque[tuple[int, T]], deque[tuple[int, T]]] = (deque(), deque())
        self.last = [None, None]  # latest time seen per side
        self.latest: int | None = None
        self.done = False

    def _floor(self, side: int) -> float:
        """No future message of ``side`` is earlier than this."""
        if self.done:
            return float("inf")
        bounds = [t for t in (self.last[side], self.latest if self.ordered else None) if t is not None]
        return max(bounds) if bounds else float("-inf")

    def push(self, side: int, time: int, item: T) -> Iterator[Paired[T] | Unpaired[T]]:
        self.queues[side].append((time, item))
        self.last[side] = time if self.last[side] is None else max(self.last[side], time)
        self.latest = time if self.latest is None else max(self.latest, time)
        yield from self._resolve()
        for s in (LEFT, RIGHT):
            while len(self.queues[s]) > self.max_queue:
                t, it = self.queues[s].popleft()
                yield Unpaired(s, t, it)

    def finish(self) -> Iterator[Paired[T] | Unpaired[T]]:
        self.done = True
        yield from self._resolve()

    def _resolve(self) -> Iterator[Paired[T] | Unpaired[T]]:
        ql, qr = self.queues
        while ql or qr:
            if not (ql and qr):
                side = LEFT if ql else RIGHT
                t, it = self.queues[side][0]
                if self._floor(1 - side) - t > self.tol:
                    self.queues[side].popleft()
                    yield Unpaired(side, t, it)
                    continue
                return
            side = LEFT if ql[0][0] <= qr[0][0] else RIGHT
            qa, qb = self.queues[side], self.queues[1 - side]
            ta, tb = qa[0][0], qb[0][0]
            gap = tb - ta
            if gap > self.tol:
                yield Unpaired(side, *qa.popleft())
                continue
            if len(qa) >= 2:
                better = abs(qa[1][0] - tb) < gap
            elif self._floor(side) - tb >= gap:
                better = False  # any later message of a's side is at least as far from b
            else:
                return  # wait for a's next message
            if better:
                yield Unpaired(side, *qa.popleft())
                continue
            (t_a, it_a), (t_b, it_b) = qa.popleft(), qb.popleft()
            if side == LEFT:
                yield Paired(t_a, it_a, t_b, it_b)
            else:
                yield Paired(t_b, it_b, t_a, it_a)


def pair_stream(
    messages: Iterable[tuple[int, int, T]],
    tolerance: float,
    *,
    ordered: bool = False,
    max_queue: int = 64,
) -> Iterator[Paired[T] | Unpaired[T]]:
    """Pair ``(side, time, item)`` messages (times in any integer unit, ``tolerance`` in the
    same unit) and yield :class:`Paired` / :class:`Unpaired` events as soon as they are
    decided; the remaining queue is resolved when ``messages`` ends. See the module
    docstring for the rule.
    """
    pairer: _Pairer[T] = _Pairer(float(tolerance), ordered, max_queue)
    for side, time, item in messages:
        yield from pairer.push(side, time, item)
    yield from pairer.finish()


def reorder_sides(
    messages: Iterable[tuple[int, int, T]],
    window: int,
    late: Callable[[int, int, T], None],
) -> Iterator[tuple[int, int, T]]:
    """Put each side's ``(side, time, item)`` messages back in time order within ``window``
    messages of that side, which is what :func:`pair_stream` assumes of each side.

    Each side holds up to ``window`` messages and yields its earliest when one more comes (ties
    keep the input order); at the end both are emptied in time order. A message earlier than
    one its side has already yielded (out of order by more than the window) is not yielded but
    given to ``late(side, time, item)``. At most ``2 * window`` items are held. Only the order
    within a side is restored: the two sides may come out interleaved in any way, as
    :func:`pair_stream` with ``ordered=False`` allows.
    """
    heaps: tuple[list[tuple[int, int, T]], list[tuple[int, int, T]]] = ([], [])
    last: list[int | None] = [None, None]  # per side, the time last yielded

    def pop(side: int) -> tuple[int, int, T] | None:
        time, _n, item = heapq.heappop(heaps[side])
        if last[side] is not None and time < last[side]:
            late(side, time, item)
            return None
        last[side] = time
        return side, time, item

    for n, (side, time, item) in enumerate(messages):
        heapq.heappush(heaps[side], (time, n, item))
        if len(heaps[side]) > window and (out := pop(side)) is not None:
            yield out
    while heaps[LEFT] or heaps[RIGHT]:
        side = LEFT if heaps[LEFT] and (not heaps[RIGHT] or heaps[LEFT][0] <= heaps[RIGHT][0]) else RIGHT
        if (out := pop(side)) is not None:
            yield out
