"""ring_node as real processes: two rings side by side in namespaces, the grip preset,
the handgrip wrench, duration mode. Expected values from the model (RingParams)."""

import math
import signal

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.srv import DescribeParameters

from ring_sensor_msgs.msg import AccelChunk, GroundTruth, MotorState
from ring_sensor_msgs.srv import LoadSchedule
from ring_sensor_sim.model import RingParams

from nodes_helpers import (BEST_EFFORT, RELIABLE, Recorder, call, check_clean_stop,
                           set_parameters, spin_for, stamp_s, wait_for)


def _grip_nfl(t):
    """The ring_grip preset as documented: 0 -> 1 over 4 s, hold 2 s, 1 -> 0 over 4 s."""
    return np.interp(t, [0.0, 4.0, 6.0, 10.0], [0.0, 1.0, 1.0, 0.0])


def test_two_rings_grip_preset_no_cross_talk(ros_process, rclpy_node):
    rings = {'left': 0.75, 'right': 1.0}
    rec = {}
    for ns in rings:
        # subscribe before the nodes exist; accel last (the nodes wait for it)
        rec[ns] = {
            'wrench': Recorder(rclpy_node, WrenchStamped, f'/{ns}/handgrip/wrench', RELIABLE),
            'truth': Recorder(rclpy_node, GroundTruth, f'/{ns}/ground_truth', RELIABLE),
            'motor': Recorder(rclpy_node, MotorState, f'/{ns}/motor_state', BEST_EFFORT),
            'accel': Recorder(rclpy_node, AccelChunk, f'/{ns}/accel', RELIABLE),
        }
    procs = {ns: ros_process('ring_sensor_sim', 'ring_node', ros_args=[
        '-r', f'__ns:=/{ns}', '-p', f'voltage:={v}', '-p', 'preset:=ring_grip',
        '-p', 'clock_mode:=fast', '-p', 'duration:=10.0', '-p', 'max_real_time_factor:=5.0',
        '-p', 'wait_for_subscribers:=1']) for ns, v in rings.items()}
    wait_for(rclpy_node, lambda: not any(p.alive() for p in procs.values()), 60.0,
             'both ring_nodes to exit after duration')
    spin_for(rclpy_node, 0.3)
    ring = RingParams()
    for ns, volts in rings.items():
        assert procs[ns].proc.returncode == 0, procs[ns].output()
        r = rec[ns]
        chunks = r['accel'].msgs
        assert len(chunks) == 200      # 10 s at 20 chunks/s, from sample 0
        assert [c.sequence for c in chunks] == list(range(200))
        assert all(c.vibration_axis == AccelChunk.AXIS_X and len(c.x) == 500 for c in chunks)
        assert chunks[0].header.frame_id == f'{ns}/ring_accel'
        # motor_state of this ring only: its own supply voltage
        assert len(r['motor']) > 100
        assert all(m.voltage == volts for m in r['motor'].msgs)
        assert all(m.header.frame_id == f'{ns}/ring_motor' for m in r['motor'].msgs)
        # the handgrip follows the grip: F = full-scale force x NFL
        w = r['wrench'].msgs
        assert len(w) == 1000            # 100 Hz for 10 s: none lost
        t = np.array([stamp_s(m.header.stamp) for m in w])
        f = np.array([m.wrench.force.z for m in w])
        assert np.allclose(f, ring.full_scale_force * _grip_nfl(t), atol=1e-9)
        assert f.max() == pytest.approx(ring.full_scale_force)
        assert all(m.header.frame_id == f'{ns}/handgrip' for m in w)
        assert all(m.wrench.force.x == 0.0 and m.wrench.torque.z == 0.0 for m in w)
        assert len(r['truth']) == 1000
        # ground truth: Figure 5 mapping of the model
        for g in r['truth'].msgs[::37]:
            nfl = g.normalized_force_level
            assert nfl == pytest.approx(_grip_nfl(stamp_s(g.header.stamp)), abs=1e-9)
            assert g.stiffness == pytest.approx(ring.stiffness(nfl), rel=1e-9)
            assert g.skin_stiffness == pytest.approx(ring.skin_stiffness(nfl), rel=1e-9)
            assert g.muscle_stiffness == pytest.approx(ring.muscle_stiffness(nfl), rel=1e-9)
            assert g.damping == pytest.approx(ring.skin_damping(nfl), rel=1e-9)
            assert g.system_mass == pytest.approx(ring.system_mass, rel=1e-12)
            assert g.grip_force == pytest.approx(ring.grip_force(nfl), rel=1e-9, abs=1e-12)


def test_ring_schedule_validation(ros_process, rclpy_node):
    """Stiffness outside the finger's range and stiffness + NFL together are rejected."""
    proc = ros_process('ring_sensor_sim', 'ring_node', ros_args=['-p', 'clock_mode:=fast',
                                                                 '-p', 'max_real_time_factor:=2.0'])
    truth = Recorder(rclpy_node, GroundTruth, '/ground_truth', RELIABLE)
    wait_for(rclpy_node, lambda: len(truth) > 0, 30.0, 'ground_truth')
    ring = RingParams()
    k_max = ring.stiffness(1.0)
    r = call(rclpy_node, LoadSchedule, '/ring_node/load_schedule', LoadSchedule.Request(
        times=[0.0, 1.0], stiffness=[100.0, 2.0 * k_max]))
    assert not r.success and 'stiffness' in r.message
    r = call(rclpy_node, LoadSchedule, '/ring_node/load_schedule', LoadSchedule.Request(
        times=[0.0], stiffness=[100.0], normalized_force_level=[0.5]))
    assert not r.success and 'not both' in r.message
    k = ring.stiffness(0.25)
    r = call(rclpy_node, LoadSchedule, '/ring_node/load_schedule', LoadSchedule.Request(
        times=[0.0], stiffness=[k], hold_last=1.0, start=True))
    assert r.success, r.message
    wait_for(rclpy_node, lambda: truth.msgs[-1].stiffness == pytest.approx(k), 10.0,
             'the stiffness schedule')
    g = truth.msgs[-1]
    assert g.normalized_force_level == pytest.approx(0.25)
    assert g.grip_force == pytest.approx(0.25 * ring.full_scale_force)
    assert not math.isnan(g.skin_stiffness)
    # full_scale_force (shared with the estimator): declared with unit and range, live
    d = call(rclpy_node, DescribeParameters, '/ring_node/describe_parameters',
             DescribeParameters.Request(names=['full_scale_force'])).descriptors[0]
    assert '[N]' in d.description and not d.read_only
    assert d.floating_point_range[0].from_value > 0
    res = set_parameters(rclpy_node, '/ring_node', {'full_scale_force': -1.0})
    assert not res[0].successful and 'full_scale_force' in res[0].reason
    wrench = Recorder(rclpy_node, WrenchStamped, '/handgrip/wrench', RELIABLE)
    res = set_parameters(rclpy_node, '/ring_node', {'full_scale_force': 20.0})
    assert res[0].successful, res[0].reason
    wait_for(rclpy_node, lambda: truth.msgs[-1].grip_force == pytest.approx(0.25 * 20.0), 10.0,
             'grip force at the new full scale')
    wait_for(rclpy_node, lambda: len(wrench) and wrench.msgs[-1].wrench.force.z ==
             pytest.approx(0.25 * 20.0), 10.0, 'handgrip/wrench at the new full scale')
    assert truth.msgs[-1].stiffness == pytest.approx(k)
    assert proc.alive(), proc.output()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_ring_node_stops_cleanly_on_signal(ros_process, rclpy_node, sig):
    """Fast mode publishes almost all the time: a signal lands inside a publishing timer
    callback; the node must still exit 0 without a traceback."""
    check_clean_stop(ros_process, rclpy_node, 'ring_node', sig, 'fast')


_SLOW_READER = r'''
import sys, rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ring_sensor_msgs.msg import AccelChunk, GroundTruth
rclpy.init()
node = rclpy.create_node('slow_reader')
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                 reliability=ReliabilityPolicy.RELIABLE)
n = {'accel': 0, 'truth': 0}
node.create_subscription(AccelChunk, '/lag/accel', lambda m: n.__setitem__('accel', n['accel'] + 1), qos)
node.create_subscription(GroundTruth, '/lag/ground_truth',
                         lambda m: n.__setitem__('truth', n['truth'] + 1), qos)
want_accel, want_truth = int(sys.argv[1]), int(sys.argv[2])
print('ready', flush=True)
idle = 0                       # consecutive empty 50 ms spins (a SIGSTOP does not count)
while idle < 100 and (n['accel'] < want_accel or n['truth'] < want_truth):
    before = n['accel'] + n['truth']
    rclpy.spin_once(node, timeout_sec=0.05)
    idle = idle + 1 if n['accel'] + n['truth'] == before else 0
print('got', n['accel'], n['truth'], flush=True)
'''


def test_fast_mode_loses_nothing_to_a_lagging_reliable_reader(ros_process, rclpy_node,
                                                              tmp_path):
    """A reliable reader that stops taking data for 30 s of simulated time (a process frozen
    with SIGSTOP: the extreme of a starved subscriber on a busy machine) still gets every
    accel chunk and every ground_truth message once it resumes: the fast-mode history holds
    100 s of simulated data on every topic. It used to be 2000 messages on every topic:
    20 s of 100 Hz ground_truth, so a lagging reader lost ground_truth (not accel)."""
    import os
    import subprocess
    import sys
    from rosgraph_msgs.msg import Clock
    # s simulated; the reader is frozen for the first `lag` s (more than the 20 s the old
    # 2000-message history held) and then has 50 s simulated (5 s wall) to catch up before
    # the node finishes and its writers go away
    T, lag = 80.0, 30.0
    script = tmp_path / 'slow_reader.py'
    script.write_text(_SLOW_READER)
    reader = subprocess.Popen([sys.executable, str(script), str(int(T * 20)), str(int(T * 100))],
                              stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert reader.stdout.readline().strip() == 'ready'
        clock = Recorder(rclpy_node, Clock, '/clock', RELIABLE)
        # A private namespace: wait_for_subscribers must count this reader, not an /accel
        # reader of an earlier test whose discovery entry has not expired yet.
        proc = ros_process('ring_sensor_sim', 'ring_node', ros_args=[
            '-r', '__ns:=/lag',
            '-p', 'clock_mode:=fast', '-p', f'duration:={T}', '-p', 'wait_for_subscribers:=1',
            '-p', 'max_real_time_factor:=10.0'])
        wait_for(rclpy_node, lambda: len(clock) > 0, 30.0, 'streaming (reader matched)')
        os.kill(reader.pid, signal.SIGSTOP)       # matched, then stops acknowledging
        wait_for(rclpy_node, lambda: len(clock) and stamp_s(clock.msgs[-1].clock) >= lag,
                 60.0, f'{lag} s of simulated time')
        assert proc.alive(), proc.output()
        os.kill(reader.pid, signal.SIGCONT)
        out, _ = reader.communicate(timeout=90)
        assert out.split() == ['got', str(int(T * 20)), str(int(T * 100))], out
        wait_for(rclpy_node, lambda: not proc.alive(), 30.0, 'ring_node to finish')
        assert proc.proc.returncode == 0, proc.output()
    finally:
        if reader.poll() is None:
            os.killpg(reader.pid, signal.SIGCONT)
            os.killpg(reader.pid, signal.SIGKILL)
            reader.wait()
