"""Every ring_sensor_msgs message and service crosses real DDS intact, and the CDR bytes
rclpy serializes decode identically with a rosbags typestore built from the .msg files."""
import array
import dataclasses
import math
import pathlib
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosbags.typesys import Stores, get_typestore, get_types_from_msg  # noqa: E402

import ring_sensor_msgs.msg as rs_msg  # noqa: E402
import ring_sensor_msgs.srv as rs_srv  # noqa: E402

PKG = pathlib.Path(__file__).resolve().parents[1]
MESSAGES = sorted(p.stem for p in (PKG / 'msg').glob('*.msg'))
SERVICES = sorted(p.stem for p in (PKG / 'srv').glob('*.srv'))


def test_every_interface_file_is_generated():
    assert MESSAGES == ['AccelChunk', 'GroundTruth', 'MotorState', 'ScheduleProgress',
                        'StiffnessEstimate']
    for name in MESSAGES:
        assert hasattr(rs_msg, name), name
    for name in SERVICES:
        assert hasattr(rs_srv, name), name


def _fill(msg, seed):
    """Give every field a distinct non-default value (recursing into nested messages)."""
    k = seed
    for field, ftype in msg.get_fields_and_field_types().items():
        k += 1
        if ftype.startswith('sequence<'):
            inner = ftype[len('sequence<'):-1]
            if inner in ('float', 'double'):
                setattr(msg, field, [0.5 * k + i * 0.25 for i in range(5 + k % 3)])
            elif inner == 'string':
                setattr(msg, field, [f's{k}', f't{k}'])
            else:
                raise NotImplementedError(ftype)
        elif ftype in ('double', 'float'):
            setattr(msg, field, 1.5 + k * 0.125)
        elif ftype.startswith(('uint', 'int', 'octet')):
            setattr(msg, field, k % 200 + 1)
        elif ftype == 'boolean':
            setattr(msg, field, bool(k % 2))
        elif ftype == 'string':
            setattr(msg, field, f'value_{k}')
        elif ftype == 'std_msgs/Header':
            msg.header.stamp.sec = 1_700_000_000 + k
            msg.header.stamp.nanosec = 123_456_789
            msg.header.frame_id = f'frame_{k}'
        else:
            raise NotImplementedError(f'{field}: {ftype}')
    return msg


def _as_plain(value):
    if isinstance(value, (array.array, np.ndarray, list, tuple)):
        return [_as_plain(v) for v in value]
    if hasattr(value, 'get_fields_and_field_types'):
        return {f: _as_plain(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if dataclasses.is_dataclass(value):  # rosbags message; constants are ClassVars
        notes = type(value).__annotations__
        return {f.name: _as_plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not str(notes.get(f.name, '')).startswith('ClassVar')}
    if isinstance(value, np.generic):
        return value.item()
    return value


def _assert_same(a, b, path=''):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for key in a:
            _assert_same(a[key], b[key], f'{path}.{key}')
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f'{path}[{i}]')
    elif isinstance(a, float) or isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-6), f'{path}: {a} != {b}'  # float32 fields
    else:
        assert a == b, f'{path}: {a!r} != {b!r}'


@pytest.fixture(scope='module')
def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in MESSAGES:
        types.update(get_types_from_msg((PKG / 'msg' / f'{name}.msg').read_text(),
                                        f'ring_sensor_msgs/msg/{name}'))
    store.register(types)
    return store


@pytest.mark.parametrize('name', MESSAGES)
def test_cdr_decodes_with_rosbags_typestore(name, typestore):
    msg = _fill(getattr(rs_msg, name)(), seed=len(name))
    data = bytes(serialize_message(msg))
    decoded = typestore.deserialize_cdr(data, f'ring_sensor_msgs/msg/{name}')
    ours = _as_plain(msg)
    theirs = _as_plain(decoded)
    # rosbags keeps the Header's nested stamp as a dataclass too; compare whole trees.
    _assert_same(ours, theirs)
    # And back: rosbags' CDR bytes decode in rclpy to the same message. (Not byte-identical:
    # Fast CDR leaves alignment padding uninitialised, rosbags writes zeros.)
    rs_type = typestore.types[f'ring_sensor_msgs/msg/{name}']
    for const in [c for c in rs_type.__annotations__ if c.isupper() and not c.startswith('_')]:
        assert getattr(rs_type, const) == getattr(msg, const), const
    back = typestore.serialize_cdr(decoded, f'ring_sensor_msgs/msg/{name}')
    assert len(back) == len(data)
    _assert_same(ours, _as_plain(deserialize_message(bytes(back), getattr(rs_msg, name))))


@pytest.fixture
def two_nodes():
    rclpy.init()
    a = rclpy.create_node('iface_test_pub')
    b = rclpy.create_node('iface_test_sub')
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor()
    ex.add_node(a)
    ex.add_node(b)
    yield a, b, ex
    ex.shutdown()
    a.destroy_node()
    b.destroy_node()
    rclpy.shutdown()


def _spin(ex, pred, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not pred():
        ex.spin_once(timeout_sec=0.05)
    return pred()


@pytest.mark.ros
@pytest.mark.parametrize('name', MESSAGES)
def test_message_round_trip_over_dds(name, two_nodes):
    pub_node, sub_node, ex = two_nodes
    cls = getattr(rs_msg, name)
    received = []
    topic = f'iface_test/{name.lower()}'
    sub_node.create_subscription(cls, topic, received.append, 10)
    pub = pub_node.create_publisher(cls, topic, 10)
    assert _spin(ex, lambda: pub.get_subscription_count() > 0, 10.0), 'no discovery'
    sent = _fill(cls(), seed=3)
    deadline = time.monotonic() + 10.0
    while not received and time.monotonic() < deadline:
        pub.publish(sent)
        _spin(ex, lambda: bool(received), 0.3)
    assert received, f'{name} not received over DDS'
    _assert_same(_as_plain(sent), _as_plain(received[0]))


@pytest.mark.ros
@pytest.mark.parametrize('name', SERVICES)
def test_service_round_trip_over_dds(name, two_nodes):
    server_node, client_node, ex = two_nodes
    cls = getattr(rs_srv, name)
    seen = []

    def handle(request, response):
        seen.append(request)
        _fill(response, seed=7)
        return response

    server_node.create_service(cls, f'iface_test/{name.lower()}', handle)
    client = client_node.create_client(cls, f'iface_test/{name.lower()}')
    assert _spin(ex, client.service_is_ready, 10.0), 'service not discovered'
    request = _fill(cls.Request(), seed=11)
    future = client.call_async(request)
    assert _spin(ex, future.done, 10.0), 'no response'
    _assert_same(_as_plain(request), _as_plain(seen[0]))
    _assert_same(_as_plain(_fill(cls.Response(), seed=7)), _as_plain(future.result()))
