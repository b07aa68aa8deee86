#!/usr/bin/env python3
"""Benchmark of the DAQ replay backend: time spent in open() (the node's configure
transition, i.e. the executor is blocked) and the parse rate of the reader thread.

Target: open() of any recording in well under 0.1 s (configure must not stall the
executor), and streaming parse far faster than real time (10 kHz x 3 axes).
Baseline, side by side: the previous loader, which parsed the whole CSV in Python
(csv.reader + float()) inside open().

Usage: source scripts/env.sh; python benchmarks/daq_replay_benchmark.py [--rows 200000]
       [--axes 3]
Numbers are noisy when other processes share the cores; the load average is printed.
"""

import argparse
import csv
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), 'ring_sensor_daq'))

from ring_sensor_daq.device import make_device  # noqa: E402


def baseline_load(path):
    """The previous ReplayDevice.open(): whole file through csv.reader and float()."""
    with open(path, newline='') as f:
        lines = f.read().splitlines()
    body = [ln for ln in lines if ln.strip() and not ln.strip().startswith('#')]
    rows = list(csv.reader(body))
    return np.array([[float(v) for v in r] for r in rows[1:] if r], dtype=np.float64)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--rows', type=int, default=200_000)
    ap.add_argument('--axes', type=int, default=3, choices=(1, 2, 3))
    a = ap.parse_args()
    axes = 'xyz'[:a.axes]
    rng = np.random.default_rng(0)
    data = rng.normal(1.65, 0.3, (a.rows, a.axes))
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, 'rec.csv')
        with open(path, 'w') as f:
            f.write('# sample_rate: 10000\n# units: V\n' + ','.join(axes) + '\n')
            for row in data:
                f.write(','.join(repr(float(v)) for v in row) + '\n')
        size = os.path.getsize(path) / 1e6
        print(f'load average {os.getloadavg()[0]:.2f}; file {a.rows} rows x {a.axes} axes, '
              f'{size:.1f} MB ({a.rows / 10000:.0f} s at 10 kHz)')

        t0 = time.perf_counter()
        ref = baseline_load(path)
        t_base = time.perf_counter() - t0

        dev = make_device('replay', file=path, chunk_size=1000, rate_factor=0)
        t0 = time.perf_counter()
        dev.open()
        t_open = time.perf_counter() - t0
        t0 = time.perf_counter()
        got, n = [], 0
        while not dev.finished:
            c = dev.read_chunk(0.01)
            if c is not None:
                got.append(c.samples)
                n += len(c)
        t_stream = time.perf_counter() - t0
        dev.close()
        exact = np.concatenate(got).tobytes() == ref.tobytes()

    print(f'{"":34s} {"measured":>12s} {"baseline":>12s} {"target":>12s}')
    print(f'{"open() = configure blocked [s]":34s} {t_open:12.4f} {t_base:12.4f} '
          f'{"< 0.1":>12s}')
    print(f'{"whole file delivered [s]":34s} {t_open + t_stream:12.3f} {t_base:12.3f} '
          f'{"-":>12s}')
    rate = n / t_stream
    print(f'{"parse + deliver rate [rows/s]":34s} {rate:12.0f} {a.rows / t_base:12.0f} '
          f'{">> 10000":>12s}')
    print(f'samples bit-exact vs float(): {exact}')
    per_10min = 6_000_000 / a.rows
    print(f'extrapolated 10-minute 10 kHz file: configure blocked {t_open:.3f} s '
          f'(baseline {t_base * per_10min:.1f} s)')
    return 0 if exact else 1


if __name__ == '__main__':
    sys.exit(main())
