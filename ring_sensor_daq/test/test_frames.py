"""Frame encoder/parser: layout, CRC against an independent reference, and seeded fuzzing."""

import random
import struct

import numpy as np
import pytest

from ring_sensor_daq.frames import (FrameError, FrameParser, HEADER_SIZE, MAX_FRAME_SIZE,
                                    MAX_SAMPLES, SYNC, encode_frame)


def crc32_bitwise(data: bytes) -> int:
    """Reference CRC-32 (reflected poly 0xEDB88320, init/xorout 0xFFFFFFFF), as in firmware."""
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def test_reference_crc_check_value():
    # the published check value of CRC-32/ISO-HDLC
    assert crc32_bitwise(b'123456789') == 0xCBF43926


def test_layout_matches_spec():
    codes = np.array([[1, 2], [3, 4000]])
    f = encode_frame(7, 1234567890123, codes, 10000.0, adc_bits=12, vref=3.3)
    assert f[:2] == b'\xA5\x5A'
    version, flags, seq, index, rate, n, c, bits, vref_mv = struct.unpack_from('<BBIQfHBBH', f, 2)
    assert (version, flags, seq, index, rate, n, c, bits, vref_mv) == \
        (1, 0, 7, 1234567890123, 10000.0, 2, 2, 12, 3300)
    assert HEADER_SIZE == 26
    assert struct.unpack_from('<4H', f, 26) == (1, 2, 3, 4000)   # interleaved by sample
    assert len(f) == 26 + 8 + 4
    assert struct.unpack_from('<I', f, len(f) - 4)[0] == crc32_bitwise(f[2:-4])


def test_volts_and_rails():
    codes = np.array([[0], [2048], [4095]])
    (frame,) = FrameParser().feed(encode_frame(0, 0, codes, 100.0, adc_bits=12, vref=3.3))
    np.testing.assert_array_equal(frame.volts()[:, 0], [0.0, 1.65, 4095 * 3.3 / 4096])
    np.testing.assert_array_equal(frame.rail_mask()[:, 0], [True, False, True])
    s = encode_frame(0, 0, np.array([[-2048], [0], [2047]]), 100.0, adc_bits=12, vref=2.5,
                     signed=True)
    (frame,) = FrameParser().feed(s)
    np.testing.assert_array_equal(frame.volts()[:, 0], [-2.5, 0.0, 2047 * 2.5 / 2048])
    np.testing.assert_array_equal(frame.rail_mask()[:, 0], [True, False, True])


@pytest.mark.parametrize('kwargs, field', [
    (dict(codes=np.zeros((MAX_SAMPLES + 1, 1))), 'n_samples'),
    (dict(codes=np.zeros((1, 9))), 'n_channels'),
    (dict(codes=np.array([[4096]])), 'codes'),
    (dict(codes=np.zeros((1, 1)), sample_rate=0.0), 'sample_rate'),
    (dict(codes=np.zeros((1, 1)), adc_bits=17), 'adc_bits'),
])
def test_encoder_rejects_bad_input(kwargs, field):
    args = dict(sequence=0, first_sample_index=0, sample_rate=100.0)
    args.update(kwargs)
    with pytest.raises(FrameError, match=field):
        encode_frame(**args)


def make_frames(rng, count, channels=3, n=None, start_seq=0):
    frames, contents, index = [], {}, 0
    for k in range(count):
        m = n or int(rng.integers(1, 200))
        codes = rng.integers(0, 4096, (m, channels))
        seq = start_seq + k
        frames.append(encode_frame(seq, index, codes, 5000.0))
        contents[seq] = (index, codes)
        index += m
    return frames, contents


def feed_in_pieces(parser, data, rng):
    out, pos = [], 0
    while pos < len(data):
        k = int(rng.integers(1, 700))
        out += parser.feed(data[pos:pos + k])
        pos += k
    return out


def test_byte_by_byte_equals_bulk():
    rng = np.random.default_rng(3)
    frames, contents = make_frames(rng, 20)
    data = b''.join(frames)
    p1, p2 = FrameParser(), FrameParser()
    bulk = p1.feed(data)
    single = [f for i in range(len(data)) for f in p2.feed(data[i:i + 1])]
    assert [f.sequence for f in bulk] == [f.sequence for f in single] == list(range(20))
    for f in single:
        np.testing.assert_array_equal(f.codes, contents[f.sequence][1])
    assert p2.frames_corrupt == 0 and p2.bytes_discarded == 0


def test_random_bytes_never_yield_frames_and_buffer_stays_bounded():
    rng = np.random.default_rng(11)
    p = FrameParser()
    total = []
    for _ in range(40):
        blob = bytearray(rng.integers(0, 256, int(rng.integers(1, 20000)), dtype=np.uint8))
        # make sync words frequent so the header/CRC checks are exercised, not just the search
        for pos in rng.integers(0, len(blob), len(blob) // 50):
            blob[pos:pos + 2] = SYNC
        for pos in rng.integers(0, len(blob), len(blob) // 500):   # plausible version/flags
            blob[pos:pos + 4] = SYNC + b'\x01\x00'
        total += feed_in_pieces(p, bytes(blob), rng)
        assert len(p._buf) <= MAX_FRAME_SIZE
    total += p.flush()
    assert total == []
    assert p.frames_bad_header > 100


def test_plausible_headers_with_random_payload_fail_crc():
    rng = np.random.default_rng(5)
    p = FrameParser()
    blob = bytearray()
    for _ in range(300):
        n, c = int(rng.integers(1, 50)), int(rng.integers(1, 4))
        hdr = struct.pack('<2sBBIQfHBBH', SYNC, 1, 0, int(rng.integers(0, 2**32)), 0,
                          1000.0, n, c, 12, 3300)
        blob += hdr + rng.integers(0, 256, 2 * n * c + 4, dtype=np.uint8).tobytes()
    out = feed_in_pieces(p, bytes(blob), rng) + p.flush()
    assert out == []
    assert p.frames_bad_crc >= 300


def test_absurd_headers_are_rejected_without_waiting():
    good = encode_frame(0, 0, np.ones((10, 1)), 1000.0)
    p = FrameParser()
    bad = []
    for off, value in [(2, 2), (3, 0x80), (20, 0)]:   # version, flags, n_samples = 0
        b = bytearray(good)
        b[off] = value
        bad.append(bytes(b))
    huge = bytearray(good)
    struct.pack_into('<H', huge, 20, 65535)              # absurd sample count
    zero_ch = bytearray(good)
    zero_ch[22] = 0
    nan_rate = bytearray(good)
    struct.pack_into('<f', nan_rate, 16, float('nan'))
    for b in bad + [bytes(huge), bytes(zero_ch), bytes(nan_rate)]:
        assert p.feed(b[:HEADER_SIZE]) == []
    out = p.feed(good)           # a good frame right after must come out at once
    assert [f.sequence for f in out] == [0]
    assert p.frames_bad_header >= 6


def test_plausible_corrupt_length_delays_but_loses_nothing():
    good = [encode_frame(k, 10 * k, np.full((10, 1), k), 1000.0) for k in range(40)]
    bad = bytearray(good[0])
    struct.pack_into('<H', bad, 20, 300)        # plausible length: parser must wait for it
    p = FrameParser()
    out = p.feed(bytes(bad) + good[1])
    assert out == []                            # held back, not emitted as garbage
    out = p.feed(b''.join(good[2:]))            # enough bytes: bad CRC, then resync
    assert [f.sequence for f in out] == list(range(1, 40))
    assert p.frames_bad_crc == 1
    p2 = FrameParser()                          # stream ends right after: flush() releases it
    assert p2.feed(bytes(bad) + good[1]) == []
    assert [f.sequence for f in p2.flush()] == [1]


def test_wrong_sample_count_is_rejected():
    good = bytearray(encode_frame(5, 0, np.ones((100, 1)), 1000.0))
    struct.pack_into('<H', good, 20, 50)         # header claims 50, payload holds 100
    nxt = encode_frame(6, 100, np.ones((100, 1)), 1000.0)
    p = FrameParser()
    out = p.feed(bytes(good) + nxt)
    assert [f.sequence for f in out] == [6]
    assert p.frames_bad_crc == 1


def test_mutation_fuzz_only_intact_frames_come_out():
    """Seeded fuzz: mutate a stream of frames; output must be exactly the intact frames."""
    for seed in range(30):
        rng = np.random.default_rng(seed)
        pyr = random.Random(seed)
        frames, contents = make_frames(rng, 60, channels=int(rng.integers(1, 4)))
        stream, intact = bytearray(), set()
        for seq, f in enumerate(frames):
            f = bytearray(f)
            op = pyr.choice(['keep', 'keep', 'keep', 'flip', 'delete', 'insert', 'truncate',
                             'garbage', 'dup_header', 'drop'])
            if op == 'flip':
                f[pyr.randrange(len(f))] ^= 1 << pyr.randrange(8)
            elif op == 'delete':
                del f[pyr.randrange(len(f))]
            elif op == 'insert':
                f.insert(pyr.randrange(1, len(f)), pyr.randrange(256))
            elif op == 'truncate':
                f = f[:pyr.randrange(1, len(f))]
            elif op == 'drop':
                f = bytearray()
            elif op == 'dup_header':   # a stray header (absurd length possible) before the frame
                junk = bytearray(f[:HEADER_SIZE])
                struct.pack_into('<H', junk, 20, pyr.randrange(1, 1025))
                f = junk + f
                intact.add(seq)
            elif op == 'garbage':
                f = bytearray(rng.integers(0, 256, pyr.randrange(1, 300), dtype=np.uint8)) + f
                intact.add(seq)
            if op == 'keep':
                intact.add(seq)
            stream += f
        p = FrameParser()
        out = feed_in_pieces(p, bytes(stream), rng)
        out += p.flush()   # end of stream
        got = [f.sequence for f in out]
        assert len(got) == len(set(got)), f'seed {seed}: duplicate frames {got}'
        for f in out:
            index, codes = contents[f.sequence]
            assert f.first_sample_index == index
            np.testing.assert_array_equal(f.codes, codes)
        # mutated frames may very rarely survive a flip of a don't-care bit: none here
        assert set(got) >= intact, f'seed {seed}: lost intact frames {sorted(intact - set(got))}'
        # every missing sequence number between received frames is counted as dropped
        missing = (max(got) - min(got) + 1) - len(got)
        assert p.frames_dropped == missing
        assert p.samples_lost == sum(len(contents[s][1]) for s in range(min(got), max(got))
                                     if s not in set(got))
        assert p.frames_ok == len(got)


def test_sequence_gap_wrap_and_device_reset():
    rng = np.random.default_rng(0)
    p = FrameParser()
    c = rng.integers(0, 4096, (10, 1))
    p.feed(encode_frame(0xFFFFFFFE, 0, c, 100.0))
    p.feed(encode_frame(0xFFFFFFFF, 10, c, 100.0))
    p.feed(encode_frame(0, 20, c, 100.0))          # wraps: no gap
    assert (p.frames_dropped, p.samples_lost, p.device_resets) == (0, 0, 0)
    p.feed(encode_frame(3, 50, c, 100.0))          # frames 1, 2 lost
    assert (p.frames_dropped, p.samples_lost) == (2, 20)
    p.feed(encode_frame(0, 0, c, 100.0))           # device restarted its counters
    assert p.device_resets == 1 and p.frames_dropped == 2


def test_expected_channels_mismatch_counted():
    p = FrameParser(expected_channels=3)
    assert p.feed(encode_frame(0, 0, np.ones((5, 1)), 100.0)) == []
    assert p.frames_mismatch == 1 and p.frames_corrupt == 1


def test_truncated_partial_frame_on_stream_reset():
    f = encode_frame(0, 0, np.ones((50, 3)), 100.0)
    p = FrameParser()
    p.feed(f[:40])
    p.reset_stream()
    assert p.frames_truncated == 1
    assert [x.sequence for x in p.feed(f)] == [0]
    assert len(MAX_FRAME_SIZE.to_bytes(4, 'little')) == 4
