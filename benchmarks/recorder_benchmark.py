#!/usr/bin/env python3
"""Recorder benchmark: does `record` keep every message of a 10 kHz accelerometer?

A source publishes ring_sensor_msgs/AccelChunk at 10 kHz in 500-sample chunks (20 Hz),
reliable keep-last 50 like the project's accel publishers, for --duration seconds
(default 600 s = the issue's 10 minutes). The recorder runs as a real process
(install/ring_sensor_analysis/lib/ring_sensor_analysis/record). At the end the bag is
read back and compared with what was published: count, missing/duplicate/out-of-order
sequence numbers and sample-index continuity.

Baseline: a plain rclpy subscriber (reliable, count only, no I/O) in the source process,
i.e. what DDS delivers to an ordinary reader on this machine at the same time.
Target: 0 messages lost.

    source scripts/env.sh
    python benchmarks/recorder_benchmark.py --duration 60
"""
import argparse
import os
import pathlib
import resource
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np


def find_record():
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        exe = pathlib.Path(prefix, 'lib', 'ring_sensor_analysis', 'record')
        if prefix and exe.exists():
            return str(exe)
    sys.exit('record executable not found: run scripts/setup.sh and source scripts/env.sh')


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=600.0, help='[s] publishing time')
    ap.add_argument('--rate', type=float, default=10_000.0, help='[Hz] sample rate')
    ap.add_argument('--chunk', type=int, default=500, help='samples per message')
    ap.add_argument('--axes', type=int, choices=(1, 3), default=1, help='measured axes')
    ap.add_argument('--compression', choices=('none', 'zstd'), default='none')
    ap.add_argument('--keep', help='keep the bag at this path (default: temporary)')
    args = ap.parse_args()

    os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 80))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='recbench_log_'))
    workdir = pathlib.Path(tempfile.mkdtemp(prefix='recbench_'))
    bag = pathlib.Path(args.keep) if args.keep else workdir / 'bench_bag'

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from ring_sensor_msgs.msg import AccelChunk
    from ring_sensor_analysis import bagio

    log = open(workdir / 'record.log', 'wb')
    rec = subprocess.Popen([find_record(), '-o', str(bag), 'bench/accel', '--status-period', '0',
                            '--compression', args.compression],
                           stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    rclpy.init()
    node = rclpy.create_node('recorder_benchmark_source')
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(AccelChunk, 'bench/accel', qos)
    baseline = {'n': 0}
    node.create_subscription(AccelChunk, 'bench/accel',
                             lambda m: baseline.__setitem__('n', baseline['n'] + 1), qos)
    t0 = time.monotonic()
    while pub.get_subscription_count() < 2 and time.monotonic() - t0 < 30:
        rclpy.spin_once(node, timeout_sec=0.05)
    if pub.get_subscription_count() < 2:
        rec.send_signal(signal.SIGINT)
        sys.exit(f'recorder did not subscribe within 30 s; log: {workdir / "record.log"}')
    rclpy.spin_once(node, timeout_sec=0.5)

    period = args.chunk / args.rate
    n_chunks = int(round(args.duration / period))
    rng = np.random.default_rng(1)
    tone = (9.81 * np.sin(2 * np.pi * 80.0 * np.arange(args.chunk) / args.rate)).astype(np.float32)
    published = 0
    late = 0
    print(f'publishing {n_chunks} chunks of {args.chunk} samples at {args.rate:.0f} Hz '
          f'({args.duration:.0f} s) to the recorder ...', flush=True)
    start = time.monotonic()
    for seq in range(n_chunks):
        due = start + seq * period
        while True:
            now = time.monotonic()
            if now >= due:
                break
            rclpy.spin_once(node, timeout_sec=min(due - now, 0.01))
        if now - due > period:
            late += 1
        msg = AccelChunk()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.header.frame_id = 'accel_link'
        msg.sequence = seq
        msg.first_sample_index = seq * args.chunk
        msg.sample_rate = args.rate
        noise = rng.normal(0.0, 0.05, (args.axes, args.chunk)).astype(np.float32)
        msg.x = (tone + noise[0]).tolist()
        if args.axes == 3:
            msg.y, msg.z = noise[1].tolist(), noise[2].tolist()
        pub.publish(msg)
        published += 1
        if seq and seq % int(60 / period) == 0:
            print(f'  {seq * period:5.0f} s: published {published}, baseline received '
                  f'{baseline["n"]}', flush=True)
    elapsed = time.monotonic() - start
    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()

    rec.send_signal(signal.SIGINT)
    t_stop = time.monotonic()
    rc = rec.wait(timeout=120)
    close_s = time.monotonic() - t_stop
    cpu = resource.getrusage(resource.RUSAGE_CHILDREN)
    log.close()

    seqs, samples_ok, prev = [], True, None
    for _, _, _, m in bagio.read_messages(bag):
        seqs.append(int(m.sequence))
        if prev is not None and m.first_sample_index != prev[0] + prev[1]:
            samples_ok = False
        prev = (int(m.first_sample_index), len(m.x))
    seqs = np.array(seqs, dtype=np.int64)
    unique = np.unique(seqs)
    missing = published - np.isin(np.arange(published), unique).sum()
    duplicates = len(seqs) - len(unique)
    out_of_order = int(np.sum(np.diff(seqs) < 0)) if len(seqs) > 1 else 0
    size = sum(f.stat().st_size for f in bag.iterdir()) / 1e6

    print()
    print(f'recorder exit code {rc}, closed {close_s:.2f} s after SIGINT; '
          f'recorder CPU {cpu.ru_utime + cpu.ru_stime:.1f} s over {elapsed:.0f} s wall; '
          f'bag {size:.1f} MB ({args.compression}); source late chunks (> 1 period): {late}')
    rows = [
        ('messages published', published, published, published),
        ('messages received/recorded', len(seqs), published, baseline['n']),
        ('missing sequence numbers', missing, 0, published - baseline['n']),
        ('duplicates', duplicates, 0, '-'),
        ('out of order', out_of_order, 0, '-'),
        ('samples recorded', int(len(seqs) * args.chunk), published * args.chunk,
         baseline['n'] * args.chunk),
        ('sample index continuous', 'yes' if samples_ok else 'NO', 'yes', '-'),
    ]
    print(f'{"metric":30s} {"recorder (bag)":>16s} {"target":>12s} {"baseline sub":>14s}')
    for name, meas, target, base in rows:
        print(f'{name:30s} {str(meas):>16s} {str(target):>12s} {str(base):>14s}')
    lost = missing > 0 or rc != 0
    print('RESULT:', 'FAIL (messages lost or recorder error)' if lost else 'PASS: no message lost')
    print('(machine shared with other jobs; timings are indicative)')
    return 1 if lost else 0


if __name__ == '__main__':
    sys.exit(main())
