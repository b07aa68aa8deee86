"""Two rings side by side, as two_rings.launch.py brings them up (the same executables,
parameter files, namespaces and frame ids): each finger's estimator tracks its own ring
and nothing crosses over. The fingers squeeze at different force levels and run different
off-balance settings, so a cross-talk would show as an estimate of the other finger's
stiffness or a foreign frame id."""
import pathlib
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from ring_sensor_msgs.msg import AccelChunk, GroundTruth, StiffnessEstimate  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'install' / 'ring_sensor_sim' / 'share' / 'ring_sensor_sim' / 'config'
# finger -> (parameter file, force level held): stiff side of the resonance dip for both
FINGERS = {'index': ('ring_experiment_1.yaml', 0.8), 'middle': ('ring_experiment_2.yaml', 0.5)}


def _frames(finger):   # as two_rings.launch.py sets them
    return {'accel_frame_id': f'{finger}_ring_accel', 'motor_frame_id': f'{finger}_ring_motor',
            'handgrip_frame_id': f'{finger}_handgrip'}


@pytest.mark.ros
def test_two_rings_independent_streams_and_estimates(ros_process, rclpy_node, tmp_path):
    procs = {}
    for finger, (fname, nfl) in FINGERS.items():
        params = str(CONFIG / fname)
        frames = _frames(finger)
        # The setting file's /**/ring_node section wins over a command-line -p (which lands
        # under /**), so the held force level comes in a second, later file.
        hold = tmp_path / f'{finger}_hold.yaml'
        hold.write_text(f'/**/ring_node:\n  ros__parameters:\n    normalized_force_level: {nfl}\n')
        ring_args = ['--params-file', params, '--params-file', str(hold), '-r', f'__ns:=/{finger}']
        for k, v in frames.items():
            ring_args += ['-p', f'{k}:={v}']
        procs[finger] = (
            ros_process('ring_sensor_sim', 'ring_node', ros_args=ring_args),
            ros_process('ring_sensor_estimator', 'estimator_node', ros_args=[
                '--params-file', params, '-r', f'__ns:=/{finger}', '-p', 'model:=ring',
                '-p', f'source_node:=/{finger}/ring_node',
                '-p', f"grip_frame_id:={frames['handgrip_frame_id']}"]))
    got = {f: {'accel': [], 'truth': [], 'estimate': []} for f in FINGERS}
    for finger in FINGERS:
        rclpy_node.create_subscription(AccelChunk, f'/{finger}/accel',
                                       got[finger]['accel'].append, 50)
        rclpy_node.create_subscription(GroundTruth, f'/{finger}/ground_truth',
                                       got[finger]['truth'].append, 100)
        rclpy_node.create_subscription(StiffnessEstimate, f'/{finger}/estimate',
                                       got[finger]['estimate'].append, 100)

    def settled():
        return all(sum(e.valid for e in got[f]['estimate']) >= 20 for f in FINGERS)

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not settled():
        rclpy.spin_once(rclpy_node, timeout_sec=0.1)
        for f, (ring, est) in procs.items():
            assert ring.alive(), f'{f} ring_node died:\n{ring.output()[-2000:]}'
            assert est.alive(), f'{f} estimator_node died:\n{est.output()[-2000:]}'
    assert settled(), {f: (len(g['estimate']), sum(e.valid for e in g['estimate']))
                       for f, g in got.items()}

    k_true = {}
    for finger, g in got.items():
        frames = _frames(finger)
        # streams: own frames only, gap-free sequence
        assert {m.header.frame_id for m in g['accel']} == {frames['accel_frame_id']}
        seq = np.array([m.sequence for m in g['accel']])
        assert np.all(np.diff(seq) == 1), f'{finger}: accel sequence not contiguous'
        assert {m.header.frame_id for m in g['estimate']} == {frames['accel_frame_id']}
        k_true[finger] = g['truth'][-1].stiffness
    # the two fingers hold clearly different stiffnesses (Figure 5 mapping)
    assert abs(k_true['index'] - k_true['middle']) > 1000.0
    for finger, g in got.items():
        valid = [e for e in g['estimate'] if e.valid][-10:]
        k_est = np.median([e.stiffness for e in valid])
        sd = np.sqrt(np.median([e.stiffness_variance for e in valid]))
        other = 'middle' if finger == 'index' else 'index'
        # own stiffness within the estimator's stated uncertainty (5 sd, at least 2 % of K),
        # and much closer to its own finger than to the other one
        tol = max(5 * sd, 0.02 * k_true[finger])
        assert abs(k_est - k_true[finger]) < tol, (finger, k_est, k_true[finger], tol)
        assert abs(k_est - k_true[other]) > 10 * abs(k_est - k_true[finger]) + 1.0
