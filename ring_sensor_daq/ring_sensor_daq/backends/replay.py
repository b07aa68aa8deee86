"""Replay backend: recorded lab data from CSV or WAV, at real time or faster.

CSV: optional comment lines ``# sample_rate: 10000`` and ``# units: V`` (or ``m/s^2``)
before a header row; columns named ``x``, ``y``, ``z`` (the axes present), optionally
``t`` / ``time`` [s] and ``sample_index``. The sample rate is the ``sample_rate``
argument, else the comment, else derived from the time column (which must be uniform).
Values are parsed with Python's float(), so every sample is reproduced exactly.

WAV: the sample rate comes from the file; channel i is ``channel_axes[i]``. Float WAVs
are taken as-is in ``units``; integer PCM is scaled so that full scale (2**(bits-1)) is
``wav_full_scale`` units (uint8 is offset by 128 first).

``rate_factor``: 1 = real time, 2 = twice as fast, 0 = as fast as the reader reads.
``loop``: start again at the end (the sample index keeps increasing).
"""

import csv
import math
import os
import time

import numpy as np

from ..device import Device, DeviceChunk, DeviceError, DeviceNotFound

AXIS_NAMES = ('x', 'y', 'z')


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


def check_finite(samples, axes, path, where):
    """DeviceError naming the file, the sample and the axis of the first NaN/inf sample.

    A non-finite reading is not a measurement: replaying it would publish garbage (or,
    counted as saturated, a number nobody recorded), so such a file is refused.
    ``where(row)`` describes the position of data row ``row`` (e.g. its line number)."""
    bad = ~np.isfinite(samples)
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        raise DeviceError(f'replay file {path!r}: {where(row)}, axis {axes[col]}: sample '
                          f'{float(samples[row, col])!r} is not finite (allowed finite numbers; '
                          f'{int(bad.any(axis=1).sum())} such sample(s) in the file); remove '
                          'or fill the gap before replaying')


def load_csv(path, sample_rate=None, units=None):
    """-> (samples (n, c), axes, sample_rate, units, first_index)."""
    meta = {}
    with open(path, newline='') as f:
        lines = f.read().splitlines()
    body, linenos = [], []
    for lineno, line in enumerate(lines, 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith('#'):
            if ':' in s:
                k, v = s[1:].split(':', 1)
                meta[k.strip().lower()] = v.strip()
            continue
        body.append(line)
        linenos.append(lineno)
    if not body:
        raise DeviceError(f'replay file {path!r}: no header row (need columns x, y and/or z)')
    rows = list(csv.reader(body))
    header = [h.strip().lower() for h in rows[0]]
    axes = tuple(a for a in AXIS_NAMES if a in header)
    if not axes:
        raise DeviceError(f'replay file {path!r}: header {header} has none of the columns x, y, z')
    try:
        data = [[float(v) for v in r] for r in rows[1:] if r]
    except ValueError as exc:
        raise DeviceError(f'replay file {path!r}: non-numeric value: {exc}') from exc
    if not data or any(len(r) != len(header) for r in data):
        raise DeviceError(f'replay file {path!r}: every row needs {len(header)} values')
    arr = np.array(data, dtype=np.float64)
    samples = arr[:, [header.index(a) for a in axes]]
    check_finite(samples, axes, path, lambda row: f'line {linenos[1 + row]}')
    tcol = 't' if 't' in header else 'time' if 'time' in header else None
    if sample_rate:
        rate = check_rate(sample_rate, path, 'the sample_rate argument')
    elif 'sample_rate' in meta:
        rate = check_rate(meta['sample_rate'], path, "the file's '# sample_rate:' line")
    else:
        rate = None
    if rate is None and tcol is not None and arr.shape[0] >= 2:
        t = arr[:, header.index(tcol)]
        dt = np.diff(t)
        period = float(np.median(dt))
        if not (period > 0 and np.max(np.abs(dt - period)) <= 0.01 * period):  # NaN: False
            raise DeviceError(f'replay file {path!r}: time column is not uniform; '
                              'give sample_rate')
        rate = check_rate(1.0 / period, path, f'from the {tcol} column')
    if rate is None:
        raise DeviceError(f'replay file {path!r}: no sample rate (give sample_rate, a '
                          '"# sample_rate: <Hz>" line or a t column)')
    first = int(arr[0, header.index('sample_index')]) if 'sample_index' in header else 0
    return samples, axes, float(rate), units or meta.get('units', 'V'), first


def load_wav(path, channel_axes=None, units='V', wav_full_scale=10.0):
    from scipy.io import wavfile
    rate, data = wavfile.read(path)
    data = np.asarray(data)
    if data.ndim == 1:
        data = data[:, None]
    if np.issubdtype(data.dtype, np.floating):
        samples = data.astype(np.float64)
    elif data.dtype == np.uint8:
        samples = (data.astype(np.float64) - 128.0) / 128.0 * wav_full_scale
    else:
        full = float(2 ** (8 * data.dtype.itemsize - 1))
        samples = data.astype(np.float64) / full * wav_full_scale
    c = samples.shape[1]
    axes = tuple(channel_axes) if channel_axes else (('z',) if c == 1 else AXIS_NAMES[:c])
    if len(axes) != c:
        raise DeviceError(f'replay file {path!r} has {c} channels but channel_axes={list(axes)}')
    check_finite(samples, axes, path, lambda row: f'sample {row}')
    return samples, axes, check_rate(rate, path, 'the WAV header'), units, 0


class ReplayDevice(Device):
    name = 'replay'

    def __init__(self, file='', sample_rate=None, chunk_size=100, rate_factor=1.0,
                 loop=False, units=None, channel_axes=None, wav_full_scale=10.0):
        super().__init__()
        self.file = file
        # None/0 = the file's rate; anything else must be a usable rate
        self.sample_rate_arg = check_rate(sample_rate, file, 'the sample_rate argument') if sample_rate \
            else None
        self.chunk_size = int(chunk_size)
        self.rate_factor = float(rate_factor)
        self.loop = bool(loop)
        self.units_arg = units
        self.channel_axes_arg = channel_axes
        self.wav_full_scale = wav_full_scale
        self.finished = False
        if self.chunk_size < 1:
            raise DeviceError(f'chunk_size={chunk_size} is invalid: allowed >= 1')
        if self.rate_factor < 0:
            raise DeviceError(f'replay_rate={rate_factor} is invalid: allowed >= 0 (0 = fast)')

    def describe(self):
        return f'replay {self.file}'

    def _open(self):
        if not self.file or not os.path.isfile(self.file):
            raise DeviceNotFound(f'replay file {self.file!r} does not exist')
        if self.file.lower().endswith('.wav'):
            s, axes, rate, units, first = load_wav(self.file, self.channel_axes_arg,
                                                   self.units_arg or 'V', self.wav_full_scale)
            if self.sample_rate_arg and abs(self.sample_rate_arg - rate) > 1e-9 * rate:
                raise DeviceError(f'sample_rate={self.sample_rate_arg} does not match the '
                                  f'WAV file rate {rate} Hz')
        else:
            s, axes, rate, units, first = load_csv(self.file, self.sample_rate_arg,
                                                   self.units_arg)
            if self.channel_axes_arg and tuple(self.channel_axes_arg) != axes:
                axes_ok = set(self.channel_axes_arg) <= set(axes)
                if not axes_ok:
                    raise DeviceError(f'replay file {self.file!r} has axes {list(axes)}, '
                                      f'not {list(self.channel_axes_arg)}')
        if units not in ('V', 'm/s^2'):
            raise DeviceError(f"units={units!r} is invalid: allowed 'V' or 'm/s^2'")
        self.samples, self.channel_axes, self.sample_rate, self.units = s, axes, rate, units
        self.first_index = first
        self._pos = 0
        self._emitted = 0
        self._t0 = time.monotonic()
        self.finished = False

    def _read(self, timeout):
        n_total = self.samples.shape[0]
        if self._pos >= n_total:
            if not self.loop or n_total == 0:
                self.finished = True
                time.sleep(timeout)
                return None
            self._pos = 0
        n = min(self.chunk_size, n_total - self._pos)
        if self.rate_factor > 0:
            due = self._t0 + (self._emitted + n) / (self.sample_rate * self.rate_factor)
            wait = due - time.monotonic()
            if wait > timeout:
                time.sleep(timeout)
                return None
            if wait > 0:
                time.sleep(wait)
        block = self.samples[self._pos:self._pos + n]
        index = self.first_index + self._emitted
        self._pos += n
        self._emitted += n
        self.stats.samples_received += n
        self.stats.frames_ok += 1
        return DeviceChunk(samples=block.copy(), first_sample_index=index,
                           sample_rate=self.sample_rate, device_time=index / self.sample_rate,
                           host_time=time.monotonic(), channel_axes=self.channel_axes,
                           units=self.units)
