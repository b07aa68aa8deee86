"""Sliding window: hop, stamps of the last sample, gap/sequence/stamp detection."""

import numpy as np
import pytest

from ring_sensor_estimator.core.flags import FLAG_GAP, FLAG_SATURATED
from ring_sensor_estimator.core.window import Chunk, SlidingWindow

FS = 1000.0


def chunks(n_chunks, size, start_index=0, t0=10.0, seq0=0):
    for k in range(n_chunks):
        first = start_index + k * size
        x = np.arange(first, first + size, dtype=float)   # sample value = its index
        yield Chunk(first, FS, x, 0, t0 + (first - start_index) / FS, seq0 + k)


def test_windows_at_hop_with_last_sample_stamp_and_contents():
    sw = SlidingWindow(window_duration=0.2, hop_duration=0.05)
    out = []
    for c in chunks(10, 100):
        out += sw.push(c)
    # 1000 samples, window 200, hop 50: ends at 199, 249, ..., 999 -> 17 windows
    assert [w.end_index for w in out] == list(range(199, 1000, 50))
    for w in out:
        assert len(w.samples) == 200
        np.testing.assert_array_equal(w.samples, np.arange(w.start_index, w.end_index + 1))
        assert w.end_stamp == pytest.approx(10.0 + w.end_index / FS)
        assert w.flags == 0
    assert sw.stats.gaps == 0 and sw.stats.windows == 17


def test_output_rate_faster_than_chunk_rate_yields_several_windows_per_chunk():
    sw = SlidingWindow(0.2, 0.01)            # 100 Hz output, 5 Hz chunks
    got = [len(sw.push(c)) for c in chunks(4, 200)]
    assert got == [1, 20, 20, 20]


def test_index_gap_is_nan_filled_and_flagged_until_it_leaves_the_window():
    sw = SlidingWindow(0.2, 0.05)
    cs = list(chunks(12, 100))
    del cs[5]                                # samples 500..599 lost (and sequence jumps)
    out = []
    for c in cs:
        out += sw.push(c)
    assert sw.stats.gaps == 1 and sw.stats.missing_samples == 100
    for w in out:
        overlaps = w.start_index <= 599 and w.end_index >= 500
        assert bool(w.flags & FLAG_GAP) == overlaps, w.end_index
        if overlaps:
            lost = min(w.end_index, 599) - max(w.start_index, 500) + 1
            assert w.n_missing == lost
            assert np.isnan(w.samples).sum() == lost
    # the stamp of a window ending inside data after the gap is the data's own stamp
    w = [w for w in out if w.end_index == 649][0]
    assert w.end_stamp == pytest.approx(10.0 + 0.649)
    # the contiguous part of a gapped window is the longest clean run
    x, start, stamp = w.contiguous_part()
    assert start == 450 and len(x) == 50 and stamp == pytest.approx(10.499)


def test_long_gap_resets_the_buffer():
    sw = SlidingWindow(0.2, 0.05)
    cs = list(chunks(10, 100))
    for c in cs[:3]:
        sw.push(c)
    out = []
    for c in chunks(5, 100, start_index=5000, t0=20.0, seq0=3):
        out += sw.push(c)
    assert sw.stats.resets == 1 and sw.stats.gaps == 1
    assert out[0].start_index == 5000 and out[0].flags == 0


def test_sequence_jump_with_contiguous_index_is_a_discontinuity():
    sw = SlidingWindow(0.2, 0.05)
    cs = list(chunks(6, 100))
    for c in cs[3:]:
        c.sequence += 5                       # chunks 3.. renumbered: a jump at sample 300
    out = []
    for c in cs:
        out += sw.push(c)
    assert sw.stats.sequence_jumps == 1
    flagged = [w.end_index for w in out if w.flags & FLAG_GAP]
    assert flagged == [e for e in range(199, 600, 50) if e - 199 < 300 <= e]
    w = [w for w in out if w.flags & FLAG_GAP][0]
    assert 300 - w.start_index in w.discontinuities


def test_stamp_jump_with_contiguous_index_is_a_discontinuity():
    sw = SlidingWindow(0.2, 0.05, stamp_tolerance=0.005)
    cs = list(chunks(6, 100))
    for c in cs[3:]:
        c.stamp += 0.5                        # clock jumps by 0.5 s at sample 300
    out = []
    for c in cs:
        out += sw.push(c)
    assert sw.stats.stamp_jumps == 1
    assert any(w.flags & FLAG_GAP for w in out)
    # small jitter is tolerated
    sw2 = SlidingWindow(0.2, 0.05, stamp_tolerance=0.005)
    for k, c in enumerate(chunks(6, 100)):
        c.stamp += 0.002 * (-1) ** k
        assert not any(w.flags for w in sw2.push(c))


def test_duplicates_dropped_and_restart_resets():
    sw = SlidingWindow(0.2, 0.05)
    cs = list(chunks(4, 100))
    out = []
    for c in cs:
        out += sw.push(c)
    out += sw.push(cs[-1])                    # duplicate delivery
    assert sw.stats.overlaps == 100
    assert all(w.flags == 0 for w in out)
    sw.push(Chunk(0, FS, np.zeros(100), 0, 30.0, 0))    # source restarted
    assert sw.stats.resets == 1
    sw.push(Chunk(0, 2 * FS, np.zeros(100), 0, 31.0, 1))  # rate change
    assert sw.stats.resets == 2


def test_saturated_count_flags_overlapping_windows():
    sw = SlidingWindow(0.2, 0.1)
    cs = list(chunks(6, 100))
    cs[2].saturated_count = 7
    out = []
    for c in cs:
        out += sw.push(c)
    for w in out:
        assert bool(w.flags & FLAG_SATURATED) == (w.start_index <= 299 and w.end_index >= 200)


def test_max_windows_per_push_skips_old_windows():
    sw = SlidingWindow(0.2, 0.01, max_windows_per_push=2)
    out = []
    for c in chunks(3, 300):
        out += sw.push(c)
    assert out[-1].end_index == 899
    assert sw.stats.skipped_windows > 0


def test_bad_arguments():
    with pytest.raises(ValueError, match='window_duration'):
        SlidingWindow(0.0, 0.05)
    with pytest.raises(ValueError, match='hop_duration'):
        SlidingWindow(0.2, -1)
    sw = SlidingWindow(0.2, 0.05)
    with pytest.raises(ValueError, match='sample_rate'):
        sw.push(Chunk(0, 0.0, np.zeros(10)))
