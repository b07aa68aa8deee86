"""The small device interface every DAQ backend implements (ROS-free).

A backend is opened, delivers chunks of uniformly sampled readings with the *device's*
sample counter, optionally drives the motor voltage, and is closed:

    dev = make_device('serial', port='/dev/ttyACM0', ...)
    dev.open()                      # raises DeviceNotFound / DeviceError
    chunk = dev.read_chunk(timeout=0.1)   # DeviceChunk or None; raises DeviceLost
    dev.write_voltage(3.0)          # [V] at the motor terminals; DeviceError if unsupported
    dev.close()

For callback-style use (like phidgets_api's attach/detach/data/error handlers) wrap it in
a :class:`DeviceStreamer`, which runs the read loop in a thread, calls the handlers, and on
device loss closes and re-opens the device with exponential back-off, without the caller
restarting anything.
"""

import threading
from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Tuple

import numpy as np


class DeviceError(RuntimeError):
    """A device could not be used (bad configuration, unsupported operation)."""


class DeviceNotFound(DeviceError):
    """The device, its driver or the Python package it needs is missing. Message names it."""


class DeviceLost(DeviceError):
    """The device went away while streaming (unplugged, port closed, driver error)."""


@dataclass
class DeviceChunk:
    """A contiguous block of samples as the device delivered them.

    samples: (n, n_channels) float64 array in ``units`` ('V' from an ADC, 'm/s^2' from an
      SI replay). Column i is ``channel_axes[i]``.
    first_sample_index: the device's count of samples (per channel) before this chunk since
      the device started streaming; consecutive chunks without loss differ by n.
    device_time: [s] time of the first sample on the device's sample clock
      (first_sample_index / sample_rate unless the device reports time itself).
    host_time: [s] time.monotonic() when the chunk was received by the host.
    rail_mask: optional bool (n, n_channels), True where the ADC reading sits at a rail.
    """

    samples: np.ndarray
    first_sample_index: int
    sample_rate: float
    device_time: float
    host_time: float
    channel_axes: Tuple[str, ...]
    units: str = 'V'
    rail_mask: Optional[np.ndarray] = None
    sequence: Optional[int] = None   # device frame sequence number, where there is one

    def __len__(self):
        return int(self.samples.shape[0])


@dataclass
class DeviceStats:
    """Counters a backend keeps; all monotonic non-decreasing while the object lives."""

    frames_ok: int = 0
    frames_corrupt: int = 0        # bad CRC / bad header / inconsistent frame
    frames_dropped: int = 0        # frames missing by sequence number
    samples_received: int = 0
    samples_lost: int = 0          # samples missing by sample index
    bytes_discarded: int = 0       # garbage between frames
    device_resets: int = 0         # device counters restarted (re-plug, reboot)
    opens: int = 0
    losses: int = 0
    extra: Dict[str, int] = field(default_factory=dict)

    def as_dict(self):
        d = {k: v for k, v in self.__dict__.items() if k != 'extra'}
        d.update(self.extra)
        return d


class Device:
    """Base class of a backend. Subclasses implement _open, _read, _close, _write_voltage."""

    name = 'device'
    supports_voltage = False
    #: False (live hardware): the driver keeps reading while its node is inactive, to keep
    #: the device healthy (no buffer overrun) and the clock mapping current; what is read
    #: then is not published. True (replay): the device supports hold()/release()/unread()
    #: and the driver holds it while inactive, so no recorded sample is consumed unseen.
    holds_while_inactive = False

    def __init__(self):
        self.stats = DeviceStats()
        self.is_open = False

    def open(self):
        if self.is_open:
            return
        self._open()
        self.is_open = True
        self.stats.opens += 1

    def read_chunk(self, timeout: float = 0.1) -> Optional[DeviceChunk]:
        """Next chunk, or None if nothing arrived within ``timeout`` [s]. DeviceLost on loss."""
        if not self.is_open:
            raise DeviceLost(f'{self.name}: not open')
        return self._read(timeout)

    def write_voltage(self, volts: float):
        """Drive the motor with ``volts`` [V] at its terminals (range checked by the backend)."""
        if not self.supports_voltage:
            raise DeviceError(f'{self.name}: this backend has no motor voltage output')
        self._write_voltage(float(volts))

    def close(self):
        if self.is_open:
            self.is_open = False
            try:
                self._close()
            except Exception:   # closing a lost device must never fail the caller
                pass

    def describe(self) -> str:
        return self.name

    # --- to implement
    def _open(self):
        raise NotImplementedError

    def _read(self, timeout):
        raise NotImplementedError

    def _close(self):
        pass

    def _write_voltage(self, volts):
        raise NotImplementedError


class Backoff:
    """Exponential back-off: initial, initial*factor, ... capped at maximum [s]."""

    def __init__(self, initial=0.1, maximum=5.0, factor=2.0):
        self.initial, self.maximum, self.factor = initial, maximum, factor
        self.reset()

    def reset(self):
        self.current = self.initial

    def next(self):
        d = self.current
        self.current = min(self.maximum, self.current * self.factor)
        return d


class DeviceStreamer:
    """Runs a device's read loop in a thread, with handlers and automatic re-open.

    on_data(chunk), on_attach(), on_detach(reason: str), on_error(reason: str) are called
    from the streaming thread. State is one of 'closed', 'opening', 'streaming',
    'lost' (waiting to retry), 'stopped'.
    """

    def __init__(self, device: Device, on_data: Callable[[DeviceChunk], None],
                 on_attach: Optional[Callable[[], None]] = None,
                 on_detach: Optional[Callable[[str], None]] = None,
                 on_error: Optional[Callable[[str], None]] = None,
                 backoff: Optional[Backoff] = None, read_timeout: float = 0.1):
        self.device = device
        self.on_data, self.on_attach = on_data, on_attach
        self.on_detach, self.on_error = on_detach, on_error
        self.backoff = backoff or Backoff()
        self.read_timeout = read_timeout
        self.state = 'closed'
        self.last_error = ''
        self._stop = threading.Event()
        self._thread = None

    def start(self):
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f'{self.device.name}-reader',
                                        daemon=True)
        self._thread.start()

    def stop(self, timeout=2.0):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self.device.close()
        self.state = 'stopped'

    def _call(self, fn, *args):
        if fn is not None:
            try:
                fn(*args)
            except Exception as exc:   # a handler bug must not kill the reader
                self.last_error = f'handler {getattr(fn, "__name__", fn)} failed: {exc!r}'

    def _run(self):
        while not self._stop.is_set():
            if not self.device.is_open:
                self.state = 'opening'
                try:
                    self.device.open()
                except DeviceError as exc:
                    self._lost(str(exc), opened=False)
                    continue
                self.backoff.reset()
                self.state = 'streaming'
                self._call(self.on_attach)
            try:
                chunk = self.device.read_chunk(self.read_timeout)
            except DeviceError as exc:
                self.device.stats.losses += 1
                self.device.close()
                self._call(self.on_detach, str(exc))
                self._lost(str(exc), opened=True)
                continue
            if chunk is not None and len(chunk):
                self._call(self.on_data, chunk)

    def _lost(self, reason, opened):
        self.state = 'lost'
        self.last_error = reason
        self._call(self.on_error, reason)
        self._stop.wait(self.backoff.next())


def make_device(backend: str, **kwargs) -> Device:
    """Factory: 'serial', 'replay' or 'nidaqmx'. Backend modules are imported only here."""
    if backend == 'serial':
        from .backends.serial_backend import SerialDevice
        return SerialDevice(**kwargs)
    if backend == 'replay':
        from .backends.replay import ReplayDevice
        return ReplayDevice(**kwargs)
    if backend == 'nidaqmx':
        from .backends.nidaqmx_backend import NidaqmxDevice
        return NidaqmxDevice(**kwargs)
    raise DeviceError(f"backend={backend!r} is invalid: allowed 'serial', 'replay', 'nidaqmx'")

