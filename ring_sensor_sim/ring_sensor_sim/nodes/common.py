"""Shared rclpy node of the simulated rigs: parameters in, messages out, time and clock.

All physics and measurement live in :mod:`ring_sensor_sim.rig` (ROS-free); this module
only maps ROS parameters to rig parameters (same names), rig chunks to messages, and
services to rig calls. See ``ring_sensor_sim/doc/nodes.md``.

Timing
------
* ``clock_mode: real_time`` (default): sample ``i`` is stamped ``t0 + i / sample_rate``
  with ``t0`` the ROS time at start. A timer checks the monotonic clock and produces every
  whole chunk that is due, so the stream never drifts from the wall clock (late timer
  ticks are caught up, never skipped).
* ``clock_mode: fast``: chunks as fast as the CPU allows (or up to ``max_real_time_factor``
  x real time), stamped with the simulated time ``i / sample_rate`` from 0, which is
  also published on ``/clock`` (before the data it covers).
* ``duration`` > 0: the node publishes exactly ``duration`` seconds of samples and exits.

Messages are built by :mod:`.messages` (shared with the offline experiment runners, so a
bag holds what the node publishes). Shutdown: SIGINT (Ctrl-C, ``ros2 launch``) and SIGTERM
stop the stream between chunks, give reliable readers up to a second to take the last
messages, then destroy the node and shut rclpy down: exit code 0, no traceback. rclpy's
own signal handler is not installed, because it shuts the context down asynchronously
while a timer callback may be publishing ("publisher's context is invalid").
"""

from __future__ import annotations

import math
import signal
import time
from typing import Dict, List

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (HistoryPolicy, QoSProfile, ReliabilityPolicy, DurabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from geometry_msgs.msg import WrenchStamped

from ring_sensor_msgs.msg import AccelChunk, GroundTruth, MotorState, ScheduleProgress
from ring_sensor_msgs.srv import LoadPreset, LoadSchedule

from ..rig import PRESETS, ModelParameterError, Rig, RigChunk, parameter_specs
from .messages import FRAMES, MessageBuilder

#: QoS of ``accel`` (architecture.md): reliable keep-last 50, so a reliable recorder gets
#: every chunk and best-effort readers still match.
ACCEL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
RELIABLE_10 = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE)
#: ground truth / wrench arrive in bursts of state_rate / chunk rate per chunk
RELIABLE_50 = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                         reliability=ReliabilityPolicy.RELIABLE)

#: reliable writer history in fast mode: every topic keeps FAST_MODE_HISTORY s of simulated
#: data (accel 2000 chunks, ground_truth / wrench 10,000 at 100 Hz), at least
#: FAST_MODE_DEPTH and at most FAST_MODE_MAX_DEPTH samples, until acknowledged
FAST_MODE_DEPTH = 2000
FAST_MODE_HISTORY = 100.0
FAST_MODE_MAX_DEPTH = 100_000

_TYPES = {'float': ParameterType.PARAMETER_DOUBLE, 'int': ParameterType.PARAMETER_INTEGER,
          'bool': ParameterType.PARAMETER_BOOL, 'str': ParameterType.PARAMETER_STRING}

#: node-only parameters: name -> (kind, default, description, range or None, read_only)
_NODE_PARAMS = {
    'clock_mode': ('str', 'real_time', "'real_time' (stamps = ROS time at sample time, paced by "
                   "the wall clock) or 'fast' (as fast as possible, stamps = simulated time, "
                   'published on /clock)', None, True),
    'duration': ('float', 0.0, '[s] simulated time to run, then exit (0 = run until stopped)',
                 (0.0, 1e7), True),
    'max_real_time_factor': ('float', 0.0, '[1] fast mode only: at most this many times real '
                             'time (0 = unlimited)', (0.0, 1e6), False),
    'wait_for_subscribers': ('int', 0, 'start streaming only once accel has at least this many '
                             'matched subscribers (scripted runs that must record from sample 0)',
                             (0, 1000), True),
    'preset': ('str', '', 'preset loaded and started at startup ("" = none); see the '
               'load_preset service', None, True),
}

_MAX_BATCH_WALL = 0.02    # s of work per timer callback before services get a turn


class SimNode(Node):
    """Base of BeamNode and RingNode (``kind`` 'beam' or 'ring', ``rig_class``)."""

    kind = ''
    rig_class = Rig
    #: frame-id parameters of this node: name -> description (defaults: messages.FRAMES)
    frames: Dict[str, str] = {}
    #: publishes handgrip/wrench (the ring's load-cell handgrip)
    has_wrench = False

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self._specs = {s.name: s for s in parameter_specs(self.kind)}
        self._declare()
        v = {n: self.get_parameter(n).value for n in self._specs}
        self._mode = self.get_parameter('clock_mode').value
        if self._mode not in ('real_time', 'fast'):
            raise ModelParameterError('clock_mode', self._mode, "'real_time' or 'fast'")
        self._duration = float(self.get_parameter('duration').value)
        self._rtf_limit = float(self.get_parameter('max_real_time_factor').value)
        self._rig = self.rig_class(v)          # raises ModelParameterError naming the field
        self._frames = {}
        for name in self.frames:
            self._frames[name] = self.get_parameter(name).value

        chunk_rate = self._rig.sample_rate / self._rig.chunk_size
        state_rate = self._rig.state_rate
        self._pub_accel = self.create_publisher(AccelChunk, 'accel',
                                                self.data_qos(ACCEL_QOS, chunk_rate))
        self._pub_motor = self.create_publisher(MotorState, 'motor_state', qos_profile_sensor_data)
        self._pub_truth = self.create_publisher(GroundTruth, 'ground_truth',
                                                self.data_qos(RELIABLE_50, state_rate))
        self._pub_progress = self.create_publisher(ScheduleProgress, 'schedule_progress',
                                                   self.data_qos(RELIABLE_10, 10.0))
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE_10)
        self._pub_clock = (self.create_publisher(Clock, '/clock',
                                                 self.data_qos(RELIABLE_10, chunk_rate))
                           if self._mode == 'fast' else None)
        self._pub_wrench = (self.create_publisher(WrenchStamped, 'handgrip/wrench',
                                                  self.data_qos(RELIABLE_50, state_rate))
                            if self.has_wrench else None)
        self._builder = MessageBuilder(self._frames, self._rig.sample_rate,
                                       wrench=self.has_wrench)
        self._stopping = False

        self.create_service(LoadSchedule, '~/load_schedule', self._srv_load_schedule)
        self.create_service(LoadPreset, '~/load_preset', self._srv_load_preset)
        self.create_service(Trigger, '~/start', self._srv_start)
        self.create_service(Trigger, '~/stop', self._srv_stop)
        self.create_service(Trigger, '~/reset', self._srv_reset)

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        preset = self.get_parameter('preset').value
        if preset:
            self._rig.load_preset(preset, start=True)

        self.done = Future()
        self._total_samples = (int(round(self._duration * self._rig.sample_rate))
                               if self._duration > 0 else None)
        self._wait_subs = int(self.get_parameter('wait_for_subscribers').value)
        self._streaming = self._wait_subs == 0
        self._start_clocks()
        self._sat_total = 0
        self._chunks_total = 0
        self._lag_max = 0
        fs = self._rig.sample_rate
        self._timer = None
        self._make_timer()
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f'{self.kind} rig: {fs:g} Hz, {self._rig.chunk_size} samples/chunk, state '
            f'{self._rig.state_rate:g} Hz, clock_mode {self._mode}, duration '
            f'{self._duration:g} s, preset {preset or "-"}; {self._rig.configuration}')

    def data_qos(self, qos: QoSProfile, rate: float) -> QoSProfile:
        """Reliable data QoS: the contract's depth in real time. In fast mode a history of
        FAST_MODE_HISTORY s of simulated data at ``rate`` [messages per simulated second],
        so a reliable reader that lags (a starved CPU) loses nothing: with one depth for
        all topics, 100 Hz ground_truth overflowed (lost) after 20 s of lag, while the
        20 Hz accel still had room."""
        if self._mode != 'fast':
            return qos
        depth = min(FAST_MODE_MAX_DEPTH,
                    max(qos.depth, FAST_MODE_DEPTH, int(math.ceil(FAST_MODE_HISTORY * rate))))
        return QoSProfile(history=qos.history, depth=depth,
                          reliability=qos.reliability, durability=qos.durability)

    # ------------------------------------------------------------ parameters
    def _declare(self):
        ns = self.get_namespace().strip('/')
        prefix = f'{ns}/' if ns else ''
        for spec in self._specs.values():
            self.declare_parameter(spec.name, spec.default, self._descriptor(
                spec.name, spec.kind, spec.description + f' (allowed: {spec.allowed()})',
                (spec.lo, spec.hi) if spec.kind in ('float', 'int') and spec.lo is not None
                else None, spec.read_only))
        for name, (kind, default, desc, rng, ro) in _NODE_PARAMS.items():
            self.declare_parameter(name, default, self._descriptor(name, kind, desc, rng, ro))
        for name, desc in self.frames.items():
            default = FRAMES[self.kind][name]
            self.declare_parameter(name, prefix + default, self._descriptor(
                name, 'str', desc + ' (default prefixed with the namespace)', None, True))

    @staticmethod
    def _descriptor(name, kind, description, rng, read_only) -> ParameterDescriptor:
        # dynamic_typing: the type is checked by our callback, whose reason names the field
        # (rclpy's own type check does not) and which accepts an integer for a double
        d = ParameterDescriptor(name=name, type=_TYPES[kind], description=description,
                                read_only=bool(read_only), dynamic_typing=True)
        if rng is not None and kind == 'float':
            d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]),
                                                         to_value=float(rng[1]), step=0.0)]
        elif rng is not None and kind == 'int':
            d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
        return d

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {}
        for p in params:
            if p.name in self._specs:
                changes[p.name] = p.value
            elif p.name == 'max_real_time_factor':
                v = p.value
                if isinstance(v, bool) or not isinstance(v, (int, float)) or \
                        not math.isfinite(v) or v < 0:
                    return SetParametersResult(
                        successful=False,
                        reason=f'invalid max_real_time_factor={v!r}: allowed finite >= 0 '
                               '(0 = unlimited)')
        try:
            self._rig.check_parameters(changes)
        except ModelParameterError as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params):
        changes = {p.name: p.value for p in params if p.name in self._specs}
        for p in params:
            if p.name == 'max_real_time_factor':
                self._rtf_limit = float(p.value)
                self._repace()
        if changes:
            try:
                self._rig.set_parameters(changes)
            except ModelParameterError as e:   # checked in _on_set_parameters
                self.get_logger().error(f'parameter change not applied: {e}')
                return
            self.get_logger().info(
                'parameters applied from sample %d: %s' % (
                    self._rig.sample_index,
                    ', '.join(f'{k}={v!r}' for k, v in changes.items())))

    # -------------------------------------------------------------- services
    def _srv_load_schedule(self, req, resp):
        interp = {LoadSchedule.Request.INTERPOLATION_STEP: 'step',
                  LoadSchedule.Request.INTERPOLATION_LINEAR: 'linear'}.get(req.interpolation)
        try:
            if interp is None:
                raise ModelParameterError('interpolation', req.interpolation,
                                          '0 (INTERPOLATION_STEP) or 1 (INTERPOLATION_LINEAR)')
            resp.duration = self._rig.load_schedule(
                list(req.times), stiffness=list(req.stiffness), damping=list(req.damping),
                normalized_force_level=list(req.normalized_force_level), interpolation=interp,
                repeat=req.repeat, hold_last=req.hold_last, start=req.start, name='custom')
        except ModelParameterError as e:
            resp.success, resp.message = False, str(e)
            return resp
        resp.success = True
        resp.message = (f'loaded {len(req.times)} breakpoints ({interp}, '
                        f'{"repeat, " if req.repeat else ""}{resp.duration:g} s per cycle), '
                        f'{"started" if req.start else "call start to play"}')
        self._builder.progress_now()
        return resp

    def _srv_load_preset(self, req, resp):
        presets = PRESETS[self.kind]
        if not req.name:
            resp.success = True
            resp.message = '; '.join(f'{k}: {v}' for k, v in presets.items())
            return resp
        try:
            resp.duration = self._rig.load_preset(req.name, start=req.start)
        except ModelParameterError as e:
            resp.success, resp.message = False, str(e)
            return resp
        resp.success = True
        resp.message = f'loaded {req.name} ({resp.duration:g} s){", started" if req.start else ""}'
        self._builder.progress_now()
        return resp

    def _srv_start(self, req, resp):
        resp.success = self._rig.start()
        resp.message = 'schedule playing' if resp.success else 'no schedule loaded'
        self._builder.progress_now()
        return resp

    def _srv_stop(self, req, resp):
        resp.success = self._rig.stop()
        resp.message = 'schedule paused' if resp.success else 'no schedule loaded'
        self._builder.progress_now()
        return resp

    def _srv_reset(self, req, resp):
        self._rig.reset()
        resp.success = True
        resp.message = f'at rest from sample {self._rig.sample_index}; schedule rewound'
        self._builder.progress_now()
        return resp

    # ------------------------------------------------------------- streaming
    def _start_clocks(self):
        """Time bases: wall (monotonic) for pacing, ROS time at sample 0 for stamps."""
        self._mono0 = time.monotonic()
        self._pace_index0 = self._rig.sample_index
        self._ros0_ns = self.get_clock().now().nanoseconds
        self._builder.stamp_base_ns = 0 if self._mode == 'fast' else self._ros0_ns
        self._diag = {'mono': self._mono0, 'samples': self._rig.sample_index,
                      'chunks': 0, 'sat': 0}

    def _repace(self):
        """Restart the fast-mode pacing origin and tick (after a change of the speed limit)."""
        self._mono0 = time.monotonic()
        self._pace_index0 = self._rig.sample_index
        self._make_timer()

    def _make_timer(self):
        """Production timer. A tick every half chunk of wall time (<= 25 ms): in real time,
        or in fast mode with a speed limit (chunk / limit); unlimited fast mode ticks
        continuously. The work is derived from the monotonic clock, so late or early
        ticks only shift when a due chunk goes out, never the data."""
        chunk = self._rig.chunk_duration
        if self._mode == 'real_time':
            period = min(0.025, 0.5 * chunk)
        elif self._rtf_limit > 0:
            period = max(0.0005, min(0.025, 0.5 * chunk / self._rtf_limit))
        else:
            period = 0.0005
        if self._timer is not None:
            if abs(self._timer.timer_period_ns - period * 1e9) < 1:
                return
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(period, self._tick)

    def _due_samples(self, now: float) -> int:
        fs = self._rig.sample_rate
        if self._mode == 'real_time':
            return int(math.floor((now - self._mono0) * fs))
        if self._rtf_limit > 0:
            i0 = self._pace_index0
            return i0 + int(math.floor((now - self._mono0) * fs * self._rtf_limit))
        return self._rig.sample_index + self._rig.chunk_size

    def _tick(self):
        if self.done.done() or self._stopping:
            return
        if not self._streaming:
            if self._pub_accel.get_subscription_count() < self._wait_subs:
                return
            self._streaming = True
            self._start_clocks()
        t_start = time.monotonic()
        rig = self._rig
        while True:
            now = time.monotonic()
            due = self._due_samples(now)
            n = rig.chunk_size
            if self._total_samples is not None:
                n = min(n, self._total_samples - rig.sample_index)
                if n <= 0:
                    self._finish()
                    return
            if rig.sample_index + n > due:
                break
            self._lag_max = max(self._lag_max, due - rig.sample_index - n)
            chunk = rig.step(n)
            self._publish(chunk)
            if self._stopping:
                break    # a stop signal arrived while publishing
            if now - t_start > _MAX_BATCH_WALL:
                break    # let services and parameter changes in; the rest is still due

    def _wait_acked(self, timeout: float):
        for pub in self._reliable_publishers():
            try:
                pub.wait_for_all_acked(Duration(seconds=timeout))
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass

    def _finish(self):
        self._wait_acked(2.0)
        self._publish_diagnostics()
        self.get_logger().info(f'duration {self._duration:g} s done: {self._chunks_total} chunks, '
                               f'{self._rig.sample_index} samples')
        self.done.set_result(True)

    def request_stop(self):
        """Stop producing chunks (safe from a signal handler: only sets a flag)."""
        self._stopping = True

    def stop_streaming(self, reason: str):
        """After :meth:`request_stop`, outside any callback: let reliable readers take the
        last messages (up to 1 s), then log. The context is still valid here."""
        self._stopping = True
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        self._wait_acked(1.0)
        self.get_logger().info(f'{reason}: stopped after {self._chunks_total} chunks, '
                               f'{self._rig.sample_index} samples')

    def _reliable_publishers(self):
        pubs = [self._pub_accel, self._pub_truth, self._pub_progress]
        return pubs + ([self._pub_wrench] if self._pub_wrench is not None else [])

    def _stamp(self, sample_index: int):
        return self._builder.stamp(sample_index)

    def _publish(self, c: RigChunk):
        b = self._builder.build(c, configuration=self._rig.configuration)
        if self._pub_clock is not None:
            self._pub_clock.publish(b.clock)      # before the data it covers
        self._pub_accel.publish(b.accel)
        self._sat_total += b.saturated_count
        self._chunks_total += 1
        pub = self._pub_motor.publish
        for m in b.motor:
            pub(m)
        pub = self._pub_truth.publish
        for m in b.truth:
            pub(m)
        if self._pub_wrench is not None:
            pub = self._pub_wrench.publish
            for m in b.wrench:
                pub(m)
        if b.progress is not None:
            self._pub_progress.publish(b.progress)

    # ----------------------------------------------------------- diagnostics
    def _publish_diagnostics(self):
        now = time.monotonic()
        d = self._diag
        wall = max(now - d['mono'], 1e-9)
        rig = self._rig
        samples = rig.sample_index - d['samples']
        chunks = self._chunks_total - d['chunks']
        sat = self._sat_total - d['sat']
        rtf = samples / rig.sample_rate / wall
        self._diag = {'mono': now, 'samples': rig.sample_index, 'chunks': self._chunks_total,
                      'sat': self._sat_total}
        lag = self._lag_max
        self._lag_max = 0
        st = DiagnosticStatus()
        st.name = f'{self.get_name()}: {self.kind} simulator'
        st.hardware_id = f'simulated {self.kind} rig ({self.get_fully_qualified_name()})'
        level, msg = DiagnosticStatus.OK, 'streaming'
        if self._mode == 'real_time' and self._diag_count_ok() and rtf < 0.95:
            level, msg = DiagnosticStatus.WARN, f'behind real time (factor {rtf:.2f})'
        if sat:
            level = max(level, DiagnosticStatus.WARN)
            msg = f'{msg}; accelerometer saturated in {sat} samples'
        if self.done.done():
            msg = 'finished'
        elif not self._streaming:
            level, msg = DiagnosticStatus.OK, f'waiting for {self._wait_subs} accel subscriber(s)'
        st.level = level
        st.message = msg
        prog = rig.progress()
        vals = {
            'clock_mode': self._mode,
            'sample_rate [Hz]': f'{rig.sample_rate:g}',
            'measured_sample_rate [Hz]': f'{samples / wall:.1f}',
            'chunk_rate [1/s]': f'{chunks / wall:.2f}',
            'real_time_factor': f'{rtf:.3f}',
            'saturated_count (last period)': str(sat),
            'saturated_count (total)': str(self._sat_total),
            'max_lag [samples]': str(lag),
            'chunks_published': str(self._chunks_total),
            'simulated_time [s]': f'{rig.time:.3f}',
            'schedule': (f'{prog.name} {"running" if prog.running else "stopped"} '
                         f'{prog.elapsed:.2f}/{prog.duration:.2f} s') if prog.loaded else 'none',
        }
        st.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header = Header(stamp=self._stamp(rig.sample_index))
        arr.status = [st]
        self._pub_diag.publish(arr)

    def _diag_count_ok(self):
        # skip the first period (start-up, numba load)
        self._diag_periods = getattr(self, '_diag_periods', 0) + 1
        return self._diag_periods > 1


class _StopSignals:
    """SIGINT / SIGTERM -> a flag (and the node's request_stop) instead of rclpy's handler,
    which shuts the context down under a publishing timer callback. A second signal
    raises KeyboardInterrupt (leaves a stuck shutdown at once)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received = None
        self.node = None
        self._old = {s: signal.signal(s, self._handle) for s in self.SIGNALS}

    def _handle(self, signum, frame):
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = signal.Signals(signum).name
        if self.node is not None:
            self.node.request_stop()

    def restore(self):
        for s, h in self._old.items():
            signal.signal(s, h)


def run_node(node_class, args=None):
    """Entry point body: spin until duration done / SIGINT / SIGTERM; exit code 0, or 2 on
    bad parameters (the error names the field and the allowed range)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = _StopSignals()
    node = None
    executor = None
    try:
        try:
            node = node_class()
        except ModelParameterError as e:
            rclpy.logging.get_logger(node_class.default_name).fatal(f'bad parameter: {e}')
            return 2
        stop.node = node
        if stop.received:
            node.request_stop()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while stop.received is None and not node.done.done():
            executor.spin_once(timeout_sec=0.1)
        if stop.received is not None and not node.done.done():
            node.stop_streaming(stop.received)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=0.5)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return 0
