"""Demo of the whole pipeline: ring_node (grip preset) -> estimator_node -> comparison.

    source scripts/env.sh
    python -m ring_sensor_estimator.demo [--setting 2] [--png demo.png] [--seconds 12]

Starts ``ring_node`` and ``estimator_node`` following it (``source_node``), each in its own
process group on a private ROS domain; once data flows and the estimator has its model
table, plays the ``ring_grip`` preset (one squeeze: NFL 0 -> 1 -> 0 over 10 s, sensor model
on) through ``/ring_node/load_preset``, records ``estimate`` and ``ground_truth``, prints the
RMS errors of stiffness and grip force (all estimates, and valid ones only) and plots
estimated against true grip force and stiffness to a PNG. Ctrl-C ends everything.
"""

import argparse
import math
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

_SETTINGS = {1: (1.01e-3, 2.11e-3), 2: (1.89e-3, 4.25e-3)}   # ring #1 / #2 (Table 3)


def _exe(pkg, name):
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        p = pathlib.Path(prefix, 'lib', pkg, name)
        if prefix and p.exists():
            return str(p)
    raise SystemExit(f'demo: {pkg}/{name} not found in AMENT_PREFIX_PATH (source scripts/env.sh)')


def _stop(p):
    try:
        os.killpg(p.pid, signal.SIGINT)
        p.wait(10)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def main(argv=None):
    ap = argparse.ArgumentParser(description='ring_node -> estimator_node demo')
    ap.add_argument('--setting', type=int, choices=(1, 2), default=2,
                    help='off-balance setting: 1 = ring #1 (1.01 g, 2.11 mm), 2 = ring #2 (1.89 g, 4.25 mm)')
    ap.add_argument('--seconds', type=float, default=12.0, help='how long to record')
    ap.add_argument('--png', default='estimator_demo.png', help='plot file ("" = no plot)')
    args = ap.parse_args(argv)
    m, l = _SETTINGS[args.setting]
    log_dir = tempfile.mkdtemp(prefix='ring_demo_')
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', str(150 + os.getpid() % 80)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_LOG_DIR=log_dir)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOG_DIR')})
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from ring_sensor_msgs.msg import GroundTruth, StiffnessEstimate
    from ring_sensor_msgs.srv import LoadPreset

    procs = []
    est_msgs, truth = [], []
    try:
        rclpy.init()
        node = rclpy.create_node('estimator_demo')
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        rx_lat = []

        def on_est(msg):
            est_msgs.append(msg)
            rx_lat.append(node.get_clock().now().nanoseconds * 1e-9
                          - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))
        node.create_subscription(StiffnessEstimate, 'estimate', on_est, qos)
        node.create_subscription(GroundTruth, 'ground_truth', truth.append, qos)
        procs.append(subprocess.Popen(
            [_exe('ring_sensor_estimator', 'estimator_node'), '--ros-args', '-p', 'source_node:=/ring_node'],
            env=env, start_new_session=True, stdout=open(os.path.join(log_dir, 'estimator.log'), 'wb'),
            stderr=subprocess.STDOUT))
        time.sleep(2.0)     # let the estimator build its first table before data arrives
        procs.append(subprocess.Popen(
            [_exe('ring_sensor_sim', 'ring_node'), '--ros-args', '-p', f'off_balance_mass:={m!r}',
             '-p', f'eccentricity:={l!r}'],
            env=env, start_new_session=True, stdout=open(os.path.join(log_dir, 'ring_node.log'), 'wb'),
            stderr=subprocess.STDOUT))
        print(f'demo: ring #{args.setting} grip preset, recording {args.seconds:g} s from the first '
              f'ground truth (logs in {log_dir}) ...')
        # wait until both streams reach us and the estimator has its table, then start the
        # squeeze through the ring_node's load_preset service, so the whole of it is recorded
        start_deadline = time.monotonic() + 60.0
        while time.monotonic() < start_deadline and not (
                truth and any(e.flags & StiffnessEstimate.FLAG_TABLE_STALE == 0 for e in est_msgs[-5:])):
            rclpy.spin_once(node, timeout_sec=0.05)
        cli = node.create_client(LoadPreset, '/ring_node/load_preset')
        if not cli.wait_for_service(timeout_sec=20.0):
            print('demo: /ring_node/load_preset not available')
            return 1
        fut = cli.call_async(LoadPreset.Request(name='ring_grip', start=True))
        while not fut.done():
            rclpy.spin_once(node, timeout_sec=0.05)
        print(f'demo: {fut.result().message}')
        del est_msgs[:], truth[:], rx_lat[:]
        end = time.monotonic() + args.seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        node.destroy_node()
        rclpy.shutdown()
    except KeyboardInterrupt:
        pass
    finally:
        for p in reversed(procs):
            _stop(p)
    if not est_msgs or not truth:
        print(f'demo: no data (estimates {len(est_msgs)}, truth {len(truth)}); see {log_dir}')
        return 1

    def st(h):
        return h.stamp.sec + h.stamp.nanosec * 1e-9
    tt = np.array([st(g.header) for g in truth])
    order = np.argsort(tt)
    tt = tt[order]
    kt = np.array([truth[i].stiffness for i in order])
    ft = np.array([truth[i].grip_force for i in order])
    te = np.array([st(e.header) for e in est_msgs])
    ke = np.array([e.stiffness for e in est_msgs])
    fe = np.array([e.grip_force for e in est_msgs])
    valid = np.array([e.valid for e in est_msgs])
    inside = (te >= tt[0]) & (te <= tt[-1])
    k_true = np.interp(te, tt, kt)
    f_true = np.interp(te, tt, ft)

    def rms(x):
        return math.sqrt(np.mean(np.square(x))) if x.size else float('nan')
    sel = inside & np.isfinite(ke)
    print(f'demo: {len(est_msgs)} estimates ({valid.mean():.0%} valid), {len(truth)} truth samples, '
          f'latency last sample -> received: median {1e3 * np.median(rx_lat):.0f} ms, '
          f'max {1e3 * np.max(rx_lat):.0f} ms')
    print(f'  stiffness RMS error: all {rms((ke - k_true)[sel]):.1f} N/m, '
          f'valid {rms((ke - k_true)[sel & valid]):.1f} N/m (range 26..5016 N/m)')
    print(f'  grip force RMS error: all {rms((fe - f_true)[sel]):.3f} N, '
          f'valid {rms((fe - f_true)[sel & valid]):.3f} N (full scale 8 N)')
    if args.png:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
        t0 = tt[0]
        ax[0].plot(tt - t0, ft, 'k-', label='true (handgrip)')
        ax[0].plot(te[valid] - t0, fe[valid], 'b.', ms=3, label='estimate (valid)')
        ax[0].plot(te[~valid] - t0, fe[~valid], 'r.', ms=3, label='estimate (flagged)')
        ax[0].set_ylabel('grip force [N]')
        ax[0].legend(loc='upper right')
        ax[1].plot(tt - t0, kt, 'k-', label='true')
        ax[1].plot(te[valid] - t0, ke[valid], 'b.', ms=3, label='estimate (valid)')
        ax[1].plot(te[~valid] - t0, ke[~valid], 'r.', ms=3, label='estimate (flagged)')
        ax[1].set_ylabel('stiffness [N/m]')
        ax[1].set_xlabel('time [s]')
        fig.suptitle(f'ring #{args.setting}, ring_grip preset: estimated vs true '
                     f'(grip RMS {rms((fe - f_true)[sel]):.2f} N)')
        fig.tight_layout()
        fig.savefig(args.png, dpi=110)
        print(f'  plot: {args.png}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
