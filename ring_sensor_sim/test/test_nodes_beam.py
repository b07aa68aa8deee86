"""beam_node as a real process over DDS, driven by an rclpy client.

Expected values come from the model library (stationary_speeds, BeamExperiment), never from
the node's own output; tolerances from the physics (2 % speed within 1 s: the motor settles
in about 0.2 s, thesis Figure 11) or exact where the schedule defines the value.
"""

import math
import signal

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from ring_sensor_msgs.msg import AccelChunk, GroundTruth, MotorState, ScheduleProgress
from ring_sensor_msgs.srv import LoadPreset, LoadSchedule
from ring_sensor_sim.model import STIFFNESS_LEVELS, presets, stationary_speeds

from nodes_helpers import (BEST_EFFORT, RELIABLE, Recorder, call, check_clean_stop,
                           get_parameters, set_parameters, spin_for, stamp_s, wait_for)

NODE = '/beam_node'


def _check_contiguous(chunks, fs):
    """No chunk lost or duplicated; stamps consistent with the sample rate."""
    seq = np.array([c.sequence for c in chunks])
    first = np.array([c.first_sample_index for c in chunks])
    n = np.array([len(c.z) for c in chunks])
    assert np.all(np.diff(seq) == 1), f'sequence jumps at {np.nonzero(np.diff(seq) != 1)[0]}'
    assert np.all(first[1:] == first[:-1] + n[:-1]), 'first_sample_index not contiguous'
    ns = np.array([c.header.stamp.sec * 10**9 + c.header.stamp.nanosec for c in chunks])
    # stamp of chunk k = stamp of chunk 0 + (first_k - first_0) / fs (ns rounding only)
    expect = np.round((first - first[0]) * (1e9 / fs)).astype(np.int64)
    assert np.all(np.abs((ns - ns[0]) - expect) <= 1), 'stamps off the sample grid'
    assert all(c.sample_rate == fs for c in chunks)


def test_voltage_change_reaches_stationary_speed(ros_process, rclpy_node):
    """A voltage step through SetParameters moves the published speed to the model's
    stationary speed (single stable root at 250 N/m) within 2 % within 1 s."""
    proc = ros_process('ring_sensor_sim', 'beam_node',
                       ros_args=['-p', 'sensor.strobe_enabled:=false'])
    motor = Recorder(rclpy_node, MotorState, '/motor_state', BEST_EFFORT)
    wait_for(rclpy_node, lambda: len(motor) > 0, 30.0, 'motor_state')
    spin_for(rclpy_node, 1.5)   # spin-up from rest settles (~0.2 s)
    e = presets.beam_experiment(1)   # node defaults: 0.75 V, setting #2, K = 250 N/m
    before = stationary_speeds(e.configuration(STIFFNESS_LEVELS[0]))
    after = stationary_speeds(e.configuration(STIFFNESS_LEVELS[0]).replace(voltage=1.5))
    assert before.n_stable == 1 and after.n_stable == 1
    w0 = motor.msgs[-1].angular_velocity
    assert w0 == pytest.approx(before.stable_speeds[0], rel=0.02)

    t_req = rclpy_node.get_clock().now().nanoseconds * 1e-9
    res = set_parameters(rclpy_node, NODE, {'voltage': 1.5})
    assert res[0].successful, res[0].reason
    spin_for(rclpy_node, 1.5)
    late = [m for m in motor.msgs if stamp_s(m.header.stamp) >= t_req + 1.0]
    assert len(late) >= 20, 'motor_state stopped after the change'
    speeds = np.array([m.angular_velocity for m in late])
    target = after.stable_speeds[0]
    assert np.all(np.abs(speeds / target - 1) < 0.02), (speeds.min(), speeds.max(), target)
    assert all(m.voltage == 1.5 for m in late)
    assert proc.alive(), proc.output()


def test_beam_preset_levels_and_ground_truth(ros_process, rclpy_node):
    """load_preset beam_levels: the 13 levels in order, each for exactly 10 s of
    schedule time, and ground truth (K, M of Table 6, C of Figure 19) exactly as the model's
    BeamExperiment gives them. Fast mode with a low state rate keeps it short."""
    proc = ros_process('ring_sensor_sim', 'beam_node', ros_args=[
        '-p', 'clock_mode:=fast', '-p', 'sample_rate:=2000.0', '-p', 'state_rate:=20.0',
        '-p', 'stiffness:=5000.0', '-p', 'max_real_time_factor:=40.0'])
    truth = Recorder(rclpy_node, GroundTruth, '/ground_truth', RELIABLE)
    progress = Recorder(rclpy_node, ScheduleProgress, '/schedule_progress', RELIABLE)
    wait_for(rclpy_node, lambda: len(truth) > 0, 30.0, 'ground_truth')
    resp = call(rclpy_node, LoadPreset, f'{NODE}/load_preset', LoadPreset.Request(name=''))
    assert resp.success and 'beam_levels' in resp.message
    resp = call(rclpy_node, LoadPreset, f'{NODE}/load_preset',
                LoadPreset.Request(name='beam_levels', start=True))
    assert resp.success, resp.message
    assert resp.duration == pytest.approx(130.0)
    bad = call(rclpy_node, LoadPreset, f'{NODE}/load_preset', LoadPreset.Request(name='nope'))
    assert not bad.success and 'beam_levels' in bad.message

    def done():
        return any(p.name == 'beam_levels' and not p.running and p.elapsed >= 130.0
                   for p in progress.msgs)
    wait_for(rclpy_node, done, 60.0, 'end of the beam_levels schedule')
    # ground_truth (20 Hz) may trail the 10 Hz progress on a busy machine: wait until it
    # has reached the end of the schedule too
    t_end = min(stamp_s(p.header.stamp) for p in progress.msgs
                if p.name == 'beam_levels' and not p.running and p.elapsed >= 130.0)
    wait_for(rclpy_node, lambda: stamp_s(truth.msgs[-1].header.stamp) >= t_end - 0.05, 30.0,
             'ground_truth up to the end of the schedule')
    spin_for(rclpy_node, 0.3)
    seq = np.array([m.sequence for m in truth.msgs])
    assert np.all(np.diff(seq) == 1), (np.nonzero(np.diff(seq) != 1), seq[np.nonzero(np.diff(seq) != 1)[0]], len(seq))
    t = np.array([stamp_s(m.header.stamp) for m in truth.msgs])
    K = np.array([m.stiffness for m in truth.msgs])
    start = np.nonzero(K != 5000.0)[0][0]
    assert np.all(K[:start] == 5000.0)
    t0 = t[start]
    levels, change_times = [K[start]], [t0]
    for i in range(start + 1, len(K)):
        if K[i] != K[i - 1]:
            levels.append(K[i])
            change_times.append(t[i])
    assert levels == list(STIFFNESS_LEVELS)
    # the schedule starts on a state sample (chunk boundary), so every change lands on one
    assert np.allclose(np.diff(change_times), 10.0, atol=1e-6)
    after_end = t >= t0 + 130.0
    assert after_end.any() and np.all(K[after_end] == STIFFNESS_LEVELS[-1])
    e = presets.beam_experiment(1)
    for m in truth.msgs[start::7]:
        cfg = e.configuration(m.stiffness)
        assert m.system_mass == pytest.approx(cfg.system_mass, rel=1e-12)
        assert m.damping == pytest.approx(cfg.damping, rel=1e-12)
        assert m.damping_ratio == pytest.approx(cfg.damping_ratio(), rel=1e-12)
        assert math.isnan(m.normalized_force_level) and math.isnan(m.grip_force)
    seg = [p.segment_index for p in progress.msgs if p.name == 'beam_levels' and p.running]
    assert seg == sorted(seg) and seg[0] == 0 and seg[-1] == 12
    assert proc.alive(), proc.output()


def test_invalid_parameters_rejected_streaming_continues(ros_process, rclpy_node):
    """Bad sets are rejected with a reason naming the field, valid ones apply within one
    chunk, and across all of it no accel chunk is lost or duplicated."""
    proc = ros_process('ring_sensor_sim', 'beam_node', ros_args=['-p', 'span_length:=0.1194'])
    accel = Recorder(rclpy_node, AccelChunk, '/accel', RELIABLE)
    truth = Recorder(rclpy_node, GroundTruth, '/ground_truth', RELIABLE)
    wait_for(rclpy_node, lambda: len(accel) > 2, 30.0, 'accel chunks')
    # span 119.4 mm is the thesis's 1500 N/m level (Eq. 16)
    assert truth.msgs[-1].stiffness == pytest.approx(1500.0, rel=0.01)

    cases = [
        ({'voltage': float('nan')}, 'voltage'),
        ({'voltage': 30.0}, 'voltage'),                   # outside FloatingPointRange
        ({'voltage': 'high'}, 'voltage'),                 # wrong type
        ({'stiffness': 3000.0}, 'span_length'),           # inconsistent with span_length > 0
        ({'sensor.range_g': 3.0}, 'range_g'),             # not an MMA7361L range
        ({'eccentricity': 0.0}, 'eccentricity'),          # m > 0 needs l > 0 (model)
        ({'sample_rate': 20000.0}, 'sample_rate'),        # read-only
        ({'damping_mode': 'magic'}, 'damping_mode'),
    ]
    for values, word in cases:
        res = set_parameters(rclpy_node, NODE, values)
        assert not res[0].successful, values
        assert word in res[0].reason, (values, res[0].reason)
    res = set_parameters(rclpy_node, NODE, {'stiffness': 3000.0, 'span_length': 0.05},
                         atomic=True)
    assert not res[0].successful and 'stiffness' in res[0].reason
    assert get_parameters(rclpy_node, NODE, ['voltage', 'stiffness', 'span_length']) == \
        [0.75, 250.0, 0.1194]

    n_before = len(truth)
    t_req = rclpy_node.get_clock().now().nanoseconds * 1e-9
    res = set_parameters(rclpy_node, NODE, {'span_length': 0.0, 'stiffness': 3000.0},
                         atomic=True)
    t_resp = rclpy_node.get_clock().now().nanoseconds * 1e-9
    assert res[0].successful, res[0].reason
    wait_for(rclpy_node, lambda: any(m.stiffness == 3000.0 for m in truth.msgs[n_before:]),
             5.0, 'stiffness 3000 in ground truth')
    first_new = next(m for m in truth.msgs[n_before:] if m.stiffness == 3000.0)
    # real time: a chunk goes out at the first timer tick (every 25 ms) after its last
    # sample is due, and the change applies from the next chunk, so the first changed
    # sample is stamped at most one chunk + one tick (75 ms) before the change, and not
    # after the reply
    ts = stamp_s(first_new.header.stamp)
    assert t_req - 0.05 - 0.025 - 0.005 <= ts <= t_resp + 0.005, (t_req, ts, t_resp)
    res = set_parameters(rclpy_node, NODE, {'voltage': 1})       # an integer for a double
    assert res[0].successful, res[0].reason
    # descriptors: units in the description, ranges, read-only structure
    from rcl_interfaces.srv import DescribeParameters
    d = call(rclpy_node, DescribeParameters, f'{NODE}/describe_parameters',
             DescribeParameters.Request(names=['voltage', 'sample_rate', 'sensor.daq_bits']))
    volt, fs, bits = d.descriptors
    assert '[V]' in volt.description and not volt.read_only
    assert (volt.floating_point_range[0].from_value, volt.floating_point_range[0].to_value) == \
        (0.0, 24.0)
    assert fs.read_only and '[Hz]' in fs.description
    assert (bits.integer_range[0].from_value, bits.integer_range[0].to_value) == (0, 24)
    spin_for(rclpy_node, 0.5)
    assert proc.alive(), proc.output()
    _check_contiguous(accel.msgs, 10_000.0)
    assert len(accel) > 10


def test_fast_mode_clock_matches_stamps(ros_process, rclpy_node):
    """Fast mode: /clock carries the simulated time; every accel stamp (first sample) and
    its end (stamp + n / fs) are on the /clock timeline; the node exits after duration."""
    proc = ros_process('ring_sensor_sim', 'beam_node', ros_args=[
        '-p', 'clock_mode:=fast', '-p', 'duration:=4.0', '-p', 'max_real_time_factor:=4.0',
        '-p', 'wait_for_subscribers:=1'])
    clock = Recorder(rclpy_node, Clock, '/clock', RELIABLE)
    accel = Recorder(rclpy_node, AccelChunk, '/accel', RELIABLE)
    wait_for(rclpy_node, lambda: not proc.alive(), 30.0, 'beam_node to exit after duration')
    assert proc.proc.returncode == 0, proc.output()
    spin_for(rclpy_node, 0.2)
    assert len(accel) == 80, len(accel)          # 4 s at 20 chunks/s, all delivered
    _check_contiguous(accel.msgs, 10_000.0)
    ck = np.array([stamp_s(c.clock) for c in clock.msgs])
    assert np.all(np.diff(ck) > 0)
    assert ck[-1] == pytest.approx(4.0, abs=1e-9)
    ends = np.array([stamp_s(c.header.stamp) + len(c.z) / c.sample_rate for c in accel.msgs])
    starts = np.array([stamp_s(c.header.stamp) for c in accel.msgs])
    assert starts[0] == pytest.approx(0.0, abs=1e-9)     # simulated time, not wall time
    assert np.allclose(np.sort(ck)[-len(ends):], ends, atol=2e-9)


def test_services_start_stop_reset(ros_process, rclpy_node):
    """Custom schedule via load_schedule, stop holds it, reset puts the motor at rest."""
    proc = ros_process('ring_sensor_sim', 'beam_node', ros_args=[
        '-p', 'clock_mode:=fast', '-p', 'max_real_time_factor:=4.0',
        '-p', 'sensor.strobe_enabled:=false'])
    truth = Recorder(rclpy_node, GroundTruth, '/ground_truth', RELIABLE)
    motor = Recorder(rclpy_node, MotorState, '/motor_state', BEST_EFFORT)
    wait_for(rclpy_node, lambda: len(truth) > 0, 30.0, 'ground_truth')
    bad = call(rclpy_node, LoadSchedule, f'{NODE}/load_schedule', LoadSchedule.Request(
        times=[0.0, 1.0, 0.5], stiffness=[500.0, 600.0, 700.0]))
    assert not bad.success and 'times' in bad.message
    ok = call(rclpy_node, LoadSchedule, f'{NODE}/load_schedule', LoadSchedule.Request(
        times=[0.0, 4.0], stiffness=[1000.0, 2000.0], interpolation=1, hold_last=1.0,
        start=True))
    assert ok.success and ok.duration == pytest.approx(5.0), ok.message
    # a 4 s ramp (1 s of wall time at 4x): the stop lands inside it even on a busy machine
    wait_for(rclpy_node, lambda: truth.msgs[-1].stiffness > 1200.0, 10.0, 'the ramp')
    assert call(rclpy_node, Trigger, f'{NODE}/stop', Trigger.Request()).success
    spin_for(rclpy_node, 0.5)
    held = truth.msgs[-1].stiffness
    spin_for(rclpy_node, 0.5)
    assert truth.msgs[-1].stiffness == held and 1000.0 < held < 2000.0
    w_before = motor.msgs[-1].angular_velocity
    assert w_before > 100.0
    n = len(motor)
    assert call(rclpy_node, Trigger, f'{NODE}/reset', Trigger.Request()).success
    wait_for(rclpy_node, lambda: any(m.angular_velocity < 0.5 * w_before
                                     for m in motor.msgs[n:]), 5.0, 'motor back at rest')
    assert call(rclpy_node, Trigger, f'{NODE}/start', Trigger.Request()).success
    wait_for(rclpy_node, lambda: truth.msgs[-1].stiffness == 2000.0, 10.0, 'ramp end')
    assert proc.alive(), proc.output()


def test_diagnostics_rate_rtf_and_saturation(ros_process, rclpy_node):
    """/diagnostics at 1 Hz reports the rate, a real-time factor near 1 and the
    saturation the model predicts: at 250 N/m and 1.0 V the stationary vibration exceeds
    the 1.5 g range, so the accelerometer clips at +-1.5 g."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from ring_sensor_sim.sensor import STANDARD_GRAVITY
    e = presets.beam_experiment(1)
    ss = stationary_speeds(e.configuration(250.0).replace(voltage=1.0))
    assert ss.n_stable == 1
    amp = ss.acceleration_amplitude[ss.stable][0]
    assert amp > 1.2 * 1.5 * STANDARD_GRAVITY
    proc = ros_process('ring_sensor_sim', 'beam_node', ros_args=[
        '-p', 'voltage:=1.0', '-p', 'sensor.range_g:=1.5'])
    diag = Recorder(rclpy_node, DiagnosticArray, '/diagnostics', RELIABLE)
    accel = Recorder(rclpy_node, AccelChunk, '/accel', RELIABLE)
    wait_for(rclpy_node, lambda: len(diag) >= 4, 20.0, '4 diagnostics messages')
    last = diag.msgs[-1].status[0]
    values = {kv.key: kv.value for kv in last.values}
    assert 'beam_node' in last.name
    assert float(values['real_time_factor']) == pytest.approx(1.0, abs=0.05)
    assert float(values['measured_sample_rate [Hz]']) == pytest.approx(10_000.0, rel=0.05)
    assert float(values['chunk_rate [1/s]']) == pytest.approx(20.0, rel=0.05)
    assert int(values['saturated_count (last period)']) > 0
    assert last.level == DiagnosticStatus.WARN and 'saturated' in last.message
    late = accel.msgs[-5:]
    assert all(c.saturated_count > 0 for c in late)
    peak = max(max(abs(v) for v in c.z) for c in late)
    assert peak == pytest.approx(1.5 * STANDARD_GRAVITY, rel=0.01)
    assert late[-1].range == pytest.approx(1.5 * STANDARD_GRAVITY, rel=1e-6)
    # real time without drift: a chunk arrives shortly after its last sample's time
    # (<= one 25 ms tick + delivery), early in the run as late in it
    lag = np.array([rx - (stamp_s(c.header.stamp) + len(c.z) / c.sample_rate)
                    for c, rx in zip(accel.msgs, accel.rx)])
    assert np.all(lag > -0.005), lag.min()
    assert np.median(lag[:20]) < 0.06 and np.median(lag[-20:]) < 0.06, (lag[:20], lag[-20:])
    _check_contiguous(accel.msgs, 10_000.0)
    assert proc.alive(), proc.output()


@pytest.mark.parametrize('sig,clock_mode', [(signal.SIGINT, 'fast'),
                                            (signal.SIGINT, 'real_time')])
def test_beam_node_stops_cleanly_on_sigint(ros_process, rclpy_node, sig, clock_mode):
    check_clean_stop(ros_process, rclpy_node, 'beam_node', sig, clock_mode)
