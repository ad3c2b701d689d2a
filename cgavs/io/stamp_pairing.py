"""Streaming left/right pairing by timestamp, in memory bounded by the tolerance window.

Rule (greedy, like an approximate-time synchroniser with one partner per message): take
the earliest waiting message ``a`` of either side and the earliest waiting message ``b``
of the other side (``t_a <= t_b``).

- ``t_b - t_a > tol``: ``a`` can have no partner (every later message of the other side is
  at least as late as ``b``) -> ``a`` is unpaired.
- else, if the next message ``a2`` of ``a``'s side is strictly closer to ``b``,
  ``a`` is unpaired (``b`` goes to ``a2`` or later); otherwise ``(a, b)`` is a pair.

A decision is taken only when the messages it depends on are known: a side's future
messages are assumed no earlier than the latest time seen on that side (per-topic time
order, which holds for recorded logs) or, when ``ordered`` is true (input in global
log-time order, as the indexed MCAP reader gives), than the latest time seen at all. Each
side waits in a queue of at most ``max_queue`` items; on overflow the oldest is declared
unpaired, which bounds memory even when one camera stops sending.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")

LEFT, RIGHT = 0, 1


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
