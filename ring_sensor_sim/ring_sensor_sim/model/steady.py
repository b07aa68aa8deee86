"""Stationary speeds by energy balance (Kononenko averaging; model-notes section 7).

With the steady response amplitude A(w) = m l w^2 / sqrt((K - (M+m) w^2)^2 + (C w)^2) the
vibration absorbs the mean torque H(w) = C w A(w)^2 / 2; stationary speeds solve

    drive(w) = V Kt/R - (nu + Kb Kt/R) w = H(w).

Multiplying by D(w) = (K - (M+m) w^2)^2 + (C w)^2 > 0 (C > 0) turns this into the quintic

    p(w) = (V Kt/R - b w) D(w) - (C m^2 l^2 / 2) w^5 = 0,

whose real roots in (0, w_free] are found exactly (up to rounding) by isolating them
between the critical points of p (recursively through its derivatives) and polishing
with safeguarded Newton steps. A root is stable when d(drive - H)/dw < 0, which has the
sign of p'(w). Compiled with numba and parallel over configurations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from numba import njit, prange

from .params import Configuration, ModelParameterError, MotorParams

__all__ = ['SteadyState', 'SteadyMap', 'SpinUp', 'stationary_speeds', 'steady_map',
           'spin_up', 'spin_up_speed', 'hysteresis', 'Hysteresis', 'response_amplitude',
           'load_torque', 'drive_torque']

MAX_ROOTS = 5


# ----------------------------------------------------------------------- kernels
@njit(cache=True, inline='always')
def _horner(c, deg, s):
    r = c[deg]
    for k in range(deg - 1, -1, -1):
        r = r * s + c[k]
    return r


@njit(cache=True)
def _bracket_root(c, dc, deg, lo, hi, plo, tol):
    """Root of polynomial c (degree deg, derivative dc) in [lo, hi] with a sign change."""
    a = lo
    b = hi
    fa = plo
    x = 0.5 * (a + b)
    for _ in range(80):
        fx = _horner(c, deg, x)
        if fx == 0.0:
            return x
        if (fx > 0.0) == (fa > 0.0):
            a = x
            fa = fx
        else:
            b = x
        if b - a < tol:
            return 0.5 * (a + b)
        d = _horner(dc, deg - 1, x) if deg > 0 else 0.0
        xn = x - fx / d if d != 0.0 else 0.5 * (a + b)
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        elif abs(xn - x) < 0.25 * tol:
            return xn
        x = xn
    return x


@njit(cache=True)
def _roots_unit(coef, lo, hi, out):
    """Real roots of sum coef[k] s^k (degree <= 5) in (lo, hi), ascending -> count."""
    # derivative table: D[j] = j-th derivative coefficients
    D = np.zeros((6, 6))
    for k in range(6):
        D[0, k] = coef[k]
    for j in range(1, 6):
        for k in range(6 - j):
            D[j, k] = D[j - 1, k + 1] * (k + 1)
    pts = np.empty(7)
    crit = np.empty(6)
    ncrit = 0          # roots of the (j+1)-th derivative, ascending
    for j in range(4, -1, -1):
        deg = 5 - j
        c = D[j]
        dc = D[j + 1]
        npts = 0
        pts[npts] = lo
        npts += 1
        for i in range(ncrit):
            pts[npts] = crit[i]
            npts += 1
        pts[npts] = hi
        npts += 1
        nnew = 0
        tol = 1e-15 if j == 0 else 1e-13
        fprev = _horner(c, deg, pts[0])
        for i in range(npts - 1):
            a = pts[i]
            b = pts[i + 1]
            fb = _horner(c, deg, b)
            if fprev == 0.0 and i > 0:
                pass  # root exactly at a critical point: recorded at the previous step
            elif (fprev > 0.0 and fb < 0.0) or (fprev < 0.0 and fb > 0.0):
                crit_new = _bracket_root(c, dc, deg, a, b, fprev, tol)
                out[nnew] = crit_new
                nnew += 1
            elif fb == 0.0 and b < hi:
                out[nnew] = b
                nnew += 1
            fprev = fb
        for i in range(nnew):
            crit[i] = out[i]
        ncrit = nnew
    return ncrit


@njit(cache=True, inline='always')
def _coeffs(V, m, l, Mt, K, C, gain, bdamp, W, coef):
    a = V * gain
    b = bdamp
    cc = 0.5 * C * m * m * l * l
    q = C * C - 2.0 * K * Mt
    coef[0] = a * K * K
    coef[1] = -b * K * K * W
    W2 = W * W
    coef[2] = a * q * W2
    coef[3] = -b * q * W2 * W
    W4 = W2 * W2
    coef[4] = a * Mt * Mt * W4
    coef[5] = -(b * Mt * Mt + cc) * W4 * W
    mx = 0.0
    for k in range(6):
        if abs(coef[k]) > mx:
            mx = abs(coef[k])
    if mx > 0.0:
        for k in range(6):
            coef[k] /= mx


@njit(cache=True)
def _steady_one(V, m, l, M, K, C, gain, bdamp, speeds, stable, amp, acc, load):
    """All stationary speeds of one configuration -> number of roots (<= MAX_ROOTS)."""
    for i in range(MAX_ROOTS):
        speeds[i] = np.nan
        stable[i] = False
        amp[i] = np.nan
        acc[i] = np.nan
        load[i] = np.nan
    Mt = M + m
    a = V * gain
    if a <= 0.0 or bdamp <= 0.0:
        # no drive (or no speed damping): the only stationary state is rest / undefined
        if a <= 0.0:
            speeds[0] = 0.0
            stable[0] = True
            amp[0] = 0.0
            acc[0] = 0.0
            load[0] = 0.0
            return 1
        return 0
    wf = a / bdamp
    cc = 0.5 * C * m * m * l * l
    if cc == 0.0:
        n = 1
        speeds[0] = wf
        stable[0] = True
        w = wf
        den = (K - Mt * w * w) ** 2 + (C * w) ** 2
        A = m * l * w * w / math.sqrt(den) if den > 0.0 else (0.0 if m * l == 0.0 else np.inf)
        amp[0] = A
        acc[0] = A * w * w
        load[0] = 0.0
        return n
    W = wf * (1.0 + 1e-7)
    coef = np.empty(6)
    _coeffs(V, m, l, Mt, K, C, gain, bdamp, W, coef)
    roots = np.empty(6)
    n = _roots_unit(coef, 1e-9, 1.0, roots)
    dcoef = np.empty(5)
    for k in range(5):
        dcoef[k] = coef[k + 1] * (k + 1)
    for i in range(min(n, MAX_ROOTS)):
        s = roots[i]
        w = s * W
        den = (K - Mt * w * w) ** 2 + (C * w) ** 2
        A = m * l * w * w / math.sqrt(den)
        speeds[i] = w
        stable[i] = _horner(dcoef, 4, s) < 0.0
        amp[i] = A
        acc[i] = A * w * w
        load[i] = 0.5 * C * w * A * A
    return n


@njit(cache=True, parallel=True)
def _steady_batch(P, speeds, stable, amp, acc, load, nroots):
    """P columns: V, m, l, M, K, C, gain, bdamp."""
    for i in prange(P.shape[0]):
        nroots[i] = _steady_one(P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5],
                                P[i, 6], P[i, 7], speeds[i], stable[i], amp[i], acc[i], load[i])


@njit(cache=True)
def _steady_serial(P, speeds, stable, amp, acc, load, nroots):
    for i in range(P.shape[0]):
        nroots[i] = _steady_one(P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5],
                                P[i, 6], P[i, 7], speeds[i], stable[i], amp[i], acc[i], load[i])


# --------------------------------------------------------------- analytic pieces
def response_amplitude(omega, off_balance_mass, eccentricity, system_mass, stiffness, damping):
    """Steady forced amplitude A(w) = m l w^2 / sqrt((K - (M+m) w^2)^2 + (C w)^2) [m]."""
    w = np.asarray(omega, dtype=float)
    mt = np.asarray(system_mass) + np.asarray(off_balance_mass)
    den = np.sqrt((stiffness - mt * w ** 2) ** 2 + (damping * w) ** 2)
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.asarray(off_balance_mass) * np.asarray(eccentricity) * w ** 2 / den


def load_torque(omega, off_balance_mass, eccentricity, system_mass, stiffness, damping):
    """Mean torque absorbed by the vibration H(w) = C w A(w)^2 / 2 [N m]."""
    A = response_amplitude(omega, off_balance_mass, eccentricity, system_mass, stiffness, damping)
    return 0.5 * np.asarray(damping) * np.asarray(omega, dtype=float) * A ** 2


def drive_torque(omega, voltage, motor: Optional[MotorParams] = None):
    """Motor torque line V Kt/R - (nu + Kb Kt/R) w [N m]."""
    motor = motor or MotorParams()
    return motor.torque(voltage, omega)


# ----------------------------------------------------------------------- results
@dataclass
class SteadyState:
    """Stationary speeds of one configuration (arrays, one entry per root, ascending)."""

    speeds: np.ndarray                  # rad/s
    stable: np.ndarray                  # bool
    displacement_amplitude: np.ndarray  # m
    acceleration_amplitude: np.ndarray  # m/s^2 (A w^2)
    load_torque: np.ndarray             # N m (H(w))

    @property
    def stable_speeds(self) -> np.ndarray:
        return self.speeds[self.stable]

    @property
    def n_stable(self) -> int:
        return int(np.count_nonzero(self.stable))

    def as_dict(self) -> dict:
        return {'speeds': self.speeds.tolist(), 'stable': self.stable.tolist(),
                'displacement_amplitude': self.displacement_amplitude.tolist(),
                'acceleration_amplitude': self.acceleration_amplitude.tolist(),
                'load_torque': self.load_torque.tolist()}


@dataclass
class SteadyMap:
    """Vectorized energy balance: arrays of shape broadcast + (max_roots,), NaN-padded."""

    speeds: np.ndarray
    stable: np.ndarray
    displacement_amplitude: np.ndarray
    acceleration_amplitude: np.ndarray
    load_torque: np.ndarray
    n_roots: np.ndarray                 # broadcast shape, total number of roots found
    n_stable: np.ndarray                # broadcast shape

    def lowest_stable(self):
        """Speed of the lowest stable root (quasi-static spin-up from rest) [rad/s]."""
        s = np.where(self.stable, self.speeds, np.inf)
        out = np.min(s, axis=-1)
        return np.where(np.isfinite(out), out, np.nan)

    def highest_stable(self):
        s = np.where(self.stable, self.speeds, -np.inf)
        out = np.max(s, axis=-1)
        return np.where(np.isfinite(out), out, np.nan)


def _params_matrix(voltage, off_balance_mass, eccentricity, system_mass, stiffness, damping,
                   motor):
    from .dynamics import _broadcast_params
    shape, arrs = _broadcast_params(voltage, off_balance_mass, eccentricity, system_mass,
                                    stiffness, damping, motor)
    n = int(np.prod(shape)) if shape else 1
    P = np.empty((n, 8))
    for j, a in enumerate(arrs):
        P[:, j] = a.ravel()
    P[:, 6] = motor.torque_gain()
    P[:, 7] = motor.speed_damping()
    return shape, P


def steady_map(voltage, off_balance_mass, eccentricity, system_mass, stiffness, damping=None,
               motor: Optional[MotorParams] = None, max_roots: int = 3,
               damping_ratio=None, parallel: bool = True) -> SteadyMap:
    """Energy balance over broadcast arrays of parameters (SI units).

    Give ``damping`` [N s/m] or ``damping_ratio`` (C = 2 z sqrt(K (M + m))). Returns
    arrays with a trailing root axis of length ``max_roots`` (NaN-padded) and ``n_roots``.
    """
    motor = motor or MotorParams()
    if not (1 <= int(max_roots) <= MAX_ROOTS):
        raise ModelParameterError('max_roots', max_roots, f'integer 1..{MAX_ROOTS}')
    if (damping is None) == (damping_ratio is None):
        raise ModelParameterError('damping', damping, 'exactly one of damping or damping_ratio')
    if damping is None:
        z = np.asarray(damping_ratio, dtype=float)
        if np.any(~np.isfinite(z)) or np.any(z < 0):
            raise ModelParameterError('damping_ratio', float(np.ravel(z)[0]), 'value >= 0, finite')
        damping = 2.0 * z * np.sqrt(np.asarray(stiffness, dtype=float) *
                                    (np.asarray(system_mass, dtype=float) +
                                     np.asarray(off_balance_mass, dtype=float)))
    shape, P = _params_matrix(voltage, off_balance_mass, eccentricity, system_mass, stiffness,
                              damping, motor)
    n = P.shape[0]
    speeds = np.empty((n, MAX_ROOTS))
    stable = np.zeros((n, MAX_ROOTS), dtype=np.bool_)
    amp = np.empty((n, MAX_ROOTS))
    acc = np.empty((n, MAX_ROOTS))
    load = np.empty((n, MAX_ROOTS))
    nroots = np.zeros(n, dtype=np.int64)
    kern = _steady_batch if (parallel and n > 256) else _steady_serial
    kern(P, speeds, stable, amp, acc, load, nroots)
    r = int(max_roots)
    shp = shape + (r,)
    return SteadyMap(speeds=speeds[:, :r].reshape(shp), stable=stable[:, :r].reshape(shp),
                     displacement_amplitude=amp[:, :r].reshape(shp),
                     acceleration_amplitude=acc[:, :r].reshape(shp),
                     load_torque=load[:, :r].reshape(shp), n_roots=nroots.reshape(shape),
                     n_stable=stable.sum(axis=1).reshape(shape))


def stationary_speeds(config: Configuration) -> SteadyState:
    """Every stationary speed of one configuration with stability, amplitudes, load."""
    if not isinstance(config, Configuration):
        raise ModelParameterError('config', config, 'a Configuration')
    mp = steady_map(config.voltage, config.off_balance_mass, config.eccentricity,
                    config.system_mass, config.stiffness, config.damping, motor=config.motor,
                    max_roots=MAX_ROOTS, parallel=False)
    k = int(min(mp.n_roots, MAX_ROOTS))
    return SteadyState(speeds=mp.speeds[:k].copy(), stable=mp.stable[:k].copy(),
                       displacement_amplitude=mp.displacement_amplitude[:k].copy(),
                       acceleration_amplitude=mp.acceleration_amplitude[:k].copy(),
                       load_torque=mp.load_torque[:k].copy())


# ---------------------------------------------------------------------- spin-up
@dataclass
class SpinUp:
    """Where a spin-up from rest ends (see :func:`spin_up`)."""

    speed: float                 # rad/s: the stationary (energy-balance) speed reached
    branch: int                  # index into steady.speeds (-1: no stable root matched)
    steady: SteadyState
    ode_speed: Optional[float]   # rad/s: ODE mean speed over the final window (None: not run)
    settling_time: Optional[float]
    method: str                  # 'energy' (single stable root) or 'ode'

    def as_dict(self) -> dict:
        return {'speed': self.speed, 'branch': self.branch, 'ode_speed': self.ode_speed,
                'settling_time': self.settling_time, 'method': self.method}


def _match_branch(ss: SteadyState, w: float, tolerance: float):
    if ss.speeds.size == 0:
        return -1
    cand = np.where(ss.stable)[0]
    if cand.size == 0:
        return -1
    j = cand[np.argmin(np.abs(ss.speeds[cand] - w))]
    return int(j) if abs(ss.speeds[j] - w) <= tolerance * max(abs(ss.speeds[j]), 1e-12) else -1


def spin_up(config: Configuration, duration: float = 2.0, method: str = 'auto',
            tolerance: float = 0.03, **ode_options) -> SpinUp:
    """Speed a spin-up from rest settles at.

    ``method='auto'``: energy balance when there is one stable speed (any spin-up ends
    there), else the compiled ODE decides the branch (passage through resonance).
    ``'ode'`` always integrates. ``speed`` is the stable root nearest to the ODE's mean
    speed over the final window (within ``tolerance``); if none is that close (not settled
    after ``duration``) it is the ODE's mean speed and ``branch`` is -1."""
    from .dynamics import spin_up_batch
    if method not in ('auto', 'ode'):
        raise ModelParameterError('method', method, "'auto' or 'ode'")
    try:
        d = float(duration)
    except (TypeError, ValueError):
        d = math.nan
    if not (0.0 < d < math.inf):     # checked even when the energy balance answers
        raise ModelParameterError('duration', duration, '0 < value, finite (s)')
    ss = stationary_speeds(config)
    stable_idx = np.where(ss.stable)[0]
    if method == 'auto' and stable_idx.size == 1:
        j = int(stable_idx[0])
        return SpinUp(float(ss.speeds[j]), j, ss, None, None, 'energy')
    r = spin_up_batch(configs=[config], duration=duration, parallel=False, **ode_options)
    w = float(r.settled_speed[0])
    j = _match_branch(ss, w, tolerance)
    speed = float(ss.speeds[j]) if j >= 0 else w
    return SpinUp(speed, j, ss, w, float(r.settling_time[0]), 'ode')


def spin_up_speed(config: Configuration, duration: float = 2.0, method: str = 'auto',
                  **kw) -> float:
    """Stationary speed [rad/s] that a spin-up from rest reaches (see :func:`spin_up`)."""
    return spin_up(config, duration=duration, method=method, **kw).speed


# ------------------------------------------------------------------- hysteresis
@dataclass
class Hysteresis:
    """Quasi-static slow sweep up then down of one parameter."""

    parameter: str
    values: np.ndarray      # swept values, sorted ascending (the up sweep's order)
    up: np.ndarray          # rad/s, speed on the up sweep
    down: np.ndarray        # rad/s, speed on the down sweep (same value order)
    jumps_up: np.ndarray    # values where the up sweep jumps (> jump_threshold relative)
    jumps_down: np.ndarray

    def as_dict(self):
        return {'parameter': self.parameter, 'values': self.values.tolist(),
                'up': self.up.tolist(), 'down': self.down.tolist(),
                'jumps_up': self.jumps_up.tolist(), 'jumps_down': self.jumps_down.tolist()}


def _follow(speeds, stable, drive_minus_load_at, w_prev):
    """Attractor of the averaged 1-D dynamics I w' = f(w) starting at w_prev."""
    ok = np.isfinite(speeds)
    r = speeds[ok]
    st = stable[ok]
    if r.size == 0:
        return np.nan
    f = drive_minus_load_at(w_prev)
    if f > 0:
        cand = r[(r >= w_prev) & st]
        return float(cand.min()) if cand.size else float(r[st].max() if st.any() else r.max())
    cand = r[(r <= w_prev) & st]
    return float(cand.max()) if cand.size else float(r[st].min() if st.any() else r.min())


def hysteresis(config: Configuration, parameter: str, values, start_speed: Optional[float] = None,
               jump_threshold: float = 0.05) -> Hysteresis:
    """Slow sweep of ``parameter`` ('stiffness', 'voltage', 'damping', 'system_mass',
    'off_balance_mass', 'eccentricity') over ``values`` up then back down, following the
    stable branch of the averaged speed equation (Sommerfeld jumps where it disappears).

    The up sweep runs in the direction of increasing ``parameter`` and starts from
    ``start_speed`` (default: rest, i.e. the lowest stable root); the down sweep returns.
    ``values`` may come in any order: they are sorted ascending (duplicates dropped) and
    ``Hysteresis.values`` holds the sorted values that ``up`` and ``down`` refer to."""
    allowed = ('stiffness', 'voltage', 'damping', 'system_mass', 'off_balance_mass', 'eccentricity')
    if parameter not in allowed:
        raise ModelParameterError('parameter', parameter, 'one of ' + ', '.join(allowed))
    vals = np.asarray(values, dtype=float).ravel()
    if not np.all(np.isfinite(vals)):
        raise ModelParameterError('values', values, 'finite numbers')
    # 'up' means increasing parameter: a descending input must not swap the branches
    vals = np.unique(vals)
    if vals.size < 2:
        raise ModelParameterError('values', values, 'at least 2 distinct values')
    base = {k: getattr(config, k) for k in ('voltage', 'off_balance_mass', 'eccentricity',
                                            'system_mass', 'stiffness', 'damping')}
    base[parameter] = vals
    mp = steady_map(motor=config.motor, max_roots=MAX_ROOTS, **base)
    mo = config.motor

    def f_at(i):
        p = {k: (np.ravel(np.broadcast_to(v, vals.shape))[i]) for k, v in base.items()}

        def f(w):
            return float(mo.torque(p['voltage'], w) - load_torque(
                w, p['off_balance_mass'], p['eccentricity'], p['system_mass'],
                p['stiffness'], p['damping']))
        return f

    def sweep(order, w):
        out = np.empty(vals.size)
        prev_n = -1
        prev_j = -1
        for i in order:
            sp, st = mp.speeds[i], mp.stable[i]
            n = int(np.count_nonzero(np.isfinite(sp)))
            if n == prev_n and 0 <= prev_j < n and st[prev_j]:
                j = prev_j                      # same root structure: continue the branch
                w = float(sp[j])
            else:                               # roots born or died: basin of w
                w = _follow(sp, st, f_at(i), w)
                j = int(np.nanargmin(np.abs(sp - w))) if n else -1
            out[i] = w
            prev_n, prev_j = n, j
        return out, w

    up, w = sweep(range(vals.size), 0.0 if start_speed is None else float(start_speed))
    down, _ = sweep(range(vals.size - 1, -1, -1), w)

    def jumps(sp, order):
        # a jump: a large speed change where the number of stable roots changes
        # (the followed branch ended in a saddle-node), not a fast-moving branch
        out = []
        ns = mp.n_stable
        for a, b in zip(order[:-1], order[1:]):
            if (ns[a] != ns[b] and
                    abs(sp[b] - sp[a]) > jump_threshold * max(sp[a], sp[b], 1e-12)):
                out.append(0.5 * (vals[a] + vals[b]))
        return np.asarray(out)
    idx = np.arange(vals.size)
    return Hysteresis(parameter, vals, up, down, jumps(up, idx), jumps(down, idx[::-1]))
