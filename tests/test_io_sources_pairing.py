"""Timestamp pairing (pure logic) and constant memory of MCAP sources on long logs."""

from __future__ import annotations

import tracemalloc

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cgavs.io.sources import open_stereo_source
from cgavs.io.stamp_pairing import LEFT, RIGHT, Paired, Unpaired, median_period, pair_stream

P = 1000  # frame period in arbitrary integer time units


@st.composite
def schedules(draw):
    """Frames 0..n-1; each side drops some; jitter below P/5 so that the true partner is the
    only message within P/2 (the truth is known without running any pairing)."""
    n = draw(st.integers(1, 40))
    drop_l = draw(st.sets(st.integers(0, n - 1)))
    drop_r = draw(st.sets(st.integers(0, n - 1)))
    jitter = st.integers(-P // 5, P // 5)
    left = [(LEFT, i * P + draw(jitter), i) for i in range(n) if i not in drop_l]
    right = [(RIGHT, i * P + draw(jitter), i) for i in range(n) if i not in drop_r]
    seed = draw(st.integers(0, 2**31))
    return n, drop_l, drop_r, left, right, seed


def _merge_randomly(left, right, seed):
    """Interleave two per-side time-ordered lists in a random (not time-sorted) way."""
    rng = np.random.default_rng(seed)
    out, i, j = [], 0, 0
    while i < len(left) or j < len(right):
        if j >= len(right) or (i < len(left) and rng.random() < 0.5):
            out.append(left[i])
            i += 1
        else:
            out.append(right[j])
            j += 1
    return out


@settings(max_examples=150, deadline=None)
@given(schedules(), st.booleans())
def test_pairs_are_exactly_the_frames_seen_by_both_cameras(schedule, ordered):
    n, drop_l, drop_r, left, right, seed = schedule
    if ordered:
        messages = sorted(left + right, key=lambda m: (m[1], m[0]))
    else:
        messages = _merge_randomly(left, right, seed)
    events = list(pair_stream(messages, P / 2, ordered=ordered, max_queue=10_000))
    pairs = [(e.left, e.right) for e in events if isinstance(e, Paired)]
    both = [i for i in range(n) if i not in drop_l and i not in drop_r]
    assert pairs == [(i, i) for i in both]
    unpaired = sorted((e.side, e.item) for e in events if isinstance(e, Unpaired))
    assert unpaired == sorted([(LEFT, i) for i in drop_r - drop_l] +
                              [(RIGHT, i) for i in drop_l - drop_r])


def test_closer_next_message_wins():
    # L at 0 and 40, R at 50, tolerance 60: both L are within tolerance, 40 is closer.
    events = list(pair_stream([(LEFT, 0, "a"), (LEFT, 40, "b"), (RIGHT, 50, "c")], 60))
    assert [type(e).__name__ for e in events] == ["Unpaired", "Paired"]
    assert events[1].left == "b" and events[0].item == "a"


def test_decisions_stream_out_and_queues_stay_bounded():
    """One camera silent for a long time: events come out while input is still being read,
    and no queue holds more than max_queue messages."""
    consumed = 0

    def feed():
        nonlocal consumed
        for i in range(5000):  # left only, in file order (no global order known)
            consumed += 1
            yield LEFT, i * P, i
        for i in range(5000, 5010):
            consumed += 1
            yield LEFT, i * P, i
            yield RIGHT, i * P + 3, i

    first_event_at = None
    counts = {"pair": 0, "unpaired": 0}
    for e in pair_stream(feed(), P / 2, ordered=False, max_queue=32):
        if first_event_at is None:
            first_event_at = consumed
        counts["pair" if isinstance(e, Paired) else "unpaired"] += 1
    assert first_event_at <= 33
    assert counts == {"pair": 10, "unpaired": 5000}


def test_median_period():
    assert median_period([0, 10, 20, 35, 45]) == 10
    assert median_period([5]) is None


# ---------------------------------------------------------------------------------------------
# memory of a whole MCAP pass does not grow with the log


def _long_log(path, n):
    from test_io_sources_mcap import raw_fields, stereo_messages, write_ros2

    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (48, 64), dtype=np.uint8)
    fields = raw_fields(img, "mono8")
    return write_ros2(path, stereo_messages(n, lambda i: ("raw", fields), lambda i: ("raw", fields)),
                      chunk_size=64 * 1024)


def _peak_of_one_pass(path):
    tracemalloc.start()
    try:
        with open_stereo_source(path) as src:
            count = sum(1 for frame in src if frame.ok)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return count, peak


def test_peak_memory_does_not_grow_with_log_length(tmp_path):
    short, long = _long_log(tmp_path / "short.mcap", 150), _long_log(tmp_path / "long.mcap", 900)
    data = long.read_bytes()
    cut = tmp_path / "long_no_summary.mcap"  # linear-read fallback path
    cut.write_bytes(data[: len(data) - 200])
    _peak_of_one_pass(short)  # warm-up: imports, generated decoders, caches
    n_short, peak_short = _peak_of_one_pass(short)
    n_long, peak_long = _peak_of_one_pass(long)
    assert (n_short, n_long) == (150, 900)
    # 900 pairs of 3 kB images are 5.5 MB of pixels and 86 chunks; a pass holds about one
    # 64 kB chunk and 24 bytes per chunk of index. (mcap's SeekingReader: +1.5 kB per chunk.)
    assert peak_long < 1.1 * peak_short + 32 * 1024, (peak_short, peak_long)
    assert peak_long < 1_000_000
    tracemalloc.start()
    try:
        n_cut = 0
        try:
            for frame in open_stereo_source(cut):
                n_cut += frame.ok
        except Exception:  # noqa: BLE001 - the truncation is reported at the end, expected
            pass
        _, peak_cut = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert n_cut >= 890 and peak_cut < 1.1 * peak_short + 64 * 1024, (peak_short, peak_cut)
