"""Test isolation and node-process helpers shared by every package's tests.

* Every pytest run takes its own ROS domain: a domain id held with an exclusive lock
  file for the run's lifetime, so concurrent runs on one machine never share a domain,
  plus localhost-only discovery. Nodes started by tests inherit it.
* ROS logs go to a private temporary directory, not ~/.ros/log.
* ``ros_process`` starts an installed executable (``lib/<pkg>/<exe>`` of the ament
  index, as ``ros2 run`` would) in its own process group and ends the whole group at
  teardown: SIGINT, then SIGKILL after a timeout. Nothing outlives a test.
"""
import fcntl
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import pytest

_DOMAIN_LOCK_DIR = pathlib.Path(tempfile.gettempdir()) / 'ring_sensor_ros_domains'
_held_lock = None


def _claim_domain_id():
    """Claim a free ROS domain id (1..100) with an exclusive lock file; keep it open."""
    global _held_lock
    _DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % 100
    for k in range(100):
        domain = 1 + (start + k) % 100
        fd = os.open(_DOMAIN_LOCK_DIR / f'{domain}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held_lock = fd
        return domain
    raise RuntimeError('no free ROS domain id in 1..100 (100 concurrent test runs?)')


def pytest_configure(config):
    if os.environ.get('RING_SENSOR_TEST_DOMAIN_CLAIMED') != str(os.getpid()):
        domain = _claim_domain_id()
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        os.environ['RING_SENSOR_TEST_DOMAIN_CLAIMED'] = str(os.getpid())
    # Jazzy: discovery only on this host; ROS_LOCALHOST_ONLY is the older spelling.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    log_dir = tempfile.mkdtemp(prefix='ring_sensor_ros_log_')
    os.environ['ROS_LOG_DIR'] = log_dir
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    os.environ['PYTHONUNBUFFERED'] = '1'
    config._ring_sensor_log_dir = log_dir


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')} "
            f"ROS_LOG_DIR={os.environ.get('ROS_LOG_DIR')}")


def find_executable(package, executable):
    """Path of ``lib/<package>/<executable>`` in the ament prefixes (what ros2 run finds)."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if not prefix:
            continue
        marker = pathlib.Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', package)
        candidate = pathlib.Path(prefix, 'lib', package, executable)
        if marker.exists() and candidate.exists():
            return str(candidate)
    raise FileNotFoundError(
        f'executable {executable!r} of package {package!r} not found in AMENT_PREFIX_PATH '
        '(run scripts/setup.sh and source scripts/env.sh)')


class NodeProcess:
    """A node executable running in its own process group."""

    def __init__(self, argv, env=None, log_path=None):
        self.argv = argv
        self.log_path = log_path
        self._log = open(log_path, 'wb') if log_path else subprocess.DEVNULL
        self.proc = subprocess.Popen(
            argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True)

    @property
    def pid(self):
        return self.proc.pid

    def alive(self):
        return self.proc.poll() is None

    def output(self):
        if not self.log_path:
            return ''
        try:
            self._log.flush()
        except (AttributeError, ValueError):
            pass
        return pathlib.Path(self.log_path).read_text(errors='replace')

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        """End the process group: ``sig`` (SIGINT), then SIGKILL after ``timeout``."""
        rc = self.proc.poll()
        if rc is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass
            try:
                rc = self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                rc = None
        # Whatever the leader did, no member of the group survives.
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        if rc is None:
            rc = self.proc.wait(timeout=5)
        if self._log is not subprocess.DEVNULL:
            self._log.close()
            self._log = subprocess.DEVNULL
        return rc


@pytest.fixture
def ros_process(tmp_path):
    """Factory: ``ros_process(pkg, exe, *args, ros_args=[...], env={...})`` -> NodeProcess.

    ``ros_args`` go after ``--ros-args`` (e.g. ['-p', 'voltage:=1.5', '-r', '__ns:=/a']).
    Every process is ended (SIGINT, then SIGKILL) at teardown. Its output is in
    ``tmp_path/<exe>-<n>.log`` (``proc.output()``).
    """
    started = []

    def start(package, executable, *args, ros_args=(), env=None):
        argv = [find_executable(package, executable), *args]
        if ros_args:
            argv += ['--ros-args', *ros_args]
        full_env = dict(os.environ)
        full_env.update(env or {})
        log = tmp_path / f'{executable}-{len(started)}.log'
        proc = NodeProcess(argv, env=full_env, log_path=str(log))
        started.append(proc)
        return proc

    yield start
    for proc in reversed(started):
        proc.stop()


@pytest.fixture
def rclpy_node():
    """rclpy (default context) and a node for test clients; shut down at teardown."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node(f'test_client_{os.getpid()}_{int(time.time() * 1000) % 100000}')
    yield node
    node.destroy_node()
    rclpy.shutdown()


def spin_until(node, predicate, timeout, executor=None):
    """Spin ``node`` until ``predicate()`` is true or ``timeout`` [s] passes; return it."""
    import rclpy

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if executor is not None:
            executor.spin_once(timeout_sec=0.05)
        else:
            rclpy.spin_once(node, timeout_sec=0.05)
    return bool(predicate())


# ---------------------------------------------------------------------------------------
# rclpy test-client helpers shared by the node tests of every package (real processes over
# DDS). Package-specific ones live in <pkg>/test/*_helpers.py and import these.
try:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                          reliability=ReliabilityPolicy.RELIABLE)
    BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
except ImportError:  # pragma: no cover - ROS-free test runs
    RELIABLE = BEST_EFFORT = None


def stamp_s(stamp):
    """builtin_interfaces/Time -> seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


class Recorder:
    """Keeps every message of one topic with its receive time."""

    def __init__(self, node, msg_type, topic, qos=None):
        self.msgs = []
        self.rx = []          # receive time [s], ROS (system) clock of the test node
        self._clock = node.get_clock()
        self.sub = node.create_subscription(msg_type, topic, self._cb,
                                            RELIABLE if qos is None else qos)

    def _cb(self, msg):
        self.msgs.append(msg)
        self.rx.append(self._clock.now().nanoseconds * 1e-9)

    def __len__(self):
        return len(self.msgs)


def call(node, srv_type, name, request, timeout=15.0):
    """Call a service and return the response (fails the test on timeout)."""
    cli = node.create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=timeout), f'service {name} not available'
    fut = cli.call_async(request)
    assert spin_until(node, fut.done, timeout), f'service {name} did not answer'
    node.destroy_client(cli)
    return fut.result()


def set_parameters(node, target, values, atomic=False):
    """Set parameters of node ``target`` (e.g. '/beam_node') through its SetParameters
    (what ``ros2 param set`` calls) or SetParametersAtomically service; returns results."""
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically
    from rclpy.parameter import Parameter

    params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    if atomic:
        req = SetParametersAtomically.Request(parameters=params)
        return [call(node, SetParametersAtomically, f'{target}/set_parameters_atomically',
                     req).result]
    req = SetParameters.Request(parameters=params)
    return list(call(node, SetParameters, f'{target}/set_parameters', req).results)


def get_parameters(node, target, names):
    """Values of ``names`` of node ``target`` through its GetParameters service."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    req = GetParameters.Request(names=list(names))
    resp = call(node, GetParameters, f'{target}/get_parameters', req)
    return [parameter_value_to_python(v) for v in resp.values]


def wait_for(node, predicate, timeout, what):
    assert spin_until(node, predicate, timeout), f'timed out after {timeout} s waiting for {what}'


def spin_for(node, seconds):
    import rclpy

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


# Make the helpers importable as ``from conftest import spin_until`` in tests.
sys.modules.setdefault('ring_sensor_conftest', sys.modules[__name__])
