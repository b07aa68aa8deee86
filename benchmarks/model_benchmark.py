#!/usr/bin/env python3
"""Benchmark of ring_sensor_sim.model against the issue-3 performance targets.

Prints measured vs target, side by side with a baseline:

1. Table 7 design optimization (240 designs x 40 NFL levels = 9600 spin-ups of 2 s):
   full-ODE path (target <= 60 s) and the whole optimization end to end (target <= 10 s),
   both with the default (hybrid-free) ODE and with method='hybrid'.
2. One ODE solve vs scipy solve_ivp LSODA at equal accuracy (0.1 % settled-speed error
   against a scipy DOP853 rtol 1e-10 reference) on a sample of the same solves spread
   over the grid (default 48: every voltage, mass and eccentricity of Table 7 and 48
   distinct NFL levels; LSODA side ~10-20 s) (target >= 100x).
3. Steady-state (energy balance) map of 100,000 configurations (target < 1 s), baseline:
   numpy.roots on the same quintic per configuration.
4. Streaming Simulator at 10 kHz in chunks of 100 samples (target < 30 % of a core).

Usage: python benchmarks/model_benchmark.py [--sample N] [--quick]
(PYTHONPATH must contain ring_sensor_sim, e.g. source scripts/env.sh). The numbers are
noisy when other processes share the cores; the load average is printed.
"""

import argparse
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), 'ring_sensor_sim'))

from scipy.integrate import ode, solve_ivp  # noqa: E402

from ring_sensor_sim.model import (Configuration, RingParams, MotorParams, Simulator,  # noqa: E402
                                   spin_up_batch, steady_map, studies)


def line(name, measured, target, baseline='', ok=None):
    flag = '' if ok is None else ('  OK' if ok else '  MISSED')
    print(f'  {name:<44s} {measured:>22s}   target {target:<12s} {baseline}{flag}')


def eq9(t, y, p):
    V, m, l, M, K, C, g, b, J = p
    x, v, th, om = y
    tau = V * g - b * om
    inertia = m * l * l + J
    s = math.sin(th)
    mls = m * l * s
    ax = (mls / inertia * tau + m * l * om * om * math.cos(th) - K * x - C * v) / (m + M - mls * mls / inertia)
    return [v, ax, om, (tau + mls * ax) / inertia]


def pvec(c):
    mo = c.motor
    return (c.voltage, c.off_balance_mass, c.eccentricity, c.system_mass, c.stiffness,
            c.damping, mo.torque_gain(), mo.speed_damping(), mo.rotor_inertia)


def dop853_reference(c, T=2.0, w=0.2):
    r = ode(eq9).set_integrator('dop853', rtol=1e-10, atol=1e-12, nsteps=10 ** 8)
    r.set_initial_value([0.0, 0.0, 0.0, 0.0], 0.0).set_f_params(pvec(c))
    th1 = r.integrate(T - w)[2]
    th2 = r.integrate(T)[2]
    return (th2 - th1) / w


def lsoda(c, rtol, T=2.0, w=0.2):
    p = pvec(c)
    t0 = time.process_time()
    sol = solve_ivp(eq9, (0.0, T), [0.0, 0.0, 0.0, 0.0], method='LSODA', rtol=rtol,
                    atol=rtol * 1e-3, t_eval=[T - w, T], args=(p,))
    dt = time.process_time() - t0
    th = sol.y[2]
    return (th[1] - th[0]) / w, dt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--sample', type=int, default=48,
                    help='solves in the LSODA comparison (>= 2, spread over the grid; default 48)')
    ap.add_argument('--quick', action='store_true', help='skip the LSODA tolerance scan')
    args = ap.parse_args()
    if args.sample < 2:
        ap.error('--sample must be >= 2')
    print(f'cores: {os.cpu_count()}   load average: {os.getloadavg()}   '
          f'numba threads: {__import__("numba").get_num_threads()}')

    # warm-up (numba cache load / compile) outside the timings
    ring = RingParams()
    c0 = Configuration(voltage=0.5, off_balance_mass=2e-3, eccentricity=2.5e-3,
                       system_mass=ring.system_mass, stiffness=500.0, damping=3.0)
    t0 = time.perf_counter()
    spin_up_batch(configs=[c0, c0], duration=0.01)
    spin_up_batch(configs=[c0], duration=0.01)
    steady_map(voltage=np.ones(300), off_balance_mass=1e-3, eccentricity=2e-3, system_mass=0.02,
               stiffness=1000.0, damping=0.3)
    Simulator(c0).advance(10)
    print(f'warm-up (numba cache load or compile): {time.perf_counter() - t0:.2f} s')

    # 1. optimization ---------------------------------------------------------
    print('\n1. Table 7 optimization: 240 designs x 40 NFL levels, 2 s spin-ups (9600 solves)')
    t0 = time.perf_counter()
    r_ode = studies.optimize(method='ode')
    t_ode = time.perf_counter() - t0
    t0 = time.perf_counter()
    r_hyb = studies.optimize(method='hybrid')
    t_hyb = time.perf_counter() - t0
    n_ode_hyb = int(np.count_nonzero(studies.evaluate_designs(
        r_hyb.voltage, r_hyb.off_balance_mass, r_hyb.eccentricity, method='energy')['n_stable'] != 1))
    line('full-ODE path (every point integrated)', f'{t_ode:.2f} s', '<= 60 s',
         '(thesis: 4 h 21 min, MATLAB ode15s)', t_ode <= 60)
    line('end to end, method=ode', f'{t_ode:.2f} s', '<= 10 s', '', t_ode <= 10)
    line('end to end, method=hybrid', f'{t_hyb:.3f} s', '<= 10 s',
         f'(ODE only at {n_ode_hyb} multi-stable points)', t_hyb <= 10)
    b = r_ode.design(r_ode.best)
    bh = r_hyb.design(r_hyb.best)
    print(f'  optimum (ode):    V={b["voltage"]:.3f} V m={b["off_balance_mass"]*1e3:.4g} g '
          f'l={b["eccentricity"]*1e3:.3g} mm  {b["sensitivity_rpm_per_newton"]:.1f} rpm/N  '
          f'{b["g_force"]:.3f} g  r={b["correlation"]:.3f}')
    print(f'  optimum (hybrid): index {bh["index"]} (ode: {b["index"]}); max speed difference '
          f'hybrid vs ode {np.nanmax(np.abs(r_hyb.speed / r_ode.speed - 1)) * 100:.2f} %')

    # 2. per-solve vs LSODA -----------------------------------------------------
    print(f'\n2. one ODE solve vs scipy LSODA at equal accuracy ({args.sample} solves of the same grid;'
          ' CPU time of one thread, both sides)')
    rng = np.random.default_rng(0)
    # stratified sample: designs evenly spaced over the 240 (every V, m, l value occurs),
    # NFL levels evenly spaced over 0..1 in a shuffled order (a Latin-hypercube pairing)
    n_s = args.sample
    di = np.round(np.linspace(0, r_ode.n_designs - 1, n_s)).astype(int)
    nj = rng.permutation(np.round(np.linspace(0, r_ode.nfl.size - 1, n_s)).astype(int))
    configs = []
    for i, j in zip(di, nj):
        configs.append(Configuration(voltage=r_ode.voltage[i], off_balance_mass=r_ode.off_balance_mass[i],
                                     eccentricity=r_ode.eccentricity[i], system_mass=ring.system_mass,
                                     stiffness=float(ring.stiffness(r_ode.nfl[j])),
                                     damping=float(ring.skin_damping(r_ode.nfl[j]))))
    sv = np.array([[c.voltage, c.off_balance_mass, c.eccentricity, c.stiffness] for c in configs])
    print(f'  sample: {len(configs)} solves, {np.unique(di).size} designs '
          f'({np.unique(sv[:, 0]).size} voltages, {np.unique(sv[:, 1]).size} masses, '
          f'{np.unique(sv[:, 2]).size} eccentricities), {np.unique(nj).size} NFL levels, '
          f'K {sv[:, 3].min():.0f}..{sv[:, 3].max():.0f} N/m')
    t0 = time.perf_counter()
    ref = np.array([dop853_reference(c) for c in configs])
    print(f'  reference: scipy DOP853 (Fortran dopri853 via scipy.integrate.ode), rtol 1e-10: '
          f'{(time.perf_counter() - t0) / len(configs):.3f} s per solve')
    ours = {}
    for label, kw in (('default (24 steps/rev, max 0.5 ms)', {}),
                      ('equal accuracy (12 steps/rev, max 1 ms)',
                       {'steps_per_revolution': 12, 'max_step': 1e-3})):
        dt = np.inf
        for _ in range(5):
            t0 = time.process_time()
            rr = spin_up_batch(configs=configs, parallel=False, **kw)
            dt = min(dt, (time.process_time() - t0) / len(configs))
        err = np.max(np.abs(rr.settled_speed / ref - 1))
        ours[label] = (dt, err)
        line(f'ours {label}', f'{dt * 1e3:.3f} ms/solve', '', f'max error {err * 100:.4f} %')
    rtols = [1e-4] if args.quick else [1e-3, 1e-4, 1e-5, 1e-6, 1e-7]
    chosen = None
    t_lsoda = time.perf_counter()
    for rtol in rtols:
        res = [lsoda(c, rtol) for c in configs]
        err = np.max(np.abs(np.array([r[0] for r in res]) / ref - 1))
        dt = np.mean([r[1] for r in res])
        print(f'  LSODA rtol {rtol:g}: {dt * 1e3:9.1f} ms/solve   max error {err * 100:.4f} %')
        if err <= 1e-3:
            chosen = (rtol, dt, err)
            break
    if chosen is None:
        chosen = (rtols[-1], dt, err)
    rtol, dt_l, err_l = chosen
    print(f'  LSODA side: {len(rtols[:rtols.index(rtol) + 1])} tolerance(s) x {len(configs)} solves '
          f'in {time.perf_counter() - t_lsoda:.1f} s wall')
    for label, (dt, err) in ours.items():
        ratio = dt_l / dt
        line(f'speed-up vs LSODA rtol {rtol:g} [{label.split(" (")[0]}]', f'{ratio:.0f}x', '>= 100x',
             f'(LSODA {dt_l * 1e3:.1f} ms, err {err_l * 100:.3f} %; ours err {err * 100:.4f} %)',
             ratio >= 100 and err <= 1e-3)

    # 3. steady map ---------------------------------------------------------
    print('\n3. energy-balance steady-state map')
    n = 100_000
    V = rng.uniform(0.3, 2.5, n)
    m = rng.uniform(0.1e-3, 2.5e-3, n)
    l = rng.uniform(0.5e-3, 4.5e-3, n)
    M = rng.uniform(10e-3, 35e-3, n)
    K = np.exp(rng.uniform(np.log(20.0), np.log(15000.0), n))
    Cz = rng.uniform(0.01, 0.9, n)
    C = 2 * Cz * np.sqrt(K * (M + m))
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        mp = steady_map(voltage=V, off_balance_mass=m, eccentricity=l, system_mass=M,
                        stiffness=K, damping=C, max_roots=5)
        best = min(best, time.perf_counter() - t0)
    # baseline: numpy.roots of the same quintic, per configuration (sample, extrapolated)
    mo = MotorParams()
    nb = 2000
    t0 = time.perf_counter()
    agree = 0
    for i in range(nb):
        a, bb = V[i] * mo.torque_gain(), mo.speed_damping()
        Mt = M[i] + m[i]
        q = C[i] ** 2 - 2 * K[i] * Mt
        c5 = -(bb * Mt ** 2 + 0.5 * C[i] * (m[i] * l[i]) ** 2)
        coeffs = [c5, a * Mt ** 2, -bb * q, a * q, -bb * K[i] ** 2, a * K[i] ** 2]
        rts = np.roots(coeffs)
        rr = np.sort(rts[(np.abs(rts.imag) < 1e-6 * np.abs(rts.real) + 1e-9) & (rts.real > 0)
                         & (rts.real <= a / bb * 1.0000001)].real)
        got = mp.speeds[i][np.isfinite(mp.speeds[i])]
        agree += int(rr.size == got.size and np.allclose(rr, got, rtol=1e-6))
    t_base = (time.perf_counter() - t0) / nb * n
    line(f'steady_map, {n} configurations', f'{best:.3f} s', '< 1 s',
         f'(numpy.roots loop: {t_base:.1f} s extrapolated; same roots in {agree}/{nb})', best < 1.0)
    print(f'  roots per configuration: {np.bincount(mp.n_roots)}')

    # 4. streaming ------------------------------------------------------------
    print('\n4. streaming Simulator, 10 kHz, chunks of 100 samples')
    sim = Simulator(c0, sample_rate=10_000.0)
    sim_t = 10.0
    chunks = int(sim_t * 10_000 / 100)
    t0 = time.process_time()
    w0 = time.perf_counter()
    for _ in range(chunks):
        sim.advance(100)
    cpu = time.process_time() - t0
    wall = time.perf_counter() - w0
    line('CPU per simulated second', f'{cpu / sim_t * 100:.2f} % of a core', '< 30 %',
         f'(wall {wall / sim_t * 1e3:.1f} ms per s)', cpu / sim_t < 0.3)


if __name__ == '__main__':
    main()
