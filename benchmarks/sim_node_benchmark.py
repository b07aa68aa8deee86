#!/usr/bin/env python3
"""Benchmark of the simulator nodes (issue 4 performance targets).

1. Real-time mode, 10 kHz accelerometer (3 axes, sensor model on): a subscriber receives
   every accel chunk (reliable), motor_state and ground_truth; measured: real-time factor
   (samples received / sample rate / wall time), chunk gaps, and CPU % of one core of the
   node process (utime + stime from /proc/<pid>/stat). Targets: RTF 1.0 at <= 30 % of a core.
2. Fast mode (same node, ``clock_mode:=fast``, ``duration`` s of simulated time, unlimited
   speed, ``wait_for_subscribers:=1``): speed-up = simulated / wall time while the
   subscriber receives everything. Target >= 20x.
Baseline, side by side: the ROS-free rig (``ring_sensor_sim.rig``) alone, same settings,
i.e. what the node costs beyond the physics + sensor model.

Usage: source scripts/env.sh; python benchmarks/sim_node_benchmark.py
       [--node beam_node|ring_node] [--seconds 10] [--fast-seconds 30] [--preset NAME]
Numbers are noisy when other processes share the cores; the load average is printed.
"""

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, 'ring_sensor_sim'))
sys.path.insert(0, ROOT)

CLK_TCK = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid):
    """utime + stime [s] of a process (fields 14, 15 of /proc/<pid>/stat)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def line(name, measured, target, baseline='', ok=None):
    flag = '' if ok is None else ('  OK' if ok else '  MISSED')
    print(f'  {name:<40s} {measured:>16s}   target {target:<10s} {baseline}{flag}')


class Counter:
    def __init__(self, node, topic_prefix, all_topics=True, wrench=False):
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from ring_sensor_msgs.msg import AccelChunk, GroundTruth, MotorState
        rel = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.chunks = 0
        self.samples = 0
        self.gaps = 0
        self.last_seq = None
        self.first_index = None
        self.last_end = None
        self.t_first = None
        self.t_last = None
        self.motor = 0
        self.truth = 0
        self.wrench = 0
        # accel last: the node starts (wait_for_subscribers) once accel is matched, and
        # the other endpoints of this participant are discovered before it (volatile
        # topics: what is published before a match is not delivered)
        if all_topics:
            node.create_subscription(MotorState, topic_prefix + 'motor_state', self._motor,
                                     qos_profile_sensor_data)
            node.create_subscription(GroundTruth, topic_prefix + 'ground_truth', self._truth,
                                     rel)
            if wrench:
                from geometry_msgs.msg import WrenchStamped
                node.create_subscription(WrenchStamped, topic_prefix + 'handgrip/wrench',
                                         self._wrench, rel)
        node.create_subscription(AccelChunk, topic_prefix + 'accel', self._accel, rel)

    def _accel(self, m):
        now = time.monotonic()
        if self.last_seq is not None and m.sequence != self.last_seq + 1:
            self.gaps += 1
        self.last_seq = m.sequence
        if self.first_index is None:
            self.first_index = m.first_sample_index
            self.t_first = now
        self.chunks += 1
        self.samples += len(m.z) or len(m.x) or len(m.y)
        self.last_end = m.first_sample_index + (len(m.z) or len(m.x) or len(m.y))
        self.t_last = now

    def _motor(self, m):
        self.motor += 1

    def _truth(self, m):
        self.truth += 1

    def _wrench(self, m):
        self.wrench += 1


def start_node(exe, ros_args, env):
    return subprocess.Popen([exe, '--ros-args', *ros_args], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, start_new_session=True)


def stop_node(p):
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGINT)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait()


_EXECUTORS = {}


def spin(node, seconds, until=None):
    """Spin ``node`` with its own executor, the node added once (rclpy.spin_once(node)
    adds and removes the node on every call, which made this subscriber, not the node
    under test, the bottleneck at a few thousand messages per second)."""
    from rclpy.executors import SingleThreadedExecutor
    ex = _EXECUTORS.get(node)
    if ex is None:
        ex = _EXECUTORS[node] = SingleThreadedExecutor()
        ex.add_node(node)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)
        if until is not None and until():
            return True
    return until() if until else True


def drop(node):
    ex = _EXECUTORS.pop(node, None)
    if ex is not None:
        ex.remove_node(node)
        ex.shutdown()
    node.destroy_node()


def rig_baseline(kind, seconds, preset):
    from ring_sensor_sim.rig import BeamRig, RingRig
    rig = (BeamRig if kind == 'beam' else RingRig)()
    if preset:
        rig.load_preset(preset)
    list(rig.run(0.5))                        # numba load / warm-up
    t0, c0 = time.perf_counter(), time.process_time()
    n = sum(len(c) for c in rig.run(seconds))
    cpu = time.process_time() - c0
    # CPU time, not wall time: robust to other processes on shared cores
    return n / rig.sample_rate / cpu, 100.0 * cpu / (n / rig.sample_rate)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--node', default='beam_node', choices=('beam_node', 'ring_node'))
    ap.add_argument('--seconds', type=float, default=10.0, help='real-time window [s]')
    ap.add_argument('--fast-seconds', type=float, default=30.0, help='fast-mode sim time [s]')
    ap.add_argument('--preset', default='', help='preset to play (default none)')
    args = ap.parse_args()

    import rclpy
    from conftest import find_executable
    kind = args.node.split('_')[0]
    exe = find_executable('ring_sensor_sim', args.node)
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 80))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='sim_bench_log_')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'ROS_LOG_DIR')})
    extra = ['-p', f'preset:={args.preset}'] if args.preset else []
    print(f'sim node benchmark: {args.node}, 10 kHz, 3 axes, sensor model on, '
          f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores '
          f'(noisy when the cores are shared)')

    rtf_base, cpu_base = rig_baseline(kind, min(args.seconds, 10.0), args.preset)

    rclpy.init()
    node = rclpy.create_node('sim_node_benchmark')
    # ---------------------------------------------------------------- real time
    cnt = Counter(node, '/')
    p = start_node(exe, ['-p', 'sample_rate:=10000.0', *extra], env)
    try:
        if not spin(node, 30.0, lambda: cnt.chunks > 0):
            print('no accel chunk within 30 s'); return 1
        spin(node, 2.0)                        # warm-up: discovery, numba load, catch-up
        c0, t0, s0, g0 = cpu_seconds(p.pid), time.monotonic(), cnt.samples, cnt.gaps
        m0, tr0 = cnt.motor, cnt.truth
        spin(node, args.seconds)
        c1, t1, s1 = cpu_seconds(p.pid), time.monotonic(), cnt.samples
        wall = t1 - t0
        rtf = (s1 - s0) / 10_000.0 / wall
        cpu = 100.0 * (c1 - c0) / wall
        motor_rate = (cnt.motor - m0) / wall
        truth_rate = (cnt.truth - tr0) / wall
        gaps = cnt.gaps - g0
    finally:
        stop_node(p)
    print('real-time mode (10 kHz, 20 chunks/s):')
    line('real-time factor (samples received)', f'{rtf:.3f}', '1.0',
         f'(rig alone: {rtf_base:.0f}x per CPU second)', abs(rtf - 1.0) < 0.02)
    line('node CPU [% of one core]', f'{cpu:.1f}', '<= 30',
         f'(rig alone: {cpu_base:.1f} % at RTF 1)', cpu <= 30.0)
    line('accel chunk gaps', str(gaps), '0', '', gaps == 0)
    line('motor_state / ground_truth rate [Hz]', f'{motor_rate:.0f} / {truth_rate:.0f}',
         '>= 100', '', motor_rate >= 95 and truth_rate >= 95)

    # ------------------------------------------------------------------ fast
    T = args.fast_seconds
    total = int(round(T * 10_000))
    print(f'fast mode ({T:g} s simulated, unlimited speed, wait_for_subscribers:=1):')
    for all_topics in (False, True):
        drop(node)
        node = rclpy.create_node('sim_node_benchmark_fast')
        cnt = Counter(node, '/', all_topics=all_topics, wrench=kind == 'ring')
        p = start_node(exe, ['-p', 'clock_mode:=fast', '-p', f'duration:={T}',
                             '-p', 'wait_for_subscribers:=1', *extra], env)
        try:
            spin(node, 60.0, lambda: cnt.chunks > 0)
            c_first, n_first = cpu_seconds(p.pid), cnt.samples
            ok = spin(node, 120.0, lambda: cnt.last_end is not None and cnt.last_end >= total)
            try:
                c_node = cpu_seconds(p.pid) - c_first
            except (FileNotFoundError, ProcessLookupError):
                c_node = float('nan')
            p.wait(30)
            # drain what DDS already delivered to this process
            seen = -1
            while seen != cnt.motor + cnt.truth + cnt.wrench:
                seen = cnt.motor + cnt.truth + cnt.wrench
                spin(node, 0.5)
        finally:
            stop_node(p)
        what = ('accel + motor_state + ground_truth' + (' + handgrip/wrench' if kind == 'ring'
                                                        else '')) if all_topics else 'accel only'
        if not ok:
            print(f'  subscriber ({what}): only {cnt.samples} of {total} samples received')
            continue
        wall = cnt.t_last - cnt.t_first
        speedup = cnt.samples / 10_000.0 / wall
        line(f'speed-up, subscriber: {what}', f'{speedup:.1f}x', '>= 20x',
             f'(rig alone: {rtf_base:.0f}x per CPU second)', speedup >= 20.0)
        t_sim = (cnt.samples - n_first) / 10_000.0
        line('  node CPU per simulated second [s]', f'{c_node / t_sim:.4f}', '',
             f'(=> {t_sim / c_node:.0f}x on a free core)')
        line('  chunks received / gaps', f'{cnt.chunks} / {cnt.gaps}', f'{total // 500} / 0', '',
             cnt.chunks == total // 500 and cnt.gaps == 0)
        if all_topics:
            line('  motor_state / ground_truth received', f'{cnt.motor} / {cnt.truth}',
                 f'{total // 100} / {total // 100}', '(motor_state is best effort)',
                 cnt.truth == total // 100)
            if kind == 'ring':
                line('  handgrip/wrench received', str(cnt.wrench), str(total // 100), '',
                     cnt.wrench == total // 100)
    drop(node)
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
