"""Eq. 9 of the thesis: eccentric-mass DC motor on a mass-spring-damper.

State (x, v, theta, omega): displacement [m] and velocity [m/s] of the vibrating mass M,
rotor angle [rad] (unwrapped) and speed [rad/s]. Motor torque (Eq. 7 with the erratum
fixed, steady electrical state)::

    tau = V Kt/R - (nu + Kb Kt/R) omega

    (m + M - (m l sin th)^2/(m l^2 + J)) x'' = m l sin th tau/(m l^2 + J)
                                             + m l omega^2 cos th - K x - C x'
    (m l^2 + J) th'' = tau + m l sin th x''

Integration: classical fixed-order RK4 in compiled numba kernels with a step chosen per
step from the state, h = min(max_step, 2 pi / (steps_per_revolution |omega|),
2 pi / (steps_per_revolution omega_n), stability bound of the damping), so the number
of steps per rotor revolution and per vibration period never drops below
``steps_per_revolution``. The streaming :class:`Simulator` uses the same rule for its
substeps inside each output sample. See README ("integration technique").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from numba import njit, prange

from .params import Configuration, ModelParameterError, MotorParams
from .schedule import Schedule, as_schedule

__all__ = ['Simulator', 'SimChunk', 'SpinUpResult', 'spin_up_batch', 'DEFAULT_STEPS_PER_REV',
           'DEFAULT_MAX_STEP', 'MAX_STEPS_PER_REV', 'MAX_STEP_LIMIT', 'check_ode_options',
           'rhs', 'mechanical_energy']

#: RK4 steps per rotor revolution / per vibration period (accuracy knob, see README)
DEFAULT_STEPS_PER_REV = 24
#: largest RK4 step [s] (used at low speed, e.g. the start of a spin-up)
DEFAULT_MAX_STEP = 5e-4

#: upper bounds of the accuracy knobs: beyond 10,000 steps per revolution RK4's error is
#: at rounding level (24 already gives 4e-5) and a run only gets slower; a step above
#: 10 ms cannot resolve the motor's ~1 ms mechanical time constant
MAX_STEPS_PER_REV = 10_000
MAX_STEP_LIMIT = 1e-2

TWO_PI = 2.0 * math.pi


def check_ode_options(steps_per_revolution, max_step):
    """Validate the RK4 knobs; returns (int steps_per_revolution, float max_step)."""
    spr_allowed = f'integer 8 <= value <= {MAX_STEPS_PER_REV}'
    try:
        spr = int(steps_per_revolution)
        ok = spr == steps_per_revolution and 8 <= spr <= MAX_STEPS_PER_REV
    except (TypeError, ValueError, OverflowError):
        ok = False
    if isinstance(steps_per_revolution, bool) or not ok:
        raise ModelParameterError('steps_per_revolution', steps_per_revolution, spr_allowed)
    try:
        h = float(max_step)
    except (TypeError, ValueError):
        h = math.nan
    if not (math.isfinite(h) and 0.0 < h <= MAX_STEP_LIMIT):
        raise ModelParameterError('max_step', max_step, f'0 < value <= {MAX_STEP_LIMIT:g} s, finite')
    return spr, h


# ----------------------------------------------------------------------- kernels
@njit(cache=True, inline='always')
def _accel(x, v, th, om, K, C, V, m, l, M, gain, bdamp, J):
    """Accelerations (x'', theta'') and torque of Eq. 9."""
    tau = V * gain - bdamp * om
    inv_i = 1.0 / (m * l * l + J)
    ml = m * l
    s = math.sin(th)
    c = math.cos(th)
    mls = ml * s
    q = mls * inv_i
    ax = (q * tau + ml * om * om * c - K * x - C * v) / (m + M - mls * q)
    al = (tau + mls * ax) * inv_i
    return ax, al, tau


@njit(cache=True, inline='always')
def _accel_sc(x, v, s, c, om, K, C, V, m, l, M, gain, bdamp, J):
    """:func:`_accel` with sin(theta), cos(theta) given."""
    tau = V * gain - bdamp * om
    inv_i = 1.0 / (m * l * l + J)
    ml = m * l
    mls = ml * s
    q = mls * inv_i
    ax = (q * tau + ml * om * om * c - K * x - C * v) / (m + M - mls * q)
    al = (tau + mls * ax) * inv_i
    return ax, al


@njit(cache=True, inline='always')
def _rotate(s, c, d):
    """(sin(th + d), cos(th + d)) from (sin th, cos th): Taylor sin/cos of a small d
    (|d| < 0.25 rad: truncation < 1e-14), math.sin/cos otherwise."""
    if abs(d) < 0.25:
        d2 = d * d
        sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))))
        cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0 * (1.0 - d2 / 90.0))))
    else:
        sd = math.sin(d)
        cd = math.cos(d)
    return s * cd + c * sd, c * cd - s * sd


@njit(cache=True, inline='always')
def _rk4(x, v, th, om, h, K0, C0, V0, K1, C1, V1, m, l, M, gain, bdamp, J):
    """One RK4 step; K, C, V vary linearly from (K0, C0, V0) to (K1, C1, V1).

    sin/cos are evaluated once per step; the stage angles th + d are reached by
    rotating (sin th, cos th) by the small d (see :func:`_rotate`)."""
    Km = 0.5 * (K0 + K1)
    Cm = 0.5 * (C0 + C1)
    Vm = 0.5 * (V0 + V1)
    s1 = math.sin(th)
    c1 = math.cos(th)
    a1, b1 = _accel_sc(x, v, s1, c1, om, K0, C0, V0, m, l, M, gain, bdamp, J)
    hh = 0.5 * h
    x2 = x + hh * v
    v2 = v + hh * a1
    o2 = om + hh * b1
    s2, c2 = _rotate(s1, c1, hh * om)
    a2, b2 = _accel_sc(x2, v2, s2, c2, o2, Km, Cm, Vm, m, l, M, gain, bdamp, J)
    x3 = x + hh * v2
    v3 = v + hh * a2
    o3 = om + hh * b2
    s3, c3 = _rotate(s1, c1, hh * o2)
    a3, b3 = _accel_sc(x3, v3, s3, c3, o3, Km, Cm, Vm, m, l, M, gain, bdamp, J)
    x4 = x + h * v3
    v4 = v + h * a3
    o4 = om + h * b3
    s4, c4 = _rotate(s1, c1, h * o3)
    a4, b4 = _accel_sc(x4, v4, s4, c4, o4, K1, C1, V1, m, l, M, gain, bdamp, J)
    h6 = h / 6.0
    xn = x + h6 * (v + 2.0 * v2 + 2.0 * v3 + v4)
    vn = v + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    tn = th + h6 * (om + 2.0 * o2 + 2.0 * o3 + o4)
    on = om + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return xn, vn, tn, on, a1


@njit(cache=True, inline='always')
def _base_step(K, C, m, M, spr, h_max):
    """Step bound from the vibration: spr steps per natural period and RK4 stability."""
    h = h_max
    mt = m + M
    if K > 0.0:
        wn = math.sqrt(K / M)   # M <= effective mass: conservative
        hv = TWO_PI / (spr * wn)
        if hv < h:
            h = hv
    if C > 0.0:
        hc = 1.0 / (C / M)      # RK4 real-axis stability limit is 2.78 / rate
        if hc < h:
            h = hc
    return h


@njit(cache=True)
def _advance_kernel(state, dt, K0a, K1a, C0a, C1a, V0a, V1a, m, l, M, gain, bdamp, J,
                    Kb, R, spr, h_max, out):
    """Integrate n = len(K0a) output samples of length dt.

    Row k of ``out`` gets the state at the *start* of sample k: x, v, a, theta, omega,
    current, torque. ``state`` (x, v, theta, omega) is updated in place to the end."""
    n = K0a.shape[0]
    x = state[0]
    v = state[1]
    th = state[2]
    om = state[3]
    dphi = TWO_PI / spr
    for k in range(n):
        K0 = K0a[k]
        K1 = K1a[k]
        C0 = C0a[k]
        C1 = C1a[k]
        V0 = V0a[k]
        V1 = V1a[k]
        ax, al, tau = _accel(x, v, th, om, K0, C0, V0, m, l, M, gain, bdamp, J)
        out[k, 0] = x
        out[k, 1] = v
        out[k, 2] = ax
        out[k, 3] = th
        out[k, 4] = om
        out[k, 5] = (V0 - Kb * om) / R
        out[k, 6] = tau
        hb = _base_step(max(K0, K1), max(C0, C1), m, M, spr, h_max)
        aom = abs(om)
        if aom * hb > dphi:
            hb = dphi / aom
        nsub = int(math.ceil(dt / hb - 1e-9))
        if nsub < 1:
            nsub = 1
        hs = dt / nsub
        for j in range(nsub):
            f0 = j / nsub
            f1 = (j + 1) / nsub
            x, v, th, om, _ = _rk4(x, v, th, om, hs,
                                   K0 + (K1 - K0) * f0, C0 + (C1 - C0) * f0, V0 + (V1 - V0) * f0,
                                   K0 + (K1 - K0) * f1, C0 + (C1 - C0) * f1, V0 + (V1 - V0) * f1,
                                   m, l, M, gain, bdamp, J)
    state[0] = x
    state[1] = v
    state[2] = th
    state[3] = om


@njit(cache=True)
def _spinup_one(V, m, l, M, K, C, gain, bdamp, J, x0, v0, th0, om0, duration, window,
                spr, h_max, rec_dt, trace, res):
    """Spin-up (or any start state) of one configuration for ``duration`` seconds.

    res: 0 settled speed (mean over the last ``window``: (theta(T) - theta(T-w)) / w),
    1 displacement amplitude (max |x| in window), 2 acceleration amplitude
    (max |x''| in window), 3 min omega in window, 4 max omega in window,
    5 number of RK4 steps, 6 final x, 7 final v, 8 final theta, 9 final omega.
    trace[i] = mean speed over record interval i (length rec_dt)."""
    x = x0
    v = v0
    th = th0
    om = om0
    t = 0.0
    t_win = duration - window
    hb = _base_step(K, C, m, M, spr, h_max)
    dphi = TWO_PI / spr
    nrec = trace.shape[0]
    irec = 0
    t_rec = rec_dt
    th_rec = th
    th_win = th
    in_win = t_win <= 0.0
    amp = 0.0
    acc = 0.0
    omin = 1e300
    omax = -1e300
    nsteps = 0
    while t < duration - 1e-12:
        h = hb
        aom = abs(om)
        if aom * h > dphi:
            h = dphi / aom
        # land exactly on the next record time and on the window start
        t_next = duration
        if irec < nrec and t_rec < t_next:
            t_next = t_rec
        if not in_win and t_win < t_next:
            t_next = t_win
        if t + h > t_next - 1e-12:
            h = t_next - t
        x, v, th, om, a1 = _rk4(x, v, th, om, h, K, C, V, K, C, V, m, l, M, gain, bdamp, J)
        nsteps += 1
        if in_win:
            ax = abs(a1)
            if ax > acc:
                acc = ax
        t += h
        if in_win:
            ax_ = abs(x)
            if ax_ > amp:
                amp = ax_
            if om < omin:
                omin = om
            if om > omax:
                omax = om
        if not in_win and abs(t - t_win) <= 1e-12:
            in_win = True
            th_win = th
        if irec < nrec and abs(t - t_rec) <= 1e-12:
            trace[irec] = (th - th_rec) / rec_dt
            th_rec = th
            irec += 1
            t_rec = (irec + 1) * rec_dt
    if window > 0.0:
        res[0] = (th - th_win) / window
    else:
        res[0] = om
    # acceleration at the final state too
    a_end, _, _ = _accel(x, v, th, om, K, C, V, m, l, M, gain, bdamp, J)
    if abs(a_end) > acc:
        acc = abs(a_end)
    res[1] = amp
    res[2] = acc
    res[3] = omin
    res[4] = omax
    res[5] = nsteps
    res[6] = x
    res[7] = v
    res[8] = th
    res[9] = om


@njit(cache=True, parallel=True)
def _spinup_batch_kernel(P, duration, window, spr, h_max, rec_dt, traces, results):
    """P columns: V, m, l, M, K, C, gain, bdamp, J, x0, v0, th0, om0."""
    n = P.shape[0]
    for i in prange(n):
        _spinup_one(P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5], P[i, 6], P[i, 7],
                    P[i, 8], P[i, 9], P[i, 10], P[i, 11], P[i, 12], duration, window, spr,
                    h_max, rec_dt, traces[i], results[i])


@njit(cache=True)
def _spinup_serial_kernel(P, duration, window, spr, h_max, rec_dt, traces, results):
    n = P.shape[0]
    for i in range(n):
        _spinup_one(P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5], P[i, 6], P[i, 7],
                    P[i, 8], P[i, 9], P[i, 10], P[i, 11], P[i, 12], duration, window, spr,
                    h_max, rec_dt, traces[i], results[i])


# --------------------------------------------------------------- python helpers
def rhs(t, y, config: Configuration):
    """Plain-Python right-hand side dy/dt of Eq. 9 for y = (x, v, theta, omega)
    (for scipy solvers and checks; the kernels are compiled separately)."""
    mo = config.motor
    ax, al, _ = _accel.py_func(y[0], y[1], y[2], y[3], config.stiffness, config.damping,
                               config.voltage, config.off_balance_mass, config.eccentricity,
                               config.system_mass, mo.torque_gain(), mo.speed_damping(),
                               mo.rotor_inertia)
    return np.array([y[1], ax, y[3], al])


def mechanical_energy(config: Configuration, x, v, theta, omega):
    """Kinetic (Eq. 4 plus rotor J) + spring potential energy [J] (vectorized)."""
    m, l, M = config.off_balance_mass, config.eccentricity, config.system_mass
    J = config.motor.rotor_inertia
    x, v, theta, omega = (np.asarray(a, dtype=float) for a in (x, v, theta, omega))
    T = (0.5 * m * (v ** 2 + l ** 2 * omega ** 2 - 2 * l * v * omega * np.sin(theta))
         + 0.5 * M * v ** 2 + 0.5 * J * omega ** 2)
    return T + 0.5 * config.stiffness * x ** 2


@dataclass
class SpinUpResult:
    """Results of :func:`spin_up_batch` (arrays over the batch)."""

    settled_speed: np.ndarray           # rad/s, mean over the last `window` seconds
    displacement_amplitude: np.ndarray  # m, max |x| in the window
    acceleration_amplitude: np.ndarray  # m/s^2, max |x''| in the window
    speed_min: np.ndarray               # rad/s, min omega in the window
    speed_max: np.ndarray               # rad/s, max omega in the window
    settling_time: np.ndarray           # s, last time the record-interval mean speed is
                                        #   outside +-settling_tolerance of settled_speed
    steps: np.ndarray                   # RK4 steps taken
    final_state: np.ndarray             # (..., 4) x, v, theta, omega at the end
    trace_time: np.ndarray              # s, end times of the record intervals
    speed_trace: Optional[np.ndarray]   # (..., nrec) mean speed per record interval
    duration: float
    window: float


def _broadcast_params(voltage, off_balance_mass, eccentricity, system_mass, stiffness,
                      damping, motor: MotorParams):
    arrs = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (
        voltage, off_balance_mass, eccentricity, system_mass, stiffness, damping)))
    shape = arrs[0].shape
    names = ('voltage', 'off_balance_mass', 'eccentricity', 'system_mass', 'stiffness', 'damping')
    limits = ((0.0, 24.0, False), (0.0, 1.0, False), (0.0, 0.1, False), (0.0, 100.0, True),
              (0.0, 1e8, False), (0.0, 1e5, False))
    for name, a, (lo, hi, lo_open) in zip(names, arrs, limits):
        bad = ~np.isfinite(a) | (a < lo) | (a > hi) | ((a == lo) if lo_open else False)
        if np.any(bad):
            rng = f'{lo:g} {"<" if lo_open else "<="} value <= {hi:g}, finite'
            raise ModelParameterError(name, float(a[bad].flat[0]), rng)
    bad = (arrs[1] > 0) & (arrs[2] == 0)
    if np.any(bad):
        raise ModelParameterError('eccentricity', 0.0, '0 < value <= 0.1 m when off_balance_mass > 0',
                                  'zero eccentricity with a nonzero off-balance mass')
    return shape, arrs


def spin_up_batch(voltage=None, off_balance_mass=None, eccentricity=None, system_mass=None,
                  stiffness=None, damping=None, motor: Optional[MotorParams] = None,
                  configs: Optional[Sequence[Configuration]] = None, duration: float = 2.0,
                  window: Optional[float] = None, state0=None,
                  steps_per_revolution: int = DEFAULT_STEPS_PER_REV,
                  max_step: float = DEFAULT_MAX_STEP, record_interval: float = 5e-3,
                  settling_tolerance: float = 0.02, store_trace: bool = False,
                  parallel: bool = True) -> SpinUpResult:
    """Integrate Eq. 9 from rest (or ``state0``) for ``duration`` s for many configurations.

    Pass either ``configs`` (a sequence of Configuration; their motors may differ) or
    broadcastable arrays of the six parameters with one ``motor``. Compiled RK4, batched
    with numba ``prange`` over the configurations. Results have the broadcast shape."""
    duration = float(duration)
    if not (duration > 0 and math.isfinite(duration)):
        raise ModelParameterError('duration', duration, '0 < value, finite (s)')
    if window is None:
        window = 0.1 * duration
    window = float(window)
    if not (0 <= window <= duration):
        raise ModelParameterError('window', window, f'0 <= value <= duration ({duration:g} s)')
    steps_per_revolution, max_step = check_ode_options(steps_per_revolution, max_step)
    if not (0 < record_interval <= duration):
        raise ModelParameterError('record_interval', record_interval, f'0 < value <= {duration:g} s')
    if configs is not None:
        configs = list(configs)
        shape = (len(configs),)
        P = np.empty((len(configs), 13))
        for i, c in enumerate(configs):
            mo = c.motor
            P[i, :9] = (c.voltage, c.off_balance_mass, c.eccentricity, c.system_mass,
                        c.stiffness, c.damping, mo.torque_gain(), mo.speed_damping(),
                        mo.rotor_inertia)
    else:
        motor = motor or MotorParams()
        shape, arrs = _broadcast_params(voltage, off_balance_mass, eccentricity, system_mass,
                                        stiffness, damping, motor)
        n = int(np.prod(shape)) if shape else 1
        P = np.empty((n, 13))
        for j, a in enumerate(arrs):
            P[:, j] = a.ravel()
        P[:, 6] = motor.torque_gain()
        P[:, 7] = motor.speed_damping()
        P[:, 8] = motor.rotor_inertia
    n = P.shape[0]
    if state0 is None:
        P[:, 9:13] = 0.0
    else:
        s0 = np.broadcast_to(np.asarray(state0, dtype=float), shape + (4,)).reshape(n, 4)
        P[:, 9:13] = s0
    nrec = max(1, int(round(duration / record_interval)))
    rec_dt = duration / nrec
    traces = np.zeros((n, nrec))
    results = np.zeros((n, 10))
    kern = _spinup_batch_kernel if (parallel and n > 1) else _spinup_serial_kernel
    kern(P, duration, window, float(steps_per_revolution), float(max_step), rec_dt, traces,
         results)
    settled = results[:, 0]
    dev = np.abs(traces - settled[:, None]) > settling_tolerance * np.abs(settled[:, None])
    any_dev = dev.any(axis=1)
    last = nrec - 1 - np.argmax(dev[:, ::-1], axis=1)
    settling = np.where(any_dev, (last + 1) * rec_dt, 0.0)
    rs = lambda a: a.reshape(shape)  # noqa: E731
    return SpinUpResult(
        settled_speed=rs(settled), displacement_amplitude=rs(results[:, 1]),
        acceleration_amplitude=rs(results[:, 2]), speed_min=rs(results[:, 3]),
        speed_max=rs(results[:, 4]), settling_time=rs(settling),
        steps=rs(results[:, 5].astype(np.int64)),
        final_state=results[:, 6:10].reshape(shape + (4,)),
        trace_time=(np.arange(nrec) + 1) * rec_dt,
        speed_trace=traces.reshape(shape + (nrec,)) if store_trace else None,
        duration=duration, window=window)


# ------------------------------------------------------------------ streaming
@dataclass
class SimChunk:
    """One chunk of samples from :meth:`Simulator.advance` (arrays of length n).

    Sample k is the state at time t[k] = start + k / sample_rate."""

    t: np.ndarray                  # s
    displacement: np.ndarray       # m (x of the vibrating mass M)
    velocity: np.ndarray           # m/s
    acceleration: np.ndarray       # m/s^2 (x'' of M: what the accelerometer sees)
    angle: np.ndarray              # rad, unwrapped rotor angle
    angular_velocity: np.ndarray   # rad/s
    current: np.ndarray            # A, (V - Kb omega) / R
    torque: np.ndarray             # N m, tau of Eq. 9
    stiffness: np.ndarray          # N/m
    damping: np.ndarray            # N s/m
    voltage: np.ndarray            # V
    sample_rate: float

    def __len__(self):
        return self.t.shape[0]


_SCHEDULED = ('stiffness', 'damping', 'voltage')
_SCHED_LIMITS = {'stiffness': (0.0, 1e8, 'N/m'), 'damping': (0.0, 1e5, 'N s/m'),
                 'voltage': (0.0, 24.0, 'V')}


class Simulator:
    """Streaming integrator of Eq. 9 (compiled RK4, substeps inside each sample).

    ``sim.stiffness``, ``sim.damping``, ``sim.voltage`` accept a float or a
    :class:`Schedule`; a Schedule's time 0 is the simulator time at assignment (use
    :meth:`set_schedule` with ``origin`` for another origin)."""

    def __init__(self, config: Configuration, sample_rate: float = 10_000.0, state=None,
                 steps_per_revolution: int = DEFAULT_STEPS_PER_REV,
                 max_step: float = DEFAULT_MAX_STEP):
        if not isinstance(config, Configuration):
            raise ModelParameterError('config', config, 'a Configuration')
        sr = float(sample_rate)
        if not (math.isfinite(sr) and 0 < sr <= 1e7):
            raise ModelParameterError('sample_rate', sample_rate, '0 < value <= 1e7 Hz, finite')
        steps_per_revolution, max_step = check_ode_options(steps_per_revolution, max_step)
        self._sample_rate = sr
        self._spr = float(int(steps_per_revolution))
        self._h_max = float(max_step)
        self._config = config
        self._sched = {}
        self._origin = {}
        self._t0 = 0.0
        self._count = 0
        self._state = np.zeros(4)
        if state is not None:
            self.state = state
        self._set_constants(config)

    # -- configuration -------------------------------------------------------
    def _set_constants(self, config: Configuration):
        mo = config.motor
        self._m = config.off_balance_mass
        self._l = config.eccentricity
        self._M = config.system_mass
        self._gain = mo.torque_gain()
        self._bdamp = mo.speed_damping()
        self._J = mo.rotor_inertia
        self._Kb = mo.back_emf_constant
        self._R = mo.resistance
        for name in _SCHEDULED:
            self._sched[name] = Schedule.constant(getattr(config, name))
            self._origin[name] = 0.0

    def set_configuration(self, config: Configuration):
        """Replace all parameters (schedules become the config's constants); the state
        (x, v, theta, omega) and the time continue."""
        if not isinstance(config, Configuration):
            raise ModelParameterError('config', config, 'a Configuration')
        config.validate()
        self._config = config
        self._set_constants(config)

    @property
    def configuration(self) -> Configuration:
        """The configuration with stiffness, damping and voltage at the current time."""
        t = self.time
        return self._config.replace(**{n: self._value(n, t) for n in _SCHEDULED})

    def _value(self, name, t):
        return float(self._sched[name].value_at(max(0.0, t - self._origin[name])))

    def set_schedule(self, name: str, value, origin: Optional[float] = None):
        """Set 'stiffness', 'damping' or 'voltage' to a float or Schedule; the schedule's
        t = 0 is ``origin`` (simulator time, default: now)."""
        if name not in _SCHEDULED:
            raise ModelParameterError('name', name, "'stiffness', 'damping' or 'voltage'")
        sched = as_schedule(value, name)
        lo, hi, unit = _SCHED_LIMITS[name]
        if np.any(sched.values < lo) or np.any(sched.values > hi):
            bad = sched.values[(sched.values < lo) | (sched.values > hi)][0]
            raise ModelParameterError(name, float(bad), f'{lo:g} <= value <= {hi:g} {unit}')
        self._sched[name] = sched
        self._origin[name] = self.time if origin is None else float(origin)

    def get_schedule(self, name: str) -> Schedule:
        return self._sched[name]

    def _prop(name):  # noqa: N805
        def getter(self):
            return self._value(name, self.time)

        def setter(self, value):
            self.set_schedule(name, value)
        return property(getter, setter, doc=f'{name} now (set: float or Schedule)')

    stiffness = _prop('stiffness')
    damping = _prop('damping')
    voltage = _prop('voltage')
    del _prop

    # -- state -----------------------------------------------------------------
    @property
    def sample_rate(self) -> float:
        return self._sample_rate

    @property
    def time(self) -> float:
        return self._t0 + self._count / self._sample_rate

    @property
    def state(self):
        """(x [m], v [m/s], theta [rad], omega [rad/s]) as a tuple of floats."""
        return tuple(float(s) for s in self._state)

    @state.setter
    def state(self, value):
        s = np.asarray(value, dtype=float).ravel()
        if s.size != 4 or not np.all(np.isfinite(s)):
            raise ModelParameterError('state', value, '4 finite numbers (x, v, theta, omega)')
        self._state = s.copy()

    def reset(self, time: Optional[float] = None, state=None):
        """Back to rest (or ``state``) at the current time, or at ``time``."""
        if time is not None:
            t = float(time)
            if not (math.isfinite(t) and t >= 0):
                raise ModelParameterError('time', time, 'value >= 0 s, finite')
            self._t0 = t
            self._count = 0
        self._state = np.zeros(4)
        if state is not None:
            self.state = state

    # -- integration -----------------------------------------------------------
    def advance(self, n_samples: int) -> SimChunk:
        """Integrate ``n_samples`` samples; returns them (state at each sample start)."""
        n = int(n_samples)
        if n < 0 or n != n_samples:
            raise ModelParameterError('n_samples', n_samples, 'integer >= 0')
        dt = 1.0 / self._sample_rate
        k = np.arange(n + 1, dtype=float)
        tb = self._t0 + (self._count + k) / self._sample_rate
        vals = {}
        for name in _SCHEDULED:
            sch = self._sched[name]
            v = np.asarray(sch.value_at(np.maximum(tb - self._origin[name], 0.0)), dtype=float)
            if sch.interpolation == 'step':
                vals[name] = (v[:-1], v[:-1])
            else:
                vals[name] = (v[:-1], v[1:])
        out = np.empty((n, 7))
        if n:
            _advance_kernel(self._state, dt, vals['stiffness'][0], vals['stiffness'][1],
                            vals['damping'][0], vals['damping'][1], vals['voltage'][0],
                            vals['voltage'][1], self._m, self._l, self._M, self._gain,
                            self._bdamp, self._J, self._Kb, self._R, self._spr, self._h_max,
                            out)
        chunk = SimChunk(t=tb[:-1], displacement=out[:, 0], velocity=out[:, 1],
                         acceleration=out[:, 2], angle=out[:, 3], angular_velocity=out[:, 4],
                         current=out[:, 5], torque=out[:, 6], stiffness=vals['stiffness'][0],
                         damping=vals['damping'][0], voltage=vals['voltage'][0],
                         sample_rate=self._sample_rate)
        self._count += n
        return chunk

    def run(self, duration: float) -> SimChunk:
        """Advance by round(duration * sample_rate) samples."""
        return self.advance(int(round(float(duration) * self._sample_rate)))
