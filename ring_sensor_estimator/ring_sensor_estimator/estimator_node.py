"""``estimator_node``: stiffness, normalized force level and grip force, online.

    ros2 run ring_sensor_estimator estimator_node --ros-args -p source_node:=/ring_node

Subscribes ``accel`` (ring_sensor_msgs/AccelChunk, sensor-data QoS) and, optionally,
``motor_state``; publishes ``estimate`` (ring_sensor_msgs/StiffnessEstimate), ``grip_force``
(geometry_msgs/WrenchStamped, force along +z, ring only) stamped with the time of the last
sample of the analysis window, and ``/diagnostics`` at 1 Hz.

All mathematics is in :mod:`ring_sensor_estimator.core` (ROS-free). This node converts
messages, parameters and time. The subscription callback only queues the chunk; a worker
thread runs the estimator (so a slow window never blocks the executor), and model tables
are built in the TableBuilder's own thread (estimates carry FLAG_TABLE_STALE meanwhile).

Following the source: with ``source_node`` set (fully qualified name, e.g. /ring_node), the
node reads the source's shared configuration parameters (voltage, off_balance_mass,
eccentricity, system_mass, motor.*, full_scale_force) at startup through its
GetParameters service and then follows its ``/parameter_events``; every change is applied
to this node's own parameters (so it is validated and visible with ``ros2 param get``).
See ring_sensor_estimator/README.md.
"""

import math
import queue
import sys
import threading
import time

import numpy as np
import rclpy
import rclpy.exceptions
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterEvent, ParameterType, SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from ring_sensor_msgs.msg import AccelChunk, MotorState, StiffnessEstimate

from ring_sensor_sim.model import MotorParams, ModelParameterError, presets

from .core.estimator import EstimatorSettings, StiffnessEstimator
from .core.flags import flag_names
from .core.grip import Calibration, CalibrationError
from .core.inversion import InversionConfig, TableBuilder
from .core.window import Chunk

RELIABLE_10 = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

_MOTOR = MotorParams()
#: defaults from the model library: ring experiment #1 (0.75 V, Table 3 setting #2)
_EX = presets.ring_experiment(1)
_D, _I, _S, _B = (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER,
                  ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_BOOL)

#: name -> (type, default, description, (lo, hi) or None, read_only)
PARAMS = {
    'model': (_S, 'ring', "body the motor shakes: 'ring' (finger, Figure 5 mapping) or 'beam' "
              "(brass cantilever, Table 6 / Figure 19)", None, False),
    'voltage': (_D, _EX.voltage, '[V] motor supply voltage', (0.01, 24.0), False),
    'off_balance_mass': (_D, _EX.off_balance_mass, '[kg] off-balance mass m (Table 3)', (1e-6, 1.0), False),
    'eccentricity': (_D, _EX.eccentricity, '[m] eccentricity l (Table 3)', (1e-6, 0.1), False),
    'system_mass': (_D, 0.0, '[kg] vibrating mass M of Eq. 9 without m; 0 = the body model '
                    '(ring: Eq. 11-12; beam: always Table 6)', (0.0, 100.0), False),
    'motor.back_emf_constant': (_D, _MOTOR.back_emf_constant, '[V s/rad] back-EMF constant Kb',
                                (0.0, 1.0), False),
    'motor.torque_constant': (_D, _MOTOR.torque_constant, '[N m/A] torque constant Kt',
                              (0.0, 1.0), False),
    'motor.viscous_friction': (_D, _MOTOR.viscous_friction, '[N m s/rad] viscous friction nu',
                               (0.0, 1.0), False),
    'motor.resistance': (_D, _MOTOR.resistance, '[ohm] winding resistance R', (1e-3, 1e6), False),
    'motor.rotor_inertia': (_D, _MOTOR.rotor_inertia, '[kg m^2] rotor inertia J', (1e-15, 1.0),
                            False),
    'full_scale_force': (_D, _EX.ring.full_scale_force, '[N] grip force at normalized force level 1 (section 3.2.3)',
                         (1e-3, 1e4), False),
    'window_duration': (_D, 0.15, '[s] analysis window length (longer: more precise, slower)',
                        (0.01, 5.0), False),
    'output_rate': (_D, 20.0, '[Hz] estimates per second (window hop = 1 / rate)', (0.5, 1000.0),
                    False),
    'calibration_file': (_S, '', 'YAML grip-force calibration (see README; "" = model mapping)',
                         None, False),
    'source_node': (_S, '', 'fully qualified name of the node whose configuration parameters '
                    'are followed via /parameter_events ("" = none)', None, True),
    'sensor_range': (_D, 0.0, '[m/s^2] accelerometer full scale for clip detection; 0 = the '
                     "chunks' range field", (0.0, 1e4), False),
    'table_points': (_I, 2001, '[1] stiffness grid points of the model table', (64, 100000), False),
    'ode_points': (_I, 81, '[1] points per table curve corrected with the Eq. 9 integrator '
                   '(0 = energy balance only)', (0, 1000), False),
    'track_dynamics': (_B, True, 'invert the speed at the window\'s last sample corrected for the '
                       'motor\'s lag (sweep fit x time constant); false = the window\'s mean speed',
                       None, False),
    'use_motor_state': (_B, False, 'fuse motor_state speed readings (encoder/strobe, variance > 0) '
                        'with the accelerometer frequency', None, False),
    'amplitude_tolerance': (_D, 0.2, '[1] relative model uncertainty of the vibration amplitude '
                            '(branch disambiguation)', (0.0, 10.0), False),
    'max_stiffness_rate': (_D, 30000.0, '[N/m/s] fastest plausible stiffness change (continuity '
                           'prior)', (1.0, 1e9), False),
    'stamp_tolerance': (_D, 0.02, '[s] allowed disagreement of a chunk stamp with the sample '
                        'clock before it counts as a discontinuity (FLAG_GAP); raise it for a '
                        'DAQ stamped with a jittery host clock', (1e-4, 10.0), False),
    'grip_frame_id': (_S, '', 'frame of the grip_force wrench ("" = the accelerometer frame)',
                      None, False),
    'queue_size': (_I, 200, '[chunks] worker queue; overflow drops the oldest chunk (counted, '
                   'and the window flags the gap)', (1, 100000), True),
}

#: parameters followed from the source node (same names on both sides, architecture.md)
SHARED = ('voltage', 'off_balance_mass', 'eccentricity', 'system_mass', 'motor.back_emf_constant',
          'motor.torque_constant', 'motor.viscous_friction', 'motor.resistance',
          'motor.rotor_inertia', 'full_scale_force')


#: [s] how long estimates wait (flagged TABLE_STALE) for the source's configuration
SYNC_TIMEOUT = 10.0


def _to_time(seconds):
    sec = math.floor(seconds)
    nsec = int(round((seconds - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nsec)


def _sec(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def settings_from(values, base=None):
    """EstimatorSettings from a dict of parameter values (raises ValueError naming the field)."""
    motor = MotorParams(back_emf_constant=values['motor.back_emf_constant'],
                        torque_constant=values['motor.torque_constant'],
                        viscous_friction=values['motor.viscous_friction'],
                        resistance=values['motor.resistance'],
                        rotor_inertia=values['motor.rotor_inertia'])
    sm = float(values['system_mass'])
    inv = InversionConfig(amplitude_tolerance=float(values['amplitude_tolerance']),
                          max_stiffness_rate=float(values['max_stiffness_rate']))
    s = EstimatorSettings(
        model=values['model'], voltage=float(values['voltage']),
        off_balance_mass=float(values['off_balance_mass']),
        eccentricity=float(values['eccentricity']), system_mass=sm if sm > 0 else None,
        motor=motor, full_scale_force=float(values['full_scale_force']),
        window_duration=float(values['window_duration']), output_rate=float(values['output_rate']),
        table_points=int(values['table_points']), ode_points=int(values['ode_points']),
        sensor_range=float(values['sensor_range']), use_motor_state=bool(values['use_motor_state']),
        track_dynamics=bool(values['track_dynamics']),
        stamp_tolerance=float(values['stamp_tolerance']),
        inversion=inv)
    s.validate()
    s.table_spec().validate()
    return s


class EstimatorNode(Node):
    def __init__(self, **kwargs):
        super().__init__('estimator_node', **kwargs)
        for name, (typ, default, desc, rng, ro) in PARAMS.items():
            d = ParameterDescriptor(name=name, type=typ, read_only=ro,
                                    description=desc + (f' (allowed: {rng[0]:g} .. {rng[1]:g})'
                                                        if rng else ''))
            if rng and typ == _D:
                d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]),
                                                             to_value=float(rng[1]), step=0.0)]
            elif rng and typ == _I:
                d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
            self.declare_parameter(name, default, d)
        self._values = {n: self.get_parameter(n).value for n in PARAMS}
        self._check_value('model', self._values['model'])
        settings = settings_from(self._values)
        cal = self._load_calibration(self._values['calibration_file'])
        # tables are computed in a spawned process: no GIL contention with the data path
        self.est = StiffnessEstimator(settings, calibration=cal,
                                      builder=TableBuilder(use_process=True),
                                      defer_table=bool(self._values['source_node']))

        self._queue = queue.Queue(maxsize=int(self._values['queue_size']))
        self._config_q = []
        self._lock = threading.Lock()
        self._stats = {'chunks_in': 0, 'dropped': 0, 'published': 0, 'valid': 0, 'lat_sum': 0.0,
                       'lat_max': 0.0, 'proc_max': 0.0, 'last_rx': None, 'flags': 0}
        self._diag_prev = {'t': time.monotonic(), 'published': 0, 'valid': 0, 'chunks_in': 0}
        self._last = None
        self._frame = ''

        self.pub_est = self.create_publisher(StiffnessEstimate, 'estimate', RELIABLE_10)
        self.pub_grip = self.create_publisher(WrenchStamped, 'grip_force', RELIABLE_10)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE_10)
        rx = MutuallyExclusiveCallbackGroup()
        # sensor-data QoS (best effort, volatile) with a deeper history than the default 5:
        # 2.5 s of 20 Hz chunks survive a busy moment (table rebuild) of this process
        accel_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                               reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
        self.create_subscription(AccelChunk, 'accel', self._on_accel, accel_qos,
                                 callback_group=rx)
        self.create_subscription(MotorState, 'motor_state', self._on_motor, qos_profile_sensor_data,
                                 callback_group=rx)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self.create_timer(1.0, self._publish_diagnostics, callback_group=MutuallyExclusiveCallbackGroup())

        self._source = self._values['source_node']
        self._source_synced = not self._source
        self._sync_t0 = time.monotonic()
        if self._source:
            if not self._source.startswith('/'):
                raise ValueError(f"source_node: {self._source!r} not allowed (fully qualified "
                                 "name starting with '/', or '' for none)")
            self.create_subscription(ParameterEvent, '/parameter_events', self._on_param_event,
                                     RELIABLE_10, callback_group=MutuallyExclusiveCallbackGroup())
            from rclpy.parameter_client import AsyncParameterClient
            self._pclient = AsyncParameterClient(self, self._source)
            self._sync_timer = self.create_timer(0.5, self._sync_source,
                                                 callback_group=MutuallyExclusiveCallbackGroup())
        self._running = True
        self._worker = threading.Thread(target=self._work, name='estimator-worker', daemon=True)
        self._worker.start()
        self.get_logger().info(
            f'estimating {settings.model} stiffness: {settings.voltage:g} V, m {settings.off_balance_mass:g} kg, '
            f'l {settings.eccentricity:g} m, window {settings.window_duration:g} s at '
            f'{settings.output_rate:g} Hz, source {self._source or "-"}, calibration '
            f'{self._values["calibration_file"] or "-"}')

    # ---------------------------------------------------------------- parameters
    def _check_value(self, name, value):
        if name == 'model' and value not in ('ring', 'beam'):
            raise ValueError(f"model: {value!r} not allowed ('ring' or 'beam')")

    def _load_calibration(self, path):
        if not path:
            return None
        return Calibration.load(path)      # CalibrationError names the field

    def _on_set_parameters(self, params):
        vals = dict(self._values)
        for p in params:
            if p.name not in PARAMS:
                continue
            typ = PARAMS[p.name][0]
            v = p.value
            if typ == _D and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            vals[p.name] = v
        try:
            for p in params:
                if p.name in PARAMS:
                    self._check_value(p.name, vals[p.name])
            settings_from(vals)
            if any(p.name == 'calibration_file' for p in params):
                self._load_calibration(vals['calibration_file'])
        except (ValueError, ModelParameterError, CalibrationError) as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params):
        changed = [p for p in params if p.name in PARAMS]
        if not changed:
            return
        for p in changed:
            v = p.value
            if PARAMS[p.name][0] == _D and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            self._values[p.name] = v
        try:
            settings = settings_from(self._values)
            cal = self.est.calibration
            if any(p.name == 'calibration_file' for p in changed):
                cal = self._load_calibration(self._values['calibration_file'])
        except (ValueError, ModelParameterError, CalibrationError) as e:   # validated before
            self.get_logger().error(f'parameter change not applied: {e}')
            return
        with self._lock:
            self._config_q.append((settings, cal))    # configurations are never dropped
        self.get_logger().info('parameters applied: ' + ', '.join(f'{p.name}={p.value!r}' for p in changed))

    # ------------------------------------------------------------ source following
    def _sync_source(self):
        """Read the source's shared parameters once (list first: GetParameters fails as a
        whole if one name is not declared by the source). If the source does not answer
        within ``SYNC_TIMEOUT`` s, continue with this node's own parameters (warned), still
        following its parameter events if it appears later."""
        if self._source_synced:
            return
        if time.monotonic() - self._sync_t0 > SYNC_TIMEOUT:
            self.get_logger().warning(
                f'{self._source} did not answer within {SYNC_TIMEOUT:g} s: using this node\'s '
                'own configuration parameters')
            self._release_table()
            self._source_synced = True
            self._sync_timer.cancel()
            return
        if getattr(self, '_sync_future', None) is not None:
            return
        if not self._pclient.services_are_ready():
            return
        self._sync_future = self._pclient.list_parameters(list(SHARED), 1)
        self._sync_future.add_done_callback(self._on_source_list)

    def _on_source_list(self, fut):
        try:
            names = [n for n in fut.result().result.names if n in SHARED]
        except Exception as e:  # noqa: BLE001 - retried on the next timer tick
            self.get_logger().warning(f'listing parameters of {self._source} failed: {e}')
            self._sync_future = None
            return
        if not names:
            self.get_logger().warning(f'{self._source} declares none of {", ".join(SHARED)}')
            self._release_table()
            self._source_synced = True
            self._sync_timer.cancel()
            return
        self._sync_names = names
        self._sync_future = self._pclient.get_parameters(names)
        self._sync_future.add_done_callback(self._on_source_params)

    def _on_source_params(self, fut):
        self._sync_future = None
        try:
            res = fut.result()
        except Exception as e:  # noqa: BLE001 - retry on the next timer tick
            self.get_logger().warning(f'reading parameters of {self._source} failed: {e}')
            return
        values = {}
        for name, pv in zip(self._sync_names, res.values):
            if pv.type != ParameterType.PARAMETER_NOT_SET:
                values[name] = parameter_value_to_python(pv)
        self._apply_shared(values, 'startup sync')
        self._release_table()
        self._source_synced = True
        self._sync_timer.cancel()

    def _on_param_event(self, ev):
        if ev.node != self._source:
            return
        values = {}
        for p in list(ev.new_parameters) + list(ev.changed_parameters):
            if p.name in SHARED:
                values[p.name] = Parameter.from_parameter_msg(p).value
        if values:
            self._apply_shared(values, 'parameter event')

    def _apply_shared(self, values, why):
        params = []
        for name, v in values.items():
            if isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            if not isinstance(v, float):
                continue
            if self._values.get(name) != v:
                params.append(Parameter(name, Parameter.Type.DOUBLE, v))
        if not params:
            return
        # atomically: one configuration change, one table build
        r = self.set_parameters_atomically(params)
        if not r.successful:
            self.get_logger().error(f'{why}: {self._source} ' + ', '.join(
                f'{p.name}={p.value!r}' for p in params) + f' rejected: {r.reason}')
            return
        self.get_logger().info(f'{why}: following {self._source}: ' +
                               ', '.join(f'{p.name}={p.value!r}' for p in params))

    def _release_table(self):
        """The configuration is settled: let the worker request the model table."""
        with self._lock:
            self._config_q.append((settings_from(self._values), self.est.calibration))

    # ----------------------------------------------------------------- data path
    def _queue_put(self, item):
        """Queue data for the worker; when full, the oldest data item is dropped (counted;
        the window then sees the index jump and flags the gap)."""
        while True:
            try:
                self._queue.put_nowait(item)
                return
            except queue.Full:
                try:
                    old = self._queue.get_nowait()
                    if old[0] == 'chunk':
                        with self._lock:
                            self._stats['dropped'] += 1
                except queue.Empty:
                    pass

    def _on_accel(self, msg):
        axis = {0: msg.x, 1: msg.y, 2: msg.z}.get(msg.vibration_axis)
        if axis is None:
            self.get_logger().error(f'accel: vibration_axis {msg.vibration_axis} not allowed (0, 1, 2)',
                                    throttle_duration_sec=5.0)
            return
        x = np.asarray(axis, dtype=np.float32)
        chunk = Chunk(first_sample_index=int(msg.first_sample_index), sample_rate=float(msg.sample_rate),
                      samples=x, saturated_count=int(msg.saturated_count), stamp=_sec(msg.header.stamp),
                      sequence=int(msg.sequence), range=float(msg.range))
        self._frame = msg.header.frame_id
        with self._lock:
            self._stats['chunks_in'] += 1
            self._stats['last_rx'] = time.monotonic()
        self._queue_put(('chunk', chunk, msg.header.frame_id, time.monotonic()))

    def _on_motor(self, msg):
        self._queue_put(('speed', _sec(msg.header.stamp), msg.angular_velocity,
                         msg.angular_velocity_variance))

    def _work(self):
        while self._running and rclpy.ok(context=self.context):
            with self._lock:
                cfg = self._config_q.pop(0) if self._config_q else None
            if cfg is not None:
                item = ('configure',) + cfg
            else:
                try:
                    item = self._queue.get(timeout=0.1)
                except queue.Empty:
                    continue
            try:
                if item[0] == 'configure':
                    self.est.configure(item[1])
                    self.est.set_calibration(item[2])
                elif item[0] == 'speed':
                    self.est.set_speed_measurement(item[1], item[2], item[3])
                elif item[0] == 'chunk':
                    _, chunk, frame, t_rx = item
                    try:
                        estimates = self.est.push(chunk)
                    except ValueError as e:
                        self.get_logger().error(f'accel chunk rejected: {e}', throttle_duration_sec=5.0)
                        continue
                    for e in estimates:
                        self._publish(e, frame, t_rx)
            except Exception as e:  # noqa: BLE001 - keep the worker alive, report
                if not rclpy.ok(context=self.context):
                    return                       # shutting down: publishers are gone
                self.get_logger().error(f'estimator worker: {type(e).__name__}: {e}',
                                        throttle_duration_sec=5.0)

    def _publish(self, e, frame, t_rx):
        m = StiffnessEstimate()
        m.header = Header(stamp=_to_time(e.stamp), frame_id=frame)
        m.sequence = e.sequence
        m.window_duration = float(e.window_duration)
        for f in ('motor_frequency', 'motor_frequency_variance', 'vibration_amplitude',
                  'vibration_amplitude_variance', 'stiffness', 'stiffness_variance',
                  'muscle_stiffness', 'muscle_stiffness_variance', 'damping', 'damping_variance',
                  'normalized_force_level', 'normalized_force_level_variance', 'grip_force',
                  'grip_force_variance'):
            setattr(m, f, float(getattr(e, f)))
        m.branch = int(e.branch)
        m.valid = bool(e.valid)
        m.flags = int(e.flags)
        if not self._source_synced:
            # the source's configuration is not known yet: the table may be for the wrong
            # motor/body, so say so (FLAG_TABLE_STALE) until the startup sync is done
            m.flags |= StiffnessEstimate.FLAG_TABLE_STALE
            m.valid = False
        self.pub_est.publish(m)
        if self.est.settings.model == 'ring':
            w = WrenchStamped()
            w.header = Header(stamp=m.header.stamp,
                              frame_id=self._values['grip_frame_id'] or frame)
            w.wrench.force.z = float(e.grip_force)
            self.pub_grip.publish(w)
        proc = time.monotonic() - t_rx
        lat = self.get_clock().now().nanoseconds * 1e-9 - e.stamp
        with self._lock:
            st = self._stats
            st['published'] += 1
            st['valid'] += e.valid
            st['flags'] |= e.flags
            st['proc_max'] = max(st['proc_max'], proc)
            st['lat_sum'] += lat
            st['lat_max'] = max(st['lat_max'], lat)
            self._last = e

    # -------------------------------------------------------------- diagnostics
    def _publish_diagnostics(self):
        now = time.monotonic()
        with self._lock:
            st = dict(self._stats)
            for k in ('flags', 'proc_max', 'lat_sum', 'lat_max'):
                self._stats[k] = 0 if k == 'flags' else 0.0
            last = self._last
        prev = self._diag_prev
        dt = max(now - prev['t'], 1e-9)
        n_pub = st['published'] - prev['published']
        n_valid = st['valid'] - prev['valid']
        n_in = st['chunks_in'] - prev['chunks_in']
        self._diag_prev = {'t': now, 'published': st['published'], 'valid': st['valid'],
                           'chunks_in': st['chunks_in']}
        ws = self.est.window_stats
        b = self.est.builder
        table = b.table
        s = self.est.settings
        level, msg = DiagnosticStatus.OK, 'estimating'
        if st['last_rx'] is None or now - st['last_rx'] > 2.0:
            level, msg = DiagnosticStatus.WARN, 'no accelerometer data'
        elif b.error is not None:
            level, msg = DiagnosticStatus.ERROR, f'model table failed: {b.error}'
        elif b.stale:
            level, msg = DiagnosticStatus.WARN, 'model table being recomputed'
        elif n_pub and n_valid < 0.5 * n_pub:
            level, msg = DiagnosticStatus.WARN, 'most estimates invalid: ' + ', '.join(flag_names(st['flags']))
        elif n_pub and n_pub / dt < 0.9 * s.output_rate:
            level, msg = DiagnosticStatus.WARN, f'output rate {n_pub / dt:.1f} Hz below {s.output_rate:g} Hz'
        kv = {
            'output rate [Hz]': f'{n_pub / dt:.2f}',
            'input chunk rate [Hz]': f'{n_in / dt:.2f}',
            'valid fraction': f'{(n_valid / n_pub) if n_pub else 0.0:.3f}',
            'flags seen': ','.join(flag_names(st['flags'])) or '-',
            'saturated windows (total)': str(self.est.counts['saturated']),
            'gap windows (total)': str(self.est.counts['gap']),
            'ambiguous windows (total)': str(self.est.counts['ambiguous']),
            'gaps (index jumps)': str(ws.gaps),
            'missing samples': str(ws.missing_samples),
            'sequence jumps': str(ws.sequence_jumps),
            'stamp jumps': str(ws.stamp_jumps),
            'source restarts': str(ws.resets),
            'chunks dropped (queue)': str(st['dropped']),
            'latency mean [s]': f'{(st["lat_sum"] / n_pub) if n_pub else float("nan"):.4f}',
            'latency max [s]': f'{st["lat_max"]:.4f}',
            'processing max [s]': f'{st["proc_max"]:.4f}',
            'table': ('stale' if b.stale else 'ready') + (', ode-refined' if table is not None and table.refined else ''),
            'table build [s]': f'{table.build_time:.3f}' if table is not None else '-',
            'model': s.model, 'voltage [V]': f'{s.voltage:g}',
            'calibration': self._values['calibration_file'] or '-',
            'source node': self._source or '-',
        }
        if last is not None:
            kv['last stiffness [N/m]'] = f'{last.stiffness:.1f}'
            kv['last motor frequency [rad/s]'] = f'{last.motor_frequency:.2f}'
            kv['last grip force [N]'] = f'{last.grip_force:.3f}'
            kv['last snr [dB]'] = f'{last.snr_db:.1f}'
        d = DiagnosticArray()
        d.header.stamp = self.get_clock().now().to_msg()
        ds = DiagnosticStatus(level=level, name=f'{self.get_name()}: stiffness estimator',
                              message=msg, hardware_id=self._frame or 'accelerometer')
        ds.values = [KeyValue(key=k, value=v) for k, v in kv.items()]
        d.status = [ds]
        self.pub_diag.publish(d)

    def destroy_node(self):
        self._running = False
        if getattr(self, '_worker', None) is not None:
            self._worker.join(2.0)
        if getattr(self, 'est', None) is not None:
            self.est.close()
        return super().destroy_node()


def main(args=None):
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        try:
            node = EstimatorNode()
        except (ValueError, ModelParameterError, CalibrationError,
                rclpy.exceptions.InvalidParameterValueException,
                rclpy.exceptions.InvalidParameterTypeException) as e:
            rclpy.logging.get_logger('estimator_node').fatal(f'bad parameter: {e}')
            code = 2
            return code
        ex = MultiThreadedExecutor(num_threads=2)
        ex.add_node(node)
        try:
            ex.spin()
        except Exception:
            if rclpy.ok():
                raise
            # SIGINT shut the context down while the executor waited: a normal exit
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
