"""Piecewise schedules of a parameter over time (stiffness, damping, voltage)."""

from __future__ import annotations

import numpy as np

from .params import ModelParameterError

__all__ = ['Schedule', 'as_schedule']


class Schedule:
    """A value as a function of time.

    ``times`` [s] are the (strictly increasing, first >= 0) knots, ``values`` the values
    at the knots. ``interpolation='step'`` holds values[i] on [times[i], times[i+1]);
    ``'linear'`` interpolates between knots. Before times[0] the first value holds.
    The schedule lasts ``duration = times[-1] + hold_last`` seconds; after that the last
    value holds, or, with ``repeat=True``, the schedule starts over (t modulo duration).
    """

    def __init__(self, times, values, interpolation: str = 'step', repeat: bool = False,
                 hold_last: float = 0.0):
        t = np.atleast_1d(np.asarray(times, dtype=float)).ravel()
        v = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
        if t.size == 0:
            raise ModelParameterError('times', times, 'at least one knot')
        if t.size != v.size:
            raise ModelParameterError('values', values, f'same length as times ({t.size})')
        if not np.all(np.isfinite(t)) or t[0] < 0:
            raise ModelParameterError('times', times, 'finite, first knot >= 0 s')
        if np.any(np.diff(t) <= 0):
            raise ModelParameterError('times', times, 'strictly increasing')
        if not np.all(np.isfinite(v)):
            raise ModelParameterError('values', values, 'finite numbers')
        if interpolation not in ('step', 'linear'):
            raise ModelParameterError('interpolation', interpolation, "'step' or 'linear'")
        hold_last = float(hold_last)
        if not np.isfinite(hold_last) or hold_last < 0:
            raise ModelParameterError('hold_last', hold_last, 'finite, >= 0 s')
        self.times = t
        self.values = v
        self.interpolation = interpolation
        self.repeat = bool(repeat)
        self.hold_last = hold_last
        self.duration = float(t[-1] + hold_last)
        if self.repeat and self.duration <= 0:
            raise ModelParameterError('hold_last', hold_last,
                                      '> 0 s when repeat=True and the schedule has one knot at 0')

    def __repr__(self):
        return (f'Schedule(times={self.times.tolist()}, values={self.values.tolist()}, '
                f'interpolation={self.interpolation!r}, repeat={self.repeat}, '
                f'hold_last={self.hold_last})')

    def _local_time(self, t):
        t = np.asarray(t, dtype=float)
        if self.repeat:
            t = np.mod(t, self.duration)
        return t

    def value_at(self, t):
        """Value at time(s) t [s] (vectorized; scalar in -> float out)."""
        tl = self._local_time(t)
        if self.interpolation == 'linear':
            out = np.interp(tl, self.times, self.values)
        else:
            idx = np.searchsorted(self.times, tl, side='right') - 1
            out = self.values[np.clip(idx, 0, self.values.size - 1)]
        return float(out) if np.ndim(t) == 0 else out

    __call__ = value_at

    def segment_index(self, t):
        """Index i of the knot interval containing t ([times[i], times[i+1])); -1 before
        the first knot; after the last knot len(times) - 1 (vectorized)."""
        tl = self._local_time(t)
        idx = np.searchsorted(self.times, tl, side='right') - 1
        return int(idx) if np.ndim(t) == 0 else idx

    def cycle(self, t):
        """Number of completed repetitions at time t (0 when repeat is False)."""
        if not self.repeat:
            return 0 if np.ndim(t) == 0 else np.zeros(np.shape(t), dtype=int)
        c = np.floor_divide(np.asarray(t, dtype=float), self.duration).astype(int)
        return int(c) if np.ndim(t) == 0 else c

    def finished(self, t) -> bool:
        """True once t is past the end (never for a repeating schedule)."""
        return (not self.repeat) and float(t) >= self.duration

    @classmethod
    def constant(cls, value: float) -> 'Schedule':
        return cls([0.0], [value])

    @classmethod
    def ramp(cls, start: float, stop: float, duration: float, t0: float = 0.0,
             hold_last: float = 0.0) -> 'Schedule':
        """Linear ramp from start (at t0) to stop (at t0 + duration)."""
        if not duration > 0:
            raise ModelParameterError('duration', duration, '> 0 s')
        return cls([t0, t0 + duration], [start, stop], 'linear', hold_last=hold_last)

    @classmethod
    def steps(cls, values, dwell: float, repeat: bool = False) -> 'Schedule':
        """Staircase: each value held for ``dwell`` seconds."""
        v = np.atleast_1d(np.asarray(values, dtype=float))
        if not dwell > 0:
            raise ModelParameterError('dwell', dwell, '> 0 s')
        return cls(np.arange(v.size) * float(dwell), v, 'step', repeat=repeat, hold_last=dwell)


def as_schedule(value, name: str) -> Schedule:
    """A float or a Schedule -> Schedule (raises naming ``name``)."""
    if isinstance(value, Schedule):
        return value
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelParameterError(name, value, 'a finite number or a Schedule') from None
    if not np.isfinite(v):
        raise ModelParameterError(name, value, 'a finite number or a Schedule')
    return Schedule.constant(v)
