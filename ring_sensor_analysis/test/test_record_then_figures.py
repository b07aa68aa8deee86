"""End to end over DDS: a ring grip from the rig is published as the nodes would publish
it, the recorder (a real process) records it, and the figures command analyses the bag.

Checked against the model: the motor speed the accelerometer shows with the finger
relaxed and at full grip is a stable stationary speed of those configurations (1.5 %,
the energy-balance vs ODE agreement plus fit precision), and the force transducer
reaches the 8 N full scale.
"""
import json
import signal
import time

import numpy as np
import pytest

from conftest import spin_until
from ring_sensor_analysis import bagio, figures

rclpy = pytest.importorskip('rclpy')
rig_mod = pytest.importorskip('ring_sensor_sim.rig')
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ring_sensor_sim.model import presets, stationary_speeds  # noqa: E402


def _time(t):
    from builtin_interfaces.msg import Time
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def test_recorded_ring_grip_gives_model_speeds(ros_process, rclpy_node, tmp_path):
    from geometry_msgs.msg import WrenchStamped
    from ring_sensor_msgs.msg import AccelChunk, GroundTruth, MotorState
    bag = tmp_path / 'bags' / 'ring1'
    rec = ros_process('ring_sensor_analysis', 'record', '-o', str(bag), '--discovery-period', '0.2')
    node = rclpy_node
    rel = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {'accel': node.create_publisher(AccelChunk, 'accel', rel),
            'motor': node.create_publisher(MotorState, 'motor_state', rel),
            'truth': node.create_publisher(GroundTruth, 'ground_truth', rel),
            'wrench': node.create_publisher(WrenchStamped, 'handgrip/wrench', rel)}
    assert spin_until(node, lambda: all(p.get_subscription_count() for p in pubs.values()), 30), \
        rec.output()
    spin_until(node, lambda: False, 0.3)
    rig = rig_mod.RingRig.from_experiment(1, params={'sensor.axes': 'x',
                                                     'sensor.vibration_axis': 'x'})
    counts = dict.fromkeys(pubs, 0)

    def publish(ch):
        m = AccelChunk()
        m.header.stamp = _time(ch.t0)
        m.header.frame_id = 'accel_link'
        m.sequence, m.first_sample_index = ch.sequence, ch.first_sample_index
        m.sample_rate, m.vibration_axis = ch.sample_rate, ch.accel.vibration_axis
        m.x = ch.accel.x.tolist()
        m.range, m.saturated_count = float(ch.accel.range), int(ch.accel.saturated_count)
        pubs['accel'].publish(m)
        counts['accel'] += 1
        for i in range(len(ch.motor)):
            ms = MotorState()
            ms.header.stamp = _time(ch.motor.t[i])
            ms.header.frame_id = 'motor_link'
            ms.sequence = int(ch.motor.sequence[i])
            ms.angular_velocity = float(ch.motor.angular_velocity[i])
            ms.voltage = float(ch.motor.voltage[i])
            pubs['motor'].publish(ms)
            g = GroundTruth()
            g.header = ms.header
            g.header.frame_id = 'finger'
            g.sequence = ms.sequence
            g.stiffness = float(ch.truth.stiffness[i])
            g.normalized_force_level = float(ch.truth.normalized_force_level[i])
            g.grip_force = float(ch.truth.grip_force[i])
            pubs['truth'].publish(g)
            w = WrenchStamped()
            w.header.stamp = ms.header.stamp
            w.header.frame_id = 'handgrip'
            w.wrench.force.z = float(ch.truth.grip_force[i])
            pubs['wrench'].publish(w)
            counts['motor'] += 1
        rclpy.spin_once(node, timeout_sec=0.0)

    t_start = time.monotonic()
    rig.set_parameters(normalized_force_level=0.0)
    chunks = list(rig.run(2.0))
    rig.load_preset('ring_grip')
    chunks += list(rig.run(10.0))
    for k, ch in enumerate(chunks):       # 5x faster than real time
        publish(ch)
        delay = t_start + (k + 1) * ch.duration / 5.0 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    spin_until(node, lambda: False, 1.5)
    assert rec.stop(signal.SIGINT) == 0, rec.output()
    topics = bagio.bag_topics(bag)
    assert topics['/accel'][1] == counts['accel'] == 240
    assert topics['/handgrip/wrench'][1] == counts['motor']
    out = tmp_path / 'fig'
    assert figures.main(['--bags', str(bag.parent), '--out', str(out), '--quiet',
                         '--only', 'fig39,fig40,fig41']) == 0
    res = json.loads((out / 'results.json').read_text())
    assert res['skipped'] == []
    r = res['ring']['ring1']
    exp = presets.ring_experiment(1)
    for nfl, w in ((0.0, r['speed_relaxed']), (1.0, r['speed_at_full_grip'])):
        ss = stationary_speeds(exp.configuration(nfl))
        stable = ss.speeds[ss.stable]
        assert np.min(abs(stable - w) / stable) <= 0.015, (nfl, w, stable)
    assert r['max_force'] == pytest.approx(8.0, rel=1e-6)
    assert not res['bags']['ring1']['simulated']      # recorded live: no runner metadata
    for fid in ('fig39_ring1_force_accel', 'fig40_ring1_nfl_vs_frequency', 'fig41_ring1_sim_vs_exp'):
        assert (out / f'{fid}.png').is_file()
