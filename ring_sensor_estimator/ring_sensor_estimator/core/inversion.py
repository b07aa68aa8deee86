"""From (motor frequency, vibration amplitude) to stiffness through the model library.

The physics is ``ring_sensor_sim.model`` only: a table of the energy-balance stationary
speeds (:func:`ring_sensor_sim.model.steady_map`, vectorized) and their acceleration
amplitudes is computed over a stiffness grid for the current configuration. How damping
and system mass follow stiffness comes from the model's parameter sets through a
:class:`TableSpec`:

* ``kind='ring'``: grid linear in the normalized force level NFL 0..1,
  ``K = RingParams.stiffness(nfl)``, ``C = RingParams.skin_damping(nfl)``,
  ``M = RingParams.system_mass`` (or the configured ``system_mass``), via
  ``presets.RingExperiment.arrays``.
* ``kind='beam'``: grid geometric in K, M and C from Table 6 / Figure 19 via
  ``presets.BeamExperiment.arrays`` (``system_mass`` is then ignored).
* ``kind='custom'``: a callable ``load(K) -> dict(system_mass=..., damping=...)``.

Inversion (:func:`invert`). The stable stationary speeds form curves w(K) (one for the
ring; the beam has a bistable stretch with two). Speed is not monotone in K (it dips near
resonance), so a measured speed usually has several preimages. Every crossing of the
measured speed with every curve is a candidate (linear interpolation inside the grid
cell); candidates are scored by

* the vibration amplitude: ``(A - A(K))^2 / (var_A + (amplitude_tolerance A(K))^2)``
  (the model's amplitude is less trustworthy than its speed: sensor gain, mounting);
* continuity in time with the previous estimate: ``(K - K_prev)^2 / sigma_p^2`` with
  ``sigma_p = sd_prev + max_stiffness_rate * dt``, and a penalty ``switch_penalty`` for
  jumping to another monotone piece of a curve (the other side of the dip) unless the
  previous or the current speed is within ``dip_tolerance`` of the speed extremum that
  separates the pieces (the speed must pass the dip to change side).

The best candidate is reported with its branch (SUBCRITICAL: w < natural frequency, stiff
side; SUPERCRITICAL: w > natural frequency). If another candidate scores within
``ambiguity_threshold`` of it and lies further than 3 standard deviations away,
FLAG_AMBIGUOUS is set (never silently guessed). Near a speed extremum (slope -> 0) the
variance grows without bound; a measurement just beyond the extremum (no crossing, but
within 3 sigma) yields the extremum itself, flagged ambiguous. A speed outside every
curve gives the nearest curve end with FLAG_OUT_OF_RANGE.

Variances: ``var_K = (var_w + (speed_tolerance w)^2) / (dw/dK)^2`` from the local slope
of the table (plus the grid's interpolation error), damping ``(dC/dK)^2 var_K``.

:class:`TableBuilder` recomputes tables in a background thread: callers never block and
see ``stale`` (FLAG_TABLE_STALE) while the table for a new configuration is built.
"""

import dataclasses
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ring_sensor_sim.model import (BeamParams, MotorParams, RingParams, load_torque,
                                   natural_frequency, presets, rotating_inertia, steady_map)

from .flags import (BRANCH_SUBCRITICAL, BRANCH_SUPERCRITICAL, BRANCH_UNKNOWN, FLAG_AMBIGUOUS,
                    FLAG_NO_SIGNAL, FLAG_OUT_OF_RANGE, FLAG_TABLE_STALE)

#: default configuration: the thesis's ring experiment #1 (0.75 V, Table 3 setting #2),
#: from the model library (never a copy of its numbers)
_DEFAULT_EXPERIMENT = presets.ring_experiment(1)

__all__ = ['TableSpec', 'InversionTable', 'InversionConfig', 'Inversion', 'Prior',
           'build_table', 'invert', 'TableBuilder']


@dataclass(frozen=True)
class TableSpec:
    """Everything a table depends on (hashable: equal specs give equal tables)."""

    kind: str = 'ring'                       # 'ring' | 'beam' | 'custom'
    voltage: float = _DEFAULT_EXPERIMENT.voltage                    # [V]
    off_balance_mass: float = _DEFAULT_EXPERIMENT.off_balance_mass  # [kg]
    eccentricity: float = _DEFAULT_EXPERIMENT.eccentricity          # [m]
    system_mass: Optional[float] = None      # [kg] M; None = the body's own (ring/custom)
    motor: MotorParams = field(default_factory=MotorParams)
    ring: RingParams = field(default_factory=RingParams)
    beam: BeamParams = field(default_factory=BeamParams)
    stiffness_range: Optional[tuple] = None  # [N/m] (lo, hi); None = the body's range
    n_points: int = 2001
    load: Optional[Callable] = None          # custom: K -> dict(system_mass=, damping=)
    ode_points: int = 81                     # ODE-corrected points per curve (0 = none)

    def validate(self):
        if self.kind not in ('ring', 'beam', 'custom'):
            raise ValueError(f"kind must be 'ring', 'beam' or 'custom', got {self.kind!r}")
        if self.kind == 'custom' and (self.load is None or self.stiffness_range is None):
            raise ValueError("kind 'custom' needs load and stiffness_range")
        if not (isinstance(self.n_points, int) and 16 <= self.n_points <= 200_000):
            raise ValueError(f'n_points must be an integer 16..200000, got {self.n_points!r}')
        if self.stiffness_range is not None:
            lo, hi = self.stiffness_range
            if not (0 < lo < hi):
                raise ValueError(f'stiffness_range must be 0 < lo < hi N/m, got {self.stiffness_range}')
        if self.system_mass is not None and not (self.system_mass > 0):
            raise ValueError(f'system_mass must be > 0 kg, got {self.system_mass}')
        return self


@dataclass
class Curve:
    """One continuous branch of stable stationary speeds over K (ascending K)."""

    stiffness: np.ndarray
    speed: np.ndarray
    amplitude: np.ndarray          # acceleration amplitude [m/s^2]
    natural_frequency: np.ndarray
    damping: np.ndarray
    piece: np.ndarray              # monotone-piece id per grid cell (len - 1)
    extrema: list                  # [(cell index, speed)] between pieces
    system_mass: np.ndarray = None
    ode_speed_ratio: np.ndarray = None   # ODE / energy-balance speed at the refined points
    speed_tolerance: np.ndarray = None   # relative model uncertainty of the speed per point
    time_constant: np.ndarray = None     # [s] of the speed's response around each point


@dataclass
class InversionTable:
    spec: TableSpec
    stiffness: np.ndarray          # grid [N/m]
    speeds: np.ndarray             # (n, r) [rad/s], NaN-padded
    stable: np.ndarray             # (n, r)
    amplitude: np.ndarray          # (n, r) acceleration amplitude [m/s^2]
    natural_frequency: np.ndarray  # (n,) [rad/s]
    damping: np.ndarray            # (n,) [N s/m]
    system_mass: np.ndarray        # (n,) [kg]
    curves: list
    build_time: float = 0.0        # [s]
    refined: bool = False          # ODE-corrected (refine_table)

    @property
    def stiffness_range(self):
        return float(self.stiffness[0]), float(self.stiffness[-1])

    @property
    def speed_range(self):
        return (float(min(np.min(c.speed) for c in self.curves)),
                float(max(np.max(c.speed) for c in self.curves)))

    def grid_spacing(self, K):
        """Local grid spacing at K [N/m] (for tolerances)."""
        i = int(np.clip(np.searchsorted(self.stiffness, K), 1, len(self.stiffness) - 1))
        return float(self.stiffness[i] - self.stiffness[i - 1])


def _load_arrays(spec):
    """Stiffness grid and the parameter arrays for steady_map, from the model's presets."""
    n = spec.n_points
    if spec.kind == 'ring':
        ring = spec.ring
        k0, k1 = ring.stiffness(0.0), ring.stiffness(1.0)
        lo, hi = spec.stiffness_range or (k0, k1)
        nfl = np.clip(ring.nfl_from_stiffness(np.linspace(lo, hi, n)), 0.0, 1.0)
        ex = presets.RingExperiment('estimator', None, spec.voltage, None, spec.off_balance_mass,
                                    spec.eccentricity, ring, spec.motor)
        arr = ex.arrays(nfl)
        K = np.asarray(arr['stiffness'], float)
        arr['system_mass'] = np.broadcast_to(
            spec.system_mass if spec.system_mass is not None else arr['system_mass'], K.shape)
    elif spec.kind == 'beam':
        lv = spec.beam.stiffness_levels
        lo, hi = spec.stiffness_range or (0.8 * min(lv), 1.1 * max(lv))
        K = np.geomspace(lo, hi, n)
        ex = presets.BeamExperiment('estimator', 0, spec.voltage, 0, spec.off_balance_mass,
                                    spec.eccentricity, spec.beam, spec.motor)
        arr = ex.arrays(K)
    else:
        lo, hi = spec.stiffness_range
        K = np.linspace(lo, hi, n)
        ld = spec.load(K)
        arr = dict(voltage=spec.voltage, off_balance_mass=spec.off_balance_mass,
                   eccentricity=spec.eccentricity, stiffness=K,
                   system_mass=np.broadcast_to(ld.get('system_mass', spec.system_mass), K.shape),
                   damping=np.broadcast_to(ld['damping'], K.shape))
    arr['system_mass'] = np.broadcast_to(np.asarray(arr['system_mass'], float), K.shape)
    arr['damping'] = np.broadcast_to(np.asarray(arr['damping'], float), K.shape)
    return K, arr


#: relative speed uncertainty of a plain energy-balance table (it differs from the ODE's
#: settled mean speed by up to ~1 % near resonance on the soft side, see refine_table)
UNREFINED_SPEED_TOLERANCE = 5e-3
#: residual relative speed uncertainty at the ODE-refined points (settling, averaging)
REFINED_SPEED_TOLERANCE = 1e-4


def _pieces(w):
    """Monotone-piece id per cell of a speed curve and the extrema between pieces."""
    sign = np.sign(np.diff(w))
    # fill zero slopes with the previous sign so plateaus do not split pieces
    for k in range(1, sign.size):
        if sign[k] == 0:
            sign[k] = sign[k - 1]
    if not sign.size:
        return np.zeros(0, int), []
    piece = np.concatenate([[0], np.cumsum(sign[1:] != sign[:-1])])
    extrema = [(int(k), float(w[k])) for k in range(1, sign.size) if sign[k] != sign[k - 1]]
    return piece, extrema


def _curves(K, speeds, stable, amp, wn, damping, mass, rel_jump=0.05):
    """Link stable roots of neighbouring grid points into continuous curves."""
    n, r = speeds.shape
    open_curves = {}      # root slot at i -> list of (i, j)
    done = []
    for i in range(n):
        js = [j for j in range(r) if stable[i, j] and np.isfinite(speeds[i, j])]
        new_open = {}
        taken = set()
        for jprev, path in open_curves.items():
            wprev = speeds[path[-1]]
            best, bd = None, None
            for j in js:
                if j in taken:
                    continue
                d = abs(speeds[i, j] - wprev)
                if d <= rel_jump * wprev and (bd is None or d < bd):
                    best, bd = j, d
            if best is None:
                done.append(path)
            else:
                taken.add(best)
                path.append((i, best))
                new_open[best] = path
        for j in js:
            if j not in taken:
                new_open[j] = [(i, j)]
        open_curves = new_open
    done.extend(open_curves.values())
    curves = []
    for path in done:
        if len(path) < 2:
            continue
        ii = np.array([p[0] for p in path])
        jj = np.array([p[1] for p in path])
        w = speeds[ii, jj]
        piece, extrema = _pieces(w)
        curves.append(Curve(stiffness=K[ii], speed=w, amplitude=amp[ii, jj],
                            natural_frequency=wn[ii], damping=damping[ii], piece=piece,
                            extrema=extrema, system_mass=mass[ii],
                            speed_tolerance=np.full(ii.size, UNREFINED_SPEED_TOLERANCE)))
    return curves


def build_table(spec, refine=True):
    """Compute the inversion table for ``spec``: energy balance (a few ms to tens of ms;
    the first call also compiles the model's kernels), then, if ``spec.ode_points`` and
    ``refine``, the ODE correction of :func:`refine_table`."""
    spec.validate()
    t0 = time.perf_counter()
    K, arr = _load_arrays(spec)
    mp = steady_map(**arr, motor=spec.motor, max_roots=3)
    speeds = np.asarray(mp.speeds, float)
    stable = np.asarray(mp.stable, bool) & np.isfinite(speeds)
    amp = np.asarray(mp.acceleration_amplitude, float)
    M = np.asarray(arr['system_mass'], float)
    wn = np.asarray(natural_frequency(K, M, spec.off_balance_mass), float)
    C = np.asarray(arr['damping'], float)
    curves = _curves(K, speeds, stable, amp, wn, C, M)
    for c in curves:
        c.time_constant = _time_constant(spec, c)
    table = InversionTable(spec=spec, stiffness=K, speeds=speeds, stable=stable, amplitude=amp,
                           natural_frequency=wn, damping=C, system_mass=M, curves=curves,
                           build_time=time.perf_counter() - t0)
    if spec.ode_points and refine:
        table = refine_table(table)
    return table


def _time_constant(spec, c):
    """Time constant [s] of the averaged speed dynamics around each stationary point.

    Averaged over a revolution, ``(J + m l^2) dw/dt = drive(w) - H(w; K)`` (model-notes
    section 7, with the model's ``load_torque`` H); linearised at a stable root
    ``tau = (J + m l^2) / (b + dH/dw)`` with b = nu + Kb Kt / R (MotorParams.speed_damping).
    The estimator uses it to undo the motor's lag when the speed changes (tracking)."""
    inertia = rotating_inertia(spec.off_balance_mass, spec.eccentricity, spec.motor)
    w = c.speed
    dw = 1e-5 * w

    def h(x):
        return load_torque(x, spec.off_balance_mass, spec.eccentricity, c.system_mass,
                           c.stiffness, c.damping)
    dh = (h(w + dw) - h(w - dw)) / (2 * dw)
    den = spec.motor.speed_damping() + dh
    with np.errstate(divide='ignore'):
        return np.where(den > 0, inertia / den, np.inf)


def refine_table(table, n_points=None):
    """Correct the energy-balance curves with the model's own Eq. 9 integrator.

    The energy balance (averaging) is an approximation of Eq. 9: its speeds differ from
    the ODE's settled mean speed by 0.01 % to ~1 % (largest on the soft, supercritical
    side of the ring near resonance). At ``n_points`` cells per curve the ODE
    (``ring_sensor_sim.model.Simulator``) is started at the stationary speed, settled
    for several vibration time constants and its mean speed (angle advance / time) and
    fundamental acceleration amplitude measured; the ratios ODE / energy balance are
    interpolated along the curve and applied. Points where the ODE leaves the branch
    (near a fold) are skipped. Costs ~0.5-3 s per table (background thread).
    """
    spec = table.spec
    n_points = n_points or spec.ode_points
    t0 = time.perf_counter()
    new_curves = []
    for c in table.curves:
        idx = np.unique(np.round(np.linspace(0, len(c.speed) - 1, n_points)).astype(int))
        ks, rw, ra, sp = [], [], [], []
        for i in idx:
            time.sleep(0.002)        # yield the GIL: this runs beside a node's callbacks
            r = _ode_point(spec, c.stiffness[i], c.damping[i], c.system_mass[i], c.speed[i])
            if r is None:
                continue
            ks.append(c.stiffness[i])
            rw.append(r[0] / c.speed[i])
            ra.append(r[1] / c.amplitude[i] if c.amplitude[i] > 0 else 1.0)
            sp.append(r[2])
        if len(ks) >= 2:
            corr_w = np.interp(c.stiffness, ks, rw)
            corr_a = np.interp(c.stiffness, ks, ra)
            # uncertainty of the linear interpolation of the correction: half the local
            # second difference of the ratios (conservative for h^2/8 |r''|)
            d2 = np.zeros(len(ks))
            if len(ks) >= 3:
                d2[1:-1] = np.abs(np.diff(rw, 2))
                d2[0], d2[-1] = d2[1], d2[-2]
            tol = np.interp(c.stiffness, ks, 0.5 * d2 + np.array(sp) + REFINED_SPEED_TOLERANCE)
        else:
            corr_w = corr_a = np.ones_like(c.speed)
            tol = np.full(len(c.speed), UNREFINED_SPEED_TOLERANCE)
        w = c.speed * corr_w
        piece, extrema = _pieces(w)
        new_curves.append(dataclasses.replace(c, speed=w, amplitude=c.amplitude * corr_a,
                                              piece=piece, extrema=extrema,
                                              ode_speed_ratio=np.array(rw), speed_tolerance=tol))
    return dataclasses.replace(table, curves=new_curves, refined=True,
                               build_time=table.build_time + time.perf_counter() - t0)


def _ode_point(spec, K, C, M, w0, block=0.2, max_time=3.0, rel_tol=2e-4):
    """(mean speed, fundamental acceleration amplitude, relative spread) of Eq. 9 settled
    from the stationary speed w0, or None if it leaves the branch.

    Integrates in blocks of ``block`` s until the mean speed of the last two blocks
    differs from that of the two before by less than ``rel_tol`` (or ``max_time``); the
    speed can beat slowly near resonance, so two blocks are averaged and their spread is
    returned as an uncertainty."""
    from ring_sensor_sim.model import Configuration, Simulator
    from .spectral import SpectralConfig, estimate_tone
    cfg = Configuration(voltage=spec.voltage, off_balance_mass=spec.off_balance_mass,
                        eccentricity=spec.eccentricity, system_mass=float(M),
                        stiffness=float(K), damping=float(C), motor=spec.motor)
    fs = max(2000.0, 20.0 * w0 / (2 * np.pi))
    nb = int(max(block, 10 * 2 * np.pi / w0) * fs)
    sim = Simulator(cfg, sample_rate=fs, state=(0.0, 0.0, 0.0, float(w0)))
    ws, last = [], None
    while True:
        o = sim.advance(nb)
        time.sleep(0)                # let other threads (node callbacks) take the GIL
        ws.append((o.angle[-1] - o.angle[0]) / (o.t[-1] - o.t[0]))
        last = o
        if len(ws) >= 4:
            a, b = 0.5 * (ws[-1] + ws[-2]), 0.5 * (ws[-3] + ws[-4])
            if abs(a - b) <= rel_tol * abs(a) or sim.time >= max_time:
                break
    w = 0.5 * (ws[-1] + ws[-2])
    if not np.isfinite(w) or abs(w / w0 - 1.0) > 0.05:
        return None
    spread = (abs(a - b) + 0.5 * abs(ws[-1] - ws[-2])) / abs(w)
    tone = estimate_tone(last.acceleration, fs, SpectralConfig(w_min=0.5 * w, w_max=1.5 * w))
    if not tone.ok:
        return None
    return float(w), float(tone.amplitude), float(spread)


@dataclass(frozen=True)
class InversionConfig:
    amplitude_tolerance: float = 0.2       # relative model uncertainty of the amplitude
    speed_tolerance: float = 0.0           # extra relative model uncertainty of the speed,
    #                                        added to the table's own (Curve.speed_tolerance)
    max_stiffness_rate: float = 30000.0    # [N/m/s] fastest plausible stiffness change
    switch_penalty: float = 25.0           # score added for a jump across a dip
    dip_tolerance: float = 0.01            # relative: |w - w_extremum| allowing a side change
    ambiguity_threshold: float = 4.0       # score difference below which it is ambiguous
    out_of_range_sigma: float = 3.0        # speed beyond a curve end by more -> out of range
    max_amplitude_score: float = 16.0      # amplitude misfit (chi^2) above -> out of range


@dataclass
class Prior:
    """Previous estimate for continuity: stiffness, its variance, time, and its curve piece."""

    stiffness: float
    variance: float
    time: float
    curve: int = -1
    piece: int = -1
    speed: float = float('nan')
    speed_rate: float = 0.0        # [rad/s^2] d(speed)/dt at the previous estimate


@dataclass
class Inversion:
    stiffness: float = float('nan')
    stiffness_variance: float = float('nan')
    damping: float = float('nan')
    damping_variance: float = float('nan')
    branch: int = BRANCH_UNKNOWN
    flags: int = 0
    predicted_amplitude: float = float('nan')
    natural_frequency: float = float('nan')
    time_constant: float = float('nan')  # [s] speed response time constant at the solution
    curve: int = -1
    piece: int = -1
    candidates: list = field(default_factory=list)   # [(K, score, branch)] for diagnostics

    def prior(self, t, speed=float('nan'), speed_rate=0.0):
        return Prior(self.stiffness, self.stiffness_variance, t, self.curve, self.piece, speed,
                     speed_rate if np.isfinite(speed_rate) else 0.0)


def _crossings(c, w):
    d = c.speed - w
    s = d[:-1] * d[1:]
    idx = np.flatnonzero((s < 0) | ((d[:-1] == 0)))
    out = []
    for i in idx:
        den = d[i] - d[i + 1]
        t = 0.0 if den == 0 else d[i] / den
        out.append((int(i), float(t)))
    return out


def _interp(arr, i, t):
    return float(arr[i] + t * (arr[i + 1] - arr[i]))


def invert(table, frequency, frequency_variance, amplitude=float('nan'),
           amplitude_variance=float('nan'), prior=None, time_now=None, config=None,
           speed_rate=0.0):
    """Stiffness from a measured motor frequency [rad/s] and amplitude [m/s^2].

    prior: :class:`Prior` of the previous estimate (or None); time_now [s] for its rate
    limit; speed_rate [rad/s^2] the measured d(speed)/dt (lets the continuity rule accept a
    pass through the dip between two estimates). Returns :class:`Inversion`.
    """
    cfg = config or InversionConfig()
    out = Inversion()
    w = float(frequency)
    if not np.isfinite(w):
        out.flags |= FLAG_NO_SIGNAL
        return out
    var_w = float(frequency_variance) if np.isfinite(frequency_variance) else 0.0
    cands = []
    for ci, c in enumerate(table.curves):
        tol_c = float(np.max(c.speed_tolerance)) if c.speed_tolerance is not None else 0.0
        var_w_tot = var_w + ((cfg.speed_tolerance + tol_c) * w) ** 2
        sd_w = np.sqrt(var_w_tot)
        for i, t in _crossings(c, w):
            K = _interp(c.stiffness, i, t)
            slope = (c.speed[i + 1] - c.speed[i]) / (c.stiffness[i + 1] - c.stiffness[i])
            # grid interpolation error of a linear interpolant: (dK^2 / 8) |w''| / |w'|
            dk = c.stiffness[i + 1] - c.stiffness[i]
            lo, hi = max(i - 1, 0), min(i + 2, len(c.speed) - 1)
            curv = 0.0
            if hi - lo >= 2:
                seg_k, seg_w = c.stiffness[lo:hi + 1], c.speed[lo:hi + 1]
                curv = abs(np.polyfit(seg_k - seg_k[0], seg_w, 2)[0] * 2.0)
            slope_abs = max(abs(slope), 1e-300)
            var_grid = ((dk * dk / 8.0) * curv / slope_abs) ** 2
            tol_i = _interp(c.speed_tolerance, i, t) if c.speed_tolerance is not None else 0.0
            var_w_loc = var_w + ((cfg.speed_tolerance + tol_i) * w) ** 2
            var_K = var_w_loc / slope_abs ** 2 + var_grid
            cands.append(dict(K=K, var=var_K, curve=ci, piece=int(c.piece[i]), cell=i, t=t,
                              kind='crossing'))
        # just beyond a speed extremum: no crossing, but compatible within n sigma
        for k, wext in c.extrema:
            tol_k = float(c.speed_tolerance[k]) if c.speed_tolerance is not None else 0.0
            sd_k = np.sqrt(var_w + ((cfg.speed_tolerance + tol_k) * w) ** 2)
            if abs(w - wext) <= cfg.out_of_range_sigma * sd_k and not any(
                    cd['curve'] == ci and abs(cd['cell'] - k) <= 2 for cd in cands):
                K = float(c.stiffness[k])
                # w ~ w_ext + 0.5 w'' dK^2: dK ~ sqrt(2 sd_w / |w''|)
                seg_k, seg_w = c.stiffness[max(k - 2, 0):k + 3], c.speed[max(k - 2, 0):k + 3]
                curv = abs(np.polyfit(seg_k - seg_k[0], seg_w, 2)[0] * 2.0) if len(seg_k) >= 3 else 0
                var_K = (2.0 * max(sd_k, abs(w - wext)) / max(curv, 1e-300))
                cands.append(dict(K=K, var=var_K, curve=ci, piece=int(c.piece[min(k, len(c.piece) - 1)]),
                                  cell=k, t=0.0, kind='extremum'))
        # just beyond a curve end (the body's range limit, e.g. NFL 1): compatible within
        # n sigma of the speed (incl. the model tolerance) -> the end itself
        for end in (0, len(c.speed) - 1):
            cell = min(end, len(c.speed) - 2)
            inner = 1 if end == 0 else end - 1
            beyond = (w - c.speed[end]) * (c.speed[end] - c.speed[inner]) > 0
            tol_e = float(c.speed_tolerance[end]) if c.speed_tolerance is not None else 0.0
            sd_e = np.sqrt(var_w + ((cfg.speed_tolerance + tol_e) * w) ** 2)
            if beyond and abs(w - c.speed[end]) <= cfg.out_of_range_sigma * sd_e and not any(
                    cd['curve'] == ci and abs(cd['cell'] - cell) <= 2 for cd in cands):
                slope = (c.speed[cell + 1] - c.speed[cell]) / (c.stiffness[cell + 1] - c.stiffness[cell])
                cands.append(dict(K=float(c.stiffness[end]),
                                  var=sd_e ** 2 / max(abs(slope), 1e-300) ** 2, curve=ci,
                                  piece=int(c.piece[cell]), cell=cell, t=1.0 if end else 0.0,
                                  kind='end'))
    if not cands:
        # outside every curve: nearest curve end in speed
        best = None
        for ci, c in enumerate(table.curves):
            for end in (0, len(c.speed) - 1):
                d = abs(c.speed[end] - w)
                if best is None or d < best[0]:
                    best = (d, ci, end)
        out.flags |= FLAG_OUT_OF_RANGE
        if best is None:
            return out
        _, ci, end = best
        c = table.curves[ci]
        cell = min(end, len(c.speed) - 2)
        cands.append(dict(K=float(c.stiffness[end]), var=float(np.inf), curve=ci,
                          piece=int(c.piece[cell]), cell=cell, t=1.0 if end else 0.0,
                          kind='outside'))

    have_amp = np.isfinite(amplitude) and amplitude > 0
    var_a = float(amplitude_variance) if np.isfinite(amplitude_variance) else 0.0
    dt = None
    if prior is not None and time_now is not None and np.isfinite(prior.stiffness):
        dt = max(0.0, float(time_now) - float(prior.time))
    for cd in cands:
        c = table.curves[cd['curve']]
        i, t = cd['cell'], cd['t']
        a_pred = _interp(c.amplitude, i, t)
        cd['a_pred'] = a_pred
        score = 0.0
        if have_amp:
            score += (amplitude - a_pred) ** 2 / (var_a + (cfg.amplitude_tolerance * a_pred) ** 2)
        cd['amp_score'] = score
        if dt is not None:
            sp = np.sqrt(max(prior.variance, 0.0)) + cfg.max_stiffness_rate * dt
            score += (cd['K'] - prior.stiffness) ** 2 / max(sp * sp, 1e-12)
            if prior.curve == cd['curve'] and prior.piece >= 0 and prior.piece != cd['piece']:
                lo_p, hi_p = sorted((prior.piece, cd['piece']))
                near_dip = False
                for k, wext in c.extrema:
                    if lo_p < int(c.piece[min(k, len(c.piece) - 1)]) <= hi_p:
                        tol_c = float(np.max(c.speed_tolerance)) if c.speed_tolerance is not None else 0.0
                        sd_c = np.sqrt(var_w + ((cfg.speed_tolerance + tol_c) * w) ** 2)
                        tol = cfg.dip_tolerance * wext + 3.0 * sd_c
                        # at the extremum now or at the previous estimate, or passed it in
                        # between: heading towards it (the sign of the previous speed rate)
                        # and down-and-back-up within what the measured rates allow
                        if abs(w - wext) <= tol:
                            near_dip = True
                        elif np.isfinite(prior.speed):
                            toward = (wext - prior.speed) * prior.speed_rate > 0
                            path = abs(prior.speed - wext) + abs(w - wext)
                            rate = max(abs(prior.speed_rate), abs(speed_rate))
                            if abs(prior.speed - wext) <= tol or (toward and path <= tol + rate * dt):
                                near_dip = True
                if not near_dip:
                    score += cfg.switch_penalty
            elif prior.curve >= 0 and prior.curve != cd['curve']:
                score += cfg.switch_penalty
        cd['score'] = score
        wn = _interp(c.natural_frequency, i, t)
        cd['wn'] = wn
        cd['branch'] = BRANCH_SUBCRITICAL if w < wn else BRANCH_SUPERCRITICAL
    cands.sort(key=lambda cd: cd['score'])
    b = cands[0]
    out.candidates = [(cd['K'], cd['score'], cd['branch']) for cd in cands]
    out.stiffness = b['K']
    out.stiffness_variance = b['var']
    out.curve, out.piece = b['curve'], b['piece']
    out.branch = b['branch']
    out.natural_frequency = b['wn']
    cb = table.curves[b['curve']]
    if cb.time_constant is not None:
        out.time_constant = _interp(cb.time_constant, b['cell'], b['t'])
    out.predicted_amplitude = b['a_pred']
    if b['kind'] == 'extremum':
        out.flags |= FLAG_AMBIGUOUS
    if b['amp_score'] > cfg.max_amplitude_score:
        # the amplitude contradicts the best candidate: the measurement does not fit the
        # model table for this configuration (wrong configuration, or a different body)
        out.flags |= FLAG_OUT_OF_RANGE
    for cd in cands[1:]:
        if cd['score'] - b['score'] < cfg.ambiguity_threshold:
            sep = abs(cd['K'] - b['K'])
            if sep > 3.0 * np.sqrt(max(b['var'], cd['var'])) or not np.isfinite(b['var']):
                out.flags |= FLAG_AMBIGUOUS
    c = table.curves[b['curve']]
    i = b['cell']
    out.damping = _interp(c.damping, i, b['t'])
    dcdk = (c.damping[i + 1] - c.damping[i]) / (c.stiffness[i + 1] - c.stiffness[i])
    out.damping_variance = dcdk * dcdk * out.stiffness_variance
    return out


def _ignore_sigint():
    """Builder process setup: it shares the node's process group, so Ctrl-C / SIGINT is
    for the node (which shuts the pool down); and it runs at a lower priority so the
    table computation yields the CPU to the data path on a busy machine."""
    import os
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(10)
    except OSError:
        pass


def _warm_up():
    """Run in a builder process: load and exercise the model's compiled kernels."""
    build_table(TableSpec(n_points=16, ode_points=2))
    return True


class TableBuilder:
    """Builds tables in a background thread; :meth:`request` never blocks.

    ``table`` is the newest finished table (possibly for an older spec); ``stale`` is
    True while the requested spec's table is not ready; ``error`` holds the exception of a
    failed build (the previous table stays in use and ``stale`` stays True).
    """

    def __init__(self, builder=build_table, on_ready=None, use_process=False):
        """``use_process``: compute the (default) tables in a separate spawned process, so
        the numerical work never competes with the caller's threads for the GIL (the
        node's data path); results come back pickled."""
        self._builder = builder
        self._use_process = bool(use_process) and builder is build_table
        self._pool = None
        if self._use_process:
            # start the worker process now and let it load the model (numba caches) while
            # the caller is still discovering its source: the first real table is then quick
            self._get_pool().submit(_warm_up)
        self._on_ready = on_ready
        self._lock = threading.Condition()
        self._wanted = None
        self._table = None
        self._building = None
        self._thread = None
        self._closed = False
        self.error = None
        self.refine_error = None
        self.builds = 0

    @property
    def table(self):
        with self._lock:
            return self._table

    @property
    def wanted(self):
        with self._lock:
            return self._wanted

    @property
    def stale(self):
        with self._lock:
            return self._table is None or self._table.spec != self._wanted

    def flags(self):
        return FLAG_TABLE_STALE if self.stale else 0

    def request(self, spec):
        """Ask for the table of ``spec``; returns immediately."""
        spec.validate()
        with self._lock:
            if self._closed:
                raise RuntimeError('TableBuilder is closed')
            self._wanted = spec
            self.error = None
            if self._table is not None and self._table.spec == spec:
                return
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name='table-builder', daemon=True)
                self._thread.start()
            self._lock.notify_all()

    def _run(self):
        while True:
            with self._lock:
                spec = self._wanted
                if self._closed or spec is None or (self._table is not None and self._table.spec == spec):
                    self._lock.notify_all()
                    return
                self._building = spec
            two_stage = self._builder is build_table and spec.ode_points
            try:
                if self._use_process:
                    table = self._in_process(build_table, spec, not two_stage)
                else:
                    table = build_table(spec, refine=False) if two_stage else self._builder(spec)
            except Exception as exc:           # reported through .error, never raised in a callback
                with self._lock:
                    self.error = exc
                    self._building = None
                    self._lock.notify_all()
                    if self._wanted == spec:
                        return
                    continue
            self._publish(table)
            if two_stage:
                # energy-balance table in use; now the ODE correction (slower)
                with self._lock:
                    if self._closed or self._wanted != spec:
                        continue
                try:
                    refined = (self._in_process(refine_table, table) if self._use_process
                               else refine_table(table))
                except Exception as exc:
                    with self._lock:
                        self.refine_error = exc
                    continue
                with self._lock:
                    current = self._wanted == spec
                if current:
                    self._publish(refined)

    def _get_pool(self):
        if self._pool is None:
            import concurrent.futures
            import multiprocessing
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context('spawn'),
                initializer=_ignore_sigint)
        return self._pool

    def _in_process(self, fn, *args):
        return self._get_pool().submit(fn, *args).result()

    def _publish(self, table):
        with self._lock:
            self._table = table
            self._building = None
            self.builds += 1
            self._lock.notify_all()
        if self._on_ready is not None:
            try:
                self._on_ready(table)
            except Exception:                   # a listener's bug must not kill the builder
                pass

    @property
    def refined(self):
        """True when the current table is the ODE-corrected one for the requested spec."""
        with self._lock:
            return (self._table is not None and self._table.spec == self._wanted
                    and self._table.refined)

    def wait(self, timeout=None, refined=False):
        """Block until the requested table is ready (with ``refined``: its ODE-corrected
        version, if the spec asks for one) or a build failed; True if ready."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            while True:
                if self._table is not None and self._table.spec == self._wanted and (
                        not refined or self._table.refined or not self._wanted.ode_points
                        or self.refine_error is not None):
                    return True
                if self.error is not None and self._building is None:
                    return False
                rem = None if deadline is None else deadline - time.monotonic()
                if rem is not None and rem <= 0:
                    return False
                self._lock.wait(rem if rem is not None else 0.5)

    def close(self, timeout=5.0):
        with self._lock:
            self._closed = True
            self._lock.notify_all()
            th = self._thread
        if th is not None:
            th.join(timeout)
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


def spec_replace(spec, **changes):
    """Copy of a TableSpec with changed fields (validated)."""
    return dataclasses.replace(spec, **changes).validate()
