"""Grip: skin/muscle split, normalized force level, grip force, and calibration.

Model mapping (:class:`GripMapping`): total stiffness -> NFL -> skin and muscle stiffness
and grip force, all through ``ring_sensor_sim.model.RingParams`` (thesis Figure 5,
section 2.2; full-scale force 8 N as in section 3.2.3, configurable). Nothing of the
mapping is re-implemented here; variances are propagated with numerical derivatives of
the model's functions.

Calibration (:class:`Calibration`, :func:`fit_calibration`): for one subject and one
motor setting, a least-squares polynomial ``F = sum c_ij u^i v^j`` in the normalised motor
frequency ``u = (w - w0) / sw`` and (optionally) vibration amplitude ``v = (A - A0) / sA``,
fitted on time-aligned pairs (estimate, force transducer). It replaces the model mapping
for the grip force when loaded (FLAG_CALIBRATED). Saved as YAML, schema below.

YAML schema (``version: 1``)::

    format: ring_sensor_estimator/calibration   # fixed string
    version: 1                                  # schema version (int)
    subject: "S01"                              # free text
    setting:                                    # what it was fitted for (free mapping;
      model: ring                               #   the node warns on mismatch)
      voltage: 0.75                             # [V]
      off_balance_mass: 0.00101                 # [kg]
      eccentricity: 0.00211                     # [m]
    created: "2026-12-13T17:40:00Z"             # ISO 8601 UTC
    inputs:
      motor_frequency:     {center: 520.0, scale: 40.0, min: 480.0, max: 600.0}  # [rad/s]
      vibration_amplitude: {center: 3.1, scale: 0.5, min: 2.0, max: 4.5}        # [m/s^2]
    terms: [[0, 0], [1, 0], [2, 0], [0, 1]]     # exponents (i, j) of u^i v^j
    coefficients: [2.1, 1.9, 0.1, -0.2]         # [N], one per term
    coefficient_covariance: [[...], ...]        # [N^2], len(terms) x len(terms)
    residual_variance: 0.01                     # [N^2] scatter of the fit
    force_range: [0.0, 7.5]                     # [N] forces seen while fitting
    n_samples: 400

``vibration_amplitude`` may be omitted (or null) when no term uses it (j = 0 for all).
Bad files raise :class:`CalibrationError` naming the field and what is allowed.
"""

import dataclasses
import datetime
import math
import os
from dataclasses import dataclass, field

import numpy as np
import yaml

from ring_sensor_sim.model import RingParams

from .flags import FLAG_OUT_OF_RANGE

__all__ = ['GripMapping', 'GripEstimate', 'Calibration', 'CalibrationError',
           'fit_calibration', 'align_to_estimates', 'FORMAT', 'VERSION']

FORMAT = 'ring_sensor_estimator/calibration'
VERSION = 1


# ----------------------------------------------------------------------- model mapping
@dataclass
class GripEstimate:
    nfl: float
    nfl_variance: float
    skin_stiffness: float
    skin_stiffness_variance: float
    muscle_stiffness: float
    muscle_stiffness_variance: float
    grip_force: float
    grip_force_variance: float
    flags: int = 0


def _deriv(f, x, h):
    return (f(x + h) - f(x - h)) / (2.0 * h)


class GripMapping:
    """Stiffness -> NFL, skin/muscle stiffness and grip force by the thesis's mapping.

    ring: a RingParams (default: the thesis's); full_scale_force [N] replaces its
    full-scale force (8 N default). nfl_tolerance: how far outside 0..1 an NFL may fall
    (noise) before FLAG_OUT_OF_RANGE is set; NFL itself is reported unclipped, skin/muscle
    stiffness and force use NFL clipped to 0..1 (the mapping is only defined there).
    """

    def __init__(self, ring=None, full_scale_force=None, nfl_tolerance=0.02):
        ring = ring if ring is not None else RingParams()
        if full_scale_force is not None:
            if not (np.isfinite(full_scale_force) and full_scale_force > 0):
                raise ValueError(f'full_scale_force must be > 0 N, got {full_scale_force}')
            ring = dataclasses.replace(ring, full_scale_force=float(full_scale_force))
        self.ring = ring
        self.nfl_tolerance = float(nfl_tolerance)
        k0, k1 = ring.stiffness(0.0), ring.stiffness(1.0)
        self.stiffness_range = (k0, k1)
        self._h = 1e-3 * (k1 - k0)

    @property
    def full_scale_force(self):
        return self.ring.full_scale_force

    def from_stiffness(self, stiffness, stiffness_variance=0.0):
        K = float(stiffness)
        r = self.ring
        nfl_of = lambda k: r.nfl_from_stiffness(max(k, 0.0))   # noqa: E731
        nfl = nfl_of(K)
        flags = 0
        if not (-self.nfl_tolerance <= nfl <= 1.0 + self.nfl_tolerance):
            flags |= FLAG_OUT_OF_RANGE
        nc = float(np.clip(nfl, 0.0, 1.0))
        h = self._h
        dn = _deriv(nfl_of, max(K, h), h)

        def clipped(fun):
            return lambda k: fun(float(np.clip(nfl_of(k), 0.0, 1.0)))

        skin, muscle, force = clipped(r.skin_stiffness), clipped(r.muscle_stiffness), clipped(r.grip_force)
        # derivative of the unclipped mapping (the clip is a range guard, not a model of
        # the uncertainty): d/dK of f(nfl(K)) = f'(nfl) dnfl/dK
        d_in = lambda fun: _deriv(lambda n: fun(float(np.clip(n, 1e-6, 1 - 1e-6))),  # noqa: E731
                                  min(max(nc, 2e-3), 1 - 2e-3), 1e-3)
        var = float(stiffness_variance)
        return GripEstimate(
            nfl=nfl, nfl_variance=dn * dn * var,
            skin_stiffness=skin(K), skin_stiffness_variance=(d_in(r.skin_stiffness) * dn) ** 2 * var,
            muscle_stiffness=muscle(K),
            muscle_stiffness_variance=(d_in(r.muscle_stiffness) * dn) ** 2 * var,
            grip_force=force(K), grip_force_variance=(d_in(r.grip_force) * dn) ** 2 * var,
            flags=flags)


# ------------------------------------------------------------------------- calibration
class CalibrationError(ValueError):
    """Bad calibration data or file; ``.field`` names the offending field."""

    def __init__(self, field_name, message):
        self.field = field_name
        super().__init__(f'{field_name}: {message}')


@dataclass
class InputScale:
    center: float
    scale: float
    min: float
    max: float


@dataclass
class Calibration:
    """Speed (and amplitude) -> grip force map of one subject and setting."""

    terms: list                        # [(i, j), ...] exponents of u^i v^j
    coefficients: np.ndarray           # [N]
    coefficient_covariance: np.ndarray  # [N^2]
    residual_variance: float           # [N^2]
    frequency: InputScale              # [rad/s]
    amplitude: InputScale = None       # [m/s^2] (None if no term uses it)
    force_range: tuple = (float('nan'), float('nan'))
    n_samples: int = 0
    subject: str = ''
    setting: dict = field(default_factory=dict)
    created: str = ''

    def _features(self, w, a):
        u = (np.asarray(w, float) - self.frequency.center) / self.frequency.scale
        if self.amplitude is not None:
            v = (np.asarray(a, float) - self.amplitude.center) / self.amplitude.scale
        else:
            v = np.zeros_like(u)
        return np.stack([u ** i * v ** j for i, j in self.terms], axis=-1), u, v

    def force(self, frequency, amplitude=float('nan'), frequency_variance=0.0,
              amplitude_variance=0.0):
        """(force [N], variance [N^2]) at motor frequency [rad/s] and amplitude [m/s^2].

        The variance adds the fit's residual scatter, the coefficients' uncertainty and
        the propagated input variances."""
        if self.amplitude is None:
            amplitude = 0.0
        x, u, v = self._features(frequency, amplitude)
        f = x @ self.coefficients
        var = self.residual_variance + np.einsum('...i,ij,...j->...', x, self.coefficient_covariance, x)
        du = sum(c * i * u ** (i - 1) * v ** j for c, (i, j) in zip(self.coefficients, self.terms) if i > 0)
        dv = sum(c * j * u ** i * v ** (j - 1) for c, (i, j) in zip(self.coefficients, self.terms) if j > 0)
        var = var + (np.asarray(du) / self.frequency.scale) ** 2 * frequency_variance
        if self.amplitude is not None:
            var = var + (np.asarray(dv) / self.amplitude.scale) ** 2 * amplitude_variance
        if np.ndim(f) == 0:
            return float(f), float(var)
        return f, var

    def in_range(self, frequency, amplitude=None, margin=0.05):
        """True where the inputs lie within the fitted range (+ margin of the span)."""
        def inside(s, x):
            span = s.max - s.min
            return (x >= s.min - margin * span) & (x <= s.max + margin * span)
        ok = inside(self.frequency, np.asarray(frequency, float))
        if self.amplitude is not None and amplitude is not None:
            ok = ok & inside(self.amplitude, np.asarray(amplitude, float))
        return ok

    # -- YAML ----------------------------------------------------------------------------
    def to_dict(self):
        def sc(s):
            return None if s is None else {k: float(getattr(s, k)) for k in ('center', 'scale', 'min', 'max')}
        return {
            'format': FORMAT, 'version': VERSION, 'subject': str(self.subject),
            'setting': {k: (float(v) if isinstance(v, (int, float, np.floating)) else v)
                        for k, v in (self.setting or {}).items()},
            'created': self.created,
            'inputs': {'motor_frequency': sc(self.frequency), 'vibration_amplitude': sc(self.amplitude)},
            'terms': [[int(i), int(j)] for i, j in self.terms],
            'coefficients': [float(c) for c in self.coefficients],
            'coefficient_covariance': [[float(c) for c in row] for row in self.coefficient_covariance],
            'residual_variance': float(self.residual_variance),
            'force_range': [float(f) for f in self.force_range],
            'n_samples': int(self.n_samples),
        }

    def save(self, path):
        tmp = f'{path}.tmp'
        with open(tmp, 'w') as fh:
            fh.write('# ring_sensor_estimator grip-force calibration (schema: core/grip.py)\n')
            yaml.safe_dump(self.to_dict(), fh, sort_keys=False, default_flow_style=None)
        os.replace(tmp, path)

    @classmethod
    def from_dict(cls, d):
        if not isinstance(d, dict):
            raise CalibrationError('(file)', f'expected a YAML mapping, got {type(d).__name__}')
        if d.get('format') != FORMAT:
            raise CalibrationError('format', f'must be {FORMAT!r}, got {d.get("format")!r}')
        if d.get('version') != VERSION:
            raise CalibrationError('version', f'supported: {VERSION}, got {d.get("version")!r}')

        def num(name, v, positive=False):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise CalibrationError(name, f'must be a finite number, got {v!r}')
            if positive and v <= 0:
                raise CalibrationError(name, f'must be > 0, got {v!r}')
            return float(v)

        def scale(name, s):
            if not isinstance(s, dict):
                raise CalibrationError(name, 'must be a mapping with center, scale, min, max')
            for k in ('center', 'scale', 'min', 'max'):
                if k not in s:
                    raise CalibrationError(f'{name}.{k}', 'missing')
            out = InputScale(num(f'{name}.center', s['center']), num(f'{name}.scale', s['scale'], True),
                             num(f'{name}.min', s['min']), num(f'{name}.max', s['max']))
            if out.max < out.min:
                raise CalibrationError(f'{name}.max', f'must be >= min = {out.min}, got {out.max}')
            return out

        for k in ('inputs', 'terms', 'coefficients', 'coefficient_covariance', 'residual_variance'):
            if k not in d:
                raise CalibrationError(k, 'missing')
        inputs = d['inputs']
        if not isinstance(inputs, dict) or 'motor_frequency' not in inputs:
            raise CalibrationError('inputs.motor_frequency', 'missing')
        freq = scale('inputs.motor_frequency', inputs['motor_frequency'])
        amp_d = inputs.get('vibration_amplitude')
        amp = None if amp_d is None else scale('inputs.vibration_amplitude', amp_d)
        terms = d['terms']
        if not isinstance(terms, list) or not terms:
            raise CalibrationError('terms', 'must be a non-empty list of [i, j] exponent pairs')
        tl = []
        for n, t in enumerate(terms):
            if (not isinstance(t, (list, tuple)) or len(t) != 2
                    or not all(isinstance(e, int) and not isinstance(e, bool) and 0 <= e <= 6 for e in t)):
                raise CalibrationError(f'terms[{n}]', f'must be [i, j] with integers 0..6, got {t!r}')
            tl.append((t[0], t[1]))
        if amp is None and any(j > 0 for _, j in tl):
            raise CalibrationError('inputs.vibration_amplitude', 'required: a term uses the amplitude')
        coef = d['coefficients']
        if not isinstance(coef, list) or len(coef) != len(tl):
            raise CalibrationError('coefficients', f'must be a list of {len(tl)} numbers (one per term)')
        coef = np.array([num(f'coefficients[{i}]', c) for i, c in enumerate(coef)])
        cov = d['coefficient_covariance']
        if (not isinstance(cov, list) or len(cov) != len(tl)
                or any(not isinstance(r, list) or len(r) != len(tl) for r in cov)):
            raise CalibrationError('coefficient_covariance', f'must be a {len(tl)} x {len(tl)} list of lists')
        cov = np.array([[num(f'coefficient_covariance[{i}][{j}]', c) for j, c in enumerate(r)]
                        for i, r in enumerate(cov)])
        if np.any(np.diag(cov) < 0):
            raise CalibrationError('coefficient_covariance', 'diagonal must be >= 0')
        rv = num('residual_variance', d['residual_variance'])
        if rv < 0:
            raise CalibrationError('residual_variance', f'must be >= 0, got {rv}')
        fr = d.get('force_range', [float('nan'), float('nan')])
        if not isinstance(fr, list) or len(fr) != 2:
            raise CalibrationError('force_range', 'must be [min, max] in N')
        setting = d.get('setting') or {}
        if not isinstance(setting, dict):
            raise CalibrationError('setting', 'must be a mapping')
        ns = d.get('n_samples', 0)
        if not isinstance(ns, int) or ns < 0:
            raise CalibrationError('n_samples', f'must be an integer >= 0, got {ns!r}')
        return cls(terms=tl, coefficients=coef, coefficient_covariance=cov, residual_variance=rv,
                   frequency=freq, amplitude=amp, force_range=(float(fr[0]), float(fr[1])),
                   n_samples=ns, subject=str(d.get('subject', '')), setting=setting,
                   created=str(d.get('created', '')))

    @classmethod
    def load(cls, path):
        if not path or not os.path.isfile(path):
            raise CalibrationError('calibration_file', f'no such file: {path!r}')
        try:
            with open(path) as fh:
                d = yaml.safe_load(fh)
        except yaml.YAMLError as exc:
            raise CalibrationError('calibration_file', f'{path}: not valid YAML ({exc})') from exc
        except OSError as exc:
            raise CalibrationError('calibration_file', f'{path}: cannot read ({exc})') from exc
        try:
            return cls.from_dict(d)
        except CalibrationError as exc:
            raise CalibrationError(exc.field, f'{exc.args[0].split(": ", 1)[-1]} (in {path})') from None


def _terms(degree, amplitude_degree):
    return [(i, j) for j in range(amplitude_degree + 1) for i in range(degree + 1) if i + j <= max(degree, 1)]


def fit_calibration(frequency, force, amplitude=None, degree=3, amplitude_degree=0,
                    subject='', setting=None):
    """Least-squares fit of force [N] against motor frequency [rad/s] (and amplitude).

    frequency, force, amplitude: equally long 1-D arrays of time-aligned samples (use
    :func:`align_to_estimates`); non-finite rows are dropped. degree: polynomial degree in
    frequency (1..4); amplitude_degree: 0 (frequency only) or more for terms in the
    amplitude (total degree <= degree). Raises CalibrationError on bad input.
    """
    w = np.asarray(frequency, float).ravel()
    f = np.asarray(force, float).ravel()
    if w.shape != f.shape:
        raise CalibrationError('force', f'length {f.size} != frequency length {w.size}')
    if not (isinstance(degree, int) and 1 <= degree <= 4):
        raise CalibrationError('degree', f'must be an integer 1..4, got {degree!r}')
    use_amp = amplitude is not None and amplitude_degree > 0
    if use_amp:
        a = np.asarray(amplitude, float).ravel()
        if a.shape != w.shape:
            raise CalibrationError('amplitude', f'length {a.size} != frequency length {w.size}')
    else:
        a = np.zeros_like(w)
    ok = np.isfinite(w) & np.isfinite(f) & np.isfinite(a)
    w, f, a = w[ok], f[ok], a[ok]
    terms = _terms(degree, amplitude_degree if use_amp else 0)
    if w.size < len(terms) + 3:
        raise CalibrationError('frequency', f'{w.size} usable samples; need at least {len(terms) + 3}')

    def mk(x):
        s = float(np.std(x))
        return InputScale(float(np.mean(x)), s if s > 0 else 1.0, float(np.min(x)), float(np.max(x)))
    fs = mk(w)
    if float(np.std(w)) <= 0:
        raise CalibrationError('frequency', 'all samples have the same frequency: nothing to fit')
    asc = mk(a) if use_amp else None
    cal = Calibration(terms=terms, coefficients=np.zeros(len(terms)),
                      coefficient_covariance=np.zeros((len(terms), len(terms))),
                      residual_variance=0.0, frequency=fs, amplitude=asc)
    x, _, _ = cal._features(w, a)
    coef, _, rank, _ = np.linalg.lstsq(x, f, rcond=None)
    if rank < len(terms):
        raise CalibrationError('amplitude' if use_amp else 'frequency',
                               f'design matrix rank {rank} < {len(terms)} terms (inputs too degenerate); '
                               'lower degree/amplitude_degree')
    r = f - x @ coef
    dof = w.size - len(terms)
    rv = float(r @ r) / dof
    cal.coefficients = coef
    cal.coefficient_covariance = rv * np.linalg.inv(x.T @ x)
    cal.residual_variance = rv
    cal.force_range = (float(f.min()), float(f.max()))
    cal.n_samples = int(w.size)
    cal.subject = subject
    cal.setting = dict(setting or {})
    cal.created = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ')
    return cal


def align_to_estimates(estimate_times, truth_times, truth_values, max_gap=0.05):
    """Ground truth linearly interpolated at the estimate times.

    Returns (values, mask): mask is False where an estimate time is outside the truth's
    span or the nearest truth samples are more than ``max_gap`` [s] apart (a hole in the
    truth record is not interpolated across).
    """
    te = np.asarray(estimate_times, float)
    tt = np.asarray(truth_times, float)
    tv = np.asarray(truth_values, float)
    if tt.size < 2:
        raise CalibrationError('truth_times', f'need at least 2 ground-truth samples, got {tt.size}')
    order = np.argsort(tt)
    tt, tv = tt[order], tv[order]
    vals = np.interp(te, tt, tv)
    idx = np.clip(np.searchsorted(tt, te), 1, tt.size - 1)
    span = tt[idx] - tt[idx - 1]
    mask = (te >= tt[0]) & (te <= tt[-1]) & (span <= max_gap) & np.isfinite(vals)
    return vals, mask
