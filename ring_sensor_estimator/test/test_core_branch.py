"""Regression (findings 1 and 7): a valid estimate is never on the wrong branch.

ROS-free: the core estimator is fed by ``ring_sensor_sim.rig.RingRig`` (the simulator the
ring node runs, sensor model on) for ring experiments #1 and #2: motor from rest (sample
index 0), settled 2 s at NFL 0, then the ``ring_grip`` preset (NFL 0 -> 1 -> 0), which
crosses the speed minimum near resonance twice. Every estimate flagged valid must lie
within a tolerance derived from the physics of the measurement:

* 5 standard deviations of its own stated stiffness variance, plus
* the stiffness change during one analysis window: a fit over the window cannot see a
  ramp start/stop inside it (|dK/dt| of the true schedule x window_duration).

A wrong branch (e.g. ~700 N/m while the truth is 5000 N/m) or the motor's spin-up from
rest read as a stationary speed (~2800 N/m at NFL 0) exceeds this by an order of
magnitude. The same holds when the ODE-refined table replaces the first one mid-grip
(after the dip). The grip must also be tracked (enough valid estimates on the stiff side of
the dip), so flagging everything cannot pass.
"""

import numpy as np
import pytest

from ring_sensor_sim.model import presets
from ring_sensor_sim.rig import RingRig
from ring_sensor_estimator.core.estimator import EstimatorSettings, StiffnessEstimator, chunk_from_arrays
from ring_sensor_estimator.core.flags import FLAG_AMBIGUOUS
from ring_sensor_estimator.core.inversion import build_table, refine_table

SETTLE = 2.0      # [s] at NFL 0 before the grip (the demo's settle)
AFTER = 11.0      # [s] ring_grip (10 s) + 1 s


class SwapBuilder:
    """The energy-balance table first, its ODE-refined version from ``swap_at`` [s] on
    (as the node's background builder delivers it, here at a chosen moment mid-grip)."""

    def __init__(self, spec, swap_at):
        self.first = build_table(spec, refine=False)
        self.second = refine_table(self.first)
        self.swap_at, self.table, self.stale, self.error = swap_at, self.first, False, None

    def request(self, spec):
        pass

    def flags(self):
        return 0

    def close(self):
        pass


def run_grip(n, swap_at=None):
    ex = presets.ring_experiment(n)
    settings = EstimatorSettings(voltage=ex.voltage, off_balance_mass=ex.off_balance_mass,
                                 eccentricity=ex.eccentricity)
    swap = SwapBuilder(settings.table_spec(), swap_at) if swap_at is not None else None
    est = StiffnessEstimator(settings, builder=swap)
    try:
        assert est.builder.wait(120.0, refined=True) if swap is None else True
        rig = RingRig.from_experiment(n)
        settle = int(round(SETTLE / rig.chunk_duration))
        out, tt, kt = [], [], []
        for k in range(int(round((SETTLE + AFTER) / rig.chunk_duration))):
            if k == settle:
                rig.load_preset('ring_grip', start=True)
            c = rig.step()
            ch = chunk_from_arrays(c.first_sample_index, c.sample_rate, c.accel.x,
                                   c.accel.saturated_count, stamp=c.t0, sequence=c.sequence,
                                   sensor_range=c.accel.range)
            if swap is not None and c.t0 >= swap.swap_at:
                swap.table = swap.second
            out += est.push(ch)
            tt += list(np.asarray(c.truth.t, float))
            kt += list(np.asarray(c.truth.stiffness, float))
        return ex, est.settings, out, np.array(tt), np.array(kt), est.spin_up_time
    finally:
        est.close()


@pytest.fixture(scope='module', params=[(2, None), (1, SETTLE + 3.0)],
                ids=['ring2', 'ring1-refined-table-mid-grip'])
def grip(request):
    return run_grip(*request.param)


def test_valid_estimates_within_physics_tolerance(grip):
    ex, s, out, tt, kt, _ = grip
    te = np.array([e.stamp for e in out])
    ke = np.array([e.stiffness for e in out])
    sd = np.sqrt(np.array([e.stiffness_variance for e in out]))
    valid = np.array([e.valid for e in out])
    k_ref = np.interp(te, tt, kt)
    rate = np.abs(np.gradient(kt, tt))
    # largest true stiffness rate within the window ending at each stamp
    rate_w = np.array([rate[(tt >= t - s.window_duration) & (tt <= t)].max(initial=0.0) for t in te])
    tol = 5.0 * sd + rate_w * s.window_duration
    err = np.abs(ke - k_ref)
    bad = valid & ~(err <= tol)
    assert not bad.any(), '\n'.join(
        f't={te[i]:.2f} s: K true {k_ref[i]:.0f}, estimate {ke[i]:.0f} +- {sd[i]:.0f} N/m, '
        f'branch {out[i].branch}, tolerance {tol[i]:.0f}' for i in np.flatnonzero(bad)[:10])
    # not by flagging everything: the grip is tracked, including the stiff side of the dip
    k_hi = ex.ring.stiffness(0.8)
    assert valid.mean() > 0.5
    stiff = k_ref > k_hi
    assert stiff.sum() > 20 and valid[stiff].mean() > 0.9


def test_spin_up_from_rest_is_not_valid(grip):
    """The motor's spin-up from rest is its own transient: no estimate is valid (and none
    seeds the continuity prior) until it can have settled; afterwards it is tracked."""
    _, _, out, tt, kt, t_spin = grip
    early = [e for e in out if e.stamp < t_spin - 1e-9]
    assert early and all(not e.valid and e.flags & FLAG_AMBIGUOUS for e in early)
    settled = [e for e in out if t_spin + 0.2 < e.stamp < SETTLE]
    assert settled and np.mean([e.valid for e in settled]) > 0.9
