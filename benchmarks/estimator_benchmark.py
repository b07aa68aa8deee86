#!/usr/bin/env python3
"""Benchmark of the estimator (issue 5) against its accuracy and speed targets.

Prints measured vs target, side by side with a baseline:

1. Motor frequency at 10 dB SNR vs the Cramer-Rao bound (target: MSE within 2x CRB).
   Baseline: the raw FFT peak (no interpolation, no fit).
2. Constant stiffness levels on simulated ring runs with the sensor model on (MMA7361L
   noise/range/bandwidth, USB-6009 quantization), at the thesis's ring settings (ring #1,
   ring #2) and the Table 8 optimum, over the part of the NFL range where the speed is
   monotone in stiffness (above the dip): stiffness RMS error in % of the ring's range
   (target <= 5 %) and grip force RMS (target <= 0.3 N). Baseline: FFT peak + the same
   inversion.
3. Tracking a 2 Hz grip modulation over the same monotone part: grip force RMS at the
   estimate's stamp (target <= 0.3 N). Baseline: the same estimator without the sweep /
   motor-lag correction (the window's mean speed, track_dynamics false).
4. Latency: processing time per window (offline, this machine) and, with --dds, the time
   from the last sample of a window (its stamp, ROS time of ring_node in real-time mode)
   to the estimate's arrival at a subscriber (target <= 100 ms).

Usage:  source scripts/env.sh; python benchmarks/estimator_benchmark.py [--quick] [--dds]
Figures are noisy when other processes share the 2 cores; the load average is printed.
"""

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
for p in ('ring_sensor_estimator', 'ring_sensor_sim'):
    sys.path.insert(0, os.path.join(ROOT, p))

from ring_sensor_sim.model import OFF_BALANCE_SETTINGS, Schedule, Simulator, presets  # noqa: E402
from ring_sensor_sim.sensor import SensorConfig, SensorModel  # noqa: E402
from ring_sensor_estimator.core.estimator import EstimatorSettings, StiffnessEstimator  # noqa: E402
from ring_sensor_estimator.core.inversion import invert  # noqa: E402
from ring_sensor_estimator.core.spectral import crb_frequency_variance, estimate_tone  # noqa: E402
from ring_sensor_estimator.core.window import Chunk  # noqa: E402

FS = 10_000.0
CHUNK = 500


def line(name, measured, target, baseline='', ok=None):
    flag = '' if ok is None else ('  OK' if ok else '  MISSED')
    print(f'  {name:<46s} {measured:>18s}   target {target:<10s} {baseline}{flag}')


# ------------------------------------------------------------------ 1. CRB
def bench_crb(trials):
    rng = np.random.default_rng(1)
    n, amp = 1500, 1.0
    s2 = amp ** 2 / 2 / 10.0
    e_ml, e_fft = [], []
    for _ in range(trials):
        w = 2 * np.pi * rng.uniform(30, 80)
        t = np.arange(n) / FS
        x = amp * np.cos(w * t + rng.uniform(0, 6.3)) + rng.normal(0, math.sqrt(s2), n)
        e_ml.append(estimate_tone(x, FS).frequency - w)
        spec = np.abs(np.fft.rfft(x - x.mean()))
        k = int(np.argmax(spec[1:])) + 1
        e_fft.append(2 * np.pi * k * FS / n - w)
    crb = crb_frequency_variance(amp, s2, n, FS)
    r_ml = np.mean(np.square(e_ml)) / crb
    r_fft = np.mean(np.square(e_fft)) / crb
    print(f'\n1. Motor frequency at 10 dB SNR, N = {n} ({n / FS:.2f} s), {trials} trials '
          f'(CRB sd {math.sqrt(crb):.4f} rad/s)')
    line('MSE / CRB (24 s^2/(A^2 N (N^2-1)) form)', f'{r_ml:.2f}', '<= 2', f'(FFT peak: {r_fft:.0f})',
         r_ml <= 2)
    line('MSE / (12 s^2/(A^2 N (N^2-1)))', f'{2 * r_ml:.2f}', '(see note)', '')
    print('     note: the 12 sigma^2 form is a factor 2 below the attainable bound for a real '
          'sinusoid (core/spectral.py)')


# -------------------------------------------------------- helpers: simulation
def simulate(ex, times, nfl_values, duration, seed=0, interpolation='linear', settle=2.0):
    # settle: the data start after the motor's spin-up from rest (the estimator flags the
    # first window + 5.3 spin-up time constants after sample 0: 1.36 s on ring #2)
    ring = ex.ring
    sim = Simulator(ex.configuration(nfl_values[0]), sample_rate=FS)
    sim.advance(int(settle * FS))
    t0 = sim.time
    nfl = Schedule(times, nfl_values, interpolation=interpolation)
    sim.stiffness = Schedule(times, [ring.stiffness(v) for v in nfl_values], interpolation=interpolation)
    sim.damping = Schedule(times, [ring.skin_damping(v) for v in nfl_values], interpolation=interpolation)
    sm = SensorModel(SensorConfig(axes='x', vibration_axis='x', seed=seed), sample_rate=FS)
    chunks, tt, tn = [], [], []
    for k in range(int(duration * FS) // CHUNK):
        start = sim.time
        c = sim.advance(CHUNK)
        r = sm.measure_accel(c.acceleration)
        chunks.append(Chunk(int(round(start * FS)), FS, r.x, r.saturated_count, start, k, r.range))
        tk = start + np.arange(0, CHUNK, 50) / FS
        tt += list(tk)
        tn += list(nfl.value_at(tk - t0))
    return chunks, np.array(tt), np.array(tn)


def estimator(ex, **kw):
    est = StiffnessEstimator(EstimatorSettings(voltage=ex.voltage, off_balance_mass=ex.off_balance_mass,
                                               eccentricity=ex.eccentricity, **kw))
    assert est.builder.wait(120.0, refined=True), est.builder.error
    return est


def monotone_nfl(est, ex):
    """Lowest NFL above which the table speed rises monotonically with stiffness."""
    c = est.builder.table.curves[0]
    k_dip = c.stiffness[c.extrema[-1][0]] if c.extrema else c.stiffness[0]
    return float(np.clip(ex.ring.nfl_from_stiffness(k_dip), 0, 1)) + 0.05


# ------------------------------------------------------- 2. constant levels
def bench_static(names, levels):
    print('\n2. Constant stiffness levels, sensor model on, window 0.15 s, monotone part')
    ring = presets.ring_experiment(1).ring
    k_range = ring.stiffness(1.0) - ring.stiffness(0.0)
    for name in names:
        ex = presets.get(name)
        est = estimator(ex)
        lo = monotone_nfl(est, ex)
        errs, ferrs, berrs = [], [], []
        for nfl in np.linspace(lo, 1.0, levels):
            est._prior = None
            chunks, tt, tn = simulate(ex, [0.0], [nfl], 0.6)
            out = []
            for c in chunks:
                out += est.push(c)
            K = ex.ring.stiffness(nfl)
            for e in out[-6:]:
                errs.append(e.stiffness - K)
                ferrs.append(e.grip_force - ex.ring.grip_force(nfl))
            # baseline: raw FFT peak of the last window + the same inversion
            x = np.concatenate([c.samples for c in chunks[-3:]]).astype(float)
            spec = np.abs(np.fft.rfft(x - x.mean()))
            kk = int(np.argmax(spec[1:])) + 1
            wb = 2 * np.pi * kk * FS / len(x)
            tone = estimate_tone(x, FS)
            rb = invert(est.builder.table, wb, 1.0, tone.amplitude, tone.amplitude_variance)
            berrs.append(rb.stiffness - K)
        rms = math.sqrt(np.mean(np.square(errs)))
        frms = math.sqrt(np.mean(np.square(ferrs)))
        brms = math.sqrt(np.mean(np.square(berrs)))
        line(f'{name}: stiffness RMS (NFL {lo:.2f}..1, {levels} levels)',
             f'{rms:.1f} N/m = {100 * rms / k_range:.2f} %', '<= 5 %',
             f'(FFT peak: {100 * brms / k_range:.1f} %)', rms / k_range <= 0.05)
        line(f'{name}: grip force RMS', f'{frms:.3f} N', '<= 0.3 N', '', frms <= 0.3)
        est.close()


# ------------------------------------------------------------ 3. tracking
def bench_tracking(names, duration):
    print(f'\n3. Tracking a 2 Hz grip modulation ({duration:g} s), monotone part, error at the stamp')
    for name in names:
        ex = presets.get(name)
        span = ex.ring.stiffness(1.0) - ex.ring.stiffness(0.0)
        for depth in ('+-0.15 NFL', 'full monotone span'):
            res = {}
            for track in (True, False):
                est = estimator(ex, track_dynamics=track)
                lo = monotone_nfl(est, ex)
                centre = 0.5 * (lo + 1.0)
                amp = 0.15 if depth.startswith('+-') else 0.5 * (1.0 - lo) - 0.02
                ts = np.arange(0.0, duration + 1e-9, 0.01)
                chunks, tt, tn = simulate(ex, list(ts), list(centre + amp * np.sin(2 * np.pi * 2.0 * ts)),
                                          duration, seed=3)
                out = []
                for c in chunks:
                    out += est.push(c)
                t = np.array([e.stamp for e in out])
                use = t > t[0] + 0.5
                f = np.array([e.grip_force for e in out])[use]
                k = np.array([e.stiffness for e in out])[use]
                ft = ex.ring.full_scale_force * np.interp(t[use], tt, tn)
                kt = ex.ring.stiffness(np.interp(t[use], tt, tn))
                res[track] = (math.sqrt(np.mean((f - ft) ** 2)), math.sqrt(np.mean((k - kt) ** 2)),
                              float(np.mean([e.valid for e in out])), centre, amp)
                est.close()
            (f1, k1, v1, c, a), (f0, k0, v0, *_) = res[True], res[False]
            line(f'{name}: grip RMS, NFL {c:.2f} +- {a:.2f}', f'{f1:.3f} N', '<= 0.3 N',
                 f'(mean-speed baseline: {f0:.3f} N)', f1 <= 0.3)
            line(f'{name}: stiffness RMS, same', f'{100 * k1 / span:.2f} %', '<= 5 %',
                 f'(baseline: {100 * k0 / span:.2f} %)', k1 / span <= 0.05)
            line(f'{name}: valid fraction, same', f'{v1:.2f}', '', f'(baseline: {v0:.2f})')
    print('     why the 2 Hz target is missed at large depth: the motor speed lags the stiffness')
    print('     with its time constant tau = (J + m l^2)/(b + dH/dw) = 30-60 ms; the first-order')
    print('     lag correction leaves ~3.6 rad/s RMS even with the exact speed (ring #2, NFL')
    print('     0.55 +- 0.3), i.e. ~0.2 N, and the sweep rate needed for it is noisy (README).')


# -------------------------------------------------------------- 4. latency
def bench_latency(dds, seconds):
    print('\n4. Latency')
    ex = presets.ring_experiment(2)
    est = estimator(ex)
    chunks, _, _ = simulate(ex, [0.0], [0.6], 2.0)
    times = []
    for c in chunks:
        t0 = time.perf_counter()
        n = len(est.push(c))
        if n:
            times.append((time.perf_counter() - t0) / n)
    est.close()
    line('processing per window (offline, mean / max)',
         f'{1e3 * np.mean(times):.1f} / {1e3 * np.max(times):.1f} ms', '<= 100 ms', '',
         np.max(times) <= 0.1)
    if dds:
        bench_dds(seconds)


def bench_dds(seconds):
    import rclpy
    from ring_sensor_msgs.msg import StiffnessEstimate
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    env = dict(os.environ, ROS_DOMAIN_ID=str(90 + os.getpid() % 9),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_LOG_DIR=tempfile.mkdtemp())
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOG_DIR')})
    lib = os.path.join(ROOT, 'install')
    ring = subprocess.Popen([os.path.join(lib, 'ring_sensor_sim/lib/ring_sensor_sim/ring_node'),
                             '--ros-args', '-p', f'off_balance_mass:={OFF_BALANCE_SETTINGS[1][0]!r}',
                             '-p', f'eccentricity:={OFF_BALANCE_SETTINGS[1][1]!r}',
                             '-p', 'normalized_force_level:=0.6'], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    est = subprocess.Popen([os.path.join(lib, 'ring_sensor_estimator/lib/ring_sensor_estimator/estimator_node'),
                            '--ros-args', '-p', 'source_node:=/ring_node'], env=env, start_new_session=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    lat = []
    try:
        rclpy.init()
        node = rclpy.create_node('latency_probe')
        node.create_subscription(StiffnessEstimate, 'estimate', lambda m: lat.append(
            node.get_clock().now().nanoseconds * 1e-9 - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9))
            if m.valid else None, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        end = time.monotonic() + seconds + 15.0
        while time.monotonic() < end and len(lat) < seconds * 20:
            rclpy.spin_once(node, timeout_sec=0.05)
        node.destroy_node()
        rclpy.shutdown()
    finally:
        for p in (est, ring):
            try:
                os.killpg(p.pid, signal.SIGINT)
                p.wait(10)
            except Exception:
                os.killpg(p.pid, signal.SIGKILL)
    if lat:
        lat = np.array(lat)
        steady = lat[100:] if lat.size > 200 else lat    # after the startup table rebuilds (5 s)
        line(f'DDS: last sample -> estimate, steady (n={steady.size})',
             f'{1e3 * np.median(steady):.0f} / {1e3 * np.percentile(steady, 99):.0f} ms', '<= 100 ms',
             '(median / p99; incl. waiting for the chunk)', np.percentile(steady, 99) <= 0.1)
        line(f'DDS: same, incl. the first 5 s (n={lat.size})',
             f'{1e3 * np.median(lat):.0f} / {1e3 * np.max(lat):.0f} ms', '', '(median / max: the '
             'startup table builds compete for the 2 cores)')
    else:
        print('  DDS: no valid estimates received')


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true', help='fewer trials / levels / seconds')
    ap.add_argument('--dds', action='store_true', help='also measure latency over DDS (needs install/)')
    args = ap.parse_args()
    print(f'estimator benchmark; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    names = ['ring1', 'ring2', 'optimum']
    bench_crb(100 if args.quick else 400)
    bench_static(names, 4 if args.quick else 8)
    bench_tracking(names, 2.0 if args.quick else 4.0)
    bench_latency(args.dds, 5 if args.quick else 20)


if __name__ == '__main__':
    main()
