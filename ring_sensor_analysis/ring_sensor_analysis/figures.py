"""Redraw the thesis's figures (model-notes section 8) from bags, plus a comparison report.

    ros2 run ring_sensor_analysis figures --bags bags/ --out figures/

Every figure is written as PNG and SVG; ``report.md`` puts the thesis's reported numbers
beside ours and explains the differences; ``results.json`` holds every number the
figures and the report use (machine-readable).

Where the data come from:

* **Bags** (``--bags``: a directory of bags or bag paths): the experiment side of every
  figure. The experiment is recognized from the bag's ``custom_data`` (written by
  ``run_experiment``) or its directory name (``beam1`` ... ``ring2``, ``motor``);
  topics are found by type, so DAQ bags work too. Speed and vibration amplitude come
  from the accelerometer with the estimator's spectral module
  (``ring_sensor_estimator.core.spectral``), as the thesis took them from its
  accelerometer (and a stroboscope, the ``motor_state`` topic).
* **The model library** (``ring_sensor_sim.model.studies``) only where a figure shows a
  simulation curve (the thesis's "simulation" lines) or is a pure model study
  (sensitivity Figures 35-38, optimization Table 8 and Figures 45-47).

A figure whose data are missing (no bag of that experiment, or a topic missing from a
bag) is skipped with a line saying what is missing; the report lists the skipped ones.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import re
import sys
import time
import traceback

import numpy as np

from . import analysis
from .analysis import MissingData
from .progress import Progress

from ring_sensor_sim.model import G   # the thesis's g [m/s^2] (one home: the model)
RPM = 60.0 / (2.0 * math.pi)

#: Numbers the thesis reports (text, captions, tables), with where they are stated.
THESIS = {
    'table5_rpm': (9553, 'Table 5 / Fig. 11'),
    'table5_free_current_mA': (15, 'Table 5'),
    'table5_stall_current_mA': (127, 'Table 5 / Fig. 13'),
    'fig11_settling_s': (0.2, 'Fig. 11 caption'),
    'fig12_max_torque_Nmm': (0.1716, 'Fig. 12 caption'),
    'fig12_max_power_mW': (43, 'Fig. 12 caption'),
    'fig13_max_efficiency_pct': (52, 'Fig. 13 caption'),
    'table2': {1.5: (9700, 17.5, 120), 3.0: (18420, 22, 260), 5.0: (31900, 32.1, 420)},
    'exp1_min_speed_rpm_sim': (3000, 'section 3.1.1'),
    'exp1_min_speed_rpm_exp': (2800, 'section 3.1.1'),
    'exp1_min_speed_stiffness': (3000, 'section 3.1.1'),
    'exp1_resonance_speed': (325, 'section 3.1.1 / Fig. 26'),
    'exp1_resonance_stiffness_fig27': (1500, 'Fig. 27/28 captions (saturated > 6 g)'),
    'table8': (0.5, 2.0e-3, 2.5e-3),
    'table8_index': 20,
    'opt_rpm_per_newton': (125.6, 'section 3.2.3'),
    'opt_g_force': (0.38, 'section 3.2.3'),
    'opt_speed_range_rpm': ((1450, 2455), 'section 3.2.3'),
    'opt_stiffness_at_min': (280, 'section 3.2.3'),
    'opt_correlation': (0.952, 'section 3.2.3 / Fig. 47'),
    'ring_max_force': {1: 4.5, 2: 6.0},
}

EXPERIMENT_RE = re.compile(r'(beam[123]|ring[12]|motor)')


# ----------------------------------------------------------------------- helpers
def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    plt.rcParams.update({'figure.dpi': 100, 'savefig.dpi': 110, 'axes.grid': True,
                         'grid.alpha': 0.3, 'font.size': 9, 'legend.fontsize': 8,
                         'svg.fonttype': 'none'})
    return plt


def _envelope(t, y, n_bins=1500):
    """Min/max envelope of a long trace (for plotting without millions of points)."""
    t = np.asarray(t)
    y = np.asarray(y)
    if y.size <= 2 * n_bins:
        return t, y
    k = y.size // n_bins
    m = k * n_bins
    yb = y[:m].reshape(n_bins, k)
    tb = t[:m].reshape(n_bins, k)[:, 0]
    lo = np.nanmin(yb, axis=1)
    hi = np.nanmax(yb, axis=1)
    return np.repeat(tb, 2), np.column_stack([lo, hi]).ravel()


def _rpm_axis(ax, which='y'):
    """Secondary axis in rpm for an axis in rad/s."""
    f = (lambda w: w * RPM, lambda r: r / RPM)
    return ax.secondary_yaxis('right', functions=f) if which == 'y' else \
        ax.secondary_xaxis('top', functions=f)


def _label_sim(rec):
    return 'simulated rig (bag, sensor model on)' if rec.simulated else 'recorded (bag)'


class Context:
    """Loaded bags, cached analyses and the model's studies, shared by the figures."""

    def __init__(self, bag_paths, out, progress=None, namespace=None):
        self.out = pathlib.Path(out)
        self.recs = {}            # experiment -> Recording
        self.unknown = []         # recordings of no known experiment
        self.notes = []
        self.skipped = []         # (figure id, reason)
        self.written = []         # (figure id, title, files)
        self.results = {}
        self.progress = progress
        self._cache = {}
        self.namespace = namespace
        self.bag_paths = list(bag_paths)

    def load(self):
        for path in self.bag_paths:
            try:
                rec = analysis.load(path, namespace=self.namespace)
            except Exception as exc:
                self.notes.append(f'could not read bag {path}: {exc}')
                continue
            exp = rec.experiment
            if not exp:
                m = EXPERIMENT_RE.search(rec.name)
                exp = m.group(1) if m else ''
                if exp:
                    rec.custom.setdefault('experiment', exp)
            for n in rec.notes:
                self.notes.append(f'{rec.name}: {n}')
            if exp and exp not in self.recs:
                self.recs[exp] = rec
            elif exp:
                self.notes.append(f'{rec.name}: a second {exp} bag; using {self.recs[exp].name}')
            else:
                self.unknown.append(rec)
            self.tick()

    def tick(self):
        if self.progress:
            self.progress.update()

    def rec(self, exp):
        rec = self.recs.get(exp)
        if rec is None:
            raise MissingData(f'no {exp} bag among the inputs')
        return rec

    def cached(self, key, fn):
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    # ------------------------------------------------------------- model / config
    def experiment_config(self, exp):
        """(voltage, off_balance_mass, eccentricity) of a bag: its stored configuration,
        else the thesis preset of that experiment."""
        from ring_sensor_sim.model import presets
        rec = self.recs.get(exp)
        cfg = rec.config() if rec is not None else {}
        if exp.startswith('beam'):
            p = presets.beam_experiment(int(exp[4:]))
        elif exp.startswith('ring'):
            p = presets.ring_experiment(int(exp[4:]))
        else:
            p = None
        V = cfg.get('voltage', getattr(p, 'voltage', math.nan))
        m = cfg.get('off_balance_mass', getattr(p, 'off_balance_mass', math.nan))
        l = cfg.get('eccentricity', getattr(p, 'eccentricity', math.nan))
        if rec is not None and rec.motor is not None and np.isfinite(rec.motor['voltage']).any():
            V = float(np.nanmedian(rec.motor['voltage']))
        return float(V), float(m), float(l)

    def levels(self, exp):
        """Per stiffness level results of a beam bag (spectral speed and amplitude)."""
        def compute():
            from ring_sensor_sim.model import MotorParams
            rec = self.rec(exp)
            V, _, _ = self.experiment_config(exp)
            w_max = 1.25 * MotorParams().free_speed(V)
            return analysis.level_results(rec, w_max=w_max, settle=2.0, window=0.5, hop=2.0)
        return self.cached(('levels', exp), compute)

    def segment_track(self, exp, seg):
        """0.1 s-window speed/amplitude track of one stiffness level: every 0.1 s over the
        first 2 s (spin-up), every 1 s after (steady). Shared by Figs. 23 and 25."""
        def compute():
            from ring_sensor_sim.model import MotorParams
            rec = self.rec(exp)
            V, _, _ = self.experiment_config(exp)
            w_max = 1.25 * MotorParams().free_speed(V)
            t_split = min(seg.t_start + 2.0, seg.t_end)
            a = analysis.tone_track(rec.accel, seg.t_start, t_split, 0.1, w_max, hop=0.1,
                                    w_min=40.0)
            b = analysis.tone_track(rec.accel, t_split, seg.t_end, 0.1, w_max, hop=1.0,
                                    w_min=40.0)
            return {k: np.concatenate([a[k], b[k]]) for k in a}
        return self.cached(('segtrack', exp, seg.index), compute)

    def beam_model(self, exp, stiffness):
        from ring_sensor_sim.model import studies
        key = ('beam_model', exp, tuple(np.round(stiffness, 6)))
        return self.cached(key, lambda: studies.beam_sweep(
            self._beam_experiment(exp), stiffness=np.asarray(stiffness), method='ode',
            store_trace=True))

    def beam_model_dense(self, exp):
        from ring_sensor_sim.model import studies
        K = np.geomspace(250.0, 12000.0, 80)
        return self.cached(('beam_dense', exp), lambda: studies.beam_sweep(
            self._beam_experiment(exp), stiffness=K, method='hybrid', store_trace=False))

    def _beam_experiment(self, exp):
        import dataclasses as dc
        from ring_sensor_sim.model import presets
        p = presets.beam_experiment(int(exp[4:]))
        V, m, l = self.experiment_config(exp)
        return dc.replace(p, voltage=V, off_balance_mass=m, eccentricity=l)

    # ------------------------------------------------------------------- saving
    def save(self, fig, fig_id, title):
        plt = _plt()
        self.out.mkdir(parents=True, exist_ok=True)
        files = []
        for ext in ('png', 'svg'):
            f = self.out / f'{fig_id}.{ext}'
            fig.savefig(f, bbox_inches='tight')
            files.append(f.name)
        plt.close(fig)
        self.written.append((fig_id, title, files))


# ------------------------------------------------------------------------ motor
def _motor_runs(rec):
    rec.require('motor')
    m = rec.motor
    V = m['voltage']
    edges = np.flatnonzero(np.abs(np.diff(V)) > 1e-6) + 1
    # a reset to rest also starts a run: speed drops to ~0
    w = np.nan_to_num(m['speed'])
    drops = np.flatnonzero((w[1:] < 0.05 * np.max(np.abs(w))) & (w[:-1] > 0.2 * np.max(np.abs(w)))) + 1
    cuts = np.unique(np.concatenate([[0], edges, drops, [len(V)]]))
    runs = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b - a < 10:
            continue
        runs.append(dict(voltage=float(np.median(V[a:b])), t=m['t'][a:b] - m['t'][a],
                         speed=m['speed'][a:b], current=m['current'][a:b],
                         torque=m['torque'][a:b]))
    if not runs:
        raise MissingData(f'bag {rec.name}: no motor run found in motor_state')
    return runs


def motor_numbers(ctx):
    rec = ctx.rec('motor')
    out = []
    for r in _motor_runs(rec):
        w = r['speed']
        wf = float(np.mean(w[-max(len(w) // 10, 1):]))
        outside = np.abs(w - wf) > 0.02 * wf
        settle = float(r['t'][np.flatnonzero(outside)[-1] + 1]) if outside.any() else 0.0
        power = r['torque'] * w
        cur = r['current']
        with np.errstate(divide='ignore', invalid='ignore'):
            eff = np.where(cur > 0, power / (r['voltage'] * cur), np.nan)
        i63 = np.flatnonzero(w >= (1 - math.exp(-1)) * wf)
        out.append(dict(voltage=r['voltage'], free_speed=wf, free_speed_rpm=wf * RPM,
                        free_current=float(np.mean(cur[-max(len(cur) // 10, 1):])),
                        stall_current=float(np.nanmax(cur)), max_torque=float(np.nanmax(r['torque'])),
                        max_power=float(np.nanmax(power)), max_efficiency=float(np.nanmax(eff)),
                        settling_time_2pct=settle,
                        time_constant=float(r['t'][i63[0]]) if i63.size else math.nan))
    ctx.results['motor'] = out
    return out


def fig_motor(ctx):
    plt = _plt()
    rec = ctx.rec('motor')
    runs = _motor_runs(rec)
    nums = motor_numbers(ctx)
    # Figure 11: speed vs time
    fig, ax = plt.subplots(figsize=(6.4, 4))
    for r, n in zip(runs, nums):
        sel = r['t'] <= 0.6
        ax.plot(r['t'][sel], r['speed'][sel], label=f"{r['voltage']:.1f} V: {n['free_speed_rpm']:.0f} rpm, "
                f"2 % settling {n['settling_time_2pct']:.3f} s")
    ax.set_xlabel('time [s]')
    ax.set_ylabel('motor speed [rad/s]')
    _rpm_axis(ax).set_ylabel('[rpm]')
    ax.set_title('Fig. 11: unloaded motor spin-up from rest (m = 0)\n' + _label_sim(rec)
                 + f'; thesis: 9553 rpm at 1.5 V, settling ~0.2 s')
    ax.legend()
    ctx.save(fig, 'fig11_motor_speed_vs_time', 'Motor velocity characteristic curve')
    # Figures 12, 13 at 1.5 V (the thesis's voltage)
    r = min(runs, key=lambda r: abs(r['voltage'] - 1.5))
    w = r['speed']
    order = np.argsort(w)
    w_s = w[order]
    tau = r['torque'][order]
    cur = r['current'][order]
    power = tau * w_s
    with np.errstate(divide='ignore', invalid='ignore'):
        eff = np.where(cur > 0, power / (r['voltage'] * cur), np.nan)
    fig, ax = plt.subplots(figsize=(6.4, 4))
    ax.plot(w_s, tau * 1e3, 'C0', label='torque (Eq. 7) [N mm]')
    ax.set_xlabel('motor speed [rad/s]')
    ax.set_ylabel('torque [N mm]', color='C0')
    ax2 = ax.twinx()
    ax2.plot(w_s, power * 1e3, 'C3', label='mechanical power [mW]')
    ax2.set_ylabel('power tau*omega [mW]', color='C3')
    ax2.grid(False)
    ax.axhline(THESIS['fig12_max_torque_Nmm'][0], color='C0', ls=':', lw=1,
               label='thesis max torque 0.1716 N mm')
    ax2.axhline(THESIS['fig12_max_power_mW'][0], color='C3', ls=':', lw=1,
                label='thesis power peak 43 mW')
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc='lower center')
    ax.set_title(f"Fig. 12: torque and power vs speed at {r['voltage']:.1f} V\n"
                 f"(from the spin-up in the motor bag; ours: {nums[runs.index(r)]['max_torque'] * 1e3:.4f} N mm, "
                 f"{nums[runs.index(r)]['max_power'] * 1e3:.1f} mW)")
    ctx.save(fig, 'fig12_motor_torque_power', 'Torque and power characteristic curves')
    fig, ax = plt.subplots(figsize=(6.4, 4))
    ax.plot(w_s, 100 * eff, 'C2', label='efficiency tau*omega/(V I)')
    ax.set_xlabel('motor speed [rad/s]')
    ax.set_ylabel('efficiency [%]', color='C2')
    ax2 = ax.twinx()
    ax2.plot(w_s, cur * 1e3, 'C1', label='current [mA]')
    ax2.set_ylabel('current [mA]', color='C1')
    ax2.grid(False)
    ax.axhline(THESIS['fig13_max_efficiency_pct'][0], color='C2', ls=':', lw=1,
               label='thesis efficiency peak 52 %')
    ax2.axhline(THESIS['table5_stall_current_mA'][0], color='C1', ls=':', lw=1,
                label='thesis max current 127 mA')
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc='center left')
    n = nums[runs.index(r)]
    ax.set_title(f"Fig. 13: efficiency and current vs speed at {r['voltage']:.1f} V\n"
                 f"(ours: efficiency peak {100 * n['max_efficiency']:.1f} %, "
                 f"max current {1e3 * n['stall_current']:.1f} mA)")
    ctx.save(fig, 'fig13_motor_efficiency_current', 'Efficiency and current characteristic curves')


# ------------------------------------------------------------------------- beam
def _beam_arrays(ctx, exp):
    res = ctx.levels(exp)
    K = np.array([r.segment.stiffness for r in res])
    d = dict(K=K, speed=np.array([r.speed for r in res]),
             speed_std=np.array([r.speed_std for r in res]),
             strobe=np.array([r.strobe_speed for r in res]),
             amp=np.array([r.amplitude for r in res]),
             peak=np.array([r.peak_accel for r in res]),
             M=np.array([r.segment.system_mass for r in res]),
             zeta=np.array([r.segment.damping_ratio for r in res]))
    _, m, _ = ctx.experiment_config(exp)
    d['wn'] = np.sqrt(K / (d['M'] + m))
    d['X'] = d['amp'] / d['speed'] ** 2
    return d


def beam_numbers(ctx, exp):
    d = _beam_arrays(ctx, exp)
    model = ctx.beam_model(exp, d['K'])
    i = int(np.nanargmin(d['speed']))
    j = int(np.nanargmin(model['speed']))
    ia = int(np.nanargmax(d['amp']))
    rec = ctx.rec(exp)
    sat_levels = []
    for r in ctx.levels(exp):
        if r.peak_accel >= 0.995 * rec.accel.range > 0:
            sat_levels.append(r.segment.stiffness)
    out = dict(stiffness=d['K'].tolist(), speed=d['speed'].tolist(), strobe=d['strobe'].tolist(),
               amplitude=d['amp'].tolist(), peak_accel=d['peak'].tolist(),
               natural_frequency=d['wn'].tolist(), displacement=d['X'].tolist(),
               model_speed=model['speed'].tolist(),
               model_acceleration=model['acceleration_amplitude'].tolist(),
               min_speed=float(d['speed'][i]), min_speed_rpm=float(d['speed'][i] * RPM),
               min_speed_stiffness=float(d['K'][i]),
               model_min_speed_rpm=float(model['speed'][j] * RPM),
               model_min_speed_stiffness=float(model['stiffness'][j]),
               max_accel_g=float(d['amp'][ia] / G), max_accel_stiffness=float(d['K'][ia]),
               saturated_levels=sat_levels, accel_range=float(rec.accel.range),
               resonance_speed=float(d['speed'][i]),
               speed_over_wn_at_min=float(d['speed'][i] / d['wn'][i]))
    ctx.results.setdefault('beam', {})[exp] = out
    return out


def fig_damping(ctx):
    plt = _plt()
    from ring_sensor_sim.model import BeamParams
    beam = BeamParams()
    fig, ax = plt.subplots(figsize=(6.4, 4))
    K = np.geomspace(250, 12000, 300)
    ax.plot(K, beam.damping_ratio(K), 'k-', label='model interpolation of Fig. 19 (BeamParams)')
    found = False
    for k, exp in enumerate(e for e in ('beam1', 'beam2', 'beam3') if e in ctx.recs):
        rec = ctx.recs[exp]
        if rec.truth is None:
            continue
        segs = analysis.segments(rec)
        ax.plot([s.stiffness for s in segs], [s.damping_ratio for s in segs], 'o', ms=5 - k,
                label=f'{exp}: ground_truth in bag')
        found = True
    if not found:
        plt.close(fig)
        raise MissingData('no beam bag with ground_truth (damping ratio per level)')
    ax.set_xscale('log')
    ax.set_xlabel('beam stiffness K [N/m]')
    ax.set_ylabel('damping ratio zeta [1]')
    ax.set_title('Fig. 19: damping ratio of the 13 beam stiffness levels')
    ax.legend()
    ctx.save(fig, 'fig19_beam_damping_ratio', 'Damping ratio evolution')


def fig_beam_speed(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    d = _beam_arrays(ctx, exp)
    model = ctx.beam_model(exp, d['K'])
    dense = ctx.beam_model_dense(exp)
    nums = beam_numbers(ctx, exp)
    V, m, l = ctx.experiment_config(exp)
    fig, ax = plt.subplots(figsize=(6.8, 4.2))
    roots = np.where(dense['roots_stable'], dense['roots'], np.nan)
    for k in range(roots.shape[1]):
        ax.plot(dense['stiffness'], roots[:, k], '-', color='0.8', lw=1,
                label='model: stable stationary speeds (energy balance)' if k == 0 else None)
    ax.plot(model['stiffness'], model['speed'], 'k-', lw=1.2,
            label='model: 2 s spin-up from rest (ODE), thesis "simulation"')
    ax.errorbar(d['K'], d['speed'], yerr=d['speed_std'], fmt='o', color='C0', ms=5,
                label=f'{_label_sim(rec)}: accelerometer (spectral fit)')
    if np.isfinite(d['strobe']).any():
        ax.plot(d['K'], d['strobe'], 'x', color='C3', label='bag: stroboscope (motor_state)')
    if exp == 'beam1':
        ax.plot([THESIS['exp1_min_speed_stiffness'][0]] * 2,
                [THESIS['exp1_min_speed_rpm_sim'][0] / RPM, THESIS['exp1_min_speed_rpm_exp'][0] / RPM],
                's', mfc='none', color='C2', ms=8,
                label='thesis: minimum 3000 rpm (sim) / 2800 rpm (exp) at 3000 N/m')
    ax.set_xscale('log')
    ax.set_xlabel('beam stiffness K [N/m]')
    ax.set_ylabel('motor speed [rad/s]')
    _rpm_axis(ax).set_ylabel('[rpm]')
    n = exp[4:]
    ax.set_title(f'Fig. {fig_id[3:5]}: experiment #{n}, motor speed vs beam stiffness '
                 f'({V:g} V, m = {m * 1e3:.2f} g, l = {l * 1e3:.2f} mm)\n'
                 f"minimum {nums['min_speed_rpm']:.0f} rpm at {nums['min_speed_stiffness']:.0f} N/m (bag)")
    ax.legend(loc='lower right')
    ctx.save(fig, fig_id, f'Experiment #{n}: speed vs stiffness')


def fig_beam_speed_time(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    d = _beam_arrays(ctx, exp)
    model = ctx.beam_model(exp, d['K'])
    fig, ax = plt.subplots(figsize=(6.8, 4.2))
    cmap = plt.get_cmap('viridis')
    tt = model['trace_time']
    segs = analysis.segments(rec)
    for k, (K, tr) in enumerate(zip(model['stiffness'], model['speed_trace'])):
        c = cmap(k / max(len(segs) - 1, 1))
        ax.plot(tt, tr, '-', color=c, lw=1, label=f'{K:.0f} N/m')
    for k, s in enumerate(segs):
        tr = ctx.segment_track(exp, s)
        c = cmap(k / max(len(segs) - 1, 1))
        ax.plot(tr['t'] - s.t_start, tr['frequency'], '.', color=c, ms=3)
    ax.plot([], [], 'k-', label='model ODE from rest (simulation)')
    ax.plot([], [], 'k.', label='bag: accelerometer, 0.1 s windows')
    ax.set_ylim(bottom=0)
    ax.set_xlabel('time since motor start [s]')
    ax.set_ylabel('motor speed [rad/s]')
    _rpm_axis(ax).set_ylabel('[rpm]')
    ax.set_xlim(0, 2.0)
    ax.set_title(f'Fig. {fig_id[3:5]}: experiment #{exp[4:]}, motor speed vs time from rest '
                 'for each stiffness')
    ax.legend(ncol=3, fontsize=6, loc='lower right')
    ctx.save(fig, fig_id, f'Experiment #{exp[4:]}: speed vs time')


def fig_beam_resonance(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    d = _beam_arrays(ctx, exp)
    model = ctx.beam_model(exp, d['K'])
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(model['frequency_ratio'], model['displacement_amplitude'] * 1e3, 'ks-', ms=4, lw=1,
            label='model: 2 s spin-up (simulation)')
    ax.plot(d['speed'] / d['wn'], d['X'] * 1e3, 'o', color='C0',
            label=f'{_label_sim(rec)}: |X| = |Acc| / w^2 (Eq. 20)')
    for K, x, y in zip(d['K'], d['speed'] / d['wn'], d['X'] * 1e3):
        ax.annotate(f'{K:.0f}', (x, y), fontsize=6, xytext=(3, 3), textcoords='offset points')
    ax.axvline(1.0, color='0.5', ls=':', lw=1)
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.set_xlabel('motor speed / natural frequency  w / wn [1]')
    ax.set_ylabel('vibration displacement amplitude |X| [mm]')
    ax.set_title(f'Fig. {fig_id[3:5]}: experiment #{exp[4:]}, resonance plot (labels: K in N/m)')
    ax.legend()
    ctx.save(fig, fig_id, f'Experiment #{exp[4:]}: resonance analysis')


def fig_beam_displacement(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    segs = analysis.segments(rec)
    fig, ax = plt.subplots(figsize=(6.8, 4.2))
    cmap = plt.get_cmap('viridis')
    for k, s in enumerate(segs):
        tr = ctx.segment_track(exp, s)
        ax.plot(tr['t'] - s.t_start, tr['amplitude'] / tr['frequency'] ** 2 * 1e3, '-',
                color=cmap(k / max(len(segs) - 1, 1)), lw=1, label=f'{s.stiffness:.0f} N/m')
    ax.set_yscale('log')
    ax.set_xlabel('time since motor start [s]')
    ax.set_ylabel('displacement amplitude |Acc|/w^2 [mm]')
    ax.set_title(f'Fig. {fig_id[3:5]}: experiment #{exp[4:]}, vibration displacement amplitude '
                 f'vs time\n({_label_sim(rec)}, 0.1 s windows, Eq. 20)')
    ax.legend(ncol=3, fontsize=6)
    ctx.save(fig, fig_id, f'Experiment #{exp[4:]}: vibration displacement')


def fig_beam_natural(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    d = _beam_arrays(ctx, exp)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(d['K'], d['wn'], 'k^-', ms=4, lw=1, label='natural frequency sqrt(K / (M + m))')
    ax.plot(d['K'], d['speed'], 'o-', color='C0', ms=5, lw=1,
            label=f'motor speed ({_label_sim(rec)})')
    if exp == 'beam1':
        ax.axhline(THESIS['exp1_resonance_speed'][0], color='C2', ls=':',
                   label='thesis: match at ~325 rad/s')
    ax.set_xscale('log')
    ax.set_xlabel('beam stiffness K [N/m]')
    ax.set_ylabel('[rad/s]')
    ax.set_title(f'Fig. {fig_id[3:5]}: experiment #{exp[4:]}, natural frequency and motor speed '
                 '(resonance where they meet)')
    ax.legend()
    ctx.save(fig, fig_id, f'Experiment #{exp[4:]}: natural frequency vs speed')


def fig_beam_accel(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    d = _beam_arrays(ctx, exp)
    model = ctx.beam_model(exp, d['K'])
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(model['stiffness'], model['acceleration_amplitude'] / G, 'ks-', ms=4, lw=1,
            label='model: acceleration amplitude (simulation)')
    ax.plot(d['K'], d['amp'] / G, 'o', color='C0',
            label=f'{_label_sim(rec)}: amplitude of the fundamental (fit, clipped samples masked)')
    ax.plot(d['K'], d['peak'] / G, 'v', color='C1', ms=4, label='bag: peak |a| (clips at range)')
    if rec.accel.range > 0:
        ax.axhline(rec.accel.range / G, color='C3', ls='--', lw=1,
                   label=f'accelerometer range {rec.accel.range / G:.1f} g')
    ax.set_xscale('log')
    ax.set_xlabel('beam stiffness K [N/m]')
    ax.set_ylabel(f'vibration acceleration [g = {G:g} m/s^2]')
    ax.set_title(f'Fig. {fig_id[3:5]}: experiment #{exp[4:]}, vibration acceleration vs stiffness')
    ax.legend(fontsize=7)
    ctx.save(fig, fig_id, f'Experiment #{exp[4:]}: acceleration vs stiffness')


def fig_beam_traces(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    rec.require('accel')
    segs = analysis.segments(rec)
    n = len(segs)
    cols = 4 if n > 6 else min(n, 3)
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 1.9 * rows), sharey=True,
                             squeeze=False)
    a = rec.accel
    for ax, s in zip(axes.ravel(), segs):
        sel = (a.t >= s.t_start) & (a.t < s.t_end)
        t, y = _envelope(a.t[sel] - s.t_start, a.a[sel] / G, 300)
        ax.plot(t, y, lw=0.5, color='C0')
        if a.range > 0:
            for sgn in (1, -1):
                ax.axhline(sgn * a.range / G, color='C3', ls='--', lw=0.7)
        ax.set_title(f'K = {s.stiffness:.0f} N/m', fontsize=8)
        ax.set_xlabel('time [s]', fontsize=7)
        ax.set_ylabel('a [g]', fontsize=7)
    for ax in axes.ravel()[n:]:
        ax.axis('off')
    fig.suptitle(f'Fig. {fig_id[3:5]}: experiment #{exp[4:]}, accelerometer traces per stiffness '
                 f'(envelope; {_label_sim(rec)}; dashed: range)', fontsize=9)
    fig.tight_layout()
    ctx.save(fig, fig_id, f'Experiment #{exp[4:]}: acceleration profiles')


# ------------------------------------------------------------------ sensitivity
def fig_sensitivity(ctx):
    plt = _plt()
    from ring_sensor_sim.model import studies
    specs = [('voltage', 'fig35_sensitivity_voltage', 'voltage', 1.0, 'V'),
             ('off_balance_mass', 'fig36_sensitivity_off_balance_mass', 'off-balance load', 1e3, 'g'),
             ('system_mass', 'fig37_sensitivity_system_mass', 'system mass M', 1e3, 'g')]
    out = {}
    for param, fig_id, label, scale, unit in specs:
        r = studies.sensitivity(param)
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for v, w, kmin in zip(r['values'], r['speed'], r['stiffness_at_min_speed']):
            ax.plot(r['stiffness'], w, '-', lw=1.2,
                    label=f'{label} {v * scale:g} {unit} (slowest at {kmin:.0f} N/m)')
        ax.set_xlabel('beam stiffness K [N/m]')
        ax.set_ylabel('motor speed [rad/s]')
        _rpm_axis(ax).set_ylabel('[rpm]')
        ax.set_title(f'Fig. {fig_id[3:5]}: sensitivity to the {label} (model, 2 s spin-ups)')
        ax.legend(fontsize=7)
        ctx.save(fig, fig_id, f'Sensitivity: {label}')
        out[param] = dict(values=r['values'].tolist(),
                          stiffness_at_min_speed=r['stiffness_at_min_speed'].tolist())
        ctx.tick()
    r = studies.voltage_speed()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for K, w in zip(r['stiffness'], r['speed']):
        ax.plot(r['voltages'], w, '-o', ms=3, lw=1, label=f'K = {K:.0f} N/m')
    ax.plot(r['voltages'], r['free_speed'], 'k:', label='unloaded motor (linear)')
    ax.set_xlabel('motor voltage [V]')
    ax.set_ylabel('motor speed [rad/s]')
    _rpm_axis(ax).set_ylabel('[rpm]')
    ax.set_title('Fig. 38: motor speed vs voltage at constant stiffness (model)')
    ax.legend(fontsize=7)
    ctx.save(fig, 'fig38_speed_vs_voltage', 'Speed vs voltage at constant stiffness')
    ctx.results['sensitivity'] = out


# ------------------------------------------------------------------------ ring
def _ring_track(ctx, exp):
    def compute():
        from ring_sensor_sim.model import MotorParams, RingParams
        rec = ctx.rec(exp)
        rec.require('accel')
        V, _, _ = ctx.experiment_config(exp)
        w_max = 1.25 * MotorParams().free_speed(V)
        tr = analysis.tone_track(rec.accel, rec.accel.t[0], rec.accel.t[-1], 0.2, w_max,
                                 hop=0.1, w_min=40.0)
        ring = RingParams()
        if rec.wrench is not None:
            F = np.interp(tr['t'], rec.wrench['t'], rec.wrench['force'])
            nfl = np.clip(ring.nfl_from_grip_force(F), 0.0, 1.0)
            src = 'force transducer (handgrip/wrench) / full-scale force'
        elif rec.truth is not None and np.isfinite(rec.truth['nfl']).any():
            nfl = np.interp(tr['t'], rec.truth['t'], rec.truth['nfl'])
            F = ring.grip_force(nfl)
            src = 'ground_truth NFL'
        else:
            raise MissingData(f'bag {rec.name} has no handgrip/wrench '
                              f'({analysis.WRENCH_T}) and no ground_truth NFL')
        tr.update(nfl=nfl, force=F, muscle=ring.muscle_stiffness(nfl), nfl_source=src)
        return tr
    return ctx.cached(('ring', exp), compute)


def ring_numbers(ctx, exp):
    tr = _ring_track(ctx, exp)
    rec = ctx.rec(exp)
    grip = tr['force'] > 0.02 * max(np.nanmax(tr['force']), 1e-9)
    w = tr['frequency'][grip] if grip.any() else tr['frequency']
    from ring_sensor_sim.model import studies
    sim = studies.ring_sweep(_ring_experiment(ctx, exp))
    out = dict(speed_min=float(np.min(w)), speed_max=float(np.max(w)),
               speed_min_rpm=float(np.min(w) * RPM), speed_max_rpm=float(np.max(w) * RPM),
               speed_relaxed=float(np.median(tr['frequency'][~grip])) if (~grip).any() else math.nan,
               speed_at_full_grip=float(np.median(tr['frequency'][tr['nfl'] > 0.98]))
               if (tr['nfl'] > 0.98).any() else math.nan,
               max_force=float(np.nanmax(tr['force'])),
               accel_max_g=float(np.nanmax(tr['amplitude']) / G),
               accel_min_g=float(np.nanmin(tr['amplitude'][grip]) / G) if grip.any() else math.nan,
               model_speed_min=float(np.nanmin(sim['speed'])),
               model_speed_max=float(np.nanmax(sim['speed'])),
               model_speed_nfl0=float(sim['speed'][0]), model_speed_nfl1=float(sim['speed'][-1]),
               nfl_source=tr['nfl_source'])
    ctx.results.setdefault('ring', {})[exp] = out
    return out


def _ring_experiment(ctx, exp):
    import dataclasses as dc
    from ring_sensor_sim.model import presets
    p = presets.ring_experiment(int(exp[4:]))
    V, m, l = ctx.experiment_config(exp)
    return dc.replace(p, voltage=V, off_balance_mass=m, eccentricity=l)


def fig_ring_traces(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    rec.require('accel')
    tr = _ring_track(ctx, exp)
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(6.8, 6), sharex=True)
    if rec.wrench is not None:
        ax1.plot(rec.wrench['t'], rec.wrench['force'], 'C1', label='force transducer (handgrip/wrench)')
    else:
        ax1.plot(tr['t'], tr['force'], 'C1', label='grip force from ground_truth NFL')
    ax1.set_ylabel('grip force [N]')
    ax1.legend(loc='upper right')
    t, y = _envelope(rec.accel.t, rec.accel.a / G, 2000)
    ax2.plot(t, y, lw=0.4, color='C0', label='accelerometer (envelope)')
    ax2.plot(tr['t'], tr['amplitude'] / G, 'k-', lw=1, label='amplitude of the fundamental')
    ax2.set_ylabel('acceleration [g]')
    ax2.legend(loc='upper right')
    ax3.plot(tr['t'], tr['frequency'], 'C2', label='motor frequency (accelerometer)')
    ax3.set_ylabel('motor speed [rad/s]')
    _rpm_axis(ax3).set_ylabel('[rpm]')
    ax3.set_xlabel('time [s]')
    ax3.legend(loc='upper right')
    fig.suptitle(f'Fig. {fig_id[3:5]}: ring experiment #{exp[4:]}, grip force and accelerometer '
                 f'profile ({_label_sim(rec)})', fontsize=9)
    fig.tight_layout()
    ctx.save(fig, fig_id, f'Ring experiment #{exp[4:]}: grip force and acceleration')


def fig_ring_nfl(ctx, exp, fig_id):
    plt = _plt()
    rec = ctx.rec(exp)
    tr = _ring_track(ctx, exp)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    rising = np.gradient(tr['nfl']) >= 0
    ax.plot(tr['frequency'][rising], 100 * tr['nfl'][rising], '.', ms=3, color='C0',
            label='grip rising / holding')
    ax.plot(tr['frequency'][~rising], 100 * tr['nfl'][~rising], '.', ms=3, color='C1',
            label='grip relaxing')
    ax.set_xlabel('motor frequency [rad/s]')
    _rpm_axis(ax, 'x').set_xlabel('[rpm]')
    ax.set_ylabel('normalized force level NFL [%]')
    ax.set_title(f'Fig. {fig_id[3:5]}: ring experiment #{exp[4:]}, NFL vs motor frequency\n'
                 f"({_label_sim(rec)}; NFL from {tr['nfl_source']})")
    ax.legend()
    ctx.save(fig, fig_id, f'Ring experiment #{exp[4:]}: NFL vs frequency')


def fig_ring_compare(ctx, exp, fig_id):
    plt = _plt()
    from ring_sensor_sim.model import studies
    rec = ctx.rec(exp)
    tr = _ring_track(ctx, exp)
    sim = studies.ring_sweep(_ring_experiment(ctx, exp))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(sim['speed'], sim['muscle_stiffness'], 'k-', lw=1.5,
            label='model: 2 s spin-up at each NFL (simulation)')
    ax.plot(tr['frequency'], tr['muscle'], '.', ms=3, color='C0',
            label=f'{_label_sim(rec)}: accelerometer frequency')
    ax.legend(loc='upper left')
    ax.set_xlabel('motor frequency [rad/s]')
    _rpm_axis(ax, 'x').set_xlabel('[rpm]')
    ax.set_ylabel('muscle stiffness [N/m] (Figure 5 mapping of NFL)')
    ax.set_title(f'Fig. {fig_id[3:5]}: ring experiment #{exp[4:]}, simulation vs experiment')
    ax.legend()
    ctx.save(fig, fig_id, f'Ring experiment #{exp[4:]}: simulation vs experiment')


# ---------------------------------------------------------------- optimization
def fig_optimization(ctx):
    plt = _plt()
    from ring_sensor_sim.model import RingParams, Simulator, presets, studies
    res = studies.optimize()
    ctx.tick()
    best = res.design(res.best)
    idx = np.arange(res.n_designs)
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    axes[0].plot(idx, res.tradeoff, '.-', lw=0.6, ms=3)
    axes[0].set_ylabel('trade-off slope/g\n[rad/s per N/m per g]')
    axes[1].plot(idx, res.slope, '.-', lw=0.6, ms=3, color='C2')
    axes[1].set_ylabel('sensitivity (slope)\n[rad/s per N/m]')
    axes[2].plot(idx, res.g_force, '.-', lw=0.6, ms=3, color='C1')
    axes[2].set_ylabel('g-force [g]')
    axes[2].set_xlabel('combination index (voltage x off-balance load x eccentricity)')
    for ax, y in zip(axes, (res.tradeoff, res.slope, res.g_force)):
        nonlin = ~res.linear
        ax.plot(idx[nonlin], y[nonlin], 'x', color='0.6', ms=3)
        ax.plot(res.best, y[res.best], 'o', color='red', ms=7)
    axes[0].plot([], [], 'x', color='0.6', label=f'dropped: correlation < {res.min_correlation}')
    axes[0].plot([], [], 'o', color='red', label=f'optimum, index {res.best}')
    axes[0].legend(fontsize=7)
    fig.suptitle(f'Fig. 45: ring design trade-off (Eq. 21) over the Table 7 grid '
                 f'({res.n_designs} designs, model)', fontsize=9)
    fig.tight_layout()
    ctx.save(fig, 'fig45_optimization_tradeoff', 'Trade-off sensitivity vs g-force')
    fig, axes = plt.subplots(3, 1, figsize=(7, 5.5), sharex=True)
    for ax, y, lab in zip(axes, (res.voltage, res.off_balance_mass * 1e3, res.eccentricity * 1e3),
                          ('voltage [V]', 'off-balance load [g]', 'eccentricity [mm]')):
        ax.plot(idx, y, '.', ms=3)
        ax.plot(res.best, y[res.best], 'o', color='red', ms=7)
        ax.set_ylabel(lab)
    axes[-1].set_xlabel('combination index')
    fig.suptitle(f"Fig. 46: parameters per combination index; optimum (red) {best['voltage']:g} V, "
                 f"{best['off_balance_mass'] * 1e3:g} g, {best['eccentricity'] * 1e3:g} mm", fontsize=9)
    fig.tight_layout()
    ctx.save(fig, 'fig46_optimization_parameters', 'Optimal set of parameters')
    # Pareto front (extra)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(res.g_force[res.linear], res.slope[res.linear], '.', color='C0', ms=4,
            label='linear designs')
    ax.plot(res.g_force[~res.linear], res.slope[~res.linear], 'x', color='0.6', ms=3,
            label='dropped (less linear)')
    pf = np.asarray(res.pareto)
    o = pf[np.argsort(res.g_force[pf])]
    ax.plot(res.g_force[o], res.slope[o], 'k-', lw=1, label='Pareto front')
    ax.plot(res.g_force[res.best], res.slope[res.best], 'o', color='red', ms=7, label='optimum (Eq. 21)')
    ax.set_xlabel('g-force [g]')
    ax.set_ylabel('sensitivity (slope) [rad/s per N/m]')
    ax.set_title('Fig. 45b: sensitivity vs g-force, Pareto front (model)')
    ax.legend(fontsize=7)
    ctx.save(fig, 'fig45b_optimization_pareto', 'Sensitivity vs g-force Pareto front')
    # Figure 47: behaviour of the optimum
    exp = presets.ring_experiment(1)
    import dataclasses as dc
    opt = dc.replace(presets.optimum(), voltage=best['voltage'],
                     off_balance_mass=best['off_balance_mass'], eccentricity=best['eccentricity'])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    w = res.speed[res.best]
    ax1.plot(res.stiffness, w, 'o-', ms=3, color='C0', label='model: 2 s spin-up per stiffness')
    j = int(np.nanargmin(w))
    p = np.polyfit(res.stiffness[j:], w[j:], 1)
    ax1.plot(res.stiffness[j:], np.polyval(p, res.stiffness[j:]), 'k--', lw=1,
             label=f"linear fit after the minimum, r = {best['correlation']:.3f}")
    ax1.set_xlabel('finger stiffness K (skin + muscle) [N/m]')
    ax1.set_ylabel('motor speed [rad/s]')
    _rpm_axis(ax1).set_ylabel('[rpm]')
    ax1.legend(fontsize=7)
    ring = RingParams()
    cmap = plt.get_cmap('viridis')
    for k, nfl in enumerate(np.linspace(0, 1, 8)):
        cfg = opt.configuration(float(nfl))
        ch = Simulator(cfg, sample_rate=2000.0).run(0.6)
        ax2.plot(ch.t, ch.angular_velocity, color=cmap(k / 7), lw=1,
                 label=f'K = {ring.stiffness(nfl):.0f} N/m')
    ax2.set_xlabel('time [s]')
    ax2.set_ylabel('motor speed [rad/s]')
    ax2.legend(fontsize=6, ncol=2)
    fig.suptitle(f"Fig. 47: optimal design {best['voltage']:g} V, {best['off_balance_mass'] * 1e3:g} g, "
                 f"{best['eccentricity'] * 1e3:g} mm (model)", fontsize=9)
    fig.tight_layout()
    ctx.save(fig, 'fig47_optimal_behaviour', 'Optimal system behaviour')
    ctx.results['optimization'] = dict(best=best, n_designs=int(res.n_designs),
                                       n_linear=int(np.count_nonzero(res.linear)),
                                       elapsed_s=res.elapsed, min_correlation=res.min_correlation,
                                       pareto=[res.design(i) for i in res.pareto])
    # The thesis's 2.5 mm is not on the Table 7 grid (1-3 mm in 6 steps = 0.4 mm spacing),
    # and it reports 200 combinations: 8 x 5 x 5 with eccentricity 1:0.5:3 mm contains
    # 2.5 mm and gives 200. Run that grid too and locate the thesis's index 20 on it.
    # (energy balance where it is exact, ODE where several speeds are stable: same optimum
    # as the all-ODE run on the 240 grid, 1000x faster)
    g200 = studies.optimize(eccentricities=np.linspace(1.0e-3, 3.0e-3, 5), method='hybrid')
    ctx.tick()
    b200 = g200.design(g200.best)
    Va = np.unique(g200.voltage)
    ma = np.unique(g200.off_balance_mass)
    la = np.unique(g200.eccentricity)
    iv = int(np.argmin(abs(Va - b200['voltage'])))
    im = int(np.argmin(abs(ma - b200['off_balance_mass'])))
    il = int(np.argmin(abs(la - b200['eccentricity'])))
    # 1-based (MATLAB) index with loops voltage (outer), eccentricity, off-balance load (inner)
    idx_vlm = 1 + iv * la.size * ma.size + il * ma.size + im
    iv8, il8, im8 = 0, int(np.argmin(abs(la - 2.5e-3))), int(np.argmin(abs(ma - 2.0e-3)))
    ctx.results['grid200'] = dict(best=b200, n_designs=int(g200.n_designs),
                                  n_linear=int(np.count_nonzero(g200.linear)),
                                  index_v_l_m_1based=int(idx_vlm),
                                  table8_index_v_l_m_1based=int(1 + iv8 * la.size * ma.size
                                                                + il8 * ma.size + im8))
    # the thesis's design evaluated the same way, for the report
    thesis_design = studies.evaluate_designs([0.5], [2.0e-3], [2.5e-3])
    met = studies.linearity_metrics(thesis_design['stiffness'], thesis_design['speed'],
                                    thesis_design['acceleration_amplitude'])
    w = thesis_design['speed'][0]
    j = int(np.nanargmin(w))
    ctx.results['optimization']['thesis_design'] = dict(
        min_speed_rpm=float(w[j] * RPM), stiffness_at_min=float(thesis_design['stiffness'][j]),
        max_speed_rpm=float(w[-1] * RPM),
        rpm_per_newton=float((w[-1] - w[j]) * RPM / ring.full_scale_force),
        g_force=float(np.ravel(met['g_force'])[0]),
        tradeoff=float(np.ravel(met['slope'])[0] / np.ravel(met['g_force'])[0]),
        correlation=float(np.ravel(met['correlation'])[0]))


# ------------------------------------------------------------------- DAQ / generic
def fig_generic(ctx, rec, fig_id):
    """Bags of no known experiment (e.g. DAQ recordings): accelerometer and its speed."""
    plt = _plt()
    rec.require('accel')
    from ring_sensor_sim.model import MotorParams
    V = float(np.nanmedian(rec.motor['voltage'])) if rec.motor is not None and \
        np.isfinite(rec.motor['voltage']).any() else 3.0
    tr = analysis.tone_track(rec.accel, rec.accel.t[0], rec.accel.t[-1], 0.2,
                             1.25 * MotorParams().free_speed(V), hop=0.1, w_min=40.0)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.8, 5), sharex=True)
    t, y = _envelope(rec.accel.t, rec.accel.a / G, 2000)
    ax1.plot(t, y, lw=0.4)
    ax1.set_ylabel('acceleration [g]')
    ax2.plot(tr['t'], tr['frequency'], '.', ms=3, label='accelerometer (spectral fit)')
    if rec.motor is not None:
        ax2.plot(rec.motor['t'], rec.motor['speed'], '-', lw=0.8, label='motor_state')
    ax2.set_ylabel('motor speed [rad/s]')
    ax2.set_xlabel('time [s]')
    ax2.legend()
    fig.suptitle(f'{rec.name}: accelerometer and motor speed ({rec.accel.topic})', fontsize=9)
    ctx.save(fig, fig_id, f'{rec.name}: accelerometer and speed')


# ------------------------------------------------------------------------ plan
def plan(ctx):
    """(figure id, title, callable) for every figure of model-notes section 8."""
    steps = [('fig11-13', 'motor characteristics (Table 5, Figs. 11-13)', lambda: fig_motor(ctx)),
             ('fig19', 'beam damping ratio', lambda: fig_damping(ctx))]
    ids = {'beam1': dict(speed='fig22_exp1_speed_vs_stiffness', time='fig23_exp1_speed_vs_time',
                         res='fig24_exp1_resonance', disp='fig25_exp1_displacement',
                         nat='fig26_exp1_natural_frequency', acc='fig27_exp1_accel_vs_stiffness',
                         traces='fig28_exp1_accel_traces'),
           'beam2': dict(speed='fig29_exp2_speed_vs_stiffness', time='fig30_exp2_speed_vs_time',
                         nat='fig31_exp2_natural_frequency'),
           'beam3': dict(speed='fig32_exp3_speed_vs_stiffness', time='fig33_exp3_speed_vs_time',
                         nat='fig34_exp3_natural_frequency')}
    funcs = dict(speed=fig_beam_speed, time=fig_beam_speed_time, res=fig_beam_resonance,
                 disp=fig_beam_displacement, nat=fig_beam_natural, acc=fig_beam_accel,
                 traces=fig_beam_traces)
    for exp, d in ids.items():
        for kind, fid in d.items():
            steps.append((fid, f'{exp} {kind}', lambda f=funcs[kind], e=exp, i=fid: f(ctx, e, i)))
    steps.append(('fig35-38', 'sensitivity studies (model)', lambda: fig_sensitivity(ctx)))
    for exp, base in (('ring1', 39), ('ring2', 42)):
        n = exp[4:]
        steps += [(f'fig{base}_ring{n}_force_accel', f'{exp} traces',
                   lambda e=exp, i=f'fig{base}_ring{n}_force_accel': fig_ring_traces(ctx, e, i)),
                  (f'fig{base + 1}_ring{n}_nfl_vs_frequency', f'{exp} NFL',
                   lambda e=exp, i=f'fig{base + 1}_ring{n}_nfl_vs_frequency': fig_ring_nfl(ctx, e, i)),
                  (f'fig{base + 2}_ring{n}_sim_vs_exp', f'{exp} compare',
                   lambda e=exp, i=f'fig{base + 2}_ring{n}_sim_vs_exp': fig_ring_compare(ctx, e, i))]
    steps.append(('fig45-47', 'optimization (Table 8, Figs. 45-47, model)',
                  lambda: fig_optimization(ctx)))
    for k, rec in enumerate(ctx.unknown):
        steps.append((f'bag_{rec.name}', f'{rec.name} (unrecognized experiment)',
                      lambda r=rec, i=f'bag_{re.sub(r"[^A-Za-z0-9_]", "_", rec.name)}':
                      fig_generic(ctx, r, i)))
    return steps


def find_bags(inputs):
    from .bagio import is_bag
    out = []
    for p in inputs:
        p = pathlib.Path(p)
        if is_bag(p):
            out.append(p)
        elif p.is_dir():
            out += sorted(q for q in p.iterdir() if is_bag(q))
        else:
            raise FileNotFoundError(f'{p}: not a bag and not a directory of bags')
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog='figures', description=__doc__.split('\n')[0])
    ap.add_argument('--bags', nargs='+', default=['bags'],
                    help='bag directories, or directories holding bags (default bags/)')
    ap.add_argument('--out', default='figures', help='output directory (default figures/)')
    ap.add_argument('--namespace', help='use the topics of this namespace (several rings)')
    ap.add_argument('--only', help='comma-separated figure-id prefixes to draw (e.g. fig22,fig39)')
    ap.add_argument('--quiet', action='store_true', help='no progress bar')
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        bags = find_bags(args.bags)
    except FileNotFoundError as exc:
        print(f'figures: {exc}', file=sys.stderr)
        return 2
    if not bags:
        print(f'figures: no bags found in {" ".join(args.bags)}', file=sys.stderr)
        return 2
    bar = Progress('reading bags', total=len(bags), quiet=args.quiet)
    ctx = Context(bags, args.out, progress=bar, namespace=args.namespace)
    ctx.load()
    bar.close()
    steps = plan(ctx)
    if args.only:
        pre = tuple(s.strip() for s in args.only.split(',') if s.strip())
        steps = [s for s in steps if s[0].startswith(pre)]
    bar = Progress('figures', total=len(steps) + 4, quiet=args.quiet)
    ctx.progress = None
    timings = {}
    for fid, title, fn in steps:
        t = time.perf_counter()
        try:
            fn()
        except MissingData as exc:
            ctx.skipped.append((fid, str(exc)))
            print(f'\nfigures: skipped {fid} ({title}): {exc}', file=sys.stderr)
        except Exception as exc:   # one broken figure must not cost the others
            ctx.skipped.append((fid, f'error: {exc!r}'))
            print(f'\nfigures: FAILED {fid} ({title}): {exc!r}', file=sys.stderr)
            traceback.print_exc()
        timings[fid] = round(time.perf_counter() - t, 3)
        bar.update(note=fid)
    # numbers for the report even where a figure was filtered out
    from . import report
    for exp in ('beam1', 'beam2', 'beam3'):
        if exp in ctx.recs and exp not in ctx.results.get('beam', {}):
            try:
                beam_numbers(ctx, exp)
            except MissingData as exc:
                ctx.notes.append(str(exc))
    for exp in ('ring1', 'ring2'):
        if exp in ctx.recs and exp not in ctx.results.get('ring', {}):
            try:
                ring_numbers(ctx, exp)
            except MissingData as exc:
                ctx.notes.append(str(exc))
    if 'motor' in ctx.recs and 'motor' not in ctx.results:
        try:
            motor_numbers(ctx)
        except MissingData as exc:
            ctx.notes.append(str(exc))
    bar.update(4)
    bar.close()
    elapsed = time.perf_counter() - t0
    ctx.results['timing'] = dict(total_s=round(elapsed, 2), per_step_s=timings)
    ctx.results['bags'] = {r.name: dict(path=str(r.path), experiment=r.experiment,
                                        simulated=r.simulated, topics=r.topics)
                           for r in list(ctx.recs.values()) + ctx.unknown}
    ctx.results['figures'] = [dict(id=f, title=t, files=fl) for f, t, fl in ctx.written]
    ctx.results['skipped'] = [dict(id=f, reason=r) for f, r in ctx.skipped]
    ctx.out.mkdir(parents=True, exist_ok=True)
    (ctx.out / 'results.json').write_text(json.dumps(ctx.results, indent=1, default=_json))
    report.write(ctx, ctx.out / 'report.md', elapsed)
    print(f'figures: {len(ctx.written)} figures ({2 * len(ctx.written)} files), '
          f'{len(ctx.skipped)} skipped, report {ctx.out / "report.md"}, in {elapsed:.1f} s')
    for note in ctx.notes:
        print(f'figures: note: {note}', file=sys.stderr)
    return 0


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, pathlib.Path):
        return str(o)
    return str(o)


if __name__ == '__main__':
    sys.exit(main())
