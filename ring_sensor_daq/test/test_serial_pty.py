"""Serial backend against a real pseudo-terminal fed by the device emulator process.

The emulator (ring_sensor_daq.emulator, a separate process) creates a pty and links its
slave at a path, paces frames at the sample rate, injects faults and logs what it did to
every frame; these tests read the real bytes through pyserial and compare.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ring_sensor_daq.conversion import ConversionConfig, Converter, STANDARD_GRAVITY
from ring_sensor_daq.device import Backoff, DeviceLost, DeviceStreamer
from ring_sensor_daq.backends.serial_backend import SerialDevice
from ring_sensor_daq.emulator import sine_accel

pytestmark = pytest.mark.slow
PKG_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RATE = 5000.0
FRAME = 50
AMPLITUDE, FREQUENCY = 4.0, 80.0
ADC_BITS, VREF, SENS = 12, 3.3, 0.800
#: one ADC step in m/s^2; rounding to the nearest code errs by at most half of it
LSB_SI = VREF / 2 ** ADC_BITS / SENS * STANDARD_GRAVITY


class Emulator:
    def __init__(self, tmp_path, *args):
        self.link = str(tmp_path / 'ttyRING0')
        self.log = str(tmp_path / 'frames.jsonl')
        self.stats = str(tmp_path / 'stats.json')
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join([PKG_DIR, env.get('PYTHONPATH', '')])
        cmd = [sys.executable, '-m', 'ring_sensor_daq.emulator', '--link', self.link,
               '--signal', 'sine', '--range-g', '1.5', '--sample-rate', str(RATE), '--frame-samples', str(FRAME),
               '--amplitude', str(AMPLITUDE), '--frequency', str(FREQUENCY),
               '--log', self.log, '--stats', self.stats] + list(args)
        self.proc = subprocess.Popen(cmd, env=env, start_new_session=True,
                                     stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 10
        while not os.path.lexists(self.link):
            assert self.proc.poll() is None, self.proc.stderr.read()
            assert time.monotonic() < deadline, 'emulator did not create its pty'
            time.sleep(0.02)

    def wait(self, timeout=15):
        try:
            return self.proc.wait(timeout)
        finally:
            self.stop()

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()

    def frames(self):
        with open(self.log) as f:
            return [json.loads(line) for line in f]

    def summary(self):
        with open(self.stats) as f:
            return json.load(f)


@pytest.fixture
def emulator(tmp_path):
    emus = []

    def start(*args):
        emus.append(Emulator(tmp_path, *args))
        return emus[-1]
    yield start
    for e in emus:
        e.stop()


def read_until_lost(dev, limit):
    chunks, t_end = [], time.monotonic() + limit
    try:
        while time.monotonic() < t_end:
            c = dev.read_chunk(0.1)
            if c is not None:
                chunks.append(c)
    except DeviceLost:
        pass
    return chunks


def test_clean_stream_arrives_in_si_with_device_timing(emulator):
    emu = emulator('--axes', 'xyz', '--gravity-axis', 'y', '--duration', '2.0')
    dev = SerialDevice(port=emu.link, channel_axes=('x', 'y', 'z'), sample_rate=RATE)
    dev.open()
    chunks = read_until_lost(dev, 6.0)   # the emulator closes its end after 2 s
    emu.wait()
    assert len(chunks) > 20
    conv = Converter(ConversionConfig(axes=('x', 'y', 'z'), accel_range_g=1.5))
    index = chunks[0].first_sample_index
    for c in chunks:
        assert c.first_sample_index == index and len(c) == FRAME    # no gap
        index += FRAME
        out = conv.convert(c.samples, rail_mask=c.rail_mask, channel_axes=c.channel_axes)
        truth = sine_accel(np.arange(c.first_sample_index, index), RATE, ('x', 'y', 'z'),
                           AMPLITUDE, FREQUENCY, 'y', STANDARD_GRAVITY)
        got = np.column_stack([out.x, out.y, out.z])
        # quantization (half an ADC step) plus float32 storage
        assert np.max(np.abs(got - truth)) <= 0.5 * LSB_SI + 1e-5 * 15
        assert out.saturated_count == 0
        assert c.device_time == pytest.approx(c.first_sample_index / RATE)
    # host arrival times follow the device sample clock: slope of arrival vs index ~ 1/rate
    idx = np.array([c.first_sample_index for c in chunks], float)
    host = np.array([c.host_time for c in chunks])
    slope = np.polyfit(idx, host, 1)[0]
    assert slope == pytest.approx(1.0 / RATE, rel=0.05)   # paced, not burst
    span = host[-1] - host[0]
    assert span == pytest.approx((idx[-1] - idx[0]) / RATE, abs=0.15)
    s = dev.counters
    assert s['frames_corrupt'] == 0 and s['frames_dropped'] == 0 and s['bytes_discarded'] == 0


def test_corruption_is_counted_and_never_emitted(emulator):
    emu = emulator('--axes', 'z', '--duration', '2.5', '--seed', '7',
                   '--bad-crc-rate', '0.08', '--garbage-rate', '0.1', '--drop-byte-rate', '0.05',
                   '--drop-frame-rate', '0.05')
    dev = SerialDevice(port=emu.link, channel_axes=('z',), sample_rate=RATE)
    dev.open()
    chunks = read_until_lost(dev, 7.0)
    emu.wait()
    log = emu.frames()
    got = {c.sequence: c for c in chunks}
    assert len(got) == len(chunks)
    first, last = min(got), max(got)
    window = [f for f in log if first <= f['seq'] <= last]
    intact = {f['seq'] for f in window if f['what'] in ('ok', 'garbage')}
    damaged = [f for f in window if f['what'] not in ('ok', 'garbage')]
    assert set(got) == intact                 # every intact frame, and only those
    for seq, c in got.items():                # and they are bit-exact
        f = next(x for x in log if x['seq'] == seq)
        assert c.first_sample_index == f['index']
        truth = sine_accel(np.arange(f['index'], f['index'] + FRAME), RATE, ('z',),
                           AMPLITUDE, FREQUENCY)
        volts = truth / STANDARD_GRAVITY * SENS + 1.65
        codes = np.clip(np.rint(volts / VREF * 4096), 0, 4095)
        np.testing.assert_array_equal(c.samples, codes * (VREF / 4096))
    s = dev.counters
    kinds = {k: sum(1 for f in damaged if f['what'] == k) for k in ('bad_crc', 'drop_byte',
                                                                     'dropped', 'unsent')}
    assert kinds['bad_crc'] > 3 and kinds['drop_byte'] > 1 and kinds['dropped'] > 1
    assert s['frames_dropped'] == len(damaged)          # gaps by sequence number
    assert s['samples_lost'] == FRAME * len(damaged)
    # a CRC flip is always seen as a corrupt frame; a dropped byte as one unless it hit a
    # sync byte (then the frame is skipped as garbage)
    assert kinds['bad_crc'] <= s['frames_bad_crc'] + s['frames_bad_header'] \
        <= kinds['bad_crc'] + kinds['drop_byte'] + 1
    garbage = sum(len_ for len_ in [emu.summary()['garbage_bytes']])
    assert s['bytes_discarded'] >= 0.5 * garbage * len(window) / len(log)


def test_unplug_is_detected_and_recovered_with_backoff(emulator):
    emu = emulator('--axes', 'z', '--duration', '3.0', '--unplug-after', '0.8',
                   '--unplug-for', '0.7')
    dev = SerialDevice(port=emu.link, channel_axes=('z',), sample_rate=RATE)
    events, data = [], []
    streamer = DeviceStreamer(
        dev, on_data=lambda c: data.append((time.monotonic(), c)),
        on_attach=lambda: events.append(('attach', time.monotonic())),
        on_detach=lambda r: events.append(('detach', time.monotonic(), r)),
        on_error=lambda r: events.append(('error', time.monotonic(), r)),
        backoff=Backoff(initial=0.05, maximum=0.2))
    streamer.start()
    try:
        deadline = time.monotonic() + 8
        while time.monotonic() < deadline and emu.proc.poll() is None:
            time.sleep(0.05)
    finally:
        streamer.stop()
    emu.wait()
    kinds = [e[0] for e in events]
    assert kinds.count('attach') >= 2, events          # first open and after re-plug
    assert 'detach' in kinds
    detach = next(e for e in events if e[0] == 'detach')
    reattach = [e for e in events if e[0] == 'attach'][1]
    # the port was gone for 0.7 s; re-open within back-off max (0.2 s) plus slack after it
    assert 0.6 <= reattach[1] - detach[1] <= 0.7 + 0.2 + 0.5
    errors_between = [e for e in events if e[0] == 'error' and detach[1] <= e[1] <= reattach[1]]
    assert len(errors_between) >= 2                    # several failed re-opens, backed off
    after = [c for t, c in data if t > reattach[1]]
    assert len(after) > 10                             # streaming again
    # the MCU restarted its counters (before the unplug they were past 0.8 s * RATE); the
    # few frames sent before the port re-opened are flushed by pyserial's open()
    before = [c for t, c in data if t < detach[1]]
    assert before[-1].first_sample_index >= 0.7 * RATE
    assert after[0].first_sample_index <= (0.2 + 0.3) * RATE
    assert dev.stats.losses >= 1 and dev.stats.opens >= 2
    assert dev.counters['device_resets'] >= 1
