"""Replay backend: CSV and WAV reproduce the recorded samples exactly, paced as asked."""

import time

import numpy as np
import pytest
from scipy.io import wavfile

from ring_sensor_daq.device import DeviceError, DeviceNotFound, make_device


def read_all(dev, limit=10.0):
    chunks, t_end = [], time.monotonic() + limit
    while time.monotonic() < t_end:
        c = dev.read_chunk(0.05)
        if c is None:
            if dev.finished:
                break
            continue
        chunks.append(c)
    return chunks


def check_contiguous(chunks, first=0):
    index = first
    for c in chunks:
        assert c.first_sample_index == index
        assert c.device_time == pytest.approx(index / c.sample_rate)
        index += len(c)
    return index


def test_csv_exact_with_rate_comment(tmp_path):
    rng = np.random.default_rng(1)
    data = rng.normal(1.65, 0.4, (1234, 3))
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write('# sample_rate: 2000\n# units: V\nx,y,z\n')
        for row in data:
            f.write(','.join(repr(float(v)) for v in row) + '\n')
    dev = make_device('replay', file=str(path), chunk_size=100, rate_factor=0)
    dev.open()
    chunks = read_all(dev)
    assert check_contiguous(chunks) == 1234
    got = np.concatenate([c.samples for c in chunks])
    np.testing.assert_array_equal(got, data)           # bit-exact
    assert chunks[0].sample_rate == 2000.0 and chunks[0].channel_axes == ('x', 'y', 'z')
    assert [len(c) for c in chunks][-1] == 34


def test_csv_rate_from_time_column_si_units_and_column_order(tmp_path):
    t = np.arange(500) / 1600.0
    z = np.sin(2 * np.pi * 50 * t) * 3.0
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write('z,t\n')
        for a, b in zip(z, t):
            f.write(f'{float(a)!r},{float(b)!r}\n')
    dev = make_device('replay', file=str(path), chunk_size=64, rate_factor=0, units='m/s^2')
    dev.open()
    chunks = read_all(dev)
    assert chunks[0].sample_rate == pytest.approx(1600.0, rel=1e-9)
    assert chunks[0].units == 'm/s^2' and chunks[0].channel_axes == ('z',)
    np.testing.assert_array_equal(np.concatenate([c.samples[:, 0] for c in chunks]), z)


@pytest.mark.parametrize('dtype', ['float32', 'int16'])
def test_wav_exact(tmp_path, dtype):
    rng = np.random.default_rng(2)
    if dtype == 'float32':
        data = rng.normal(0.0, 1.0, (3000, 2)).astype(np.float32)
        expect = data.astype(np.float64)
    else:
        data = rng.integers(-32768, 32768, (3000, 2)).astype(np.int16)
        expect = data.astype(np.float64) / 32768.0 * 10.0    # full scale = 10 V
    path = tmp_path / 'rec.wav'
    wavfile.write(path, 8000, data)
    dev = make_device('replay', file=str(path), chunk_size=250, rate_factor=0,
                      channel_axes=('y', 'z'), wav_full_scale=10.0)
    dev.open()
    chunks = read_all(dev)
    check_contiguous(chunks)
    assert chunks[0].sample_rate == 8000.0
    np.testing.assert_array_equal(np.concatenate([c.samples for c in chunks]), expect)


def test_real_time_and_faster_pacing(tmp_path):
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write('# sample_rate: 1000\nz\n' + '1.65\n' * 400)   # 0.4 s of data
    for factor, expect in [(1.0, 0.4), (4.0, 0.1)]:
        dev = make_device('replay', file=str(path), chunk_size=50, rate_factor=factor)
        dev.open()
        t0 = time.monotonic()
        chunks = read_all(dev)
        elapsed = time.monotonic() - t0
        assert sum(len(c) for c in chunks) == 400
        # the last chunk is due at duration/factor; allow scheduling slack on a shared CPU
        assert expect * 0.95 <= elapsed <= expect + 0.25, (factor, elapsed)


def test_loop_keeps_index_increasing(tmp_path):
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write('# sample_rate: 100\nz\n' + ''.join(f'{k}\n' for k in range(30)))
    dev = make_device('replay', file=str(path), chunk_size=20, rate_factor=0, loop=True,
                      units='m/s^2')
    dev.open()
    chunks = [dev.read_chunk(0.1) for _ in range(6)]   # 20, 10 per pass of 30
    assert check_contiguous(chunks) == 90
    np.testing.assert_array_equal(np.concatenate([c.samples[:, 0] for c in chunks]),
                                  np.concatenate([np.arange(30)] * 3))


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(DeviceNotFound, match='does not exist'):
        make_device('replay', file=str(tmp_path / 'missing.csv')).open()
    p = tmp_path / 'norate.csv'
    p.write_text('z\n1\n2\n')
    with pytest.raises(DeviceError, match='sample rate'):
        make_device('replay', file=str(p)).open()
    p.write_text('# sample_rate: 10\na,b\n1,2\n')
    with pytest.raises(DeviceError, match='x, y, z'):
        make_device('replay', file=str(p)).open()
    p.write_text('# sample_rate: 10\nz\n1\nbanana\n')
    with pytest.raises(DeviceError, match='non-numeric'):
        make_device('replay', file=str(p)).open()
    with pytest.raises(DeviceError, match='backend'):
        make_device('usb-magic')


@pytest.mark.parametrize('value', ['abc', '0', '-100', 'nan', 'inf', ''])
def test_bad_sample_rate_line_is_refused_naming_it_and_the_file(tmp_path, value):
    p = tmp_path / 'rate.csv'
    p.write_text(f'# sample_rate: {value}\nz\n1.6\n1.7\n')
    with pytest.raises(DeviceError) as err:
        make_device('replay', file=str(p), rate_factor=0).open()
    msg = str(err.value)
    assert 'sample_rate' in msg and str(p) in msg and '> 0' in msg, msg


@pytest.mark.parametrize('value', [-100.0, float('nan'), float('inf')])
def test_bad_sample_rate_argument_is_refused(tmp_path, value):
    p = tmp_path / 'ok.csv'
    p.write_text('# sample_rate: 100\nz\n1.6\n')
    with pytest.raises(DeviceError, match='sample_rate'):
        make_device('replay', file=str(p), sample_rate=value).open()


def test_time_column_with_a_nan_gives_no_rate(tmp_path):
    p = tmp_path / 't.csv'
    p.write_text('t,z\n0.0,1\nnan,2\n0.002,3\n')
    with pytest.raises(DeviceError, match='not uniform'):
        make_device('replay', file=str(p)).open()


@pytest.mark.parametrize('bad', ['nan', 'inf', '-inf', 'NaN'])
def test_non_finite_sample_is_refused_naming_line_and_axis(tmp_path, bad):
    """Policy: a NaN/inf sample is not a measurement; the file is refused, never replayed."""
    p = tmp_path / 'gap.csv'
    p.write_text('# sample_rate: 100\n\nx,z\n1.6,1.6\n1.6,1.7\n\n1.6,' + bad + '\n1.6,1.6\n')
    with pytest.raises(DeviceError) as err:
        make_device('replay', file=str(p), rate_factor=0).open()
    msg = str(err.value)
    assert 'line 7' in msg and 'axis z' in msg and 'not finite' in msg and str(p) in msg, msg


def test_non_finite_float_wav_sample_is_refused(tmp_path):
    data = np.zeros((100, 2), dtype=np.float32)
    data[42, 1] = np.nan
    p = tmp_path / 'gap.wav'
    wavfile.write(p, 1000, data)
    with pytest.raises(DeviceError, match=r'sample 42, axis z: sample nan is not finite'):
        make_device('replay', file=str(p), channel_axes=('y', 'z')).open()


# --- streamed parsing: blocks of BLOCK_BYTES, reproduced exactly across block boundaries

TRICKY = ['0.1', '1e-320', '2.2250738585072011e-308', '9007199254740993', '-0.0', '.5',
          '5.', ' +1.5 ', '1.5E+3', '4.9e-324', '0.30000000000000004', '1.7976931348623157e308',
          '123456789012345678901234567890', '"2.5"']


def test_csv_blocks_reproduce_every_sample_exactly(tmp_path, monkeypatch):
    """Many small blocks (4 KiB), chunks that straddle them, blank and comment lines and
    quoted values in the body: every value is the double Python's float() gives."""
    from ring_sensor_daq.backends import replay
    monkeypatch.setattr(replay, 'BLOCK_BYTES', 4096)
    rng = np.random.default_rng(4)
    x = rng.standard_normal(6000) * 10.0 ** rng.integers(-300, 300, 6000)
    cells = [repr(float(v)) for v in x] + TRICKY * 10
    rng.shuffle(cells)
    lines = ['# sample_rate: 1000', '# units: m/s^2', 'Z , t']
    for k, cell in enumerate(cells):
        lines.append(f'{cell},{k / 1000.0!r}')
        if k % 777 == 5:
            lines += ['', '# a note in the middle']
    path = tmp_path / 'big.csv'
    path.write_text('\n'.join(lines) + '\n')
    assert path.stat().st_size > 20 * 4096
    dev = make_device('replay', file=str(path), chunk_size=97, rate_factor=0)
    dev.open()
    chunks = read_all(dev)
    assert check_contiguous(chunks) == len(cells) and not dev.failed
    got = np.concatenate([c.samples[:, 0] for c in chunks])
    expect = np.array([float(c.strip('"')) for c in cells])
    assert got.tobytes() == expect.tobytes()          # bit-exact, sign of zero included
    assert {len(c) for c in chunks[:-1]} == {97}


def test_open_parses_only_the_first_block_and_a_later_defect_stops_just_before_it(
        tmp_path, monkeypatch):
    """A NaN far into the file does not fail open() (the file is not read yet); playback
    delivers every sample before it, then stops with the line and axis in ``failed``."""
    from ring_sensor_daq.backends import replay
    monkeypatch.setattr(replay, 'BLOCK_BYTES', 4096)
    values = [f'{1.65 + 0.001 * (k % 100)!r}' for k in range(5000)]
    bad_row = 4321
    values[bad_row] = 'nan'
    path = tmp_path / 'late_nan.csv'
    path.write_text('# sample_rate: 500\nz\n' + '\n'.join(values) + '\n')
    dev = make_device('replay', file=str(path), chunk_size=100, rate_factor=0, loop=True)
    dev.open()
    assert not dev.failed
    chunks = read_all(dev)
    assert check_contiguous(chunks) == bad_row            # all before it, nothing after
    np.testing.assert_array_equal(np.concatenate([c.samples[:, 0] for c in chunks]),
                                  [float(v) for v in values[:bad_row]])
    assert dev.finished and f'line {bad_row + 3}' in dev.failed and 'axis z' in dev.failed
    assert dev.read_chunk(0.01) is None                   # stays stopped, even with loop


def test_late_non_numeric_and_ragged_rows_stop_with_the_line(tmp_path, monkeypatch):
    from ring_sensor_daq.backends import replay
    monkeypatch.setattr(replay, 'BLOCK_BYTES', 2048)
    for bad, what in (('banana,1', "non-numeric value 'banana' in column 'z'"),
                      ('1.0', 'has 1 values')):
        rows = ['1.5,2.5'] * 3000
        rows[2500] = bad
        path = tmp_path / 'late.csv'
        path.write_text('# sample_rate: 1000\nz,y\n' + '\n'.join(rows) + '\n')
        dev = make_device('replay', file=str(path), chunk_size=64, rate_factor=0)
        dev.open()
        chunks = read_all(dev)
        assert sum(len(c) for c in chunks) == 2500
        assert 'line 2503' in dev.failed and what in dev.failed, dev.failed


def test_time_column_rate_checked_in_every_block(tmp_path, monkeypatch):
    from ring_sensor_daq.backends import replay
    monkeypatch.setattr(replay, 'BLOCK_BYTES', 2048)
    t = np.arange(4000) / 800.0
    t[3000:] += 0.5                                      # a jump in the recording's clock
    path = tmp_path / 'tjump.csv'
    path.write_text('t,z\n' + ''.join(f'{float(a)!r},1.6\n' for a in t))
    dev = make_device('replay', file=str(path), chunk_size=50, rate_factor=0)
    dev.open()
    assert dev.sample_rate == pytest.approx(800.0, rel=1e-9)
    chunks = read_all(dev)
    assert sum(len(c) for c in chunks) == 3000
    assert 'line 3002' in dev.failed and 'uniform sampling of 800 Hz' in dev.failed


def test_loop_over_many_blocks_repeats_the_file_exactly(tmp_path, monkeypatch):
    from ring_sensor_daq.backends import replay
    monkeypatch.setattr(replay, 'BLOCK_BYTES', 1024)
    monkeypatch.setattr(replay, 'WAV_BLOCK_FRAMES', 128)
    n = 1000
    path = tmp_path / 'loop.csv'
    path.write_text('# sample_rate: 100\nz\n' + ''.join(f'{k}\n' for k in range(n)))
    wav = tmp_path / 'loop.wav'
    wavfile.write(wav, 100, np.arange(n, dtype=np.float32))
    for f in (path, wav):
        dev = make_device('replay', file=str(f), chunk_size=300, rate_factor=0, loop=True,
                          units='m/s^2')
        dev.open()
        chunks = [dev.read_chunk(0.1) for _ in range(8)]      # 300, 300, 300, 100 per pass
        assert [len(c) for c in chunks] == [300, 300, 300, 100] * 2
        assert check_contiguous(chunks) == 2 * n
        np.testing.assert_array_equal(np.concatenate([c.samples[:, 0] for c in chunks]),
                                      np.concatenate([np.arange(n)] * 2))


def test_late_non_finite_wav_sample_stops_just_before_it(tmp_path, monkeypatch):
    from ring_sensor_daq.backends import replay
    monkeypatch.setattr(replay, 'WAV_BLOCK_FRAMES', 256)
    data = np.linspace(-1, 1, 3000, dtype=np.float32)
    data[2222] = np.inf
    p = tmp_path / 'late.wav'
    wavfile.write(p, 1000, data)
    dev = make_device('replay', file=str(p), chunk_size=100, rate_factor=0)
    dev.open()
    chunks = read_all(dev)
    np.testing.assert_array_equal(np.concatenate([c.samples[:, 0] for c in chunks]),
                                  data[:2222].astype(np.float64))
    assert 'sample 2222, axis z' in dev.failed and 'not finite' in dev.failed


def test_hold_consumes_nothing_and_release_starts_at_the_next_sample(tmp_path):
    """The node holds a replay while inactive: nothing is read; released, it continues
    with the next sample, paced from the release; an unread chunk comes back first."""
    path = tmp_path / 'rec.csv'
    path.write_text('# sample_rate: 1000\nz\n' + ''.join(f'{k}\n' for k in range(400)))
    dev = make_device('replay', file=str(path), chunk_size=50, rate_factor=1.0,
                      units='m/s^2')
    assert dev.holds_while_inactive
    dev.open()
    dev.hold()
    t_end = time.monotonic() + 0.3
    while time.monotonic() < t_end:          # 0.3 s held = 300 samples not consumed
        assert dev.read_chunk(0.05) is None
    dev.release()
    t0 = time.monotonic()
    first = dev.read_chunk(0.2)
    assert first.first_sample_index == 0 and first.samples[0, 0] == 0.0
    # paced from the release (due one chunk period = 50 ms later), not a burst of the
    # 0.3 s spent held
    assert time.monotonic() - t0 >= 0.045
    dev.unread(first)
    again = dev.read_chunk(0.05)
    assert again is first
    nxt = dev.read_chunk(0.2)
    assert nxt.first_sample_index == 50
    dev.hold()
    assert dev.read_chunk(0.01) is None
    dev.release()
    rest = read_all(dev)
    assert check_contiguous([first, nxt] + rest) == 400
    np.testing.assert_array_equal(np.concatenate([c.samples[:, 0] for c in
                                                  [first, nxt] + rest]), np.arange(400))
    assert dev.stats.samples_received == 400
