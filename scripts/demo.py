#!/usr/bin/env python3
"""The ring-sensor demo: the whole pipeline on a simulated finger.

1. starts ``ring_node`` (the ring on a finger squeezing a load-cell handgrip) and
   ``estimator_node`` as real processes, each in its own process group, both configured
   by the same parameter file;
2. loads the thesis's grip procedure (``ring_grip`` preset: force level rising from 0 to
   100 %, holding, relaxing over 10 s) through the node's ``load_preset`` service;
3. subscribes to the ground truth (what the handgrip's load cell reads) and to the
   estimator's output, prints estimate against truth once a second, and at the end the RMS
   errors of grip force and stiffness, and plots both to a PNG.

Everything goes over real DDS on a private, localhost-only domain (see demo.sh).
"""
import argparse
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def find_executable(package, executable):
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = pathlib.Path(prefix, 'lib', package, executable)
        if prefix and candidate.exists():
            return str(candidate)
    raise SystemExit(f'demo: {package}/{executable} is not installed (run scripts/setup.sh)')


def start(argv, log_path):
    log = open(log_path, 'wb')
    return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def stop(proc, timeout=8.0):
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=timeout)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def stamp_to_s(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--params-file', default=None,
                    help='parameter file for both nodes (default: the installed '
                         'ring_experiment_1.yaml of ring_sensor_sim, if present)')
    ap.add_argument('--preset', default='ring_grip')
    ap.add_argument('--settle', type=float, default=1.5,
                    help='[s] run before the grip starts (motor spin-up)')
    ap.add_argument('--out', default=str(ROOT / 'log' / 'demo'),
                    help='directory for the plot and the node logs')
    args = ap.parse_args()

    import numpy as np
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from ring_sensor_msgs.msg import GroundTruth, StiffnessEstimate
    from ring_sensor_msgs.srv import LoadPreset

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = args.params_file
    if params is None:
        from ament_index_python.packages import get_package_share_directory
        candidate = pathlib.Path(get_package_share_directory('ring_sensor_sim'),
                                 'config', 'ring_experiment_1.yaml')
        params = str(candidate) if candidate.exists() else None
    ros_args = ['--ros-args'] + (['--params-file', params] if params else [])
    print(f'demo: ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID")}, '
          f'parameters: {params or "node defaults"}')

    ring = start([find_executable('ring_sensor_sim', 'ring_node'), *ros_args],
                 out / 'ring_node.log')
    est = start([find_executable('ring_sensor_estimator', 'estimator_node'), *ros_args,
                 '-p', 'model:=ring', '-p', 'source_node:=/ring_node'],
                out / 'estimator_node.log')
    rclpy.init()
    node = rclpy.create_node('demo_client')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    truth, estimates, forces = [], [], []
    node.create_subscription(GroundTruth, 'ground_truth', truth.append, 100)
    arrivals = []   # ROS time when each estimate arrived: latency = arrival - data stamp

    def on_estimate(msg):
        estimates.append(msg)
        arrivals.append(node.get_clock().now().nanoseconds * 1e-9)

    node.create_subscription(StiffnessEstimate, 'estimate', on_estimate, 100)
    node.create_subscription(WrenchStamped, 'grip_force', forces.append, 100)
    client = node.create_client(LoadPreset, '/ring_node/load_preset')
    rc = 1
    try:
        deadline = time.monotonic() + 30
        while not client.service_is_ready() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
            for p, name in ((ring, 'ring_node'), (est, 'estimator_node')):
                if p.poll() is not None:
                    raise SystemExit(f'demo: {name} exited ({p.returncode}); '
                                     f'see {out / (name + ".log")}')
        if not client.service_is_ready():
            raise SystemExit('demo: ring_node\'s load_preset service did not appear in 30 s')
        t_end = time.monotonic() + args.settle
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        future = client.call_async(LoadPreset.Request(name=args.preset, start=True))
        while not future.done():
            ex.spin_once(timeout_sec=0.05)
        result = future.result()
        if not result.success:
            raise SystemExit(f'demo: preset {args.preset!r} rejected: {result.message}')
        print(f'demo: preset {args.preset!r} loaded ({result.duration:.1f} s): {result.message}')
        t_run = time.monotonic() + result.duration + 1.0
        next_print = time.monotonic() + 1.0
        print(f'{"t [s]":>6} {"F true [N]":>11} {"F est [N]":>10} {"K true [N/m]":>13} '
              f'{"K est [N/m]":>12} {"valid":>6}')
        while time.monotonic() < t_run:
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() >= next_print and truth and estimates:
                next_print += 1.0
                g, e = truth[-1], estimates[-1]
                print(f'{stamp_to_s(e.header.stamp) - stamp_to_s(truth[0].header.stamp):6.1f} '
                      f'{g.grip_force:11.2f} {e.grip_force:10.2f} {g.stiffness:13.0f} '
                      f'{e.stiffness:12.0f} {str(e.valid):>6}')
        rc = report(np, truth, estimates, forces, out, arrivals)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        stop(est)
        stop(ring)
    return rc


def report(np, truth, estimates, forces, out, arrivals):
    if not truth or not estimates:
        print(f'demo: received {len(truth)} ground-truth and {len(estimates)} estimate '
              'messages: the pipeline did not run; see the node logs in', out)
        return 1
    tt = np.array([stamp_to_s(m.header.stamp) for m in truth])
    t0 = tt[0]
    ft = np.array([m.grip_force for m in truth])
    kt = np.array([m.stiffness for m in truth])
    te = np.array([stamp_to_s(m.header.stamp) for m in estimates])
    fe = np.array([m.grip_force for m in estimates])
    ke = np.array([m.stiffness for m in estimates])
    valid = np.array([m.valid for m in estimates])
    inside = (te >= tt[0]) & (te <= tt[-1])
    # truth at the time each estimate describes (estimates are stamped with their data time)
    f_ref = np.interp(te, tt, ft)
    k_ref = np.interp(te, tt, kt)
    sel = inside & valid & np.isfinite(fe) & np.isfinite(ke)
    n = int(sel.sum())
    print(f'demo: {len(truth)} ground-truth messages, {len(estimates)} estimates '
          f'({n} valid, {len(forces)} WrenchStamped grip forces)')
    if n == 0:
        print('demo: no valid estimate: nothing to compare')
        return 1
    rms_f = math.sqrt(float(np.mean((fe[sel] - f_ref[sel]) ** 2)))
    rms_k = math.sqrt(float(np.mean((ke[sel] - k_ref[sel]) ** 2)))
    k_range = float(kt.max() - kt.min()) or 1.0
    rate = (len(te) - 1) / (te[-1] - te[0]) if len(te) > 1 else float('nan')
    latency = np.array(arrivals[:len(te)]) - te
    print(f'demo: latency from the last sample of a window to its estimate: median '
          f'{1e3 * np.median(latency):.0f} ms, 95th percentile '
          f'{1e3 * np.percentile(latency, 95):.0f} ms')
    print(f'demo: RMS grip-force error {rms_f:.3f} N (full scale {ft.max():.1f} N); '
          f'RMS stiffness error {rms_k:.0f} N/m = {100 * rms_k / k_range:.1f} % of the '
          f'{kt.min():.0f}-{kt.max():.0f} N/m range; estimate rate {rate:.1f} Hz')
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
        a1.plot(tt - t0, ft, 'k-', label='true (load cell)')
        a1.plot(te[sel] - t0, fe[sel], 'r.', ms=3, label='estimated (valid)')
        a1.plot(te[~sel & inside] - t0, fe[~sel & inside], 'x', color='0.6', ms=3,
                label='estimated (flagged)')
        a1.set_ylabel('grip force [N]')
        a1.legend(loc='upper right')
        a1.set_title(f'ring_node + estimator_node: RMS {rms_f:.2f} N, {rms_k:.0f} N/m')
        a2.plot(tt - t0, kt, 'k-', label='true')
        a2.plot(te[sel] - t0, ke[sel], 'b.', ms=3, label='estimated (valid)')
        a2.set_ylabel('stiffness [N/m]')
        a2.set_xlabel('time [s]')
        a2.legend(loc='upper right')
        fig.tight_layout()
        png = out / 'demo.png'
        fig.savefig(png, dpi=120)
        print(f'demo: plot written to {png}')
    except Exception as exc:  # the numbers above stand without the plot
        print(f'demo: plot not written ({exc})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
