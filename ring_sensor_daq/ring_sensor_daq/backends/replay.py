"""Replay backend: recorded lab data from CSV or WAV, at real time or faster.

CSV: optional comment lines ``# sample_rate: 10000`` and ``# units: V`` (or ``m/s^2``)
before a header row; columns named ``x``, ``y``, ``z`` (the axes present), optionally
``t`` / ``time`` [s] and ``sample_index``. The sample rate is the ``sample_rate``
argument, else the comment, else derived from the time column (which must be uniform).
Values are parsed by numpy's C parser (``np.loadtxt``), which rounds like Python's
float(), so every sample is reproduced exactly.

WAV: the sample rate comes from the file; channel i is ``channel_axes[i]``. Float WAVs
are taken as-is in ``units``; integer PCM is scaled so that full scale (2**(bits-1)) is
``wav_full_scale`` units (uint8 is offset by 128 first).

``rate_factor``: 1 = real time, 2 = twice as fast, 0 = as fast as the reader reads.
``loop``: start again at the end (the sample index keeps increasing).

Files are streamed, not loaded: ``open()`` (called from the node's configure transition)
reads the header and parses only the first block (``BLOCK_BYTES`` of CSV text, or
``WAV_BLOCK_FRAMES`` frames of a memory-mapped WAV), so it takes milliseconds whatever
the length of the recording; the reader thread parses the following blocks as playback
needs them. Everything wrong in the first block (no rate, non-numeric value, NaN/inf
sample, ragged row) fails ``open()`` with a DeviceError naming the file and the line or
sample. A defect found later stops the replay just before the bad sample: every sample
before it is delivered, then ``failed`` holds the reason (the node reports it as ERROR
on /diagnostics) and nothing more is read.
"""

import csv
import math
import os
import time
import warnings
from collections import deque

import numpy as np

from ..device import Device, DeviceChunk, DeviceError, DeviceNotFound

AXIS_NAMES = ('x', 'y', 'z')

#: [bytes] CSV text parsed per block (about 10-20k rows, ~10 ms with numpy)
BLOCK_BYTES = 1 << 18
#: [frames] WAV frames checked/converted per block
WAV_BLOCK_FRAMES = 1 << 15


def check_rate(value, path, source):
    """-> value as a float [Hz]; DeviceError naming sample_rate, its source and the file
    unless it is a finite number > 0."""
    try:
        rate = float(value)
    except (TypeError, ValueError):
        rate = None
    if rate is None or not math.isfinite(rate) or rate <= 0:
        raise DeviceError(f'replay file {path!r}: sample_rate={value!r} ({source}) is invalid: '
                          'allowed a finite number > 0 Hz')
    return rate


class CsvReader:
    """A replay CSV as a stream of parsed blocks (samples of the axis columns, float64)."""

    def __init__(self, path, sample_rate=None, units=None, block_bytes=None):
        self.path, self.block_bytes = path, int(block_bytes or BLOCK_BYTES)
        try:
            self._f = open(path, newline='', encoding='utf-8')
        except OSError as exc:
            raise DeviceError(f'replay file {path!r} cannot be read: {exc}') from exc
        try:
            self._init(sample_rate, units)
        except Exception:
            self.close()
            raise

    def _init(self, sample_rate, units):
        path, meta = self.path, {}
        lineno, header = 0, None
        while header is None:
            line = self._readline()
            if not line:
                raise DeviceError(f'replay file {path!r}: no header row (need columns x, y '
                                  'and/or z)')
            lineno += 1
            s = line.strip()
            if not s:
                continue
            if s.startswith('#'):
                if ':' in s:
                    k, v = s[1:].split(':', 1)
                    meta[k.strip().lower()] = v.strip()
                continue
            header = [h.strip().lower() for h in next(csv.reader([line]))]
        self.header = header
        self.axes = tuple(a for a in AXIS_NAMES if a in header)
        if not self.axes:
            raise DeviceError(f'replay file {path!r}: header {header} has none of the columns '
                              'x, y, z')
        self._cols = [header.index(a) for a in self.axes]
        self._tcol = header.index('t') if 't' in header else \
            header.index('time') if 'time' in header else None
        self._body_offset, self._body_line = self._f.tell(), lineno
        self.rewind()
        if sample_rate:
            rate = check_rate(sample_rate, path, 'the sample_rate argument')
        elif 'sample_rate' in meta:
            rate = check_rate(meta['sample_rate'], path, "the file's '# sample_rate:' line")
        else:
            rate = None
        self._period = None          # set when the rate comes from the time column
        first, err, raw = self._parse_block(keep_raw=True)
        if err is not None:
            raise DeviceError(err)
        if first.shape[0] == 0:
            raise DeviceError(f'replay file {path!r}: no data rows after the header')
        if rate is None and self._tcol is not None and raw.shape[0] >= 2:
            t = raw[:, self._tcol]
            period = float(np.median(np.diff(t)))
            if not period > 0:       # NaN or not increasing
                raise DeviceError(f'replay file {path!r}: time column is not uniform; '
                                  'give sample_rate')
            if np.max(np.abs(np.diff(t) - period)) > 0.01 * period:
                raise DeviceError(f'replay file {path!r}: time column is not uniform; '
                                  'give sample_rate')
            self._period = period
            rate = check_rate(1.0 / period, path, f'from the {header[self._tcol]} column')
        if rate is None:
            raise DeviceError(f'replay file {path!r}: no sample rate (give sample_rate, a '
                              '"# sample_rate: <Hz>" line or a t column)')
        self.sample_rate = rate
        self.units = units or meta.get('units', 'V')
        self.first_index = int(raw[0, header.index('sample_index')]) \
            if 'sample_index' in header else 0
        self.first_block = first

    def _readline(self):
        try:
            return self._f.readline()
        except UnicodeDecodeError as exc:
            raise DeviceError(f'replay file {self.path!r} is not a UTF-8 text CSV: {exc}') \
                from exc

    def rewind(self):
        """Back to the first data row (loop)."""
        self._f.seek(self._body_offset)
        self._lineno = self._body_line      # number of the last line read
        self._t_prev = None
        self.eof = False

    def close(self):
        self._f.close()

    def next_block(self):
        """-> (samples (n, len(axes)), error or None). n = 0 and error None at the end.

        With an error, ``samples`` are the rows before the bad one (possibly none)."""
        samples, err, _ = self._parse_block()
        return samples, err

    def _parse_block(self, keep_raw=False):
        empty = np.zeros((0, len(self.axes)))
        while True:
            try:
                lines = self._f.readlines(self.block_bytes)
            except UnicodeDecodeError as exc:
                return empty, (f'replay file {self.path!r} after line {self._lineno}: not '
                               f'UTF-8 text: {exc}'), None
            if not lines:
                self.eof = True
                return empty, None, None
            first_line = self._lineno + 1
            self._lineno += len(lines)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter('ignore', UserWarning)   # block of comments only
                    raw = np.loadtxt(lines, delimiter=',', comments='#', quotechar='"',
                                     ndmin=2, dtype=np.float64)
            except ValueError:
                raw = None
            if raw is not None and raw.shape[0] == 0:
                continue                                      # blank/comment lines only
            if raw is None or raw.shape[1] != len(self.header):
                # locate the offending line exactly (rare path, plain Python)
                raw, err, linenos = self._parse_slow(lines, first_line)
            else:
                err, linenos = None, None
            samples = raw[:, self._cols]
            cut, why = self._first_defect(raw, samples)
            if cut is not None:
                linenos = linenos or self._data_linenos(lines, first_line)
                raw, samples = raw[:cut], samples[:cut]
                err = f'replay file {self.path!r}: line {linenos[cut]}{why}'
            if self._tcol is not None and raw.shape[0]:
                self._t_prev = float(raw[-1, self._tcol])
            return samples, err, (raw if keep_raw else None)

    def _first_defect(self, raw, samples):
        """-> (row, description) of the first non-finite sample or time step, or (None, '')."""
        cut, why = None, ''
        bad = ~np.isfinite(samples)
        if bad.any():
            row, col = (int(i) for i in np.argwhere(bad)[0])
            cut = row
            why = (f', axis {self.axes[col]}: sample {float(samples[row, col])!r} is not '
                   'finite (allowed finite numbers); remove or fill the gap before replaying')
        if self._period is not None and raw.shape[0]:
            t = raw[:, self._tcol] if cut is None else raw[:cut, self._tcol]
            row = self._bad_time_row(t)
            if row is not None and (cut is None or row < cut):
                cut, why = row, (f': {self.header[self._tcol]}={float(t[row])!r} breaks the '
                                 f'uniform sampling of {1.0 / self._period:g} Hz')
        return cut, why

    def _bad_time_row(self, t):
        prev = self._t_prev
        full = np.concatenate([[prev], t]) if prev is not None else t
        dt = np.diff(full)
        ok = np.abs(dt - self._period) <= 0.01 * self._period        # NaN: not ok
        if ok.all():
            return None
        return int(np.argmin(ok)) + (0 if prev is not None else 1)

    @staticmethod
    def _data_linenos(lines, first_line):
        out = []
        for k, line in enumerate(lines):
            s = line.split('#', 1)[0].strip()
            if s:
                out.append(first_line + k)
        return out

    def _parse_slow(self, lines, first_line):
        """Python parse of a block numpy refused: rows before the first bad line + error."""
        rows, linenos, err = [], [], None
        n = len(self.header)
        for k, line in enumerate(lines):
            text = line.split('#', 1)[0]
            if not text.strip():
                continue
            lineno = first_line + k
            fields = next(csv.reader([text]))
            if len(fields) != n:
                err = (f'replay file {self.path!r}: line {lineno} has {len(fields)} values; '
                       f'every row needs {n} (header {self.header})')
                break
            try:
                rows.append([float(v) for v in fields])
            except ValueError:
                bad = next(i for i, v in enumerate(fields) if not _is_float(v))
                err = (f'replay file {self.path!r}: line {lineno}: non-numeric value '
                       f'{fields[bad].strip()!r} in column {self.header[bad]!r}')
                break
            linenos.append(lineno)
        raw = np.array(rows, dtype=np.float64).reshape(len(rows), n)
        return raw, err, linenos


def _is_float(v):
    try:
        float(v)
        return True
    except ValueError:
        return False


class WavReader:
    """A WAV file (memory-mapped where scipy can) as a stream of converted blocks."""

    def __init__(self, path, channel_axes=None, units='V', wav_full_scale=10.0,
                 block_frames=None):
        from scipy.io import wavfile
        self.path, self.block_frames = path, int(block_frames or WAV_BLOCK_FRAMES)
        try:
            try:
                rate, data = wavfile.read(path, mmap=True)
            except ValueError:               # formats scipy cannot map (e.g. 24-bit)
                rate, data = wavfile.read(path)
        except (ValueError, OSError) as exc:
            raise DeviceError(f'replay file {path!r} is not a readable WAV file: {exc}') \
                from exc
        if data.ndim == 1:
            data = data[:, None]
        self._data = data
        self._float = np.issubdtype(data.dtype, np.floating)
        self._full = None if self._float else (
            128.0 if data.dtype == np.uint8 else float(2 ** (8 * data.dtype.itemsize - 1)))
        self._scale = float(wav_full_scale)
        c = data.shape[1]
        axes = tuple(channel_axes) if channel_axes else (('z',) if c == 1 else AXIS_NAMES[:c])
        if len(axes) != c:
            raise DeviceError(f'replay file {path!r} has {c} channels but channel_axes='
                              f'{list(axes)}')
        self.axes, self.units, self.first_index = axes, units, 0
        self.sample_rate = check_rate(rate, path, 'the WAV header')
        if data.shape[0] == 0:
            raise DeviceError(f'replay file {path!r}: no samples')
        self.rewind()
        first, err = self.next_block()
        if err is not None:
            raise DeviceError(err)
        self.first_block = first

    def rewind(self):
        self._pos = 0
        self.eof = False

    def close(self):
        self._data = None

    def next_block(self):
        n_total = self._data.shape[0]
        if self._pos >= n_total:
            self.eof = True
            return np.zeros((0, len(self.axes))), None
        raw = np.asarray(self._data[self._pos:self._pos + self.block_frames])
        start = self._pos
        self._pos += raw.shape[0]
        if self._float:
            samples = raw.astype(np.float64)
        elif raw.dtype == np.uint8:
            samples = (raw.astype(np.float64) - 128.0) / 128.0 * self._scale
        else:
            samples = raw.astype(np.float64) / self._full * self._scale
        bad = ~np.isfinite(samples)
        if bad.any():
            row, col = (int(i) for i in np.argwhere(bad)[0])
            return samples[:row], (
                f'replay file {self.path!r}: sample {start + row}, axis {self.axes[col]}: '
                f'sample {float(samples[row, col])!r} is not finite (allowed finite numbers); '
                'remove or fill the gap before replaying')
        return samples, None


class ReplayDevice(Device):
    """Replay of a recording. ``hold()`` pauses it (nothing is read, nothing consumed),
    ``release()`` resumes at the next sample with the pacing restarted from now, and
    ``unread(chunk)`` puts the last chunk back to be delivered again first: the node holds
    the replay while inactive and puts back a chunk that raced with a deactivation."""

    name = 'replay'
    holds_while_inactive = True

    def __init__(self, file='', sample_rate=None, chunk_size=100, rate_factor=1.0,
                 loop=False, units=None, channel_axes=None, wav_full_scale=10.0):
        super().__init__()
        self.file = file
        # None/0 = the file's rate; anything else must be a usable rate
        self.sample_rate_arg = check_rate(sample_rate, file, 'the sample_rate argument') \
            if sample_rate else None
        self.chunk_size = int(chunk_size)
        self.rate_factor = float(rate_factor)
        self.loop = bool(loop)
        self.units_arg = units
        self.channel_axes_arg = channel_axes
        self.wav_full_scale = wav_full_scale
        self.finished = False
        self.failed = ''
        self._reader = None
        self._held = False
        self._unread = None
        if self.chunk_size < 1:
            raise DeviceError(f'chunk_size={chunk_size} is invalid: allowed >= 1')
        if not self.rate_factor >= 0:
            raise DeviceError(f'replay_rate={rate_factor} is invalid: allowed >= 0 (0 = fast)')

    def describe(self):
        return f'replay {self.file}'

    def _open(self):
        if not self.file or not os.path.isfile(self.file):
            raise DeviceNotFound(f'replay file {self.file!r} does not exist')
        if self.file.lower().endswith('.wav'):
            r = WavReader(self.file, self.channel_axes_arg, self.units_arg or 'V',
                          self.wav_full_scale)
            if self.sample_rate_arg and \
                    abs(self.sample_rate_arg - r.sample_rate) > 1e-9 * r.sample_rate:
                r.close()
                raise DeviceError(f'sample_rate={self.sample_rate_arg} does not match the '
                                  f'WAV file rate {r.sample_rate} Hz')
        else:
            r = CsvReader(self.file, self.sample_rate_arg, self.units_arg)
            if self.channel_axes_arg and tuple(self.channel_axes_arg) != r.axes and \
                    not set(self.channel_axes_arg) <= set(r.axes):
                r.close()
                raise DeviceError(f'replay file {self.file!r} has axes {list(r.axes)}, '
                                  f'not {list(self.channel_axes_arg)}')
        if r.units not in ('V', 'm/s^2'):
            r.close()
            raise DeviceError(f"units={r.units!r} is invalid: allowed 'V' or 'm/s^2'")
        self._reader = r
        self.channel_axes, self.sample_rate, self.units = r.axes, r.sample_rate, r.units
        self.first_index = r.first_index
        self._blocks = deque([r.first_block]) if r.first_block.shape[0] else deque()
        self._buffered = sum(b.shape[0] for b in self._blocks)
        self._error = None           # a defect found ahead of playback, not reached yet
        self._emitted = 0
        self._emitted_pass = 0
        self._t0 = time.monotonic()
        self.finished = False
        self.failed = ''

    def hold(self):
        self._held = True

    def release(self):
        if self._held and self._reader is not None and self.rate_factor > 0:
            # pace from now on: the next chunk is due one chunk period after the release
            self._t0 = time.monotonic() - self._emitted / (self.sample_rate * self.rate_factor)
        self._held = False

    @property
    def held(self):
        return self._held

    def unread(self, chunk):
        """Deliver ``chunk`` (the one just read) again on the next read."""
        self._unread = chunk
        self.stats.samples_received -= len(chunk)
        self.stats.frames_ok -= 1

    def _close(self):
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def _fill(self, n):
        """Parse ahead until ``n`` rows are buffered, the file ends or a defect is found."""
        while self._buffered < n and self._error is None and not self._reader.eof:
            block, err = self._reader.next_block()
            if block.shape[0]:
                self._blocks.append(block)
                self._buffered += block.shape[0]
            if err is not None:
                self._error = err

    def _take(self, n):
        parts = []
        while n > 0:
            b = self._blocks[0]
            if b.shape[0] <= n:
                parts.append(self._blocks.popleft())
                n -= b.shape[0]
            else:
                parts.append(b[:n])
                self._blocks[0] = b[n:]
                n = 0
        out = parts[0] if len(parts) == 1 else np.concatenate(parts)
        self._buffered -= out.shape[0]
        return out

    def _read(self, timeout):
        if self._held:
            time.sleep(timeout)
            return None
        if self._unread is not None:
            chunk, self._unread = self._unread, None
            chunk.host_time = time.monotonic()
            self.stats.samples_received += len(chunk)
            self.stats.frames_ok += 1
            return chunk
        if self.finished:
            time.sleep(timeout)
            return None
        self._fill(self.chunk_size)
        if self._buffered == 0:
            if self._error is not None:
                self.failed, self.finished = self._error, True     # stop before the defect
            elif self.loop and self._emitted_pass > 0:
                self._reader.rewind()
                self._emitted_pass = 0
                return self._read(timeout)
            else:
                self.finished = True
            time.sleep(timeout)
            return None
        n = min(self.chunk_size, self._buffered)
        if self.rate_factor > 0:
            due = self._t0 + (self._emitted + n) / (self.sample_rate * self.rate_factor)
            wait = due - time.monotonic()
            if wait > timeout:
                time.sleep(timeout)
                return None
            if wait > 0:
                time.sleep(wait)
        block = self._take(n)
        index = self.first_index + self._emitted
        self._emitted += n
        self._emitted_pass += n
        self.stats.samples_received += n
        self.stats.frames_ok += 1
        return DeviceChunk(samples=block, first_sample_index=index,
                           sample_rate=self.sample_rate, device_time=index / self.sample_rate,
                           host_time=time.monotonic(), channel_axes=self.channel_axes,
                           units=self.units)
