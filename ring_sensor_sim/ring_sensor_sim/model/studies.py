"""The thesis's analyses as library functions (any grid, any parameter).

* :func:`motor_curves`      Table 5, Figures 11-13 (unloaded motor)
* :func:`beam_sweep`        Figures 22-34, simulation side of the beam experiments
* :func:`grid_sweep`        spin-ups over any grid of any Configuration fields
* :func:`sensitivity`       Figures 35-37 (parameter x stiffness), :func:`voltage_speed` Fig. 38
* :func:`ring_sweep`        ring NFL sweep (Figures 41, 44 simulation side)
* :func:`optimize`          Table 7 grid, Eq. 21 trade-off, linearity filter, Table 8,
                            Figures 45-47, Pareto front, rpm/N and g-force at the optimum

Results are plain dicts of numpy arrays / floats (``to_jsonable`` makes them JSON-ready).
Speeds are rad/s unless a key ends in ``_rpm``; accelerations m/s^2 unless ``_g``.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Sequence, Union

import numpy as np

from .dynamics import Simulator, spin_up_batch
from .params import (G, RPM_PER_RAD_S, BeamParams, Configuration, ModelParameterError,
                     MotorParams, RingParams, _check)
from .presets import (BeamExperiment, RingExperiment, beam_experiment, ring_experiment,
                      sensitivity_base)
from .steady import MAX_ROOTS, steady_map

__all__ = ['time_series', 'motor_curves', 'beam_sweep', 'grid_sweep', 'sensitivity', 'voltage_speed',
           'ring_sweep', 'optimize', 'OptimizationResult', 'evaluate_designs', 'pareto_front',
           'linearity_metrics', 'to_jsonable', 'TABLE7', 'FIELDS', 'MOTOR_FIELDS', 'SWEEP_FIELDS']

#: Configuration fields (the six parameters of Eq. 9 besides the motor)
FIELDS = ('voltage', 'off_balance_mass', 'eccentricity', 'system_mass', 'stiffness', 'damping')
#: motor constants a sweep may vary, named as the shared node parameters ('motor.<field>')
MOTOR_FIELDS = tuple('motor.' + f for f in ('resistance', 'back_emf_constant', 'torque_constant',
                                            'viscous_friction', 'rotor_inertia'))
#: every name grid_sweep / sensitivity accept
SWEEP_FIELDS = FIELDS + MOTOR_FIELDS

#: Table 7 bounds and number of values (linspace, inclusive): 8 x 5 x 6 = 240 designs
TABLE7 = {'voltage': (0.5, 2.0, 8), 'off_balance_mass': (0.25e-3, 2.0e-3, 5),
          'eccentricity': (1.0e-3, 3.0e-3, 6)}

ProgressFn = Optional[Callable[[int, int], None]]


def to_jsonable(obj):
    """numpy arrays/scalars inside dicts/lists -> lists/floats (NaN -> None)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if hasattr(obj, 'as_dict'):
        return to_jsonable(obj.as_dict())
    return obj


# ------------------------------------------------------------------ solvers
def _solve(params: dict, motor: MotorParams, method: str, duration: float,
           progress: ProgressFn = None, chunk: Optional[int] = None, store_trace: bool = False,
           **ode_kw) -> dict:
    """Settled spin-up speed etc. for broadcast parameter arrays.

    method 'ode': compiled RK4 spin-up of every point; 'energy': lowest stable root of the
    energy balance (quasi-static spin-up from rest, no transient); 'hybrid': energy
    balance where there is a single stable speed (every spin-up ends there), the ODE
    where there are several (branch decided by the transient). ``chunk``: ODE batch size
    (None: 2048, or with ``progress`` about 1/50 of the integrated points, >= 16, so the
    bar moves)."""
    if method not in ('ode', 'energy', 'hybrid'):
        raise ModelParameterError('method', method, "'ode', 'energy' or 'hybrid'")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer))
                              or chunk < 1):
        raise ModelParameterError('chunk', chunk, 'integer >= 1 (ODE batch size) or None')
    mkeys = [k for k in MOTOR_FIELDS if k in params]
    keys = list(FIELDS) + mkeys
    arrs = np.broadcast_arrays(*(np.asarray(params[k], dtype=float) for k in keys))
    shape = arrs[0].shape
    flat = {k: a.ravel() for k, a in zip(keys, arrs)}
    n = flat['voltage'].size
    # points with the same motor constants share one MotorParams (validated: a bad
    # motor value raises naming its field) and one batch of kernel calls
    if mkeys:
        mcols = np.column_stack([flat[k] for k in mkeys])
        uniq, inv = np.unique(mcols, axis=0, return_inverse=True)
        inv = inv.ravel()
        groups = [(motor.replace(**{k[len('motor.'):]: float(u[j]) for j, k in enumerate(mkeys)}),
                   np.where(inv == g)[0]) for g, u in enumerate(uniq)]
    else:
        groups = [(motor, np.arange(n))]
    out = {
        'speed': np.full(n, np.nan), 'displacement_amplitude': np.full(n, np.nan),
        'acceleration_amplitude': np.full(n, np.nan), 'settling_time': np.full(n, np.nan),
        'n_stable': np.zeros(n, dtype=np.int64), 'roots': np.full((n, MAX_ROOTS), np.nan),
        'roots_stable': np.zeros((n, MAX_ROOTS), dtype=bool),
        'ode': np.zeros(n, dtype=bool),
    }
    work = []                          # (motor, indices needing the ODE)
    for mo, gi in groups:
        mp = steady_map(motor=mo, max_roots=MAX_ROOTS, **{k: flat[k][gi] for k in FIELDS})
        out['n_stable'][gi] = mp.n_stable
        out['roots'][gi] = mp.speeds
        out['roots_stable'][gi] = mp.stable
        if method == 'ode':
            need = np.ones(gi.size, dtype=bool)
        elif method == 'energy':
            need = np.zeros(gi.size, dtype=bool)
        else:
            need = mp.n_stable != 1
        # energy-balance points: lowest stable root (the unique one for 'hybrid')
        low = mp.lowest_stable()
        j = np.argmin(np.where(mp.stable, mp.speeds, np.inf), axis=1)
        idx = np.arange(gi.size)
        e = ~need
        out['speed'][gi[e]] = low[e]
        out['displacement_amplitude'][gi[e]] = mp.displacement_amplitude[idx, j][e]
        out['acceleration_amplitude'][gi[e]] = mp.acceleration_amplitude[idx, j][e]
        work.append((mo, gi[need]))
    trace = None
    n_ode = sum(w[1].size for w in work)
    done = n - n_ode
    if chunk is None:
        chunk = min(2048, max(16, -(-n_ode // 50))) if progress else 2048
    if progress:
        progress(done, n)
    for mo, sel in work:
        for start in range(0, sel.size, chunk):
            s = sel[start:start + chunk]
            r = spin_up_batch(motor=mo, duration=duration, store_trace=store_trace,
                              **{k: flat[k][s] for k in FIELDS}, **ode_kw)
            out['speed'][s] = r.settled_speed
            out['displacement_amplitude'][s] = r.displacement_amplitude
            out['acceleration_amplitude'][s] = r.acceleration_amplitude
            out['settling_time'][s] = r.settling_time
            out['ode'][s] = True
            if store_trace:
                if trace is None:
                    trace = np.full((n, r.speed_trace.shape[-1]), np.nan)
                    out['trace_time'] = r.trace_time
                trace[s] = r.speed_trace
            done += s.size
            if progress:
                progress(done, n)
    res = {k: (v.reshape(shape + v.shape[1:]) if isinstance(v, np.ndarray) and v.ndim >= 1
               and v.shape[0] == n else v) for k, v in out.items()}
    if trace is not None:
        res['speed_trace'] = trace.reshape(shape + trace.shape[1:])
    return res


# ------------------------------------------------------------- time series
def time_series(config: Configuration, duration: float = 2.0, sample_rate: float = 10_000.0,
                **sim_kw) -> dict:
    """Spin-up from rest as time series (Figs. 23, 25, 28 traces): t, displacement,
    velocity, acceleration (and in g), angle, angular_velocity, current, torque."""
    ch = Simulator(config, sample_rate=sample_rate, **sim_kw).run(duration)
    return {'t': ch.t, 'displacement': ch.displacement, 'velocity': ch.velocity,
            'acceleration': ch.acceleration, 'acceleration_g': ch.acceleration / G,
            'angle': ch.angle, 'angular_velocity': ch.angular_velocity,
            'speed_rpm': ch.angular_velocity * RPM_PER_RAD_S, 'current': ch.current,
            'torque': ch.torque, 'sample_rate': sample_rate}


# ------------------------------------------------------------------- motor
def motor_curves(motor: Optional[MotorParams] = None, voltage: float = 1.5,
                 n_points: int = 201, duration: float = 0.3,
                 sample_rate: float = 10_000.0) -> dict:
    """Unloaded motor characteristics (Table 5, Figures 11-13).

    Curves vs speed from stall to free speed: torque [N m], current [A], mechanical power
    tau*omega [W], efficiency tau*omega / (V I). Figure 11: speed vs time from rest
    (simulated, m = 0). Settling time: last time outside +-2 % of the free speed."""
    motor = motor or MotorParams()
    wf = motor.free_speed(voltage)
    w = np.linspace(0.0, wf, int(n_points))
    tau = motor.torque(voltage, w)
    cur = motor.current(voltage, w)
    power = tau * w
    with np.errstate(divide='ignore', invalid='ignore'):
        eff = np.where(cur > 0, power / (voltage * cur), 0.0)
    c = Configuration(voltage=voltage, off_balance_mass=0.0, eccentricity=0.0,
                      system_mass=1e-2, stiffness=0.0, damping=0.0, motor=motor)
    ch = Simulator(c, sample_rate=sample_rate).run(duration)
    wt = ch.angular_velocity
    outside = np.abs(wt - wf) > 0.02 * wf
    settle = float(ch.t[np.where(outside)[0][-1] + 1]) if outside.any() else 0.0
    i = int(np.argmax(power))
    return {
        'voltage': voltage, 'free_speed': wf, 'free_speed_rpm': wf * RPM_PER_RAD_S,
        'free_current': motor.free_current(voltage), 'stall_current': motor.stall_current(voltage),
        'stall_torque': motor.stall_torque(voltage), 'max_power': float(power[i]),
        'speed_at_max_power': float(w[i]), 'max_efficiency': float(np.max(eff)),
        'speed_at_max_efficiency': float(w[int(np.argmax(eff))]),
        'time_constant': motor.time_constant(), 'settling_time_2pct': settle,
        'curves': {'speed': w, 'speed_rpm': w * RPM_PER_RAD_S, 'torque': tau, 'current': cur,
                   'power': power, 'efficiency': eff},
        'time_response': {'t': ch.t, 'speed': wt, 'current': ch.current},
    }


# -------------------------------------------------------------------- beam
def beam_sweep(experiment: Union[int, BeamExperiment] = 1, stiffness=None,
               duration: Optional[float] = None, method: str = 'ode',
               store_trace: bool = True, progress: ProgressFn = None, **ode_kw) -> dict:
    """Simulation side of Figures 22-34 for a beam experiment over stiffness levels.

    Returns per stiffness: span [m], system_mass (M of Eq. 9), total_mass (Table 6),
    damping, damping_ratio, natural_frequency sqrt(K/(M+m)), settled speed (and rpm),
    frequency_ratio speed/natural_frequency (Fig. 24 abscissa), displacement and
    acceleration amplitude (and in g), settling_time, the energy-balance roots, and the
    speed-vs-time traces (Fig. 23)."""
    exp = beam_experiment(experiment) if isinstance(experiment, int) else experiment
    K = np.asarray(exp.stiffness_levels if stiffness is None else stiffness, dtype=float)
    duration = exp.duration if duration is None else duration
    p = exp.arrays(K)
    r = _solve(p, exp.motor, method, duration, store_trace=store_trace, progress=progress,
               **ode_kw)
    M = np.asarray(p['system_mass'])
    wn = np.sqrt(K / (M + exp.off_balance_mass))
    out = {
        'experiment': exp.name, 'voltage': exp.voltage, 'off_balance_mass': exp.off_balance_mass,
        'eccentricity': exp.eccentricity, 'stiffness': K, 'span': exp.beam.span_from_stiffness(K),
        'system_mass': M, 'total_mass': exp.beam.total_mass(K), 'damping': p['damping'],
        'damping_ratio': exp.beam.damping_ratio(K), 'natural_frequency': wn,
        'speed': r['speed'], 'speed_rpm': r['speed'] * RPM_PER_RAD_S,
        'frequency_ratio': r['speed'] / wn,
        'displacement_amplitude': r['displacement_amplitude'],
        'acceleration_amplitude': r['acceleration_amplitude'],
        'acceleration_amplitude_g': r['acceleration_amplitude'] / G,
        'settling_time': r['settling_time'], 'roots': r['roots'], 'roots_stable': r['roots_stable'],
        'n_stable': r['n_stable'], 'duration': duration, 'method': method,
    }
    if 'speed_trace' in r:
        out['trace_time'] = r['trace_time']
        out['speed_trace'] = r['speed_trace']
    return out


# -------------------------------------------------------------- grid sweep
def grid_sweep(base: Configuration, grid: Dict[str, Sequence[float]],
               damping_ratio: Union[None, float, str] = None, beam: Optional[BeamParams] = None,
               duration: float = 2.0, method: str = 'ode', progress: ProgressFn = None,
               **ode_kw) -> dict:
    """Spin-ups over the Cartesian grid of ``grid`` (field name -> values), other fields
    from ``base``. Axes in the order of ``grid``. Names: the Configuration fields
    (``FIELDS``) and the motor constants as ``'motor.resistance'``,
    ``'motor.back_emf_constant'``, ``'motor.torque_constant'``, ``'motor.viscous_friction'``,
    ``'motor.rotor_inertia'`` (``MOTOR_FIELDS``; other motor constants from ``base.motor``).

    ``damping_ratio``: None keeps C (from base or grid); a float sets C = 2 z sqrt(K(M+m));
    'fig19' uses the Figure 19 interpolation of the beam at each stiffness."""
    for k in grid:
        if k not in SWEEP_FIELDS:
            raise ModelParameterError('grid', k, 'keys among ' + ', '.join(SWEEP_FIELDS))
    names = list(grid)
    axes = [np.asarray(grid[k], dtype=float).ravel() for k in names]
    mesh = np.meshgrid(*axes, indexing='ij') if axes else []
    p = {k: getattr(base, k) for k in FIELDS}
    for k, m in zip(names, mesh):
        p[k] = m
    shape = mesh[0].shape if mesh else ()
    K = np.broadcast_to(np.asarray(p['stiffness'], float), shape)
    Mt = np.broadcast_to(np.asarray(p['system_mass'], float) + np.asarray(p['off_balance_mass'], float), shape)
    if isinstance(damping_ratio, str):
        if damping_ratio != 'fig19':
            raise ModelParameterError('damping_ratio', damping_ratio, "None, a number or 'fig19'")
        z = (beam or BeamParams()).damping_ratio(np.maximum(K, 1e-9))
        p['damping'] = 2.0 * z * np.sqrt(K * Mt)
    elif damping_ratio is not None:
        p['damping'] = 2.0 * float(damping_ratio) * np.sqrt(K * Mt)
    r = _solve(p, base.motor, method, duration, progress=progress, **ode_kw)
    r['axes'] = dict(zip(names, axes))
    r['damping'] = np.broadcast_to(np.asarray(p['damping'], float), shape).copy()
    r['speed_rpm'] = r['speed'] * RPM_PER_RAD_S
    r['acceleration_amplitude_g'] = r['acceleration_amplitude'] / G
    return r


def sensitivity(parameter: str, values=None, stiffness=None, base: Optional[Configuration] = None,
                duration: float = 2.0, method: str = 'ode', progress: ProgressFn = None,
                **ode_kw) -> dict:
    """Figures 35-37: speed vs beam stiffness for several values of one parameter.

    Defaults follow section 2.4.1.2: base 1.5 V / 1.01 g / 2.11 mm / total mass 19.5 g
    (0.75 V for the voltage study is replaced by the swept values), stiffness 300 ..
    10,000 N/m, damping from the Figure 19 interpolation with M + m. ``parameter`` may be
    a motor constant ('motor.resistance', ... see ``MOTOR_FIELDS``); its default values
    are 0.5, 0.75, 1, 1.5 and 2 times the base motor's."""
    base = base or sensitivity_base()
    defaults = {'voltage': [0.5, 0.75, 1.0, 1.5, 2.0, 2.5],
                'off_balance_mass': [0.25e-3, 0.5e-3, 1.01e-3, 1.5e-3, 1.89e-3, 2.5e-3],
                'system_mass': [10e-3, 14e-3, 18.49e-3, 22e-3, 26e-3, 30e-3],
                'eccentricity': [1e-3, 1.5e-3, 2.11e-3, 3e-3, 4.25e-3]}
    if parameter in MOTOR_FIELDS:
        defaults[parameter] = [f * getattr(base.motor, parameter[len('motor.'):])
                               for f in (0.5, 0.75, 1.0, 1.5, 2.0)]
    if parameter not in SWEEP_FIELDS or parameter == 'stiffness':
        raise ModelParameterError('parameter', parameter, 'one of ' + ', '.join(
            f for f in SWEEP_FIELDS if f != 'stiffness'))
    if values is None:
        if parameter not in defaults:
            raise ModelParameterError('values', values, f'required for {parameter}')
        values = defaults[parameter]
    K = np.linspace(300.0, 10000.0, 40) if stiffness is None else stiffness
    dr = None if parameter == 'damping' else 'fig19'
    r = grid_sweep(base, {parameter: values, 'stiffness': K}, damping_ratio=dr,
                   duration=duration, method=method, progress=progress, **ode_kw)
    r['parameter'] = parameter
    r['values'] = np.asarray(values, float)
    r['stiffness'] = np.asarray(K, float)
    # stiffness of the slowest speed per curve (Figs. 35-37 discussion)
    r['stiffness_at_min_speed'] = r['stiffness'][np.nanargmin(r['speed'], axis=1)]
    return r


def voltage_speed(voltages=None, stiffness=(500.0, 1500.0, 3000.0, 6000.0, 10000.0),
                  base: Optional[Configuration] = None, duration: float = 2.0,
                  method: str = 'ode', progress: ProgressFn = None, **ode_kw) -> dict:
    """Figure 38: speed vs voltage at constant stiffness levels (1.01 g, 2.11 mm, 19.5 g)."""
    base = base or sensitivity_base()
    V = np.linspace(0.25, 3.0, 23) if voltages is None else voltages
    r = grid_sweep(base, {'stiffness': stiffness, 'voltage': V}, damping_ratio='fig19',
                   duration=duration, method=method, progress=progress, **ode_kw)
    r['voltages'] = np.asarray(V, float)
    r['stiffness'] = np.asarray(stiffness, float)
    r['free_speed'] = base.motor.free_speed(1.0) * r['voltages']
    return r


# -------------------------------------------------------------------- ring
def ring_sweep(experiment: Union[int, RingExperiment] = 1, nfl=None,
               duration: Optional[float] = None, method: str = 'ode',
               progress: ProgressFn = None, **ode_kw) -> dict:
    """Ring experiment simulation over the NFL (fraction 0..1, 40 levels by default):
    stiffness (skin + muscle), muscle stiffness (Figs. 41/44 plot it vs frequency),
    damping, grip force, speed [rad/s, rpm, Hz], acceleration amplitude."""
    exp = ring_experiment(experiment) if isinstance(experiment, int) else experiment
    nfl = np.linspace(0.0, 1.0, 40) if nfl is None else np.asarray(nfl, dtype=float)
    duration = exp.duration if duration is None else duration
    p = exp.arrays(nfl)
    r = _solve(p, exp.motor, method, duration, progress=progress, **ode_kw)
    return {
        'experiment': exp.name, 'voltage': exp.voltage, 'off_balance_mass': exp.off_balance_mass,
        'eccentricity': exp.eccentricity, 'system_mass': exp.system_mass, 'nfl': nfl,
        'stiffness': p['stiffness'], 'muscle_stiffness': exp.ring.muscle_stiffness(nfl),
        'damping': p['damping'], 'grip_force': exp.ring.grip_force(nfl),
        'speed': r['speed'], 'speed_rpm': r['speed'] * RPM_PER_RAD_S,
        'frequency_hz': r['speed'] / (2 * math.pi),
        'displacement_amplitude': r['displacement_amplitude'],
        'acceleration_amplitude': r['acceleration_amplitude'],
        'acceleration_amplitude_g': r['acceleration_amplitude'] / G,
        'settling_time': r['settling_time'], 'n_stable': r['n_stable'], 'method': method,
    }


# ------------------------------------------------------------ optimization
def linearity_metrics(stiffness, speed, accel, fit: str = 'post_minimum',
                      g_force: str = 'mean'):
    """Slope, correlation and g-force of speed-vs-stiffness curves (last axis).

    fit 'post_minimum': from the slowest point (the motor "right before resonance",
    section 3.2.3) to the stiffest; 'full': all points. slope: least-squares d speed /
    d stiffness [rad/s per N/m] on the fit range; correlation: Pearson r on the fit
    range; g_force: acceleration amplitude in g over the fit range, 'mean' or 'max'.
    Curves whose fit range has < 3 points get NaN."""
    K = np.asarray(stiffness, dtype=float)
    w = np.asarray(speed, dtype=float)
    a = np.asarray(accel, dtype=float) / G
    n = w.shape[-1]
    if fit == 'post_minimum':
        start = np.nanargmin(w, axis=-1)
    elif fit == 'full':
        start = np.zeros(w.shape[:-1], dtype=int)
    else:
        raise ModelParameterError('fit', fit, "'post_minimum' or 'full'")
    mask = np.arange(n) >= start[..., None]
    cnt = mask.sum(-1)
    Kb = np.broadcast_to(K, w.shape)
    km = np.where(mask, Kb, 0).sum(-1) / cnt
    wm = np.where(mask, w, 0).sum(-1) / cnt
    dk = np.where(mask, Kb - km[..., None], 0)
    dw = np.where(mask, w - wm[..., None], 0)
    sxx = (dk * dk).sum(-1)
    syy = (dw * dw).sum(-1)
    sxy = (dk * dw).sum(-1)
    with np.errstate(divide='ignore', invalid='ignore'):
        slope = sxy / sxx
        r = sxy / np.sqrt(sxx * syy)
    if g_force == 'mean':
        g = np.where(mask, a, 0).sum(-1) / cnt
    elif g_force == 'max':
        g = np.where(mask, a, -np.inf).max(-1)
    else:
        raise ModelParameterError('g_force', g_force, "'mean' or 'max'")
    bad = cnt < 3
    slope = np.where(bad, np.nan, slope)
    r = np.where(bad, np.nan, r)
    g = np.where(bad, np.nan, g)
    return {'slope': slope, 'correlation': r, 'g_force': g, 'fit_start': start,
            'fit_points': cnt}


def pareto_front(sensitivity_values, g_force, candidates=None) -> np.ndarray:
    """Indices of designs not dominated in (max sensitivity, min g-force), sorted by g."""
    s = np.asarray(sensitivity_values, float).ravel()
    g = np.asarray(g_force, float).ravel()
    ok = np.isfinite(s) & np.isfinite(g)
    if candidates is not None:
        ok &= np.asarray(candidates, bool).ravel()
    idx = np.where(ok)[0]
    order = idx[np.lexsort((-s[idx], g[idx]))]   # by g ascending, then s descending
    front = []
    best = -np.inf
    for i in order:
        if s[i] > best:
            front.append(i)
            best = s[i]
    return np.asarray(front, dtype=int)


@dataclass
class OptimizationResult:
    """Everything of the design optimization; arrays are over designs (combination index
    = (i_voltage * n_mass + i_mass) * n_eccentricity + i_eccentricity, 0-based)."""

    voltage: np.ndarray
    off_balance_mass: np.ndarray
    eccentricity: np.ndarray
    nfl: np.ndarray
    stiffness: np.ndarray                 # over nfl
    speed: np.ndarray                     # (designs, nfl) rad/s
    acceleration_amplitude: np.ndarray    # (designs, nfl) m/s^2
    settling_time: np.ndarray             # (designs, nfl) s (NaN where not integrated)
    slope: np.ndarray                     # rad/s per N/m
    correlation: np.ndarray
    g_force: np.ndarray                   # g
    tradeoff: np.ndarray                  # Eq. 21 slope / g-force
    linear: np.ndarray                    # bool: correlation >= min_correlation
    sensitivity_rpm_per_newton: np.ndarray
    best: int                             # index of the optimum (max trade-off, linear)
    pareto: np.ndarray                    # indices on the sensitivity-vs-g-force front
    min_correlation: float
    method: str
    elapsed: float
    full_scale_force: float
    settings: dict = field(default_factory=dict)

    @property
    def n_designs(self) -> int:
        return self.voltage.size

    def design(self, i: int) -> dict:
        """Summary of design i (the optimum: ``design(result.best)``)."""
        w = self.speed[i]
        j = int(np.nanargmin(w))
        return {
            'index': int(i), 'voltage': float(self.voltage[i]),
            'off_balance_mass': float(self.off_balance_mass[i]),
            'eccentricity': float(self.eccentricity[i]),
            'inertial_factor': float(self.off_balance_mass[i] * self.eccentricity[i] ** 2),
            'slope': float(self.slope[i]),
            'slope_rpm_per_n_per_m': float(self.slope[i] * RPM_PER_RAD_S),
            'correlation': float(self.correlation[i]), 'g_force': float(self.g_force[i]),
            'tradeoff': float(self.tradeoff[i]), 'linear': bool(self.linear[i]),
            'stiffness_at_min_speed': float(self.stiffness[j]),
            'min_speed_rpm': float(w[j] * RPM_PER_RAD_S),
            'max_nfl_speed_rpm': float(w[-1] * RPM_PER_RAD_S),
            'speed_increase_rpm': float((w[-1] - w[j]) * RPM_PER_RAD_S),
            'sensitivity_rpm_per_newton': float(self.sensitivity_rpm_per_newton[i]),
            'max_settling_time_post_minimum': float(np.nanmax(self.settling_time[i, j:]))
            if np.any(np.isfinite(self.settling_time[i, j:])) else None,
        }

    def as_dict(self, curves: bool = False) -> dict:
        d = {
            'n_designs': self.n_designs, 'method': self.method, 'elapsed_s': self.elapsed,
            'min_correlation': self.min_correlation, 'best': self.design(self.best),
            'pareto': [self.design(i) for i in self.pareto],
            'n_linear': int(np.count_nonzero(self.linear)), 'settings': self.settings,
            'designs': {'voltage': self.voltage, 'off_balance_mass': self.off_balance_mass,
                        'eccentricity': self.eccentricity, 'slope': self.slope,
                        'correlation': self.correlation, 'g_force': self.g_force,
                        'tradeoff': self.tradeoff, 'linear': self.linear,
                        'sensitivity_rpm_per_newton': self.sensitivity_rpm_per_newton},
        }
        if curves:
            d['nfl'] = self.nfl
            d['stiffness'] = self.stiffness
            d['speed'] = self.speed
            d['acceleration_amplitude'] = self.acceleration_amplitude
        return d


def evaluate_designs(voltage, off_balance_mass, eccentricity, nfl=None,
                     ring: Optional[RingParams] = None, motor: Optional[MotorParams] = None,
                     duration: float = 2.0, method: str = 'ode', progress: ProgressFn = None,
                     **ode_kw) -> dict:
    """Ring NFL sweep (40 levels by default) for each design (1-D arrays of equal length)."""
    ring = ring or RingParams()
    motor = motor or MotorParams()
    nfl = np.linspace(0.0, 1.0, 40) if nfl is None else np.asarray(nfl, dtype=float)
    V = np.asarray(voltage, float).ravel()[:, None]
    m = np.asarray(off_balance_mass, float).ravel()[:, None]
    l = np.asarray(eccentricity, float).ravel()[:, None]
    K = ring.stiffness(nfl)[None, :]
    C = ring.skin_damping(nfl)[None, :]
    r = _solve(dict(voltage=V, off_balance_mass=m, eccentricity=l,
                    system_mass=ring.system_mass, stiffness=K, damping=C),
               motor, method, duration, progress=progress, **ode_kw)
    r['nfl'] = nfl
    r['stiffness'] = K[0]
    return r


def optimize(voltages=None, off_balance_masses=None, eccentricities=None, nfl=None,
             ring: Optional[RingParams] = None, motor: Optional[MotorParams] = None,
             duration: float = 2.0, method: str = 'ode', min_correlation: float = 0.96,
             fit: str = 'post_minimum', g_force: str = 'mean', progress: ProgressFn = None,
             **ode_kw) -> OptimizationResult:
    """Design optimization of section 2.4.2.2 on any grid (default Table 7, 240 designs).

    For every design (V, m, l) the ring is swept over the NFL (stiffness 26 -> 5016 N/m,
    damping 1 -> 17 N s/m, M = ring system mass), each point a 2 s spin-up from rest.
    Eq. 21 trade-off = slope / g-force; designs with correlation < ``min_correlation``
    (the "less linear" ones) are dropped before picking the best trade-off (if none
    passes, the best of all is returned and ``linear[best]`` is False). The Pareto front
    of sensitivity (slope) vs g-force is returned too."""
    t0 = time.perf_counter()
    ring = ring or RingParams()
    motor = motor or MotorParams()
    min_correlation = _check('min_correlation', min_correlation, -1.0, 1.0)

    def axis(name, given):
        lo, hi, n = TABLE7[name]
        return np.linspace(lo, hi, n) if given is None else np.asarray(given, float).ravel()
    Va = axis('voltage', voltages)
    ma = axis('off_balance_mass', off_balance_masses)
    la = axis('eccentricity', eccentricities)
    for name, a in (('voltages', Va), ('off_balance_masses', ma), ('eccentricities', la)):
        if a.size == 0:
            raise ModelParameterError(name, a.tolist(), 'at least one value')
    nfl = np.linspace(0.0, 1.0, 40) if nfl is None else np.asarray(nfl, dtype=float).ravel()
    if nfl.size < 3:
        raise ModelParameterError('nfl', nfl.tolist(), 'at least 3 levels (the linearity fit needs 3 points)')
    combos = np.array(list(itertools.product(Va, ma, la)))
    r = evaluate_designs(combos[:, 0], combos[:, 1], combos[:, 2], nfl=nfl, ring=ring,
                         motor=motor, duration=duration, method=method, progress=progress,
                         **ode_kw)
    met = linearity_metrics(r['stiffness'], r['speed'], r['acceleration_amplitude'], fit=fit,
                            g_force=g_force)
    with np.errstate(divide='ignore', invalid='ignore'):
        trade = met['slope'] / met['g_force']
    linear = np.nan_to_num(met['correlation'], nan=-1.0) >= float(min_correlation)
    w = r['speed']
    jmin = np.nanargmin(w, axis=1)
    wmin = w[np.arange(w.shape[0]), jmin]
    sens = (w[:, -1] - wmin) * RPM_PER_RAD_S / ring.full_scale_force
    score = np.where(np.isfinite(trade), trade, -np.inf)
    cand = np.where(linear & np.isfinite(trade))[0]
    best = int(cand[np.argmax(score[cand])]) if cand.size else int(np.argmax(score))
    front = pareto_front(met['slope'], met['g_force'], candidates=linear if cand.size else None)
    return OptimizationResult(
        voltage=combos[:, 0], off_balance_mass=combos[:, 1], eccentricity=combos[:, 2],
        nfl=r['nfl'], stiffness=r['stiffness'], speed=w,
        acceleration_amplitude=r['acceleration_amplitude'], settling_time=r['settling_time'],
        slope=met['slope'], correlation=met['correlation'], g_force=met['g_force'],
        tradeoff=trade, linear=linear, sensitivity_rpm_per_newton=sens, best=best,
        pareto=front, min_correlation=float(min_correlation), method=method,
        elapsed=time.perf_counter() - t0, full_scale_force=ring.full_scale_force,
        settings={'fit': fit, 'g_force': g_force, 'duration': duration,
                  'n_nfl': int(r['nfl'].size), 'voltages': Va, 'off_balance_masses': ma,
                  'eccentricities': la})
