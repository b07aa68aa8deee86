"""Recorder node: writes ring-sensor topics to a rosbag2 bag (MCAP, definitions embedded).

    ros2 run ring_sensor_analysis record -o bags/my_run                 # all project topics
    ros2 run ring_sensor_analysis record -o bags/my_run accel motor_state
    ros2 run ring_sensor_analysis record -o bags/my_run --all           # every topic
    ros2 run ring_sensor_analysis record -o bags/my_run --overwrite --compression zstd

Design (why it loses nothing at 10 kHz):

* Subscriptions are ``raw=True``: the callback receives the CDR bytes exactly as they
  arrived and the bag stores them unchanged (no deserialize/serialize round trip).
* Callbacks only append ``(topic, receive time, bytes)`` to an in-memory queue; a
  background writer thread owns the bag and does all the file I/O and compression.
* Each topic is subscribed RELIABLE when every publisher offers reliable (the accel
  publishers are reliable keep-last 50), with a deep history (``reliable_depth``), and
  BEST_EFFORT otherwise (a reliable reader does not match a best-effort writer).
* Topics are discovered periodically (``discovery_period``); new ones are added while
  recording.
* SIGINT and SIGTERM stop the subscriptions, drain the queue and close the bag (MCAP
  summary and metadata.yaml written), so the bag is complete.

The recorder never overwrites an existing bag unless ``--overwrite`` (parameter
``overwrite``) is given.
"""

import argparse
import datetime
import importlib
import queue
import signal
import sys
import threading
import time

import rclpy
import rclpy.executors
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from . import bagio

#: Message types recorded by default (besides every ring_sensor_msgs type).
DEFAULT_STANDARD_TYPES = (
    'geometry_msgs/msg/WrenchStamped',
    'rosgraph_msgs/msg/Clock',
    'diagnostic_msgs/msg/DiagnosticArray',
)
_STOP = object()


def default_output():
    return datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def import_message(msgtype):
    """Python class of ``pkg/msg/Type`` (what rosidl_runtime_py.get_message does)."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def wanted_type(msgtype, record_all=False):
    if record_all:
        return True
    return msgtype.startswith(bagio.PROJECT_PACKAGE + '/msg/') or msgtype in DEFAULT_STANDARD_TYPES


def _to_bag_qos(profile):
    """rclpy QoSProfile -> rosbags Qos for the bag's offered_qos_profiles."""
    return bagio.qos_profile(reliable=profile.reliability == ReliabilityPolicy.RELIABLE,
                             depth=max(int(profile.depth), 1),
                             transient_local=profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)


class BagWriterThread(threading.Thread):
    """Owns the bag. Consumes ('add', topic, type, qos) and (topic, t_ns, data) items."""

    def __init__(self, writer, logger):
        super().__init__(name='bag-writer', daemon=True)
        self.writer = writer
        self.queue = queue.SimpleQueue()
        self.logger = logger
        self.error = None
        self.written = 0

    def run(self):
        try:
            while True:
                item = self.queue.get()
                if item is _STOP:
                    break
                if item[0] == 'add':
                    _, topic, msgtype, qos = item
                    self.writer.add_topic(topic, msgtype, qos)
                    continue
                topic, t_ns, data = item
                self.writer.write_raw(topic, t_ns, data)
                self.written += 1
        except Exception as exc:   # disk full, bad type, ...: stop recording, say why
            self.error = exc
            self.logger.error(f'bag writer failed: {exc!r}; recording stops')
        finally:
            try:
                self.writer.close()
            except Exception as exc:
                self.error = self.error or exc
                self.logger.error(f'closing the bag failed: {exc!r}')


class Recorder(Node):
    """Subscribes raw to the selected topics and hands the bytes to the writer thread."""

    def __init__(self, defaults=None, **kwargs):
        super().__init__('recorder', **kwargs)
        d = {'output': default_output(), 'topics': [], 'all_topics': False,
             'overwrite': False, 'compression': 'none', 'discovery_period': 1.0,
             'status_period': 10.0, 'reliable_depth': 1000}
        d.update({k: v for k, v in (defaults or {}).items() if v is not None})

        def ro(desc):
            return ParameterDescriptor(description=desc, read_only=True)

        self.declare_parameter('output', d['output'], ro(
            'Output bag directory (rosbag2, MCAP storage). Must not exist unless overwrite.'))
        self.declare_parameter('topics', d['topics'] or [''], ParameterDescriptor(
            description='Topics to record (relative names resolve in the node namespace). '
                        "Empty: every ring_sensor_msgs, WrenchStamped, Clock and "
                        'DiagnosticArray topic discovered.',
            type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True))
        self.declare_parameter('all_topics', bool(d['all_topics']), ro(
            'Record every discovered topic whose type definition can be found.'))
        self.declare_parameter('overwrite', bool(d['overwrite']), ro(
            'Replace an existing bag at output (only if it is a rosbag2 directory).'))
        self.declare_parameter('compression', d['compression'], ro(
            "MCAP chunk compression: 'none' or 'zstd'."))
        self.declare_parameter('discovery_period', float(d['discovery_period']),
                               ParameterDescriptor(
            description='[s] period of the topic discovery that adds new topics.',
            floating_point_range=[FloatingPointRange(from_value=0.05, to_value=60.0)]))
        self.declare_parameter('status_period', float(d['status_period']), ParameterDescriptor(
            description='[s] period of the message-count log line; 0 = off.',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0)]))
        self.declare_parameter('reliable_depth', int(d['reliable_depth']), ParameterDescriptor(
            description='[messages] history depth of each subscription (buffer for bursts).',
            integer_range=[IntegerRange(from_value=1, to_value=100000, step=1)],
            read_only=True))
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)

        p = self.get_parameter
        compression = p('compression').value
        if compression not in bagio.COMPRESSION_CHOICES:
            raise ValueError(f"parameter 'compression' must be one of "
                             f'{bagio.COMPRESSION_CHOICES}, got {compression!r}')
        output = p('output').value
        if not output:
            raise ValueError("parameter 'output' must be a non-empty path")
        self.record_all = p('all_topics').value
        self.requested = {self._resolve(t) for t in p('topics').value if t}
        self.depth = p('reliable_depth').value

        writer = bagio.BagWriter(output, overwrite=p('overwrite').value,
                                 compression=compression,
                                 custom_data={'recorded_by': 'ring_sensor_analysis record'})
        writer.open()     # raises BagExistsError before anything is subscribed
        self.bag_path = writer.path
        self.writer_thread = BagWriterThread(writer, self.get_logger())
        self.writer_thread.start()

        self.subs = {}            # topic -> (subscription, msgtype, reliable)
        self.received = {}        # topic -> count
        self.skipped = set()
        self._stopping = False
        self._discovery_timer = self.create_timer(p('discovery_period').value, self._discover)
        self._status_timer = None
        self._set_status_timer(p('status_period').value)
        what = ', '.join(sorted(self.requested)) if self.requested else (
            'every topic' if self.record_all else 'all ring-sensor topics')
        self.get_logger().info(f'recording {what} to {self.bag_path}')
        self._discover()

    # -- parameters
    def _validate(self, params):
        for param in params:
            if param.name == 'discovery_period' and not param.value > 0:
                return SetParametersResult(successful=False,
                                           reason='discovery_period must be > 0 s')
        return SetParametersResult(successful=True)

    def _apply(self, params):
        for param in params:
            if param.name == 'discovery_period':
                self.destroy_timer(self._discovery_timer)
                self._discovery_timer = self.create_timer(param.value, self._discover)
            elif param.name == 'status_period':
                self._set_status_timer(param.value)

    def _set_status_timer(self, period):
        if self._status_timer is not None:
            self.destroy_timer(self._status_timer)
            self._status_timer = None
        if period > 0:
            self._status_timer = self.create_timer(period, self._status)

    def _resolve(self, topic):
        try:
            return self.resolve_topic_name(topic)
        except Exception:
            return topic if topic.startswith('/') else '/' + topic

    # -- discovery
    def _discover(self):
        if self._stopping:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or topic in self.skipped:
                continue
            if self.requested and topic not in self.requested:
                continue
            msgtype = types[0]
            if not self.requested and not wanted_type(msgtype, self.record_all):
                continue
            self._subscribe(topic, msgtype)

    def _subscribe(self, topic, msgtype):
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return      # seen only through subscribers; wait for a publisher's QoS
        try:
            cls = import_message(msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().warning(f'not recording {topic}: type {msgtype} not importable '
                                      f'({exc})')
            self.skipped.add(topic)
            return
        if not bagio.ensure_type(self.writer_thread.writer.typestore, msgtype):
            self.get_logger().warning(f'not recording {topic}: no definition of {msgtype}')
            self.skipped.add(topic)
            return
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for i in infos)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        self.writer_thread.queue.put(('add', topic, msgtype,
                                      [_to_bag_qos(i.qos_profile) for i in infos]))
        self.received[topic] = 0
        q = self.writer_thread.queue
        clock = self.get_clock()
        counts = self.received

        def callback(data, topic=topic):
            # No I/O here: stamp, count, enqueue.
            q.put((topic, clock.now().nanoseconds, data))
            counts[topic] += 1

        sub = self.create_subscription(cls, topic, callback, qos, raw=True)
        self.subs[topic] = (sub, msgtype, reliable)
        self.get_logger().info(f'subscribed {topic} [{msgtype}] '
                               f"{'reliable' if reliable else 'best effort'} depth {self.depth}")

    def _status(self):
        parts = ', '.join(f'{t}: {n}' for t, n in sorted(self.received.items()))
        self.get_logger().info(f'received {sum(self.received.values())} messages ({parts}); '
                               f'{self.writer_thread.written} written')

    # -- shutdown
    def finish(self):
        """Stop subscribing, write what was received, close the bag. Returns exit code."""
        self._stopping = True
        for sub, _, _ in self.subs.values():
            self.destroy_subscription(sub)
        self.writer_thread.queue.put(_STOP)
        self.writer_thread.join()
        counts = self.writer_thread.writer.counts()
        total = sum(counts.values())
        summary = ', '.join(f'{t}: {n}' for t, n in sorted(counts.items())) or 'no topics'
        if self.writer_thread.error is not None:
            print(f'[recorder] ERROR: {self.writer_thread.error}; bag {self.bag_path} '
                  f'holds {total} messages ({summary})', file=sys.stderr, flush=True)
            return 1
        print(f'[recorder] closed {self.bag_path}: {total} messages ({summary})', flush=True)
        return 0


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='record', description='Record ring-sensor topics to a rosbag2 MCAP bag.')
    parser.add_argument('topics', nargs='*', help='topics to record (default: all project topics)')
    parser.add_argument('-o', '--output', help='output bag directory (default rosbag2_<date>)')
    parser.add_argument('--all', action='store_true', help='record every discovered topic')
    parser.add_argument('--overwrite', action='store_true', help='replace an existing bag')
    parser.add_argument('--compression', choices=bagio.COMPRESSION_CHOICES,
                        help='MCAP chunk compression (default none)')
    parser.add_argument('--discovery-period', type=float, help='[s] topic discovery period')
    parser.add_argument('--status-period', type=float, help='[s] status log period, 0 = off')
    return parser.parse_args(argv)


def main(argv=None):
    argv = sys.argv if argv is None else argv
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args
    args = parse_args(remove_ros_args(argv)[1:])
    # Our own SIGINT/SIGTERM handling: finish the bag instead of dying mid-write.
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = Recorder(defaults={
            'output': args.output, 'topics': args.topics or None, 'all_topics': args.all or None,
            'overwrite': args.overwrite or None, 'compression': args.compression,
            'discovery_period': args.discovery_period, 'status_period': args.status_period})
    except (bagio.BagError, ValueError) as exc:
        print(f'[recorder] ERROR: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok() and node.writer_thread.is_alive():
            executor.spin_once(timeout_sec=0.1)
        # Deliver what already arrived before the stop (no new subscriptions matter now).
        deadline = time.monotonic() + 0.2
        while time.monotonic() < deadline and rclpy.ok():
            executor.spin_once(timeout_sec=0.02)
    finally:
        rc = node.finish()
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    sys.exit(main())
