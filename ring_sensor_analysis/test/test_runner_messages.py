"""The experiment runners write exactly what a simulator node publishes.

For every rig chunk a runner produced, the bag's messages (read back as raw CDR and
deserialized with rclpy) must equal, field by field, the messages the node-side builder
of a real ``RingNode`` / ``BeamNode`` (in-process, default parameters, fast clock) makes
from the same chunk: same topics, frame ids, stamps and values.
"""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402

from ring_sensor_analysis import bagio, experiments  # noqa: E402


def _fields_equal(a, b, path=''):
    """Recursive field-by-field comparison (NaN == NaN); returns a list of differences."""
    if hasattr(a, 'get_fields_and_field_types'):
        if type(a) is not type(b):
            return [f'{path}: type {type(a).__name__} != {type(b).__name__}']
        out = []
        for name in a.get_fields_and_field_types():
            out += _fields_equal(getattr(a, name), getattr(b, name), f'{path}.{name}')
        return out
    if isinstance(a, float) or isinstance(b, float):
        same = (math.isnan(a) and math.isnan(b)) or a == b
        return [] if same else [f'{path}: {a!r} != {b!r}']
    if not isinstance(a, (str, bytes, int, bool)):          # arrays / sequences
        x, y = np.asarray(a), np.asarray(b)
        same = x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == 'f')
        return [] if same else [f'{path}: arrays differ (len {x.size} / {y.size})']
    return [] if a == b else [f'{path}: {a!r} != {b!r}']


@pytest.fixture
def rclpy_context():
    rclpy.init()
    yield
    rclpy.shutdown()


def _capture(monkeypatch):
    """Record every (chunk, progress override, configuration) a runner writes."""
    calls = []
    orig = experiments.MessageWriter.write_chunk

    def spy(self, ch, progress_override=None, configuration=None):
        calls.append((ch, progress_override, configuration))
        return orig(self, ch, progress_override, configuration)

    monkeypatch.setattr(experiments.MessageWriter, 'write_chunk', spy)
    return calls


def get_message(msgtype):
    import importlib
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def _bag_by_topic(path):
    out = {}
    for topic, msgtype, ns, raw in bagio.read_messages(path, raw=True):
        out.setdefault(topic, []).append((ns, deserialize_message(raw, get_message(msgtype))))
    return out


def _compare(bag, calls, node):
    b = node._builder
    expect = {}
    progress = {}
    for ch, prog, cfg in calls:
        b.progress_now()               # progress of every chunk; the bag has a subset
        built = b.build(ch, progress=prog, configuration=cfg)
        for topic, ns, msg in built.items():
            name = '/' + topic.lstrip('/')
            if topic == 'schedule_progress':
                progress[ns] = msg
            else:
                expect.setdefault(name, []).append((ns, msg))
    assert set(bag) == set(expect) | {'/schedule_progress'}
    for topic, msgs in expect.items():
        got = bag[topic]
        assert len(got) == len(msgs), topic
        for (ns_b, mb), (ns_n, mn) in zip(got, msgs):
            assert ns_b == ns_n, topic
            diff = _fields_equal(mb, mn, topic)
            assert not diff, diff[:5]
    assert 0 < len(bag['/schedule_progress']) <= len(progress)
    for ns, m in bag['/schedule_progress']:
        assert ns in progress
        diff = _fields_equal(m, progress[ns], '/schedule_progress')
        assert not diff, diff[:5]


def test_ring_runner_bag_is_what_ring_node_publishes(tmp_path, monkeypatch, rclpy_context):
    from ring_sensor_sim.nodes.ring_node import RingNode
    calls = _capture(monkeypatch)
    path = experiments.run_ring(1, tmp_path, preroll=0.5, quiet=True)
    bag = _bag_by_topic(path)
    node = RingNode(parameter_overrides=[Parameter('clock_mode', value='fast')])
    try:
        node.destroy_timer(node._timer)
        _compare(bag, calls, node)
    finally:
        node.destroy_node()
    # the node's frame ids (its parameters), not a runner's own
    assert bag['/accel'][0][1].header.frame_id == node.get_parameter('accel_frame_id').value
    assert bag['/handgrip/wrench'][0][1].header.frame_id == \
        node.get_parameter('handgrip_frame_id').value
    assert len(bag['/handgrip/wrench']) == len(bag['/ground_truth']) == 1050   # 10.5 s x 100 Hz
    # strobe speed reading: no encoder, angle and torque unmeasured, as the node says
    assert all(math.isnan(m.angle) and math.isnan(m.torque) for _, m in bag['/motor_state'])


def test_motor_runner_bag_is_what_beam_node_publishes(tmp_path, monkeypatch, rclpy_context):
    from ring_sensor_sim.nodes.beam_node import BeamNode
    calls = _capture(monkeypatch)
    path = experiments.run_motor(tmp_path, voltages=(1.5,), duration=0.3, quiet=True)
    bag = _bag_by_topic(path)
    node = BeamNode(parameter_overrides=[Parameter('clock_mode', value='fast')])
    try:
        node.destroy_timer(node._timer)
        _compare(bag, calls, node)
    finally:
        node.destroy_node()
    assert bag['/motor_state'][0][1].header.frame_id == node.get_parameter('motor_frame_id').value
    # strobe off: exact angle and torque are in the bag (the motor figures need torque)
    assert all(math.isfinite(m.torque) for _, m in bag['/motor_state'])
