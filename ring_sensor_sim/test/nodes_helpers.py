"""rclpy test-client helpers for the simulator node tests (real processes over DDS)."""

import time

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from conftest import spin_until

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                         reliability=ReliabilityPolicy.BEST_EFFORT)


def stamp_s(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class Recorder:
    """Keeps every message of one topic with its receive time."""

    def __init__(self, node, msg_type, topic, qos=RELIABLE):
        self.msgs = []
        self.rx = []          # receive time [s], ROS (system) clock of the test node
        self._clock = node.get_clock()
        self.sub = node.create_subscription(msg_type, topic, self._cb, qos)

    def _cb(self, msg):
        self.msgs.append(msg)
        self.rx.append(self._clock.now().nanoseconds * 1e-9)

    def __len__(self):
        return len(self.msgs)


def call(node, srv_type, name, request, timeout=10.0):
    """Call a service and return the response (fails the test on timeout)."""
    cli = node.create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=timeout), f'service {name} not available'
    fut = cli.call_async(request)
    assert spin_until(node, fut.done, timeout), f'service {name} did not answer'
    node.destroy_client(cli)
    return fut.result()


def set_parameters(node, target, values: dict, atomic=False):
    """Set parameters of node ``target`` (e.g. '/beam_node') through its SetParameters
    (what ``ros2 param set`` calls) or SetParametersAtomically service; returns results."""
    params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    if atomic:
        req = SetParametersAtomically.Request(parameters=params)
        return [call(node, SetParametersAtomically, f'{target}/set_parameters_atomically',
                     req).result]
    req = SetParameters.Request(parameters=params)
    return list(call(node, SetParameters, f'{target}/set_parameters', req).results)


def get_parameters(node, target, names):
    req = GetParameters.Request(names=list(names))
    resp = call(node, GetParameters, f'{target}/get_parameters', req)
    return [parameter_value_to_python(v) for v in resp.values]


def wait_for(node, predicate, timeout, what):
    assert spin_until(node, predicate, timeout), f'timed out after {timeout} s waiting for {what}'


def spin_for(node, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


def check_clean_stop(ros_process, rclpy_node, exe, sig, clock_mode, topic='/accel'):
    """Start ``exe`` streaming to a reliable subscriber, send ``sig`` to its process group
    mid-stream (what ``ros2 launch`` / Ctrl-C / ``kill`` do) and check it stops cleanly:
    exit code 0, no traceback (rclpy's own SIGINT handler used to shut the context down
    under a publishing timer: "RCLError: Failed to publish: publisher's context is
    invalid"), and the stop logged."""
    from ring_sensor_msgs.msg import AccelChunk
    accel = Recorder(rclpy_node, AccelChunk, topic, RELIABLE)
    proc = ros_process('ring_sensor_sim', exe, ros_args=['-p', f'clock_mode:={clock_mode}'])
    wait_for(rclpy_node, lambda: len(accel) >= 5, 30.0, f'{exe} accel chunks')
    spin_for(rclpy_node, 0.3)                  # mid-stream, reader attached
    assert proc.alive(), proc.output()
    rc = proc.stop(sig, timeout=10.0)
    out = proc.output()
    assert rc == 0, f'{exe} exit code {rc} after {sig.name}:\n{out}'
    assert 'Traceback' not in out and 'RCLError' not in out, out
    assert f'{sig.name}: stopped after' in out, out
