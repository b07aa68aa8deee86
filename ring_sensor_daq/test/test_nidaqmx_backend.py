"""NI-DAQmx backend: the task configuration, as far as the nidaqmx package allows without
the NI driver. The plan is applied to a recorder that binds every call against the real
nidaqmx method signatures and enum types; opening without a driver must name what is
missing. Reading and writing real samples needs hardware (not tried; see README)."""

import inspect

import pytest

from ring_sensor_daq.backends import nidaqmx_backend as nb
from ring_sensor_daq.device import DeviceError, DeviceNotFound, make_device

nidaqmx = pytest.importorskip('nidaqmx')
from nidaqmx import constants  # noqa: E402
from nidaqmx.task import Timing  # noqa: E402
from nidaqmx.task.collections import AIChannelCollection, AOChannelCollection  # noqa: E402


class Recorder:
    """Stands in for nidaqmx.Task's sub-objects; checks calls against the real API."""

    def __init__(self):
        self.calls = []
        self.ai_channels = self._proxy(AIChannelCollection)
        self.ao_channels = self._proxy(AOChannelCollection)
        self.timing = self._proxy(Timing)

    def _proxy(self, cls):
        rec = self

        class P:
            def __getattr__(self, name):
                sig = inspect.signature(getattr(cls, name))

                def call(*args, **kwargs):
                    sig.bind(None, *args, **kwargs)     # raises TypeError on a wrong call
                    rec.calls.append((cls.__name__, name, kwargs))
                return call
        return P()


def usb6009(**kw):
    cfg = dict(device='Dev1', ai_channels=('ai0', 'ai1', 'ai2'), sample_rate=10000.0,
               chunk_size=200, terminal_config='RSE', ai_min=0.0, ai_max=3.3,
               buffer_seconds=1.0, ao_channel='ao0')
    cfg.update(kw)
    return cfg


def test_ai_plan_applies_to_the_real_api():
    rec = Recorder()
    nb.apply_plan(rec, nb.ai_plan(**usb6009()), constants)
    chans = [c for c in rec.calls if c[1] == 'add_ai_voltage_chan']
    assert [c[2]['physical_channel'] for c in chans] == ['Dev1/ai0', 'Dev1/ai1', 'Dev1/ai2']
    for c in chans:
        assert c[2]['terminal_config'] is constants.TerminalConfiguration.RSE
        assert (c[2]['min_val'], c[2]['max_val']) == (0.0, 3.3)
    (timing,) = [c for c in rec.calls if c[1] == 'cfg_samp_clk_timing']
    assert timing[2]['rate'] == 10000.0
    assert timing[2]['sample_mode'] is constants.AcquisitionType.CONTINUOUS   # hardware-timed
    assert timing[2]['samps_per_chan'] == 10000                              # 1 s buffer


def test_ao_plan_applies_to_the_real_api():
    rec = Recorder()
    nb.apply_plan(rec, nb.ao_plan(**usb6009()), constants)
    assert rec.calls == [('AOChannelCollection', 'add_ao_voltage_chan',
                          dict(physical_channel='Dev1/ao0', min_val=0.0, max_val=5.0))]


@pytest.mark.parametrize('kw, field', [
    (dict(sample_rate=20000.0), 'aggregate'),         # 3 x 20 kS/s > 48 kS/s of the USB-6009
    (dict(terminal_config='SINGLE'), 'daqmx_terminal_config'),
    (dict(ai_min=5.0, ai_max=0.0), 'daqmx_ai_min'),
    (dict(device='Dev1/ai0'), 'daqmx_device'),
    (dict(buffer_seconds=0.01), 'daqmx_buffer_seconds'),
    (dict(ai_channels=()), 'daqmx_ai_channels'),
])
def test_bad_configuration_is_rejected_before_the_driver(kw, field):
    with pytest.raises(DeviceError, match=field):
        nb.validate_config(**usb6009(**kw))


def test_motor_voltage_range_enforced():
    # a 0..5 V AO driving a x2.4 power amplifier reaches 12 V at the motor
    assert nb.motor_to_ao(6.0, 2.4, 0.0, 5.0, 12.0) == pytest.approx(2.5)
    for bad in (-0.1, 12.5, float('nan')):
        with pytest.raises(DeviceError, match='motor_voltage'):
            nb.motor_to_ao(bad, 2.4, 0.0, 5.0, 12.0)
    with pytest.raises(DeviceError, match='motor_voltage_max'):
        nb.validate_config(**usb6009(driver_gain=1.0, motor_voltage_max=12.0))


def test_open_without_driver_names_what_is_missing():
    dev = make_device('nidaqmx', channel_axes=('x', 'y', 'z'), **usb6009())
    try:
        names = [d.name for d in nidaqmx.system.System.local().devices]
    except nidaqmx.errors.DaqNotFoundError:
        names = None
    if names is not None:
        pytest.skip(f'an NI-DAQmx driver is installed here (devices {names})')
    with pytest.raises(DeviceNotFound, match='NI-DAQmx driver'):
        dev.open()
    assert not dev.is_open


def test_axes_must_match_channels():
    with pytest.raises(DeviceError, match='daqmx_ai_channels'):
        make_device('nidaqmx', channel_axes=('z',), **usb6009())


def test_missing_python_package_names_it(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, 'nidaqmx', None)      # import nidaqmx -> ImportError
    with pytest.raises(DeviceNotFound, match='Python package "nidaqmx"'):
        make_device('nidaqmx', channel_axes=('z',), **usb6009(ai_channels=('ai0',))).open()
