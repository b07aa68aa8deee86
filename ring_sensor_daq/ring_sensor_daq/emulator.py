"""Device emulator: an MCU that streams frames of a simulated accelerometer in real time.

Writes frames of doc/frame_format.md to a pseudo-terminal it creates (``--link PATH``:
the pty's slave is symlinked at PATH, like a /dev/serial/by-id link) or to an existing
tty/pty (``--port PATH``). Paced at real time by the configured sample rate. The signal
is the streaming model ``ring_sensor_sim.model.Simulator`` when that library is present
(``--signal model``), else a sinusoid (``--signal sine``, deterministic: a pure function of
the sample index, see :func:`sine_accel`). Accelerations are converted to MMA7361L volts
and quantized by an ADC of ``--adc-bits`` at ``--vref``.

Fault injection (seeded): ``--bad-crc-rate`` (flip a bit in a frame's samples/CRC),
``--garbage-rate`` (random bytes before a frame), ``--drop-byte-rate`` (delete one byte of
a frame), ``--drop-frame-rate`` (skip a frame), ``--unplug-after S --unplug-for D`` (close
the pty and remove the link for D s, then come back with restarted counters, like a
re-plugged MCU; SIGUSR1 does the same at once), ``--duration`` (stop and close). Host commands ``V <volts>`` on the same
port set the motor voltage (used by the model signal). ``--log`` writes one JSON line per
frame (sequence, first index, what was done to it), ``--stats`` a JSON summary at exit.

    python -m ring_sensor_daq.emulator --link /tmp/ttyRING --sample-rate 10000 --axes z
"""

import argparse
import json
import os
import signal
import sys
import termios
import time
import tty

import numpy as np

from .conversion import AXES, STANDARD_GRAVITY, AxisCalibration, MMA7361L_ZERO_G, accel_to_volts, \
    nominal_sensitivity
from .frames import MAX_SAMPLES, SYNC, encode_frame


def sine_accel(index, sample_rate, axes, amplitude, frequency, gravity_axis=None,
               gravity=0.0):
    """[m/s^2] (n, len(axes)) of the deterministic test signal at absolute sample indices.

    Axis k (position in AXES) has phase k * pi/2; the gravity axis adds ``gravity``.
    """
    t = np.asarray(index, dtype=np.float64) / sample_rate
    out = np.empty((t.size, len(axes)))
    for col, axis in enumerate(axes):
        k = AXES.index(axis)
        out[:, col] = amplitude * np.sin(2.0 * np.pi * frequency * t + k * np.pi / 2.0)
        if axis == gravity_axis:
            out[:, col] += gravity
    return out


def accel_to_codes(accel, axes, range_g, adc_bits, vref):
    """[m/s^2] -> ADC codes via nominal MMA7361L calibration; clipped at the rails."""
    cal = AxisCalibration(MMA7361L_ZERO_G, nominal_sensitivity(range_g))
    volts = accel_to_volts(accel, cal)
    codes = np.rint(volts / vref * (1 << adc_bits))
    return np.clip(codes, 0, (1 << adc_bits) - 1).astype(np.uint16)


class SineSource:
    name = 'sine'

    def __init__(self, args):
        self.args = args

    def accel(self, first_index, n):
        a = self.args
        return sine_accel(np.arange(first_index, first_index + n), a.sample_rate, a.axes,
                          a.amplitude, a.frequency, a.gravity_axis, a.gravity)

    def set_voltage(self, volts):
        pass


class ModelSource:
    """Acceleration of the vibrating mass from ring_sensor_sim.model.Simulator."""

    name = 'model'

    def __init__(self, args):
        from ring_sensor_sim.model import Simulator, presets   # noqa: raises ImportError
        self.args = args
        exp = presets.beam_experiment(args.experiment)
        self.config = exp.configuration(args.stiffness)
        if args.voltage is not None:
            self.config = self.config.replace(voltage=args.voltage)
        self.sim = Simulator(self.config, sample_rate=args.sample_rate)
        self.rng = np.random.default_rng(args.seed + 1)

    def accel(self, first_index, n):
        a = self.args
        vib = np.asarray(self.sim.advance(n).acceleration, dtype=np.float64)
        out = np.zeros((n, len(a.axes)))
        for col, axis in enumerate(a.axes):
            if axis == a.vibration_axis:
                out[:, col] = vib
            if axis == a.gravity_axis:
                out[:, col] += a.gravity
        if a.noise > 0:
            out += self.rng.normal(0.0, a.noise, out.shape)
        return out

    def set_voltage(self, volts):
        self.sim.voltage = float(volts)


class PtyPort:
    """A pseudo-terminal pair owned by the emulator; slave symlinked at ``link``."""

    def __init__(self, link):
        self.link = link
        self.master = self.slave = None

    def open(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave, termios.TCSANOW)   # no echo, no CR/NL or flow-control mangling
        os.set_blocking(self.master, False)
        name = os.ttyname(self.slave)
        tmp = self.link + '.tmp'
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(name, tmp)
        os.replace(tmp, self.link)
        return name

    def close(self):
        if self.link and os.path.lexists(self.link):
            os.unlink(self.link)
        for fd in (self.master, self.slave):
            if fd is not None:
                os.close(fd)
        self.master = self.slave = None

    @property
    def fd(self):
        return self.master


class PathPort:
    """An existing tty/pty path (a real serial port or the other end of socat)."""

    def __init__(self, path):
        self.path, self.fd = path, None

    def open(self):
        self.fd = os.open(self.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        if os.isatty(self.fd):
            tty.setraw(self.fd, termios.TCSANOW)
        return self.path

    def close(self):
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog='device_emulator', description=__doc__.split('\n\n')[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument('--link', help='create a pty and symlink its slave at this path')
    g.add_argument('--port', help='write to this existing tty/pty path')
    p.add_argument('--sample-rate', type=float, default=10000.0, help='[Hz]')
    p.add_argument('--frame-samples', type=int, default=100, help='samples per frame')
    p.add_argument('--axes', default='z', help='channels, e.g. z or xyz')
    p.add_argument('--vibration-axis', default='z')
    p.add_argument('--range-g', type=float, default=6.0, help='MMA7361L range [g]: 1.5 or 6')
    p.add_argument('--adc-bits', type=int, default=12)
    p.add_argument('--vref', type=float, default=3.3, help='[V] ADC reference')
    p.add_argument('--signal', choices=('auto', 'model', 'sine'), default='auto')
    p.add_argument('--amplitude', type=float, default=5.0, help='[m/s^2] sine amplitude')
    p.add_argument('--frequency', type=float, default=120.0, help='[Hz] sine frequency')
    p.add_argument('--gravity-axis', default=None, help='axis that also sees gravity')
    p.add_argument('--gravity', type=float, default=STANDARD_GRAVITY, help='[m/s^2]')
    p.add_argument('--noise', type=float, default=0.0, help='[m/s^2] rms (model signal)')
    p.add_argument('--experiment', type=int, default=1, help='beam experiment preset (model)')
    p.add_argument('--stiffness', type=float, default=1500.0, help='[N/m] (model)')
    p.add_argument('--voltage', type=float, default=None, help='[V] initial motor voltage')
    p.add_argument('--bad-crc-rate', type=float, default=0.0)
    p.add_argument('--garbage-rate', type=float, default=0.0)
    p.add_argument('--garbage-any', action='store_true',
                   help='garbage may contain the sync byte (counts no longer exact)')
    p.add_argument('--drop-byte-rate', type=float, default=0.0)
    p.add_argument('--drop-frame-rate', type=float, default=0.0)
    p.add_argument('--unplug-after', type=float, default=None, help='[s]')
    p.add_argument('--unplug-for', type=float, default=1.0, help='[s]')
    p.add_argument('--keep-counters', action='store_true',
                   help='on re-plug continue sequence/sample index (default: restart at 0)')
    p.add_argument('--duration', type=float, default=None, help='[s] then close and exit')
    p.add_argument('--seed', type=int, default=1)
    p.add_argument('--log', default=None, help='JSON lines per frame')
    p.add_argument('--stats', default=None, help='JSON summary at exit')
    args = p.parse_args(argv)
    args.axes = tuple(args.axes)
    for a in args.axes + (args.vibration_axis,):
        if a not in AXES:
            p.error(f'axis {a!r} is invalid: allowed x, y, z')
    if not 1 <= args.frame_samples <= MAX_SAMPLES:
        p.error(f'--frame-samples={args.frame_samples} is invalid: allowed 1..{MAX_SAMPLES}')
    nominal_sensitivity(args.range_g)
    return args


def make_source(args):
    if args.signal in ('auto', 'model'):
        try:
            return ModelSource(args)
        except Exception as exc:
            if args.signal == 'model':
                raise SystemExit(f'--signal model needs ring_sensor_sim.model: {exc!r}')
    return SineSource(args)


class Emulator:
    def __init__(self, args):
        self.args = args
        self.rng = np.random.default_rng(args.seed)
        self.port = PtyPort(args.link) if args.link else PathPort(args.port)
        self.source = make_source(args)
        self.log = open(args.log, 'w') if args.log else None
        self.stats = dict(signal=self.source.name, frames=0, sent=0, bad_crc=0, garbage=0,
                          garbage_bytes=0, drop_byte=0, dropped=0, unsent=0, unplugs=0,
                          commands=[], samples=0)
        self._stop = False
        self._unplug_now = False
        self._cmd = b''

    def _record(self, seq, index, n, what):
        if self.log:
            self.log.write(json.dumps(dict(seq=seq, index=index, n=n, what=what)) + '\n')

    def _mangle(self, frame):
        a, rng = self.args, self.rng
        what = 'ok'
        data = bytearray(frame)
        if rng.random() < a.drop_frame_rate:
            return b'', 'dropped'
        if rng.random() < a.bad_crc_rate:
            pos = int(rng.integers(26, len(data)))      # samples or CRC: never the header
            data[pos] ^= 1 << int(rng.integers(0, 8))
            what = 'bad_crc'
        elif rng.random() < a.drop_byte_rate:
            del data[int(rng.integers(0, len(data)))]
            what = 'drop_byte'
        if rng.random() < a.garbage_rate:
            g = rng.integers(0, 256, int(rng.integers(1, 65)), dtype=np.uint8).tobytes()
            if not a.garbage_any:
                g = g.replace(SYNC[:1], b'\x00')
            self.stats['garbage'] += 1
            self.stats['garbage_bytes'] += len(g)
            data = bytearray(g) + data
            if what == 'ok':
                what = 'garbage'
        return bytes(data), what

    def _write(self, data):
        try:
            return os.write(self.port.fd, data) == len(data)
        except BlockingIOError:
            return False
        except OSError:
            return False

    def _poll_commands(self):
        try:
            data = os.read(self.port.fd, 4096)
        except (BlockingIOError, OSError):
            return
        self._cmd = (self._cmd + data)[-4096:]
        while b'\n' in self._cmd:
            line, self._cmd = self._cmd.split(b'\n', 1)
            parts = line.decode('ascii', 'replace').split()
            if len(parts) == 2 and parts[0] == 'V':
                try:
                    v = float(parts[1])
                except ValueError:
                    continue
                self.stats['commands'].append(v)
                self.source.set_voltage(v)

    def run(self):
        a = self.args
        name = self.port.open()
        print(f'device_emulator: streaming {self.source.name} signal, {a.sample_rate:g} Hz, '
              f'axes {"".join(a.axes)} on {name}' + (f' (link {a.link})' if a.link else ''),
              file=sys.stderr, flush=True)
        n = a.frame_samples
        seq, index = 0, 0
        t_start = time.monotonic()
        t0 = t_start          # time of sample index 0
        unplug_at = t_start + a.unplug_after if a.unplug_after is not None else None
        while not self._stop:
            now = time.monotonic()
            if a.duration is not None and now - t_start >= a.duration:
                break
            if (unplug_at is not None and now >= unplug_at) or self._unplug_now:
                self._unplug_now = False
                self.port.close()
                self.stats['unplugs'] += 1
                print('device_emulator: unplugged', file=sys.stderr, flush=True)
                time.sleep(a.unplug_for)
                name = self.port.open()
                print(f'device_emulator: re-plugged on {name}', file=sys.stderr, flush=True)
                unplug_at = None
                if not a.keep_counters:
                    seq, index = 0, 0
                t0 = time.monotonic() - index / a.sample_rate
                continue
            due = t0 + (index + n) / a.sample_rate
            if due > now:
                time.sleep(min(due - now, 0.05))
                continue
            codes = accel_to_codes(self.source.accel(index, n), a.axes, a.range_g,
                                   a.adc_bits, a.vref)
            frame = encode_frame(seq, index, codes, a.sample_rate, a.adc_bits, a.vref)
            data, what = self._mangle(frame)
            self.stats['frames'] += 1
            if what in ('bad_crc', 'drop_byte', 'dropped'):
                self.stats[what] += 1
            if data and not self._write(data):
                what = 'unsent'
                self.stats['unsent'] += 1
            elif data:
                self.stats['sent'] += 1
            self._record(seq, index, n, what)
            self._poll_commands()
            seq = (seq + 1) & 0xFFFFFFFF
            index += n
            self.stats['samples'] = index
        self.close()

    def close(self):
        self.port.close()
        if self.log:
            self.log.close()
            self.log = None
        if self.args.stats:
            with open(self.args.stats, 'w') as f:
                json.dump(self.stats, f)


def main(argv=None):
    args = parse_args(argv)
    emu = Emulator(args)

    def stop(signum, frame):
        emu._stop = True
    def unplug(signum, frame):
        emu._unplug_now = True
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGUSR1, unplug)
    emu.run()
    return 0


if __name__ == '__main__':
    sys.exit(main())
