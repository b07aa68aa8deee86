"""Closed loop over DDS: ring_node (simulator + sensor model) -> estimator_node.

Real processes (conftest ros_process: own process group, SIGINT then SIGKILL), real
SetParameters/GetParameters services, real /parameter_events. Tolerances: 3 reported
standard deviations (measurement noise + the table's stated model tolerance)."""

import math

import numpy as np
import pytest
import rclpy  # noqa: F401
from geometry_msgs.msg import WrenchStamped
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import qos_profile_sensor_data

from ring_sensor_msgs.msg import AccelChunk, GroundTruth, StiffnessEstimate
from ring_sensor_sim.model import RingParams

from node_helpers import (RING2, RELIABLE, Recorder, get_parameters, ros_args, set_parameters,
                          spin_for, stamp_s, wait_for)

EST = '/estimator_node'
RING = '/ring_node'
BEAM_FRAME = 'beam_accel'   # beam_node's default accel_frame_id


def start_pair(ros_process, ring_params, est_params=None):
    ring = ros_process('ring_sensor_sim', 'ring_node', ros_args=ros_args(ring_params))
    est = ros_process('ring_sensor_estimator', 'estimator_node',
                      ros_args=ros_args({'source_node': RING, **(est_params or {})}))
    return ring, est


def truth_at(truth, t):
    ts = np.array([stamp_s(m.header.stamp) for m in truth])
    i = int(np.clip(np.searchsorted(ts, t), 0, len(ts) - 1))
    return truth[i]


def test_constant_levels_follow_source_and_match_truth(ros_process, rclpy_node):
    """The estimator starts with ring #1 defaults, reads ring #2's configuration from the
    source node, and recovers constant stiffness levels set through SetParameters."""
    ring, est = start_pair(ros_process, {**RING2, 'normalized_force_level': 0.3})
    ests = Recorder(rclpy_node, StiffnessEstimate, 'estimate')
    grip = Recorder(rclpy_node, WrenchStamped, 'grip_force')
    truth = Recorder(rclpy_node, GroundTruth, 'ground_truth')
    wait_for(rclpy_node, lambda: len([e for e in ests.msgs if e.valid]) >= 10, 40.0,
             'valid estimates')
    assert get_parameters(rclpy_node, EST, ['off_balance_mass', 'eccentricity']) == [
        RING2['off_balance_mass'], RING2['eccentricity']]
    for nfl in (0.3, 0.75):
        if nfl != 0.3:
            assert set_parameters(rclpy_node, RING, {'normalized_force_level': nfl})[0].successful
        n0 = len(ests)
        spin_for(rclpy_node, 3.0)
        late = [e for e in ests.msgs[n0:] if e.valid][-10:]
        assert len(late) >= 8, f'too few valid estimates at NFL {nfl}'
        for e in late:
            tr = truth_at(truth.msgs, stamp_s(e.header.stamp))
            assert tr.normalized_force_level == pytest.approx(nfl)
            assert abs(e.stiffness - tr.stiffness) <= 3 * math.sqrt(e.stiffness_variance), (nfl, e)
            assert abs(e.grip_force - tr.grip_force) <= 3 * math.sqrt(e.grip_force_variance) + 1e-3
            assert e.branch == StiffnessEstimate.BRANCH_SUBCRITICAL or e.branch == StiffnessEstimate.BRANCH_SUPERCRITICAL
            assert e.header.frame_id == 'ring_accel'
    # >= 20 Hz output, stamps 1/output_rate apart (time of the window's last sample)
    st = np.array([stamp_s(e.header.stamp) for e in ests.msgs[-40:]])
    assert np.median(np.diff(st)) == pytest.approx(0.05, abs=1e-6)
    # receive rate over the last 2 s (on a loaded 2-core machine delivery jitters; the
    # stamps above are exact)
    rx = np.array(ests.rx)
    recent = rx[rx >= rx[-1] - 2.0]
    assert (len(recent) - 1) / (recent[-1] - recent[0]) >= 17.0
    # grip_force wrench: same stamps, force along +z
    g = grip.msgs[-1]
    match = [e for e in ests.msgs if e.header.stamp == g.header.stamp]
    assert match and g.wrench.force.z == pytest.approx(match[0].grip_force)
    assert ring.alive() and est.alive()


def test_stiffness_step_converges_within_half_a_second(ros_process, rclpy_node):
    ring, est = start_pair(ros_process, {**RING2, 'normalized_force_level': 0.4})
    ests = Recorder(rclpy_node, StiffnessEstimate, 'estimate')
    truth = Recorder(rclpy_node, GroundTruth, 'ground_truth')
    wait_for(rclpy_node, lambda: len([e for e in ests.msgs if e.valid]) >= 10, 40.0, 'estimates')
    assert set_parameters(rclpy_node, RING, {'normalized_force_level': 0.8})[0].successful
    wait_for(rclpy_node, lambda: truth.msgs and truth.msgs[-1].normalized_force_level > 0.79, 10.0,
             'the step in the ground truth')
    spin_for(rclpy_node, 1.5)
    t_step = next(stamp_s(m.header.stamp) for m in truth.msgs if m.normalized_force_level > 0.79)
    k1 = truth.msgs[-1].stiffness
    after = [e for e in ests.msgs if stamp_s(e.header.stamp) >= t_step]
    ok = [e.valid and abs(e.stiffness - k1) <= 3 * math.sqrt(e.stiffness_variance) + 0.01 * k1
          for e in after]
    # first time from which every estimate is within tolerance
    first = next(i for i in range(len(ok)) if all(ok[i:]))
    t_conv = stamp_s(after[first].header.stamp) - t_step
    print(f'step 0.4 -> 0.8 NFL: converged {t_conv:.3f} s after the step')
    assert t_conv <= 0.5


def test_saturated_accelerometer_flagged_no_crash(ros_process, rclpy_node):
    # ring #2 at NFL 0.05 vibrates at ~25 m/s^2, beyond the 1.5 g (14.7 m/s^2) range
    ring, est = start_pair(ros_process, {**RING2, 'normalized_force_level': 0.05,
                                         'sensor.range_g': 1.5})
    ests = Recorder(rclpy_node, StiffnessEstimate, 'estimate')
    diags = Recorder(rclpy_node, DiagnosticArray, '/diagnostics')
    def sat_ready():
        # saturated estimates once a table for the source's configuration exists (before
        # that, stiffness is NaN and FLAG_TABLE_STALE is set)
        return [e for e in ests.msgs if e.flags & StiffnessEstimate.FLAG_SATURATED
                and not e.flags & StiffnessEstimate.FLAG_TABLE_STALE]
    wait_for(rclpy_node, lambda: len(sat_ready()) >= 10, 40.0, 'saturated estimates')
    sat = [e for e in ests.msgs if e.flags & StiffnessEstimate.FLAG_SATURATED]
    assert all(not e.valid for e in sat)
    assert all(math.isfinite(e.stiffness) for e in sat_ready())
    wait_for(rclpy_node, lambda: any(
        kv.key == 'saturated windows (total)' and int(kv.value) > 0
        for d in diags.msgs for s in d.status if 'estimator' in s.name for kv in s.values),
        10.0, 'saturation in the diagnostics')
    assert est.alive()


def _sine_chunk(k, n=500, fs=10_000.0, w=250.0, amp=10.0, seq=None, t0=1000.0):
    m = AccelChunk()
    first = k * n
    t = (first + np.arange(n)) / fs
    m.header.stamp.sec = int(t0 + first / fs)
    m.header.stamp.nanosec = int(round(((t0 + first / fs) % 1.0) * 1e9))
    m.header.frame_id = 'fake_accel'
    m.sequence = k if seq is None else seq
    m.first_sample_index = first
    m.sample_rate = fs
    m.x = (amp * np.cos(w * t)).astype(np.float32).tolist()
    m.vibration_axis = AccelChunk.AXIS_X
    m.range = 58.8
    return m


def test_gap_in_data_flagged_and_bad_parameters_rejected(ros_process, rclpy_node):
    est = ros_process('ring_sensor_estimator', 'estimator_node', ros_args=ros_args(RING2))
    pub = rclpy_node.create_publisher(AccelChunk, 'accel', RELIABLE)
    ests = Recorder(rclpy_node, StiffnessEstimate, 'estimate')
    diags = Recorder(rclpy_node, DiagnosticArray, '/diagnostics')
    wait_for(rclpy_node, lambda: pub.get_subscription_count() > 0, 20.0, 'estimator subscription')
    wait_for(rclpy_node, lambda: any(kv.key == 'table' and 'ode-refined' in kv.value
                                     for d in diags.msgs for s in d.status for kv in s.values),
             60.0, 'the model table')
    for k in range(30):
        if k != 12:                                 # chunk 12 lost: samples 6000..6499
            pub.publish(_sine_chunk(k))
        spin_for(rclpy_node, 0.05)                  # real time: 500 samples at 10 kHz
    # 27 windows end in the 29 chunks sent (the first chunks may be lost while the
    # best-effort subscription matches)
    wait_for(rclpy_node, lambda: len(ests) >= 20, 20.0, 'estimates')
    gap = [e for e in ests.msgs if e.flags & StiffnessEstimate.FLAG_GAP]
    assert gap and all(not e.valid for e in gap)
    for e in ests.msgs:
        end = round((stamp_s(e.header.stamp) - 1000.0) * 10_000)
        n = round(e.window_duration * 10_000)
        overlaps = end - n + 1 <= 6499 and end >= 6000
        assert bool(e.flags & StiffnessEstimate.FLAG_GAP) == overlaps, end
    assert ests.msgs[-1].motor_frequency == pytest.approx(250.0, abs=0.05)
    # invalid parameters: rejected with a reason naming the field and range
    for values, field in (({'voltage': -1.0}, 'voltage'), ({'model': 'finger'}, 'model'),
                          ({'calibration_file': '/nonexistent.yaml'}, 'calibration_file'),
                          ({'window_duration': 0.0}, 'window_duration')):
        res = set_parameters(rclpy_node, EST, values)[0]
        assert not res.successful and field in res.reason, (values, res.reason)
    res = set_parameters(rclpy_node, EST, {'output_rate': 40.0})[0]
    assert res.successful
    assert est.alive()


def test_source_parameter_events_are_followed(ros_process, rclpy_node):
    ring, est = start_pair(ros_process, {**RING2, 'normalized_force_level': 0.6})
    ests = Recorder(rclpy_node, StiffnessEstimate, 'estimate')
    wait_for(rclpy_node, lambda: len([e for e in ests.msgs if e.valid]) >= 5, 40.0, 'estimates')
    assert set_parameters(rclpy_node, RING, {'voltage': 0.9})[0].successful
    wait_for(rclpy_node, lambda: get_parameters(rclpy_node, EST, ['voltage'])[0] == 0.9, 10.0,
             'the estimator to follow the voltage')
    n0 = len(ests)
    spin_for(rclpy_node, 3.0)
    late = [e for e in ests.msgs[n0:] if e.valid][-5:]
    assert late, 'no valid estimate after the voltage change'
    truth_k = RingParams().stiffness(0.6)          # the ring node's NFL 0.6, from the model
    for e in late:
        assert abs(e.stiffness - truth_k) <= 3 * math.sqrt(e.stiffness_variance) + 0.01 * truth_k


@pytest.mark.parametrize('arg,field', [('voltage:=-3.0', 'voltage'), ('model:=finger', 'model'),
                                       ('calibration_file:=/nonexistent.yaml', 'calibration_file')])
def test_bad_startup_parameters_exit_2_naming_the_field(ros_process, arg, field):
    proc = ros_process('ring_sensor_estimator', 'estimator_node', ros_args=['-p', arg])
    rc = proc.proc.wait(timeout=30)
    assert rc == 2
    assert field in proc.output() and 'bad parameter' in proc.output()


def test_beam_stiffness_from_beam_node(ros_process, rclpy_node):
    """Beam experiment #1 (0.75 V, setting #2) at 5000 N/m: one stationary speed on the
    low branch; the 6 g accelerometer clips (~68 m/s^2, as the thesis saw on the beam),
    so estimates are flagged SATURATED but the clip-aware fit still recovers K."""
    beam = ros_process('ring_sensor_sim', 'beam_node', ros_args=['-p', 'stiffness:=5000.0'])
    est = ros_process('ring_sensor_estimator', 'estimator_node',
                      ros_args=['-p', 'source_node:=/beam_node', '-p', 'model:=beam'])
    ests = Recorder(rclpy_node, StiffnessEstimate, 'estimate')
    grip = Recorder(rclpy_node, WrenchStamped, 'grip_force')

    def ready():
        return [e for e in ests.msgs if not e.flags & StiffnessEstimate.FLAG_TABLE_STALE
                and math.isfinite(e.stiffness)]
    wait_for(rclpy_node, lambda: len(ready()) >= 15, 60.0, 'beam estimates')
    for e in ready()[-10:]:
        assert e.flags & ~StiffnessEstimate.FLAG_SATURATED == 0, e.flags
        assert abs(e.stiffness - 5000.0) <= 3 * math.sqrt(e.stiffness_variance) + 0.005 * 5000.0
        assert math.isnan(e.grip_force) and math.isnan(e.normalized_force_level)
        assert e.branch == StiffnessEstimate.BRANCH_SUBCRITICAL
        assert e.header.frame_id == BEAM_FRAME
    assert len(grip) == 0                      # no grip wrench for the beam
    assert beam.alive() and est.alive()
