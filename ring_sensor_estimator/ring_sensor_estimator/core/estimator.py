"""The whole estimator as one ROS-free object: chunks in, estimates out.

``StiffnessEstimator.push(chunk)`` feeds :class:`~.window.SlidingWindow`; every complete
window goes through :func:`~.spectral.estimate_tone` (search range from the motor's free
speed at the configured voltage), :func:`~.inversion.invert` (table from a background
:class:`~.inversion.TableBuilder`, continuity with the previous clean estimate) and the
grip mapping / calibration, and becomes an :class:`Estimate` whose fields are those of
``ring_sensor_msgs/StiffnessEstimate``. The node only converts messages and parameters.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ring_sensor_sim.model import BeamParams, MotorParams, RingParams, presets, rotating_inertia

from .flags import (BRANCH_UNKNOWN, FLAG_AMBIGUOUS, FLAG_CALIBRATED, FLAG_GAP, FLAG_NO_SIGNAL,
                    FLAG_OUT_OF_RANGE, FLAG_SATURATED, FLAG_TABLE_STALE, is_valid)
from .grip import Calibration, GripMapping
from .inversion import (UNREFINED_SPEED_TOLERANCE, InversionConfig, Prior, TableBuilder, TableSpec,
                        invert)
from .spectral import SpectralConfig, estimate_tone
from .window import Chunk, SlidingWindow

__all__ = ['EstimatorSettings', 'Estimate', 'StiffnessEstimator', 'PUBLISHED_FLAGS']

PUBLISHED_FLAGS = 0x7F   # the message's bits; internal FIT_FLAG_* bits are not published

NAN = float('nan')

#: defaults from the model library: ring experiment #1 (0.75 V, Table 3 setting #2) and the
#: ring's full-scale force (section 3.2.3)
_DEFAULT_EXPERIMENT = presets.ring_experiment(1)


@dataclass(frozen=True)
class EstimatorSettings:
    """Configuration of the estimator (SI units)."""

    model: str = 'ring'                      # 'ring' | 'beam'
    voltage: float = _DEFAULT_EXPERIMENT.voltage                    # [V]
    off_balance_mass: float = _DEFAULT_EXPERIMENT.off_balance_mass  # [kg]
    eccentricity: float = _DEFAULT_EXPERIMENT.eccentricity          # [m]
    system_mass: Optional[float] = None      # [kg] None: the body's own (ring: RingParams)
    motor: MotorParams = field(default_factory=MotorParams)
    ring: RingParams = field(default_factory=RingParams)
    beam: BeamParams = field(default_factory=BeamParams)
    full_scale_force: float = _DEFAULT_EXPERIMENT.ring.full_scale_force   # [N] at NFL 1
    window_duration: float = 0.15            # [s] (tracking 2 Hz vs precision: README)
    output_rate: float = 20.0                # [Hz]
    table_points: int = 2001
    min_speed_fraction: float = 0.05         # search from this fraction of the free speed
    max_speed_fraction: float = 1.1          # ... up to this (free speed + model margin)
    sensor_range: float = 0.0                # [m/s^2] override of the chunks' range (0: use chunk)
    stamp_tolerance: float = 0.02            # [s]
    prior_timeout: float = 1.0               # [s] continuity prior older than this is dropped
    max_windows_per_chunk: int = 10
    ode_points: int = 81                     # ODE-refined points per table curve (0 = none)
    use_motor_state: bool = False            # fuse an external speed reading (encoder/strobe)
    chirp_order: int = 2                     # frequency-sweep polynomial order of the fit
    chirp_deadband: float = 20.0             # [rad/s^2] sweep rates below are not corrected
    track_dynamics: bool = True              # invert the speed at the window's end, corrected
    #                                          for the motor's lag (chirp rate x time constant)
    inversion: InversionConfig = field(default_factory=InversionConfig)

    def validate(self):
        def pos(name, v, hi=None):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0 and (hi is None or v <= hi)):
                rng = f'0 < value <= {hi}' if hi is not None else 'value > 0'
                raise ValueError(f'{name}: {v!r} not allowed ({rng})')
        if self.model not in ('ring', 'beam'):
            raise ValueError(f"model: {self.model!r} not allowed ('ring' or 'beam')")
        pos('voltage', self.voltage, 24.0)
        pos('off_balance_mass', self.off_balance_mass, 1.0)
        pos('eccentricity', self.eccentricity, 0.1)
        if self.system_mass is not None:
            pos('system_mass', self.system_mass, 100.0)
        pos('full_scale_force', self.full_scale_force, 1e4)
        pos('window_duration', self.window_duration, 10.0)
        pos('output_rate', self.output_rate, 1000.0)
        if self.window_duration * self.output_rate < 1.0 - 1e-9:
            pass   # windows need not overlap; allowed
        return self

    def table_spec(self):
        return TableSpec(kind=self.model, voltage=self.voltage,
                         off_balance_mass=self.off_balance_mass, eccentricity=self.eccentricity,
                         system_mass=self.system_mass if self.model == 'ring' else None,
                         motor=self.motor, ring=self.ring, beam=self.beam,
                         n_points=int(self.table_points), ode_points=int(self.ode_points))

    def replace(self, **changes):
        return dataclasses.replace(self, **changes).validate()


@dataclass
class Estimate:
    """One published estimate (fields of ring_sensor_msgs/StiffnessEstimate)."""

    stamp: float                      # [s] time of the last sample of the window
    sequence: int
    window_duration: float
    motor_frequency: float = NAN
    motor_frequency_variance: float = NAN
    vibration_amplitude: float = NAN
    vibration_amplitude_variance: float = NAN
    stiffness: float = NAN
    stiffness_variance: float = NAN
    muscle_stiffness: float = NAN
    muscle_stiffness_variance: float = NAN
    damping: float = NAN
    damping_variance: float = NAN
    normalized_force_level: float = NAN
    normalized_force_level_variance: float = NAN
    grip_force: float = NAN
    grip_force_variance: float = NAN
    branch: int = BRANCH_UNKNOWN
    valid: bool = False
    flags: int = 0
    snr_db: float = NAN
    quasi_static_frequency: float = NAN   # [rad/s] the speed the inversion used
    frequency_end: float = NAN            # [rad/s] at the last sample (sweep fit)
    chirp_rate: float = NAN               # [rad/s^2] at the last sample (sweep fit)
    time_constant: float = NAN            # [s] motor speed time constant used
    end_index: int = 0
    n_clipped: int = 0
    n_missing: int = 0


class StiffnessEstimator:
    """Chunks -> estimates. Not thread-safe: call push/configure from one thread."""

    def __init__(self, settings=None, calibration=None, builder=None, defer_table=False):
        """``defer_table``: do not request a model table until the first :meth:`configure`
        (a node waiting for its source's configuration); estimates are TABLE_STALE."""
        self._defer = bool(defer_table)
        self.settings = (settings or EstimatorSettings()).validate()
        self.builder = builder or TableBuilder()
        self.calibration = calibration
        self.sequence = 0
        self._prior = None
        self._prior_table = None    # the table the prior's curve/piece refer to
        self._window = None
        self._speed = None          # (stamp, speed, variance) of an external speed reading
        self._apply(self.settings, reset_window=True)
        self.counts = {'estimates': 0, 'valid': 0, 'saturated': 0, 'gap': 0, 'ambiguous': 0,
                       'no_signal': 0, 'out_of_range': 0, 'stale': 0, 'prior_resets': 0,
                       'spin_up': 0}

    # -- configuration ------------------------------------------------------------------
    def _apply(self, s, reset_window):
        if not self._defer:
            self.builder.request(s.table_spec())
        self.grip = GripMapping(s.ring, s.full_scale_force) if s.model == 'ring' else None
        w_free = s.motor.free_speed(s.voltage)
        self.spectral = SpectralConfig(w_min=s.min_speed_fraction * w_free,
                                       w_max=s.max_speed_fraction * w_free,
                                       fit_chirp=s.track_dynamics, chirp_order=s.chirp_order)
        if reset_window or self._window is None:
            self._window = SlidingWindow(s.window_duration, 1.0 / s.output_rate,
                                         stamp_tolerance=s.stamp_tolerance,
                                         max_windows_per_push=s.max_windows_per_chunk)

    def configure(self, settings):
        """Apply new settings live. A new motor/body configuration requests a new table
        (estimates carry FLAG_TABLE_STALE until it is ready) and drops the continuity
        prior; a new window length or rate restarts the window."""
        settings = settings.validate()
        self._defer = False
        old = self.settings
        self.settings = settings
        if settings.table_spec() != old.table_spec():
            self._prior = None
        reset = (settings.window_duration != old.window_duration
                 or settings.output_rate != old.output_rate
                 or settings.stamp_tolerance != old.stamp_tolerance)
        self._apply(settings, reset)

    def set_calibration(self, calibration):
        if calibration is not None and not isinstance(calibration, Calibration):
            raise TypeError('calibration must be a Calibration or None')
        self.calibration = calibration

    def set_speed_measurement(self, stamp, speed, variance):
        """External speed reading (MotorState from an encoder/strobe): [s], [rad/s],
        [rad^2/s^2]. Fused (inverse-variance) with the accelerometer's frequency when
        ``use_motor_state`` is set and the reading falls inside the window; readings with
        a variance <= 0 (exact simulator truth would make the accelerometer irrelevant)
        or unknown (-1) are ignored."""
        if np.isfinite(speed) and np.isfinite(variance) and variance > 0:
            self._speed = (float(stamp), float(speed), float(variance))

    @property
    def spin_up_time(self):
        """[s] after a source's sample index 0 during which estimates are not valid.

        Sample index 0 is a source's start, where the motor starts from rest. Until the
        speed has settled to within the table's model tolerance of a stationary speed
        (first-order lag: ln(1 / tolerance) spin-up time constants (J + m l^2) / b of the
        rotor with its off-balance mass, MotorParams.time_constant) and one window has
        passed, the measured speed is the motor's own transient, not the stationary speed
        of any stiffness (read as one, it lands on an arbitrary branch).
        """
        s = self.settings
        tau = s.motor.time_constant(rotating_inertia(s.off_balance_mass, s.eccentricity, s.motor)
                                    - s.motor.rotor_inertia)
        return s.window_duration + tau * math.log(1.0 / UNREFINED_SPEED_TOLERANCE)

    @property
    def window_stats(self):
        return self._window.stats

    # -- data ---------------------------------------------------------------------------
    def push(self, chunk):
        """Feed one :class:`Chunk`; returns the estimates of the windows it completed."""
        return [self._estimate(w) for w in self._window.push(chunk)]

    def _estimate(self, win):
        s = self.settings
        clip = s.sensor_range if s.sensor_range > 0 else win.clip_level
        tone = estimate_tone(win.samples, win.sample_rate, self.spectral,
                             clip_level=clip if clip > 0 else None)
        stamp = win.end_stamp if win.end_stamp is not None else win.end_index / win.sample_rate
        self.sequence += 1
        e = Estimate(stamp=stamp, sequence=self.sequence, window_duration=win.duration,
                     end_index=win.end_index, n_clipped=tone.n_clipped, n_missing=tone.n_missing)
        flags = (win.flags | tone.flags) & PUBLISHED_FLAGS
        e.snr_db = tone.snr_db
        table = self.builder.table
        if self.builder.stale:
            flags |= FLAG_TABLE_STALE
        if tone.ok and s.use_motor_state and self._speed is not None:
            ts, ws, vs = self._speed
            if stamp - win.duration <= ts <= stamp + 1e-3:
                # into the speed at the window's end when the sweep is tracked (the reading
                # is the latest one), else into the window's mean speed
                attr = ('frequency_end' if s.track_dynamics and np.isfinite(tone.frequency_end)
                        else 'frequency')
                w0, v0 = getattr(tone, attr), getattr(tone, attr + '_variance')
                v = 1.0 / (1.0 / v0 + 1.0 / vs)
                setattr(tone, attr, v * (w0 / v0 + ws / vs))
                setattr(tone, attr + '_variance', v)
        if tone.ok:
            # the speed at the stamp (last sample) when the sweep is fitted, else the mean
            track = s.track_dynamics and np.isfinite(tone.frequency_end)
            e.motor_frequency = tone.frequency_end if track else tone.frequency
            e.motor_frequency_variance = (tone.frequency_end_variance if track
                                          else tone.frequency_variance)
            e.vibration_amplitude = tone.amplitude
            e.vibration_amplitude_variance = tone.amplitude_variance
        if tone.ok and table is not None:
            prior = self._prior
            if prior is not None and self._prior_table is not table:
                # a new table for the same configuration (the ODE-refined one landing
                # mid-grip): its curves and monotone pieces may be numbered differently, so
                # carry the branch history over by locating the prior on the new table
                prior = self._prior = _remap_prior(prior, table)
                self._prior_table = table
            if prior is not None and stamp - prior.time > s.prior_timeout:
                prior = None
            w_inv, var_inv = tone.frequency, tone.frequency_variance
            if s.track_dynamics and np.isfinite(tone.frequency_end):
                # quasi-static speed at the last sample: w_end + tau dw/dt (the speed lags
                # a stiffness change with the motor's time constant tau)
                first = invert(table, tone.frequency_end, tone.frequency_end_variance,
                               tone.amplitude, tone.amplitude_variance, prior=prior,
                               time_now=stamp, config=s.inversion)
                tau = first.time_constant if np.isfinite(first.time_constant) else 0.0
                tau = min(tau, s.window_duration)     # guard near a fold (tau -> inf)
                # dead band: at constant stiffness the speed still beats slowly (~10 rad/s^2
                # sweep rates); those are not stiffness changes. Inside the band no
                # correction, but its size counts as model uncertainty in the variance.
                rate = tone.chirp_rate
                band = s.chirp_deadband + 3.0 * math.sqrt(max(tone.chirp_rate_variance, 0.0))
                used = math.copysign(max(abs(rate) - band, 0.0), rate)
                w_inv = tone.frequency_end + tau * used
                var_inv = (tone.frequency_end_variance + tau * tau * tone.chirp_rate_variance
                           + 2.0 * tau * tone.cov_end_chirp + (tau * min(abs(rate), band)) ** 2)
            rate_now = tone.chirp_rate if np.isfinite(tone.chirp_rate) else 0.0
            inv = invert(table, w_inv, var_inv, tone.amplitude,
                         tone.amplitude_variance, prior=prior, time_now=stamp, config=s.inversion,
                         speed_rate=rate_now)
            if prior is not None and inv.flags & FLAG_OUT_OF_RANGE:
                # continuity must not trap the estimate on a branch the measurement
                # contradicts (e.g. after one bad window): without the prior, does a
                # candidate fit? Then the prior was wrong: drop it.
                alt = invert(table, w_inv, var_inv, tone.amplitude, tone.amplitude_variance,
                             config=s.inversion, speed_rate=rate_now)
                if not alt.flags & FLAG_OUT_OF_RANGE:
                    inv = alt
                    self._prior = None
                    self.counts['prior_resets'] += 1
            e.quasi_static_frequency = w_inv
            self._var_inv = var_inv
            e.frequency_end, e.chirp_rate = tone.frequency_end, tone.chirp_rate
            if s.track_dynamics and np.isfinite(tone.frequency_end):
                e.time_constant = tau
            flags |= inv.flags & PUBLISHED_FLAGS
            e.stiffness, e.stiffness_variance = inv.stiffness, inv.stiffness_variance
            e.damping, e.damping_variance = inv.damping, inv.damping_variance
            e.branch = inv.branch
            clean = not (inv.flags & (FLAG_AMBIGUOUS | FLAG_OUT_OF_RANGE | FLAG_NO_SIGNAL))
            if clean and not (flags & FLAG_TABLE_STALE) and np.isfinite(inv.stiffness_variance):
                self._prior = inv.prior(stamp, w_inv, rate_now)
                self._prior_table = table
            if self.grip is not None and np.isfinite(inv.stiffness):
                g = self.grip.from_stiffness(inv.stiffness, inv.stiffness_variance)
                flags |= g.flags
                e.muscle_stiffness, e.muscle_stiffness_variance = g.muscle_stiffness, g.muscle_stiffness_variance
                e.normalized_force_level, e.normalized_force_level_variance = g.nfl, g.nfl_variance
                e.grip_force, e.grip_force_variance = g.grip_force, g.grip_force_variance
        if tone.ok and self.calibration is not None and s.model == 'ring':
            # the calibration maps quasi-static speeds (fitted on a slow squeeze): use the
            # lag-corrected speed when tracking
            wq = e.quasi_static_frequency if np.isfinite(e.quasi_static_frequency) else tone.frequency
            vq = self._var_inv if np.isfinite(e.quasi_static_frequency) else tone.frequency_variance
            f, v = self.calibration.force(wq, tone.amplitude, vq, tone.amplitude_variance)
            e.grip_force, e.grip_force_variance = f, v
            flags |= FLAG_CALIBRATED
            if not self.calibration.in_range(wq, tone.amplitude):
                flags |= FLAG_OUT_OF_RANGE
        if (win.end_index + 1) / win.sample_rate < self.spin_up_time:
            flags |= FLAG_AMBIGUOUS            # spin-up transient: branch not established
            self._prior = None                 # and no continuity from it
            self.counts['spin_up'] += 1
        e.flags = int(flags)
        e.valid = bool(tone.ok and np.isfinite(e.stiffness) and is_valid(flags))
        c = self.counts
        c['estimates'] += 1
        c['valid'] += e.valid
        for name, bit in (('saturated', FLAG_SATURATED), ('gap', FLAG_GAP), ('ambiguous', FLAG_AMBIGUOUS),
                          ('no_signal', FLAG_NO_SIGNAL), ('out_of_range', FLAG_OUT_OF_RANGE),
                          ('stale', FLAG_TABLE_STALE)):
            c[name] += bool(flags & bit)
        return e

    def close(self):
        self.builder.close()


def _remap_prior(prior, table):
    """The prior's (curve, piece) on ``table``: the curve point at the prior's stiffness
    whose speed is nearest the prior's speed (the branch it was on). Unchanged if no curve
    covers that stiffness."""
    best = None
    for ci, c in enumerate(table.curves):
        if not (c.stiffness[0] <= prior.stiffness <= c.stiffness[-1]) or len(c.stiffness) < 2:
            continue
        i = int(np.clip(np.searchsorted(c.stiffness, prior.stiffness) - 1, 0, len(c.piece) - 1))
        w = float(np.interp(prior.stiffness, c.stiffness, c.speed))
        d = abs(w - prior.speed) if np.isfinite(prior.speed) else 0.0
        if best is None or d < best[0]:
            best = (d, ci, int(c.piece[i]))
    if best is None:
        return prior
    return dataclasses.replace(prior, curve=best[1], piece=best[2])


def chunk_from_arrays(first_sample_index, sample_rate, samples, saturated_count=0, stamp=None,
                      sequence=None, sensor_range=0.0):
    """Convenience constructor of a :class:`~.window.Chunk`."""
    return Chunk(int(first_sample_index), float(sample_rate), np.asarray(samples),
                 int(saturated_count), stamp, sequence, float(sensor_range))
