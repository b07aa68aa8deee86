"""daq_node: lifecycle driver publishing ``accel`` and ``motor_state`` from real hardware.

Thin ROS layer over the ROS-free core (device.py, backends/, conversion.py, timing.py).

Lifecycle:
* configure: validates the parameters, creates the backend and opens the device (a
  missing device/driver/package fails the transition with an error naming it), creates
  the lifecycle publishers ``accel`` (AccelChunk, reliable keep-last 50, like the
  simulator) and ``motor_state`` (MotorState, sensor-data QoS) and starts the reader
  thread. While inactive, a live device is read (device health, clock mapping) but
  nothing is published; a replay is *held*: the file is not consumed until activate.
* activate: publishes every chunk; drives the motor voltage where the backend can; a
  replay starts (or continues) at its next unpublished sample.
* deactivate: stops publishing; motor voltage to 0 V; a replay is held again.
* cleanup / shutdown: stops the reader, motor to 0 V, closes the device, destroys the
  publishers.

Device loss while configured: reported as ERROR on ``/diagnostics`` and the device is
re-opened with exponential back-off in the reader thread, without a transition or
restart; the stamps/indices re-anchor so that the outage is a visible gap.

Parameters: see PARAMETERS below and ring_sensor_daq/README.md. Structural ones
(backend, port, rates, axes, ...) can only be changed while unconfigured; the rest apply
live.
"""

import array
import math
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lifecycle_msgs.msg import Transition
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import (HistoryPolicy, QoSProfile, ReliabilityPolicy, DurabilityPolicy,
                       qos_profile_sensor_data)
from ring_sensor_msgs.msg import AccelChunk, MotorState
from ring_sensor_sim.model import presets as _presets

from .conversion import (AXES, AxisCalibration, ConversionConfig, ConversionError, Converter,
                         MMA7361L_SENSITIVITY, MMA7361L_ZERO_G, nominal_sensitivity)
from .device import Backoff, DeviceError, DeviceStreamer, make_device
from .timing import Timeline

ACCEL_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       depth=50, durability=DurabilityPolicy.VOLATILE)

D, I, S, B, SA = (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER,
                  ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_BOOL,
                  ParameterType.PARAMETER_STRING_ARRAY)

# name: (default, type, description, range (lo, hi) or None, structural)
PARAMETERS = {
    'backend': ('serial', S, "data source: 'serial' (MCU frame stream), 'nidaqmx' "
                "(NI-DAQmx device, e.g. USB-6009) or 'replay' (CSV/WAV file)", None, True),
    'port': ('/dev/ttyACM0', S, 'serial: port path or pyserial URL', None, True),
    'baud': (921600, I, 'serial: baud rate [bit/s] (ignored by USB CDC)', (1200, 12000000), True),
    'sample_rate': (10000.0, D, '[Hz] sample rate per channel. nidaqmx: the hardware sample '
                    'clock; serial: the rate frames must carry (0 = accept the device\'s); '
                    'replay: overrides the file\'s (0 = from the file)', (0.0, 1.0e6), True),
    'chunk_size': (100, I, '[samples] per published chunk (nidaqmx, replay; serial: set by '
                   'the firmware\'s frame size)', (1, 1024), True),
    'axes': ('z', S, 'accelerometer axes in device channel order, letters of xyz (like the '
             "simulator's sensor.axes), e.g. 'xyz' = channel 0 is X, 'z' = one channel", None,
             True),
    'vibration_axis': ('z', S, 'axis aligned with the vibration (beam: z, ring: x)', None, False),
    'accel_range_g': (6.0, D, '[g] MMA7361L g-Select range: 1.5 (800 mV/g) or 6 (206 mV/g); '
                      'readings at or beyond it count as saturated', (1.5, 6.0), False),
    'adc_min': (0.0, D, '[V] lower rail of the input (sensor output 0 V); readings at it are '
                'saturated. nidaqmx: AI channel min_val', (-10.0, 10.0), False),
    'adc_max': (3.3, D, '[V] upper rail of the input (sensor Vdd); readings at it are '
                'saturated. nidaqmx: AI channel max_val', (-10.0, 10.0), False),
    'voltage': (0.0, D, '[V] motor supply voltage (shared name with the simulator and the '
                'estimator). Driven through the backend\'s output where it has one (nidaqmx '
                'AO, serial "V" command), else it records what the bench supply is set to; '
                'at most motor_voltage_max', (0.0, 30.0), False),
    'motor_voltage_max': (5.0, D, '[V] highest motor voltage the driver may command',
                          (0.0, 30.0), True),
    'motor_driver_gain': (1.0, D, '[V/V] nidaqmx: motor volts per AO volt of the motor '
                          'driver/amplifier', (0.01, 100.0), True),
    'accel_frame_id': ('accel', S, 'frame_id of the accel chunks (the accelerometer as '
                       'mounted)', None, False),
    'motor_frame_id': ('motor', S, 'frame_id of motor_state', None, False),
    'motor_state_rate': (10.0, D, '[Hz] motor_state publication rate while active (0 = off)',
                         (0.0, 1000.0), True),
    'diagnostics_period': (1.0, D, '[s] period of /diagnostics', (0.1, 60.0), True),
    'reconnect.initial_backoff': (0.1, D, '[s] first retry delay after a device loss',
                                  (0.01, 10.0), True),
    'reconnect.max_backoff': (5.0, D, '[s] longest retry delay (doubles up to this)',
                              (0.1, 60.0), True),
    'replay.file': ('', S, 'replay: CSV or WAV file', None, True),
    'replay.rate': (1.0, D, 'replay: speed factor, 1 = real time, 0 = as fast as possible',
                    (0.0, 1000.0), True),
    'replay.loop': (False, B, 'replay: restart at the end of the file', None, True),
    'replay.units': ('', S, "replay: units of the file's values, 'V' or 'm/s^2' "
                     "(empty = the CSV '# units:' line, else V)", None, True),
    'replay.wav_full_scale': (10.0, D, 'replay: value of integer WAV full scale in the file '
                              'units', (1e-6, 1e6), True),
    'daqmx.device': ('Dev1', S, 'nidaqmx: device name in NI MAX', None, True),
    'daqmx.ai_channels': (['ai0'], SA, 'nidaqmx: AI channel per axis, same order as axes',
                          None, True),
    'daqmx.terminal_config': ('RSE', S, 'nidaqmx: RSE, NRSE, DIFF, PSEUDO_DIFF or DEFAULT',
                              None, True),
    'daqmx.ao_channel': ('', S, 'nidaqmx: AO channel for the motor driver (e.g. ao0; empty '
                         '= none)', None, True),
    'daqmx.buffer_seconds': (1.0, D, '[s] nidaqmx: input buffer length', (0.01, 60.0), True),
}
PARAMETERS['autostart'] = (False, B, 'configure and activate at start-up (retrying configure '
                           'every reconnect.max_backoff until the device is there), for a rig '
                           'without a lifecycle manager', None, True)

# Rig description with the names shared by the simulator and the estimator
# (docs/architecture.md): not used by the driver itself; declared so that one parameter
# file configures source and estimator, and estimator_node (source_node:=<this node>)
# follows them. Defaults: the model library's ring experiment 1.
_RIG = _presets.ring_experiment(1)
_RIG_DESC = ' (rig description for the estimator; the driver does not use it)'
PARAMETERS.update({
    'off_balance_mass': (_RIG.off_balance_mass, D, '[kg] off-balance mass m of Eq. 9' + _RIG_DESC,
                         (1e-6, 1.0), False),
    'eccentricity': (_RIG.eccentricity, D, '[m] eccentricity l of Eq. 9' + _RIG_DESC,
                     (1e-6, 0.1), False),
    'system_mass': (0.0, D, '[kg] M of Eq. 9 without m; 0 = the body model' + _RIG_DESC,
                    (0.0, 100.0), False),
    'motor.back_emf_constant': (_RIG.motor.back_emf_constant, D, '[V s/rad] Kb' + _RIG_DESC,
                                (0.0, 1.0), False),
    'motor.torque_constant': (_RIG.motor.torque_constant, D, '[N m/A] Kt' + _RIG_DESC,
                              (0.0, 1.0), False),
    'motor.viscous_friction': (_RIG.motor.viscous_friction, D, '[N m s/rad] nu' + _RIG_DESC,
                               (0.0, 1.0), False),
    'motor.resistance': (_RIG.motor.resistance, D, '[ohm] R' + _RIG_DESC, (1e-3, 1e6), False),
    'motor.rotor_inertia': (_RIG.motor.rotor_inertia, D, '[kg m^2] J' + _RIG_DESC,
                            (1e-15, 1.0), False),
    'full_scale_force': (_RIG.ring.full_scale_force, D, '[N] grip force at normalized force '
                         'level 1' + _RIG_DESC, (1e-3, 1e4), False),
})

for _axis in AXES:
    PARAMETERS[f'{_axis}.zero_g_offset'] = (
        MMA7361L_ZERO_G, D, f'[V] {_axis} axis output at 0 g (data sheet: Vdd/2)',
        (-10.0, 10.0), False)
    PARAMETERS[f'{_axis}.sensitivity'] = (
        0.0, D, f'[V/g] {_axis} axis sensitivity; 0 = data-sheet value of accel_range_g; '
        'negative flips the axis', (-10.0, 10.0), False)

CHOICES = {
    'backend': ('serial', 'replay', 'nidaqmx'),
    'vibration_axis': AXES,
    'replay.units': ('', 'V', 'm/s^2'),
    'daqmx.terminal_config': ('RSE', 'NRSE', 'DIFF', 'PSEUDO_DIFF', 'DEFAULT'),
}


def to_time_msg(t):
    sec = math.floor(t)
    ns = int(round((t - sec) * 1e9))
    if ns >= 1_000_000_000:
        sec, ns = sec + 1, ns - 1_000_000_000
    return Time(sec=int(sec), nanosec=ns)


def float32_array(values):
    a = array.array('f')
    a.frombytes(values.astype('<f4').tobytes())
    return a


class DaqNode(LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__('daq_node', **kwargs)
        self._guard_change_state_service()
        for name, (default, ptype, desc, rng, structural) in PARAMETERS.items():
            d = ParameterDescriptor(name=name, type=ptype, description=desc +
                                    (' (structural: change while unconfigured)' if structural
                                     else ' (applies live)'))
            if rng is not None and ptype == D:
                d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]),
                                                             to_value=float(rng[1]), step=0.0)]
            elif rng is not None and ptype == I:
                d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]),
                                                step=1)]
            if name in CHOICES:
                d.additional_constraints = 'one of: ' + ', '.join(repr(c) for c in CHOICES[name])
            self.declare_parameter(name, default, d)
        self._lock = threading.RLock()
        self._state = 'unconfigured'
        self._active = False
        self.device = self.streamer = self.converter = self.timeline = None
        self.accel_pub = self.motor_pub = self.motor_timer = None
        self._accel_seq = 0
        self._motor_seq = 0
        self._device_state = 'closed'
        self._last_error = ''
        self._failed_logged = ''
        self._rate = 0.0
        self._reset_counters()
        errors = self._validate(self._values())
        if errors:
            raise SystemExit(f'daq_node: invalid parameters: {"; ".join(errors)}')
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._diag_last = time.monotonic()
        self.diag_timer = self.create_timer(self._p('diagnostics_period'), self._publish_diagnostics)
        self.autostart_timer = None
        if self._p('autostart'):
            self.autostart_timer = self.create_timer(self._p('reconnect.max_backoff'),
                                                     self._autostart)
            self._autostart()

    # ------------------------------------------------------------------ ChangeState guard
    # rclpy 7.1.x (Jazzy) answers a ChangeState request for a transition the current state
    # does not have (e.g. activate while unconfigured) by raising RCLError 'Transition is
    # not registered' out of the service callback, which ends rclpy.spin and the process
    # (ros2/rclpy#1209, fixed upstream by #1319). The node's own service callback is
    # replaced by one that checks the request against the available transitions first and
    # answers success=False, then runs the transition through the public trigger_* API.
    _TRIGGERS = {
        Transition.TRANSITION_CONFIGURE: 'trigger_configure',
        Transition.TRANSITION_CLEANUP: 'trigger_cleanup',
        Transition.TRANSITION_ACTIVATE: 'trigger_activate',
        Transition.TRANSITION_DEACTIVATE: 'trigger_deactivate',
        Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: 'trigger_shutdown',
        Transition.TRANSITION_INACTIVE_SHUTDOWN: 'trigger_shutdown',
        Transition.TRANSITION_ACTIVE_SHUTDOWN: 'trigger_shutdown',
    }

    def _guard_change_state_service(self):
        srv = getattr(self, '_service_change_state', None)
        if srv is None or not hasattr(self, '_state_machine'):
            raise RuntimeError('daq_node: this rclpy has no LifecycleNode._service_change_state/'
                               '_state_machine; review the ChangeState guard (rclpy#1209)')
        srv.callback = self._on_change_state

    def _on_change_state(self, req, resp):
        state_id, state_label = self._state_machine.current_state
        available = {t[0]: t[1] for t in self._state_machine.available_transitions}
        tid, label = req.transition.id, req.transition.label
        if label:      # like rclpy: a label, when given, selects the transition
            tid = next((i for i, lab in available.items() if lab == label), None)
        if tid not in available or tid not in self._TRIGGERS:
            asked = f'{label!r}' if label else f'id {req.transition.id}'
            self.get_logger().warn(
                f'change_state: transition {asked} is not available in state {state_label!r} '
                f'(available: {", ".join(f"{lab} ({i})" for i, lab in available.items())})')
            resp.success = False
            return resp
        try:
            ret = getattr(self, self._TRIGGERS[tid])()
        except _rclpy.RCLError as exc:     # belt and braces: never let it end spin
            self.get_logger().error(f'change_state: transition {tid} failed: {exc}')
            resp.success = False
            return resp
        resp.success = ret == TransitionCallbackReturn.SUCCESS
        return resp

    def _autostart(self):
        if self._state == 'unconfigured':
            self.trigger_configure()
        if self._state == 'inactive':
            self.trigger_activate()
        if self._state in ('active', 'finalized') and self.autostart_timer is not None:
            self.destroy_timer(self.autostart_timer)
            self.autostart_timer = None

    # ------------------------------------------------------------------ parameters
    def _p(self, name):
        return self.get_parameter(name).value

    def _values(self):
        return {n: self._p(n) for n in PARAMETERS}

    def _validate(self, v):
        """List of reasons why the parameter set ``v`` is not acceptable (empty = fine)."""
        errors = []
        for name, choices in CHOICES.items():
            if v[name] not in choices:
                errors.append(f'{name}={v[name]!r} is invalid: allowed {list(choices)}')
        if float(v['accel_range_g']) not in MMA7361L_SENSITIVITY:
            errors.append(f"accel_range_g={v['accel_range_g']} is invalid: allowed "
                          f'{sorted(MMA7361L_SENSITIVITY)} g (MMA7361L g-Select)')
        if v['voltage'] > v['motor_voltage_max']:
            errors.append(f"voltage={v['voltage']} V is invalid: allowed [0, "
                          f"motor_voltage_max={v['motor_voltage_max']}] V")
        if v['backend'] == 'nidaqmx':
            if v['sample_rate'] <= 0:
                errors.append('sample_rate=0 is invalid for backend nidaqmx: allowed > 0 Hz')
            if len(v['daqmx.ai_channels']) != len(tuple(v['axes'])):
                errors.append(f"daqmx.ai_channels={list(v['daqmx.ai_channels'])} is invalid: "
                              f"one channel per axis of axes={list(v['axes'])}")
        if v['backend'] == 'replay' and not v['replay.file']:
            errors.append("replay.file='' is invalid for backend replay: give a CSV or WAV file")
        if v['reconnect.initial_backoff'] > v['reconnect.max_backoff']:
            errors.append('reconnect.initial_backoff is invalid: allowed <= reconnect.max_backoff')
        if not v['accel_frame_id']:
            errors.append("accel_frame_id='' is invalid: allowed a non-empty frame id")
        for a in AXES:
            s = v[f'{a}.sensitivity']
            if s != 0.0 and abs(s) < 1e-3:
                errors.append(f'{a}.sensitivity={s} is invalid: allowed 0 (data sheet) or '
                              '1e-3 <= |s| <= 10 V/g')
        try:
            self._conversion_config(v).validate()
        except ConversionError as exc:
            if not (exc.field == 'accel_range_g' and
                    any(e.startswith('accel_range_g=') for e in errors)):   # said once
                errors.append(str(exc))
        return errors

    def _on_set_parameters(self, params):
        v = self._values()
        for p in params:
            if p.name not in PARAMETERS:
                continue
            if PARAMETERS[p.name][4] and self._state != 'unconfigured':
                return SetParametersResult(
                    successful=False,
                    reason=f'{p.name} is structural: change it while unconfigured '
                           f'(node is {self._state}; deactivate and cleanup first)')
            v[p.name] = p.value
        errors = self._validate(v)
        if errors:
            return SetParametersResult(successful=False, reason='; '.join(errors))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params):
        names = {p.name for p in params}
        with self._lock:
            if self.converter is not None and any(
                    n in names for n in ('vibration_axis', 'accel_range_g', 'adc_min', 'adc_max')
                    or n.endswith('.zero_g_offset') or n.endswith('.sensitivity')
                    for n in names):
                self.converter = Converter(self._conversion_config(self._values()))
        if 'voltage' in names and self._active:
            self._apply_voltage(self._p('voltage'))

    def _conversion_config(self, v):
        rng = float(v['accel_range_g'])
        cal = {}
        for a in AXES:
            sens = v[f'{a}.sensitivity'] or nominal_sensitivity(rng)   # ConversionError
            cal[a] = AxisCalibration(float(v[f'{a}.zero_g_offset']), float(sens))
        return ConversionConfig(axes=tuple(v['axes']), calibration=cal,  # 'xz' -> ('x', 'z')
                                vibration_axis=v['vibration_axis'], accel_range_g=rng,
                                adc_min=float(v['adc_min']), adc_max=float(v['adc_max']))

    def _device_kwargs(self, v):
        axes = tuple(v['axes'])
        rate = float(v['sample_rate'])
        if v['backend'] == 'serial':
            return dict(port=v['port'], baud=int(v['baud']), channel_axes=axes,
                        sample_rate=rate or None, motor_voltage_max=v['motor_voltage_max'])
        if v['backend'] == 'replay':
            return dict(file=v['replay.file'], sample_rate=rate or None,
                        chunk_size=int(v['chunk_size']), rate_factor=float(v['replay.rate']),
                        loop=bool(v['replay.loop']), units=v['replay.units'] or None,
                        channel_axes=axes if v['replay.file'].lower().endswith('.wav') else None,
                        wav_full_scale=float(v['replay.wav_full_scale']))
        return dict(device=v['daqmx.device'], ai_channels=tuple(v['daqmx.ai_channels']),
                    channel_axes=axes, sample_rate=rate, chunk_size=int(v['chunk_size']),
                    terminal_config=v['daqmx.terminal_config'], ai_min=float(v['adc_min']),
                    ai_max=float(v['adc_max']), buffer_seconds=float(v['daqmx.buffer_seconds']),
                    ao_channel=v['daqmx.ao_channel'], driver_gain=float(v['motor_driver_gain']),
                    motor_voltage_max=float(v['motor_voltage_max']))

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        v = self._values()
        errors = self._validate(v)
        if errors:
            self._last_error = '; '.join(errors)
            self.get_logger().error('configure failed: ' + self._last_error)
            return TransitionCallbackReturn.FAILURE
        device = None
        try:
            device = make_device(v['backend'], **self._device_kwargs(v))
            device.open()
            missing = [a for a in v['axes'] if a not in device.channel_axes]
            if missing:
                raise DeviceError(f"axes={v['axes']!r} is invalid for {device.describe()}: it "
                                  f'has no {missing} channel (it has {list(device.channel_axes)})')
        except Exception as exc:   # DeviceError, or a backend bug: never a silent ERROR
            if device is not None:
                device.close()
            reason = str(exc) if isinstance(exc, DeviceError) else \
                f'{v["backend"]} backend: unexpected {type(exc).__name__}: {exc}'
            self._last_error = reason
            self.get_logger().error(f'configure failed: {reason}')
            return TransitionCallbackReturn.FAILURE
        with self._lock:
            self.device = device
        try:
            self._start(device, v)
        except Exception as exc:
            self._teardown()
            self._last_error = f'configure failed after opening the device: ' \
                               f'{type(exc).__name__}: {exc}'
            self.get_logger().error(self._last_error)
            return TransitionCallbackReturn.FAILURE
        self._state = 'inactive'
        self.get_logger().info(f'configured: {device.describe()}')
        return TransitionCallbackReturn.SUCCESS

    def _start(self, device, v):
        """Configure, after the device opened: conversion, publishers, reader thread."""
        with self._lock:
            self.converter = Converter(self._conversion_config(v))
            self.timeline = Timeline()
            self._reset_counters()
            self._device_state = 'streaming'
            self._last_error = ''
        self.accel_pub = self.create_lifecycle_publisher(AccelChunk, 'accel', ACCEL_QOS)
        self.motor_pub = self.create_lifecycle_publisher(MotorState, 'motor_state',
                                                         qos_profile_sensor_data)
        if v['motor_state_rate'] > 0:
            self.motor_timer = self.create_timer(1.0 / v['motor_state_rate'],
                                                 self._publish_motor_state)
        if device.holds_while_inactive:
            device.hold()            # replay: nothing is consumed before activate
        self.streamer = DeviceStreamer(
            device, on_data=self._on_data, on_attach=self._on_attach,
            on_detach=self._on_detach, on_error=self._on_device_error,
            backoff=Backoff(v['reconnect.initial_backoff'], v['reconnect.max_backoff']))
        self.streamer.start()

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)
        with self._lock:
            self._active = True
            self._state = 'active'
            dev = self.device
            if dev is not None and dev.holds_while_inactive and dev.held:
                if self.timeline is not None:
                    self.timeline.resume()      # stamps catch up, index stays contiguous
                dev.release()
        self._apply_voltage(self._p('voltage'))
        self.get_logger().info('active: publishing accel')
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            # hold a replay first; a chunk already read goes back to it (_on_data), and one
            # being published finishes before the publishers are deactivated (the lock)
            if self.device is not None and self.device.holds_while_inactive:
                self.device.hold()
            self._active = False
        self._apply_voltage(0.0)
        self._state = 'inactive'
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        self._state = 'unconfigured'
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        self._state = 'finalized'
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        self._state = 'unconfigured'
        return TransitionCallbackReturn.SUCCESS

    def _teardown(self):
        self._active = False
        if self.device is not None and self.device.is_open:
            self._apply_voltage(0.0, quiet=True)
        if self.streamer is not None:
            self.streamer.stop()
        if self.device is not None:
            self.device.close()
        if self.motor_timer is not None:
            self.destroy_timer(self.motor_timer)
        for pub in (self.accel_pub, self.motor_pub):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        with self._lock:
            self.streamer = self.device = self.motor_timer = None
            self.accel_pub = self.motor_pub = None
            self._device_state = 'closed'

    # ------------------------------------------------------------------ device side
    def _apply_voltage(self, volts, quiet=False):
        dev = self.device
        if dev is None or not dev.supports_voltage:
            return
        try:
            dev.write_voltage(volts)
        except DeviceError as exc:
            if not quiet:
                self._last_error = f'motor voltage not applied: {exc}'
                self.get_logger().warn(self._last_error)

    def _on_attach(self):
        with self._lock:
            self._device_state = 'streaming'
            if self.timeline is not None:
                self.timeline.reanchor()
        self.get_logger().info('device re-opened: streaming again')
        if self._active:
            self._apply_voltage(self._p('voltage'))

    def _on_detach(self, reason):
        with self._lock:
            self._device_state = 'lost'
            self._last_error = reason
            self._c['losses'] += 1
        self.get_logger().error(f'device lost: {reason}; re-opening with back-off')

    def _on_device_error(self, reason):
        with self._lock:
            self._device_state = 'lost'
            self._last_error = reason

    def _reset_counters(self):
        self._c = dict(samples=0, chunks_published=0, saturated_samples=0, gaps=0,
                       missing_samples=0, losses=0, not_published_inactive=0)
        self._period = dict(samples=0, saturated=0, corrupt=0, dropped=0)
        self._prev_dev = {}

    def _ros_now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_data(self, chunk):
        """Reader thread: convert, map the time, publish (when active)."""
        with self._lock:
            conv, tl, dev = self.converter, self.timeline, self.device
            if conv is None or tl is None:
                return
            if not self._active and dev is not None and dev.holds_while_inactive:
                dev.unread(chunk)    # replay: read as the node deactivated; deliver later
                return
            host = self._ros_now() - (time.monotonic() - chunk.host_time)
            m = tl.map(chunk.first_sample_index, len(chunk), chunk.sample_rate, host)
            try:
                out = conv.convert(chunk.samples, units=chunk.units, rail_mask=chunk.rail_mask,
                                   channel_axes=chunk.channel_axes)
            except ConversionError as exc:
                self._last_error = f'chunk rejected: {exc}'
                return
            n = len(chunk)
            self._c['samples'] += n
            self._period['samples'] += n
            self._c['saturated_samples'] += out.saturated_count
            self._period['saturated'] += out.saturated_count
            if m.gap:
                self._c['gaps'] += 1
                self._c['missing_samples'] += m.gap
            self._rate = chunk.sample_rate
            if not self._active or self.accel_pub is None:
                self._c['not_published_inactive'] += n
                return
            msg = AccelChunk()
            msg.header.stamp = to_time_msg(m.stamp)
            msg.header.frame_id = self._p('accel_frame_id')
            msg.sequence = self._accel_seq
            msg.first_sample_index = m.index
            msg.sample_rate = float(chunk.sample_rate)
            msg.x, msg.y, msg.z = (float32_array(out.x), float32_array(out.y),
                                   float32_array(out.z))
            msg.vibration_axis = AXES.index(conv.config.vibration_axis)
            msg.range = float(out.range_si)
            msg.saturated_count = out.saturated_count
            self._accel_seq += 1
            self._c['chunks_published'] += 1
            self.accel_pub.publish(msg)   # under the lock: on_deactivate waits for it

    def _publish_motor_state(self):
        if not self._active or self.motor_pub is None:
            return
        msg = MotorState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self._p('motor_frame_id')
        msg.sequence = self._motor_seq
        self._motor_seq += 1
        nan = float('nan')
        # no encoder/strobe on this rig: speed, angle, current and torque are unknown
        msg.angular_velocity, msg.angular_velocity_variance = nan, -1.0
        msg.angle, msg.current, msg.torque = nan, nan, nan
        msg.voltage = float(self._p('voltage')) if self._active else 0.0
        self.motor_pub.publish(msg)

    # ------------------------------------------------------------------ diagnostics
    def _device_counters(self):
        dev = self.device
        if dev is None:
            return {}
        c = getattr(dev, 'counters', None)
        return dict(c) if isinstance(c, dict) else dev.stats.as_dict()

    def _publish_diagnostics(self):
        now = time.monotonic()
        with self._lock:
            dt = max(1e-9, now - self._diag_last)
            self._diag_last = now
            dc = self._device_counters()
            corrupt = dc.get('frames_corrupt', 0)
            dropped = dc.get('frames_dropped', 0) + dc.get('rate_mismatch', 0)
            d_corrupt = corrupt - self._prev_dev.get('corrupt', 0)
            d_dropped = dropped - self._prev_dev.get('dropped', 0)
            self._prev_dev = dict(corrupt=corrupt, dropped=dropped)
            achieved = self._period['samples'] / dt
            sat = self._period['saturated']
            self._period = dict(samples=0, saturated=0, corrupt=0, dropped=0)
            v = self._values()
            expected = v['sample_rate'] or self._rate
            if v['backend'] == 'replay':
                expected = expected * v['replay.rate'] if v['replay.rate'] > 0 else 0.0
            dev = self.device
            held = bool(dev is not None and dev.holds_while_inactive and dev.held)
            if held:
                expected = 0.0            # a held replay reads nothing, on purpose
            failed = str(getattr(dev, 'failed', '') or '')
            if failed and failed != self._failed_logged:
                self._failed_logged = failed
                self.get_logger().error(f'replay stopped: {failed}')
            st = DiagnosticStatus()
            st.name = f'{self.get_fully_qualified_name()}: DAQ'
            st.hardware_id = dev.describe() if dev is not None else v['backend']
            finished = bool(getattr(dev, 'finished', False))
            if self._state == 'unconfigured':
                st.level, st.message = DiagnosticStatus.STALE, 'unconfigured'
                if self._last_error:
                    st.level, st.message = DiagnosticStatus.ERROR, \
                        f'unconfigured: {self._last_error}'
            elif self._device_state == 'lost':
                st.level = DiagnosticStatus.ERROR
                st.message = f'device lost, re-opening: {self._last_error}'
            elif failed:
                st.level, st.message = DiagnosticStatus.ERROR, f'replay stopped: {failed}'
            elif finished:
                st.level, st.message = DiagnosticStatus.WARN, 'replay finished'
            else:
                problems = []
                if d_corrupt:
                    problems.append(f'{d_corrupt} corrupt frames')
                if d_dropped:
                    problems.append(f'{d_dropped} dropped frames')
                if sat:
                    problems.append(f'{sat} saturated samples')
                bad_rate = getattr(dev, 'last_mismatched_rate', None)
                if bad_rate is not None and d_dropped:
                    problems.append(f"device sends {bad_rate:g} Hz but sample_rate is "
                                    f"{v['sample_rate']:g} Hz: frames rejected")
                if expected > 0 and abs(achieved - expected) > 0.1 * expected:
                    problems.append(f'rate {achieved:.0f} Hz, expected {expected:.0f} Hz')
                st.level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
                st.message = (', '.join(problems) if problems else 'streaming') + \
                    ('' if self._active else ' (inactive: replay held until activate)'
                     if held else ' (inactive: not publishing)')
            values = dict(lifecycle_state=self._state, backend=v['backend'],
                          device_state=self._device_state,
                          achieved_sample_rate=f'{achieved:.1f}',
                          expected_sample_rate=f'{expected:.1f}',
                          saturated_samples_last_period=sat,
                          last_error=self._last_error)
            values.update(self._c)
            values.update(dc)
            if self.streamer is not None and self.streamer.last_error.startswith('handler'):
                values['reader_error'] = self.streamer.last_error
            st.values = [KeyValue(key=str(k), value=str(x)) for k, x in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [st]
        self.diag_pub.publish(msg)


def main(args=None):
    rclpy.init(args=args)
    node = None
    try:
        node = DaqNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node._teardown()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
