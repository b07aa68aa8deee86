"""Recorder node over real DDS: round trip, clean close on SIGINT/SIGTERM, no overwrite."""
import signal
import time

import numpy as np
import pytest
import yaml

from conftest import spin_until
from ring_sensor_analysis import bagio

rclpy = pytest.importorskip('rclpy')
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402


def _accel_publisher(node, topic='accel'):
    from ring_sensor_msgs.msg import AccelChunk
    pub = node.create_publisher(
        AccelChunk, topic, QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))

    def publish(seq, n=500, rate=10_000.0):
        msg = AccelChunk()
        msg.header.frame_id = 'accel_link'
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.sequence = seq
        msg.first_sample_index = seq * n
        msg.sample_rate = rate
        msg.x = (np.sin(np.arange(n) * 0.3) * 9.81).astype(np.float32).tolist()
        pub.publish(msg)
    return pub, publish


def _wait_subscribed(node, pub, timeout=20.0):
    assert spin_until(node, lambda: pub.get_subscription_count() > 0, timeout), \
        'recorder never subscribed'
    # the subscription count goes up on discovery; give the reliable reader a moment
    spin_until(node, lambda: False, 0.3)


def _recorded_sequences(bag, topic):
    return [m.sequence for t, _, _, m in bagio.read_messages(bag, topics=[topic])]


def test_round_trip_over_dds_all_sequences_in_order(ros_process, rclpy_node, tmp_path):
    bag = tmp_path / 'rt'
    rec = ros_process('ring_sensor_analysis', 'record', '-o', str(bag),
                      '--discovery-period', '0.2')
    pub, publish = _accel_publisher(rclpy_node, 'ring1/accel')
    _wait_subscribed(rclpy_node, pub)
    n = 200
    for seq in range(n):          # 20 Hz chunks sent as fast as DDS takes them
        publish(seq)
        if seq % 20 == 0:
            rclpy.spin_once(rclpy_node, timeout_sec=0.001)
    spin_until(rclpy_node, lambda: False, 1.0)
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    assert f'closed {bag}' in rec.output()
    assert _recorded_sequences(bag, '/ring1/accel') == list(range(n)), rec.output()
    topics = bagio.bag_topics(bag)
    assert topics['/ring1/accel'] == ('ring_sensor_msgs/msg/AccelChunk', n)
    first = next(m for _, _, _, m in bagio.read_messages(bag))
    assert first.header.frame_id == 'accel_link' and len(first.x) == 500
    np.testing.assert_allclose(first.x[:3], np.sin(np.arange(3) * 0.3) * 9.81, rtol=1e-6)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    qos = meta['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'][0]
    assert qos['reliability'] == 'reliable'   # (history depth is not discoverable over DDS)


def test_only_chosen_topics_are_recorded(ros_process, rclpy_node, tmp_path):
    bag = tmp_path / 'chosen'
    rec = ros_process('ring_sensor_analysis', 'record', '-o', str(bag), 'a/accel',
                      '--discovery-period', '0.2')
    pub_a, publish_a = _accel_publisher(rclpy_node, 'a/accel')
    pub_b, publish_b = _accel_publisher(rclpy_node, 'b/accel')
    _wait_subscribed(rclpy_node, pub_a)
    for seq in range(10):
        publish_a(seq)
        publish_b(seq)
    spin_until(rclpy_node, lambda: False, 0.8)
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    assert set(bagio.bag_topics(bag)) == {'/a/accel'}
    assert pub_b.get_subscription_count() == 0


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_while_publishing_leaves_complete_bag(ros_process, rclpy_node, tmp_path, sig):
    bag = tmp_path / 'sig'
    rec = ros_process('ring_sensor_analysis', 'record', '-o', str(bag),
                      '--discovery-period', '0.2')
    pub, publish = _accel_publisher(rclpy_node)
    _wait_subscribed(rclpy_node, pub)
    seq = 0
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:          # 20 Hz stream, signal arrives mid-stream
        publish(seq)
        seq += 1
        rclpy.spin_once(rclpy_node, timeout_sec=0.05)
    rc = rec.stop(sig, timeout=10.0)
    out = rec.output()
    assert rc == 0, out
    # complete bag: metadata written, MCAP summary readable, counts agree
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    seqs = _recorded_sequences(bag, '/accel')
    assert meta['message_count'] == len(seqs) > 10
    # what was recorded is a gap-free prefix of what was published (nothing lost inside)
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert seqs[0] == 0
    assert f'{len(seqs)} messages' in out


def test_refuses_to_overwrite_existing_bag(ros_process, tmp_path):
    store = bagio.make_typestore()
    bag = tmp_path / 'exists'
    with bagio.BagWriter(bag, typestore=store) as writer:
        writer.write('/accel', 1, bagio.new_message(store, 'ring_sensor_msgs/msg/AccelChunk',
                                                    sequence=42))
    before = (bag / 'exists.mcap').read_bytes()
    rec = ros_process('ring_sensor_analysis', 'record', '-o', str(bag))
    rc = rec.proc.wait(timeout=30)
    assert rc == 2
    assert 'exists already' in rec.output() and str(bag) in rec.output()
    assert (bag / 'exists.mcap').read_bytes() == before
    rec2 = ros_process('ring_sensor_analysis', 'record', '-o', str(bag), '--overwrite')
    spin = time.monotonic() + 20
    while time.monotonic() < spin and 'recording' not in rec2.output():
        time.sleep(0.1)
    assert rec2.stop(signal.SIGINT) == 0, rec2.output()
    assert bagio.bag_topics(bag) == {}
