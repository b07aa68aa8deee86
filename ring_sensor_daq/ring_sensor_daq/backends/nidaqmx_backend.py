"""NI-DAQmx backend (nidaqmx Python package) for an NI USB-6009 or any DAQmx device.

The task configuration is built as a plain *plan* (a list of DAQmx calls with their
arguments, :func:`ai_plan` / :func:`ao_plan`) and then applied to a real ``nidaqmx.Task``
(:func:`apply_plan`). The plan is testable without the NI driver; the rest needs hardware.

Analog input: one RSE voltage channel per accelerometer axis (``Dev1/ai0`` ...),
hardware-timed by the device's sample clock, continuous acquisition into a buffer of
``buffer_seconds``, read in chunks of ``chunk_size`` samples per channel. The USB-6009
samples at most 48 kS/s aggregate (all channels together); its RSE range is +/-10 V,
14-bit differential / 13-bit single-ended resolution.

Analog output: the motor command goes to ``ao_channel`` (USB-6009: ao0/ao1, 0..5 V,
software-timed, 5 mA: it must drive a motor driver / power amplifier, never the motor).
``motor_voltage`` [V at the motor] = ``driver_gain`` * AO volts; both the motor range and
the AO range are enforced before anything is written.
"""

import time

import numpy as np

from ..device import Device, DeviceChunk, DeviceError, DeviceLost, DeviceNotFound

TERMINAL_CONFIGS = ('RSE', 'NRSE', 'DIFF', 'PSEUDO_DIFF', 'DEFAULT')
# One home for the instrument's numbers: the simulator's measurement model.
from ring_sensor_sim.sensor import USB6009_MAX_AGGREGATE_RATE  # [S/s] all AI channels
USB6009_AO_RANGE = (0.0, 5.0)          # [V]
ERR_SAMPLES_NOT_YET_AVAILABLE = -200284
ERR_SAMPLES_NO_LONGER_AVAILABLE = -200279   # buffer overrun


def _nidaqmx():
    """Import nidaqmx or raise DeviceNotFound naming the missing package."""
    try:
        import nidaqmx  # noqa: F401
        import nidaqmx.constants  # noqa: F401
        import nidaqmx.stream_readers  # noqa: F401
        import nidaqmx.system  # noqa: F401
        return nidaqmx
    except ImportError as exc:
        raise DeviceNotFound('nidaqmx backend needs the Python package "nidaqmx" '
                             f'(pip install nidaqmx==1.7.0): {exc}') from exc


def validate_config(device='Dev1', ai_channels=('ai0',), sample_rate=1000.0, chunk_size=100,
                    terminal_config='RSE', ai_min=0.0, ai_max=3.3, buffer_seconds=1.0,
                    max_aggregate_rate=USB6009_MAX_AGGREGATE_RATE, ao_channel='',
                    ao_min=USB6009_AO_RANGE[0], ao_max=USB6009_AO_RANGE[1], driver_gain=1.0,
                    motor_voltage_max=5.0):
    if not device or '/' in device:
        raise DeviceError(f'daqmx_device={device!r} is invalid: a device name like "Dev1"')
    if not ai_channels:
        raise DeviceError('daqmx_ai_channels is empty: one channel (e.g. "ai0") per axis')
    if terminal_config not in TERMINAL_CONFIGS:
        raise DeviceError(f'daqmx_terminal_config={terminal_config!r} is invalid: '
                          f'allowed {list(TERMINAL_CONFIGS)}')
    if not sample_rate > 0:
        raise DeviceError(f'sample_rate={sample_rate} is invalid: allowed > 0 Hz')
    if sample_rate * len(ai_channels) > max_aggregate_rate:
        raise DeviceError(f'sample_rate={sample_rate} Hz x {len(ai_channels)} channels exceeds '
                          f'the device aggregate rate {max_aggregate_rate} S/s')
    if not ai_min < ai_max:
        raise DeviceError(f'daqmx_ai_min/max=({ai_min}, {ai_max}) is invalid: min < max')
    if chunk_size < 1:
        raise DeviceError(f'chunk_size={chunk_size} is invalid: allowed >= 1')
    if not buffer_seconds * sample_rate >= 2 * chunk_size:
        raise DeviceError(f'daqmx_buffer_seconds={buffer_seconds} is invalid: the buffer must '
                          f'hold at least two chunks ({2 * chunk_size / sample_rate} s)')
    if ao_channel:
        if not ao_min < ao_max:
            raise DeviceError(f'daqmx_ao_min/max=({ao_min}, {ao_max}) is invalid: min < max')
        if not driver_gain > 0:
            raise DeviceError(f'motor_driver_gain={driver_gain} is invalid: allowed > 0')
        if motor_voltage_max > driver_gain * ao_max + 1e-12:
            raise DeviceError(f'motor_voltage_max={motor_voltage_max} V cannot be reached: '
                              f'driver_gain {driver_gain} x AO max {ao_max} V')


def ai_plan(device, ai_channels, sample_rate, chunk_size, terminal_config='RSE', ai_min=0.0,
            ai_max=3.3, buffer_seconds=1.0, **_):
    """DAQmx calls that configure the accelerometer task: [(attribute path, kwargs)]."""
    plan = []
    for ch in ai_channels:
        plan.append(('ai_channels.add_ai_voltage_chan',
                     dict(physical_channel=f'{device}/{ch}', terminal_config=terminal_config,
                          min_val=float(ai_min), max_val=float(ai_max))))
    plan.append(('timing.cfg_samp_clk_timing',
                 dict(rate=float(sample_rate), sample_mode='CONTINUOUS',
                      samps_per_chan=int(max(2 * chunk_size, round(buffer_seconds * sample_rate))))))
    return plan


def ao_plan(device, ao_channel, ao_min=0.0, ao_max=5.0, **_):
    return [('ao_channels.add_ao_voltage_chan',
             dict(physical_channel=f'{device}/{ao_channel}', min_val=float(ao_min),
                  max_val=float(ao_max)))]


def resolve(kwargs, constants):
    """Turn the plan's enum names into nidaqmx.constants members."""
    out = dict(kwargs)
    if 'terminal_config' in out:
        out['terminal_config'] = getattr(constants.TerminalConfiguration, out['terminal_config'])
    if 'sample_mode' in out:
        out['sample_mode'] = getattr(constants.AcquisitionType, out['sample_mode'])
    return out


def apply_plan(task, plan, constants):
    for path, kwargs in plan:
        obj = task
        parts = path.split('.')
        for p in parts[:-1]:
            obj = getattr(obj, p)
        getattr(obj, parts[-1])(**resolve(kwargs, constants))


def motor_to_ao(motor_voltage, driver_gain, ao_min, ao_max, motor_voltage_max):
    """[V at the motor] -> [V at the AO pin], range enforced (DeviceError names the field)."""
    if not (np.isfinite(motor_voltage) and 0.0 <= motor_voltage <= motor_voltage_max):
        raise DeviceError(f'motor_voltage={motor_voltage} V is invalid: allowed '
                          f'[0, {motor_voltage_max}] V')
    ao = motor_voltage / driver_gain
    if not ao_min - 1e-12 <= ao <= ao_max + 1e-12:
        raise DeviceError(f'motor_voltage={motor_voltage} V needs {ao} V at the AO, outside '
                          f'[{ao_min}, {ao_max}] V')
    return min(max(ao, ao_min), ao_max)


class NidaqmxDevice(Device):
    name = 'nidaqmx'

    def __init__(self, device='Dev1', ai_channels=('ai0',), channel_axes=('z',),
                 sample_rate=1000.0, chunk_size=100, terminal_config='RSE', ai_min=0.0,
                 ai_max=3.3, buffer_seconds=1.0, max_aggregate_rate=USB6009_MAX_AGGREGATE_RATE,
                 ao_channel='', ao_min=USB6009_AO_RANGE[0], ao_max=USB6009_AO_RANGE[1],
                 driver_gain=1.0, motor_voltage_max=5.0):
        super().__init__()
        self.cfg = dict(device=device, ai_channels=tuple(ai_channels), sample_rate=float(sample_rate),
                        chunk_size=int(chunk_size), terminal_config=terminal_config,
                        ai_min=float(ai_min), ai_max=float(ai_max), buffer_seconds=float(buffer_seconds),
                        max_aggregate_rate=float(max_aggregate_rate), ao_channel=ao_channel,
                        ao_min=float(ao_min), ao_max=float(ao_max), driver_gain=float(driver_gain),
                        motor_voltage_max=float(motor_voltage_max))
        validate_config(**self.cfg)
        if len(channel_axes) != len(ai_channels):
            raise DeviceError(f'axes={list(channel_axes)} and daqmx_ai_channels='
                              f'{list(ai_channels)} must have the same length')
        self.channel_axes = tuple(channel_axes)
        self.supports_voltage = bool(ao_channel)
        self._ai = self._ao = self._reader = None
        self._index = 0

    def describe(self):
        c = self.cfg
        return f'nidaqmx {c["device"]}/{",".join(c["ai_channels"])}'

    def _open(self):
        nidaqmx = _nidaqmx()
        from nidaqmx import constants, errors
        from nidaqmx.stream_readers import AnalogMultiChannelReader
        c = self.cfg
        try:
            names = [d.name for d in nidaqmx.system.System.local().devices]
        except errors.DaqNotFoundError as exc:
            raise DeviceNotFound('NI-DAQmx driver (the NI-DAQmx C library, libnidaqmx) is not '
                                 f'installed on this machine: {exc}') from exc
        except errors.Error as exc:
            raise DeviceNotFound(f'NI-DAQmx driver error listing devices: {exc}') from exc
        if c['device'] not in names:
            raise DeviceNotFound(f'NI-DAQmx device {c["device"]!r} not found; present: {names}')
        try:
            self._ai = nidaqmx.Task()
            apply_plan(self._ai, ai_plan(**c), constants)
            self._reader = AnalogMultiChannelReader(self._ai.in_stream)
            if c['ao_channel']:
                self._ao = nidaqmx.Task()
                apply_plan(self._ao, ao_plan(**c), constants)
            self._ai.start()
        except errors.Error as exc:
            self._close()
            raise DeviceError(f'NI-DAQmx task configuration failed on {c["device"]}: {exc}') from exc
        self._index = 0
        self._buf = np.zeros((len(c['ai_channels']), c['chunk_size']))

    def _close(self):
        for t in (self._ai, self._ao):
            if t is not None:
                try:
                    t.close()
                except Exception:
                    pass
        self._ai = self._ao = self._reader = None

    def _read(self, timeout):
        from nidaqmx import errors
        c = self.cfg
        n = c['chunk_size']
        try:
            avail = self._ai.in_stream.avail_samp_per_chan
            if avail < n:
                time.sleep(min(timeout, (n - avail) / c['sample_rate']))
                if self._ai.in_stream.avail_samp_per_chan < n:
                    return None
            self._reader.read_many_sample(self._buf, number_of_samples_per_channel=n,
                                          timeout=max(timeout, 0.0))
        except errors.DaqError as exc:
            if exc.error_code == ERR_SAMPLES_NOT_YET_AVAILABLE:
                return None
            if exc.error_code == ERR_SAMPLES_NO_LONGER_AVAILABLE:
                self.stats.extra['overruns'] = self.stats.extra.get('overruns', 0) + 1
            raise DeviceLost(f'NI-DAQmx read failed on {c["device"]}: {exc}') from exc
        host = time.monotonic()
        index = self._index
        self._index += n
        self.stats.samples_received += n
        self.stats.frames_ok += 1
        return DeviceChunk(samples=self._buf.T.copy(), first_sample_index=index,
                           sample_rate=c['sample_rate'], device_time=index / c['sample_rate'],
                           host_time=host, channel_axes=self.channel_axes, units='V')

    def _write_voltage(self, volts):
        c = self.cfg
        ao = motor_to_ao(volts, c['driver_gain'], c['ao_min'], c['ao_max'],
                         c['motor_voltage_max'])
        if self._ao is None:
            raise DeviceLost('NI-DAQmx analog output task is not open')
        from nidaqmx import errors
        try:
            self._ao.write(ao, auto_start=True)
        except errors.DaqError as exc:
            raise DeviceLost(f'NI-DAQmx AO write failed on {c["device"]}: {exc}') from exc
