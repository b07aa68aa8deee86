"""Sliding analysis window over accelerometer chunks, with gap detection.

Chunks (``ring_sensor_msgs/AccelChunk`` as plain data: first_sample_index, sample_rate,
samples of the vibration axis, saturated_count, stamp of the first sample, sequence,
sensor range) are appended to a buffer indexed by the absolute sample index. Every
``hop`` samples a window of the last ``window`` samples is yielded.

Gaps are never papered over:

* ``first_sample_index`` ahead of the expected index -> the missing samples are stored as
  NaN (a gap longer than a window resets the buffer); every window that contains them
  carries FLAG_GAP and ``n_missing``.
* ``sequence`` jump while the sample index is contiguous, or a stamp that disagrees with
  the sample clock by more than ``stamp_tolerance``: the source contradicts itself, so a
  *discontinuity* is recorded at that sample and every window spanning it carries FLAG_GAP.
* index going backwards: a duplicate/overlap is dropped (counted); a jump back by more
  than a window or to index 0, or a change of sample rate, is a source restart and resets
  the buffer (counted).

A window with a gap can be analysed on its longest contiguous part
(:meth:`AnalysisWindow.contiguous_part`) or as a whole with the missing samples masked
(the spectral fit accepts NaN); either way the flag stays on the result.
"""

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .flags import FLAG_GAP, FLAG_SATURATED

__all__ = ['Chunk', 'AnalysisWindow', 'WindowStats', 'SlidingWindow']


@dataclass
class Chunk:
    """One block of uniformly sampled accelerometer data (one axis)."""

    first_sample_index: int
    sample_rate: float                 # [Hz]
    samples: np.ndarray                # [m/s^2]
    saturated_count: int = 0
    stamp: float = None                # [s] time of the first sample (None = unknown)
    sequence: int = None               # chunk counter of the source (None = unknown)
    range: float = 0.0                 # [m/s^2] sensor full scale (0 = unknown)


@dataclass
class AnalysisWindow:
    """A window of ``len(samples)`` samples ending at absolute index ``end_index``."""

    samples: np.ndarray                # float64, NaN = missing
    start_index: int
    sample_rate: float
    end_stamp: float                   # [s] time of the LAST sample (None if unknown)
    flags: int = 0                     # FLAG_GAP / FLAG_SATURATED
    n_missing: int = 0
    saturated_count: int = 0           # from the chunks' saturated_count (overlapping chunks)
    discontinuities: tuple = ()        # offsets in the window where continuity is doubtful
    clip_level: float = 0.0            # sensor range of the newest chunk

    @property
    def end_index(self):
        return self.start_index + len(self.samples) - 1

    @property
    def duration(self):
        return len(self.samples) / self.sample_rate

    def contiguous_part(self):
        """(samples, start_index, end_stamp) of the longest run without gap/discontinuity."""
        x = self.samples
        bad = ~np.isfinite(x)
        cuts = set(self.discontinuities)
        best = (0, 0)
        start = 0
        for i in range(len(x) + 1):
            if i == len(x) or bad[i]:
                if i - start > best[1] - best[0]:
                    best = (start, i)
                start = i + 1
            elif i in cuts:
                if i - start > best[1] - best[0]:
                    best = (start, i)
                start = i
        a, b = best
        end_stamp = None
        if self.end_stamp is not None:
            end_stamp = self.end_stamp - (len(x) - b) / self.sample_rate
        return x[a:b], self.start_index + a, end_stamp


@dataclass
class WindowStats:
    """Counters for diagnostics."""

    chunks: int = 0
    samples: int = 0
    gaps: int = 0                  # index jumps forward
    missing_samples: int = 0       # samples lost in those jumps
    sequence_jumps: int = 0
    stamp_jumps: int = 0
    overlaps: int = 0              # duplicate samples dropped
    resets: int = 0                # source restarts / rate changes / long gaps
    windows: int = 0
    skipped_windows: int = 0       # windows not yielded because of max_windows_per_push
    saturated_samples: int = 0
    extra: dict = field(default_factory=dict)


class SlidingWindow:
    """Buffer fed with :class:`Chunk` objects that yields :class:`AnalysisWindow` objects.

    window_duration: [s] window length. hop_duration: [s] between window ends (1 / output
    rate). stamp_tolerance: [s] allowed disagreement between a chunk's stamp and the
    sample clock before it counts as a discontinuity (None: do not check stamps).
    max_windows_per_push: yield at most this many (the newest) windows per chunk; older
    due windows are skipped and counted (None: all).
    """

    def __init__(self, window_duration, hop_duration, stamp_tolerance=0.02,
                 max_windows_per_push=None):
        if not (window_duration > 0):
            raise ValueError(f'window_duration must be > 0 s, got {window_duration}')
        if not (hop_duration > 0):
            raise ValueError(f'hop_duration must be > 0 s, got {hop_duration}')
        if stamp_tolerance is not None and not (stamp_tolerance > 0):
            raise ValueError(f'stamp_tolerance must be > 0 s or None, got {stamp_tolerance}')
        self.window_duration = float(window_duration)
        self.hop_duration = float(hop_duration)
        self.stamp_tolerance = stamp_tolerance
        self.max_windows_per_push = max_windows_per_push
        self.stats = WindowStats()
        self._clear()

    # -- state -------------------------------------------------------------------------
    def _clear(self):
        self._fs = None
        self._buf = np.empty(0)
        self._buf_start = None        # absolute index of _buf[0]
        self._next_index = None       # expected first_sample_index of the next chunk
        self._next_end = None         # absolute index of the last sample of the next window
        self._seq = None
        self._chunks = deque()        # (start, n, stamp, saturated_count)
        self._disc = deque()          # absolute indices i: continuity between i-1 and i doubtful
        self._range = 0.0

    def reset(self):
        """Drop the buffer (e.g. on a configuration change); keeps the statistics."""
        self._clear()

    @property
    def sample_rate(self):
        return self._fs

    @property
    def window_samples(self):
        return None if self._fs is None else max(8, int(round(self.window_duration * self._fs)))

    @property
    def hop_samples(self):
        return None if self._fs is None else max(1, int(round(self.hop_duration * self._fs)))

    def _start(self, chunk):
        self._fs = float(chunk.sample_rate)
        self._buf = np.empty(0)
        self._buf_start = int(chunk.first_sample_index)
        self._next_index = self._buf_start
        self._next_end = self._buf_start + self.window_samples - 1
        self._chunks.clear()
        self._disc.clear()

    # -- feeding -----------------------------------------------------------------------
    def push(self, chunk):
        """Append a chunk; return the list of windows that became complete."""
        fs = float(chunk.sample_rate)
        if not (np.isfinite(fs) and fs > 0):
            raise ValueError(f'sample_rate must be > 0 Hz, got {chunk.sample_rate}')
        x = np.asarray(chunk.samples, dtype=float).ravel()
        first = int(chunk.first_sample_index)
        st = self.stats
        st.chunks += 1
        if x.size == 0:
            self._seq = chunk.sequence if chunk.sequence is not None else self._seq
            return []
        discontinuity = False
        if self._fs is None:
            self._start(chunk)
        elif fs != self._fs:
            st.resets += 1
            st.extra['last_reset'] = f'sample rate changed {self._fs} -> {fs} Hz'
            self._start(chunk)
        else:
            expected = self._next_index
            if first > expected:
                gap = first - expected
                st.gaps += 1
                st.missing_samples += gap
                if gap >= self.window_samples:
                    st.resets += 1
                    st.extra['last_reset'] = f'gap of {gap} samples'
                    self._start(chunk)
                else:
                    self._append(np.full(gap, np.nan), expected, None, 0)
            elif first < expected:
                back = expected - first
                if first == 0 or back > self.window_samples:
                    st.resets += 1
                    st.extra['last_reset'] = f'sample index went back by {back} (source restart)'
                    self._start(chunk)
                else:
                    # duplicate delivery / overlap: keep only the new samples
                    drop = min(back, x.size)
                    st.overlaps += drop
                    if drop == x.size:
                        self._seq = chunk.sequence if chunk.sequence is not None else self._seq
                        return []
                    x = x[drop:]
                    first += drop
                    if chunk.stamp is not None:
                        chunk = Chunk(first, fs, x, chunk.saturated_count,
                                      chunk.stamp + drop / fs, chunk.sequence, chunk.range)
            else:
                # contiguous by index: cross-check the sequence and the stamp
                if (chunk.sequence is not None and self._seq is not None
                        and int(chunk.sequence) != self._seq + 1):
                    st.sequence_jumps += 1
                    discontinuity = True
                if self.stamp_tolerance is not None and chunk.stamp is not None and self._chunks:
                    s0, n0, t0, _ = self._chunks[-1]
                    if t0 is not None:
                        predicted = t0 + (first - s0) / fs
                        if abs(chunk.stamp - predicted) > self.stamp_tolerance:
                            st.stamp_jumps += 1
                            discontinuity = True
        if chunk.sequence is not None:
            self._seq = int(chunk.sequence)
        if discontinuity and self._buf.size:
            self._disc.append(first)
        self._range = float(chunk.range or 0.0)
        st.samples += x.size
        st.saturated_samples += int(chunk.saturated_count or 0)
        self._append(x, first, chunk.stamp, int(chunk.saturated_count or 0))
        return self._emit()

    def _append(self, x, first, stamp, saturated):
        if self._buf.size == 0:
            self._buf_start = first
        self._buf = np.concatenate([self._buf, x])
        self._next_index = first + x.size
        self._chunks.append((first, x.size, stamp, saturated))

    def _emit(self):
        n = self.window_samples
        hop = self.hop_samples
        last = self._next_index - 1
        due = []
        while self._next_end <= last:
            due.append(self._next_end)
            self._next_end += hop
        if self.max_windows_per_push is not None and len(due) > self.max_windows_per_push:
            self.stats.skipped_windows += len(due) - self.max_windows_per_push
            due = due[-self.max_windows_per_push:]
        out = [self._window(e, n) for e in due if e - n + 1 >= self._buf_start]
        self.stats.windows += len(out)
        self._trim(n)
        return out

    def _window(self, end, n):
        start = end - n + 1
        a = start - self._buf_start
        x = self._buf[a:a + n].copy()
        n_missing = int(np.count_nonzero(~np.isfinite(x)))
        disc = tuple(int(d - start) for d in self._disc if start < d <= end)
        sat = 0
        end_stamp = None
        for s0, n0, t0, sc in self._chunks:
            if s0 <= end and s0 + n0 - 1 >= start:
                sat += sc
            if t0 is not None and s0 <= end <= s0 + n0 - 1:
                end_stamp = t0 + (end - s0) / self._fs
        if end_stamp is None:
            # the last sample is in a NaN filler: extrapolate from the newest stamped chunk
            for s0, n0, t0, _ in reversed(self._chunks):
                if t0 is not None:
                    end_stamp = t0 + (end - s0) / self._fs
                    break
        flags = 0
        if n_missing or disc:
            flags |= FLAG_GAP
        if sat:
            flags |= FLAG_SATURATED
        return AnalysisWindow(samples=x, start_index=start, sample_rate=self._fs,
                              end_stamp=end_stamp, flags=flags, n_missing=n_missing,
                              saturated_count=sat, discontinuities=disc, clip_level=self._range)

    def _trim(self, n):
        keep_from = self._next_end - n + 1        # first sample the next window needs
        drop = keep_from - self._buf_start
        if drop > 0:
            drop = min(drop, self._buf.size)
            self._buf = self._buf[drop:]
            self._buf_start += drop
        while self._chunks and self._chunks[0][0] + self._chunks[0][1] <= self._buf_start:
            self._chunks.popleft()
        while self._disc and self._disc[0] <= self._buf_start:
            self._disc.popleft()
