"""rclpy test-client helpers for the estimator node tests (real processes over DDS)."""

import time

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from conftest import spin_until
from ring_sensor_sim.model import presets

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE)

# ring experiment #2 (thesis 2.3.3.1): 0.75 V, setting #1 (1.89 g, 4.25 mm); its speed
# rises monotonically with stiffness above ~500 N/m (NFL > 0.1)
_EX2 = presets.ring_experiment(2)
RING2 = {'voltage': _EX2.voltage, 'off_balance_mass': _EX2.off_balance_mass,
         'eccentricity': _EX2.eccentricity}


def stamp_s(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class Recorder:
    def __init__(self, node, msg_type, topic, qos=RELIABLE):
        self.msgs = []
        self.rx = []
        self.sub = node.create_subscription(msg_type, topic, self._cb, qos)

    def _cb(self, msg):
        self.msgs.append(msg)
        self.rx.append(time.monotonic())

    def __len__(self):
        return len(self.msgs)


def call(node, srv_type, name, request, timeout=15.0):
    cli = node.create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=timeout), f'service {name} not available'
    fut = cli.call_async(request)
    assert spin_until(node, fut.done, timeout), f'service {name} did not answer'
    node.destroy_client(cli)
    return fut.result()


def set_parameters(node, target, values):
    params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    return list(call(node, SetParameters, f'{target}/set_parameters',
                     SetParameters.Request(parameters=params)).results)


def get_parameters(node, target, names):
    resp = call(node, GetParameters, f'{target}/get_parameters', GetParameters.Request(names=list(names)))
    return [parameter_value_to_python(v) for v in resp.values]


def wait_for(node, predicate, timeout, what):
    assert spin_until(node, predicate, timeout), f'timed out after {timeout} s waiting for {what}'


def spin_for(node, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


def ros_args(values):
    out = []
    for k, v in values.items():
        out += ['-p', f'{k}:={v!r}' if isinstance(v, float) else f'{k}:={v}']
    return out
