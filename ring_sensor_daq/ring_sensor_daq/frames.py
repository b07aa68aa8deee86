"""Binary frame format of the serial MCU stream: encoder and resynchronizing parser.

ROS-free. The spec (byte layout, CRC, rules) is doc/frame_format.md; in short, version 1,
all fields little-endian:

    off size field
      0   2  sync word, bytes A5 5A
      2   1  version (1)
      3   1  flags: bit 0 = samples are signed int16 (bipolar ADC), else uint16; others 0
      4   4  sequence (uint32, +1 per frame, wraps)
      8   8  first_sample_index (uint64, samples per channel since the device started)
     16   4  sample_rate (float32, Hz, of the device's hardware sample clock)
     20   2  n_samples (uint16, samples per channel, 1..MAX_SAMPLES)
     22   1  n_channels (uint8, 1..MAX_CHANNELS)
     23   1  adc_bits (uint8, 1..16)
     24   2  vref_mv (uint16, ADC full-scale reference in mV, > 0)
     26 2*n*c samples, interleaved by sample: s0c0 s0c1 .. s1c0 ..
      .   4  CRC-32 (IEEE 802.3 / zlib.crc32) of bytes 2 .. end of samples

Code -> volts: unsigned v = code * vref / 2**bits (rails: 0 and 2**bits - 1);
signed v = code * vref / 2**(bits-1) (rails: -2**(bits-1) and 2**(bits-1) - 1).

The parser never raises on input bytes and never returns a frame whose CRC does not
match: garbage is skipped byte-wise to the next sync word, a frame with an implausible
header or a bad CRC is counted and the search resumes one byte after its sync word (so a
good frame hidden inside a bad one is still found). Sequence and sample-index jumps of
good frames are counted as dropped frames / lost samples, a restart of the device's
counters as a device reset.
"""

import struct
import zlib
from dataclasses import dataclass

import numpy as np

SYNC = b'\xA5\x5A'
VERSION = 1
FLAG_SIGNED = 0x01
HEADER = struct.Struct('<2sBBIQfHBBH')
HEADER_SIZE = HEADER.size          # 26
CRC_SIZE = 4
MAX_SAMPLES = 1024
MAX_CHANNELS = 8
MAX_FRAME_SIZE = HEADER_SIZE + 2 * MAX_SAMPLES * MAX_CHANNELS + CRC_SIZE
MAX_SAMPLE_RATE = 1.0e6            # [Hz] anything above is an implausible header


class FrameError(ValueError):
    """Encoder input out of range; message names the field and the allowed range."""


@dataclass
class Frame:
    sequence: int
    first_sample_index: int
    sample_rate: float
    adc_bits: int
    vref: float                 # [V]
    codes: np.ndarray           # (n_samples, n_channels) int16 or uint16
    signed: bool = False

    @property
    def n_samples(self):
        return int(self.codes.shape[0])

    @property
    def n_channels(self):
        return int(self.codes.shape[1])

    def volts(self) -> np.ndarray:
        c = self.codes.astype(np.float64)
        full = 2.0 ** (self.adc_bits - 1 if self.signed else self.adc_bits)
        return c * (self.vref / full)

    def rail_mask(self) -> np.ndarray:
        if self.signed:
            lo, hi = -(1 << (self.adc_bits - 1)), (1 << (self.adc_bits - 1)) - 1
        else:
            lo, hi = 0, (1 << self.adc_bits) - 1
        c = self.codes.astype(np.int64)
        return (c <= lo) | (c >= hi)


def encode_frame(sequence, first_sample_index, codes, sample_rate, adc_bits=12,
                 vref=3.3, signed=False) -> bytes:
    """Bytes of one frame. codes: (n_samples, n_channels) integers within adc_bits."""
    codes = np.asarray(codes)
    if codes.ndim == 1:
        codes = codes[:, None]
    n, c = codes.shape
    if not 1 <= n <= MAX_SAMPLES:
        raise FrameError(f'n_samples={n} is invalid: allowed 1..{MAX_SAMPLES}')
    if not 1 <= c <= MAX_CHANNELS:
        raise FrameError(f'n_channels={c} is invalid: allowed 1..{MAX_CHANNELS}')
    if not 1 <= adc_bits <= 16:
        raise FrameError(f'adc_bits={adc_bits} is invalid: allowed 1..16')
    vref_mv = int(round(vref * 1000.0))
    if not 1 <= vref_mv <= 65535:
        raise FrameError(f'vref={vref} is invalid: allowed 0.001..65.535 V')
    if not 0.0 < sample_rate <= MAX_SAMPLE_RATE:
        raise FrameError(f'sample_rate={sample_rate} is invalid: allowed (0, {MAX_SAMPLE_RATE}] Hz')
    if signed:
        lo, hi, dt = -(1 << (adc_bits - 1)), (1 << (adc_bits - 1)) - 1, '<i2'
    else:
        lo, hi, dt = 0, (1 << adc_bits) - 1, '<u2'
    if codes.size and (codes.min() < lo or codes.max() > hi):
        raise FrameError(f'codes out of range: allowed {lo}..{hi} for {adc_bits} bits')
    header = HEADER.pack(SYNC, VERSION, FLAG_SIGNED if signed else 0,
                         sequence & 0xFFFFFFFF, int(first_sample_index) & 0xFFFFFFFFFFFFFFFF,
                         float(sample_rate), n, c, adc_bits, vref_mv)
    body = header[2:] + codes.astype(dt).tobytes()
    return SYNC + body + struct.pack('<I', zlib.crc32(body) & 0xFFFFFFFF)


class FrameParser:
    """Streaming, resynchronizing parser. feed(bytes) -> list of good Frames.

    expected_channels: if set, good frames with another channel count are rejected and
    counted as ``frames_mismatch`` (the firmware does not match the configuration).
    """

    COUNTERS = ('bytes_received', 'bytes_discarded', 'frames_ok', 'frames_bad_crc',
                'frames_bad_header', 'frames_mismatch', 'frames_truncated', 'frames_dropped',
                'samples_lost', 'device_resets')

    def __init__(self, expected_channels=None):
        self.expected_channels = expected_channels
        self._buf = bytearray()
        for k in self.COUNTERS:
            setattr(self, k, 0)
        self._next_seq = None
        self._next_index = None

    @property
    def frames_corrupt(self):
        return self.frames_bad_crc + self.frames_bad_header + self.frames_mismatch \
            + self.frames_truncated

    def counters(self):
        d = {k: getattr(self, k) for k in self.COUNTERS}
        d['frames_corrupt'] = self.frames_corrupt
        return d

    def flush(self) -> list:
        """The stream stalled or ended: give up on an incomplete frame and rescan the rest.

        A corrupted but plausible header makes the parser wait for up to MAX_FRAME_SIZE
        bytes; when no more bytes are coming, call flush() so that intact frames buffered
        behind it are not held back. Returns those frames.
        """
        frames = []
        while len(self._buf) >= 2 and self._buf.startswith(SYNC):
            self.frames_truncated += 1
            self.bytes_discarded += 1
            del self._buf[:1]
            frames += self.feed(b'')
        return frames

    def reset_stream(self):
        """The byte stream was interrupted (port closed/reopened): a partial frame is lost."""
        if self._buf:
            if self._buf.startswith(SYNC) and len(self._buf) >= 2:
                self.frames_truncated += 1
            self.bytes_discarded += len(self._buf)
        self._buf.clear()

    @staticmethod
    def _header_ok(version, flags, n, c, bits, vref_mv, rate):
        return (version == VERSION and (flags & ~FLAG_SIGNED) == 0
                and 1 <= n <= MAX_SAMPLES and 1 <= c <= MAX_CHANNELS and 1 <= bits <= 16
                and vref_mv > 0 and rate == rate and 0.0 < rate <= MAX_SAMPLE_RATE)

    def feed(self, data) -> list:
        self._buf += data
        self.bytes_received += len(data)
        frames = []
        buf = self._buf
        pos = 0
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                # keep a trailing A5 that may start the next sync word
                keep = 1 if len(buf) > pos and buf[-1] == SYNC[0] else 0
                self.bytes_discarded += len(buf) - pos - keep
                pos = len(buf) - keep
                break
            self.bytes_discarded += i - pos
            pos = i
            if len(buf) - pos < HEADER_SIZE:
                break
            (_, version, flags, seq, index, rate, n, c, bits, vref_mv) = \
                HEADER.unpack_from(buf, pos)
            if not self._header_ok(version, flags, n, c, bits, vref_mv, rate):
                self.frames_bad_header += 1
                self.bytes_discarded += 1
                pos += 1
                continue
            size = HEADER_SIZE + 2 * n * c + CRC_SIZE
            if len(buf) - pos < size:
                break
            end = pos + size - CRC_SIZE
            (crc,) = struct.unpack_from('<I', buf, end)
            if zlib.crc32(memoryview(buf)[pos + 2:end]) & 0xFFFFFFFF != crc:
                self.frames_bad_crc += 1
                self.bytes_discarded += 1
                pos += 1
                continue
            signed = bool(flags & FLAG_SIGNED)
            dt = '<i2' if signed else '<u2'
            codes = np.frombuffer(bytes(buf[pos + HEADER_SIZE:end]), dtype=dt).reshape(n, c)
            pos += size
            if signed:
                lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
            else:
                lo, hi = 0, (1 << bits) - 1
            if codes.min() < lo or codes.max() > hi or \
                    (self.expected_channels is not None and c != self.expected_channels):
                self.frames_mismatch += 1
                continue
            self._account(seq, index, n)
            self.frames_ok += 1
            frames.append(Frame(seq, index, float(rate), bits, vref_mv / 1000.0,
                                codes.astype(np.int16 if signed else np.uint16), signed))
        del buf[:pos]
        if len(buf) > 2 * MAX_FRAME_SIZE:   # cannot happen by construction; bound anyway
            self.bytes_discarded += len(buf) - MAX_FRAME_SIZE
            del buf[:len(buf) - MAX_FRAME_SIZE]
        return frames

    def _account(self, seq, index, n):
        if self._next_seq is not None:
            if index < self._next_index:
                self.device_resets += 1
            else:
                gap = (seq - self._next_seq) & 0xFFFFFFFF
                if gap >= 1 << 31:        # sequence went backwards with the index forwards
                    self.device_resets += 1
                else:
                    self.frames_dropped += gap
                self.samples_lost += index - self._next_index
        self._next_seq = (seq + 1) & 0xFFFFFFFF
        self._next_index = index + n
