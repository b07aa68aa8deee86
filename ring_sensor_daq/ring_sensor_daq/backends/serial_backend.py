"""Serial MCU stream backend (pyserial): frames of doc/frame_format.md -> DeviceChunks.

The port is any pyserial URL or path (/dev/ttyACM0, /dev/serial/by-id/..., a pty link of
the device emulator, loop://). Motor voltage is sent to the firmware as an ASCII line
``V <volts>\\n`` (see doc/firmware/ring_sensor_stream.ino); the firmware maps it to its
PWM/DAC through the motor driver and clamps it to its own limit.
"""

import time

from ..device import Device, DeviceChunk, DeviceError, DeviceLost, DeviceNotFound
from ..frames import FrameParser

try:
    import serial
except ImportError:   # pragma: no cover - pyserial is a declared dependency
    serial = None


class SerialDevice(Device):
    name = 'serial'
    POLL = 0.02   # [s] longest single blocking read
    supports_voltage = True

    def __init__(self, port='/dev/ttyACM0', baud=921600, channel_axes=('z',),
                 sample_rate=None, rate_tolerance=0.01, motor_voltage_max=5.0,
                 max_read=65536, stall_timeout=0.25):
        super().__init__()
        if serial is None:
            raise DeviceNotFound('serial backend needs the Python package pyserial '
                                 '(pip install pyserial)')
        self.port, self.baud = port, int(baud)
        self.channel_axes = tuple(channel_axes)
        self.sample_rate = sample_rate      # expected rate [Hz] or None (take the device's)
        self.rate_tolerance = rate_tolerance
        self.motor_voltage_max = float(motor_voltage_max)
        self.max_read = int(max_read)
        self.stall_timeout = float(stall_timeout)
        self._last_data = time.monotonic()
        self.parser = FrameParser(expected_channels=len(self.channel_axes))
        self.rate_mismatch = 0
        self.last_mismatched_rate = None
        self._ser = None
        self._pending = []

    def describe(self):
        return f'serial {self.port} @ {self.baud} baud'

    def _open(self):
        try:
            self._ser = serial.serial_for_url(self.port, baudrate=self.baud, timeout=self.POLL,
                                              write_timeout=0.5, exclusive=True)
        except TypeError:   # URL handlers without 'exclusive'
            self._ser = serial.serial_for_url(self.port, baudrate=self.baud, timeout=self.POLL,
                                              write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceNotFound(f'serial port {self.port!r} cannot be opened: {exc}') from exc
        self.parser.reset_stream()
        self._last_data = time.monotonic()
        # note: pyserial's open() flushes the OS input buffer (tcflush), so samples the
        # device sent before the port was opened are not seen; the sample index shows it

    def _close(self):
        ser, self._ser = self._ser, None
        self.parser.reset_stream()
        self._pending = []
        if ser is not None:
            ser.close()

    def _read(self, timeout):
        """Read what is there (waiting up to ``timeout`` for the first byte); one chunk per frame."""
        if self._pending:
            return self._pending.pop(0)
        deadline = time.monotonic() + timeout
        while True:
            try:
                # blocks at most POLL s when nothing is waiting (timeout set at open)
                data = self._ser.read(min(max(self._ser.in_waiting, 1), self.max_read))
            except (serial.SerialException, OSError) as exc:
                raise DeviceLost(f'serial port {self.port!r} lost: {exc}') from exc
            host_time = time.monotonic()
            frames = []
            if data:
                self._last_data = host_time
                frames = self.parser.feed(data)
            elif host_time - self._last_data > self.stall_timeout:
                # nothing more is coming for now: do not hold intact frames behind a
                # corrupt header that claims more bytes than will arrive
                frames = self.parser.flush()
            if frames:
                for frame in frames:
                    chunk = self._to_chunk(frame, host_time)
                    if chunk is not None:
                        self._pending.append(chunk)
                if self._pending:
                    return self._pending.pop(0)
            if time.monotonic() >= deadline:
                return None

    def _to_chunk(self, frame, host_time):
        rate = frame.sample_rate
        if self.sample_rate:
            if abs(rate - self.sample_rate) > self.rate_tolerance * self.sample_rate:
                self.rate_mismatch += 1
                self.last_mismatched_rate = rate
                return None
        self.stats.samples_received += frame.n_samples
        return DeviceChunk(samples=frame.volts(), first_sample_index=frame.first_sample_index,
                           sample_rate=rate, device_time=frame.first_sample_index / rate,
                           host_time=host_time, channel_axes=self.channel_axes, units='V',
                           rail_mask=frame.rail_mask(), sequence=frame.sequence)

    def _write_voltage(self, volts):
        if not (0.0 <= volts <= self.motor_voltage_max):
            raise DeviceError(f'motor_voltage={volts} V is invalid: allowed '
                              f'[0, {self.motor_voltage_max}] V')
        if self._ser is None:
            raise DeviceLost(f'serial port {self.port!r} not open')
        try:
            self._ser.write(f'V {volts:.4f}\n'.encode('ascii'))
        except (serial.SerialException, OSError) as exc:
            raise DeviceLost(f'serial port {self.port!r} lost on write: {exc}') from exc

    @property
    def counters(self):
        """Parser counters plus backend ones (copied into self.stats)."""
        p = self.parser
        s = self.stats
        s.frames_ok, s.frames_corrupt = p.frames_ok, p.frames_corrupt
        s.frames_dropped, s.samples_lost = p.frames_dropped, p.samples_lost
        s.bytes_discarded, s.device_resets = p.bytes_discarded, p.device_resets
        d = s.as_dict()
        d.update(p.counters())
        d['rate_mismatch'] = self.rate_mismatch
        return d

