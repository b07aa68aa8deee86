"""Offline closed loop: model simulator + sensor model -> StiffnessEstimator.

The model's Eq. 9 integrator (ring_sensor_sim.model.Simulator) and measurement model
(ring_sensor_sim.sensor) produce accelerometer chunks; the estimator must recover the
stiffness the simulator was given. Tolerances: 3 reported standard deviations, which
include the estimator's documented speed-model tolerance (energy balance vs ODE)."""

import numpy as np
import pytest

from ring_sensor_sim.model import Schedule, Simulator, presets
from ring_sensor_sim.sensor import SensorConfig, SensorModel
from ring_sensor_estimator.core.estimator import EstimatorSettings, StiffnessEstimator
from ring_sensor_estimator.core.flags import (FLAG_AMBIGUOUS, FLAG_GAP, FLAG_SATURATED,
                                              FLAG_TABLE_STALE)
from ring_sensor_estimator.core.window import Chunk

FS = 10_000.0
CHUNK = 500


def settings_for(ex, **kw):
    return EstimatorSettings(model='ring', voltage=ex.voltage, off_balance_mass=ex.off_balance_mass,
                             eccentricity=ex.eccentricity, **kw)


def run(ex, nfl, duration, est, sensor=None, settle=1.0, drop=None, t0=0.0):
    """Simulate; feed chunks (after ``settle`` s) into ``est``; return estimates."""
    sim = Simulator(ex.configuration(nfl), sample_rate=FS)
    sim.advance(int(settle * FS))
    sm = SensorModel(sensor or SensorConfig(axes='x', vibration_axis='x'), sample_rate=FS)
    out = []
    first = int(round(settle * FS))   # the source's sample counter includes the settle
    for k in range(int(duration * FS) // CHUNK):
        c = sim.advance(CHUNK)
        r = sm.measure_accel(c.acceleration)
        if drop is None or k not in drop:
            out += est.push(Chunk(first, FS, r.x, r.saturated_count, t0 + first / FS, k, r.range))
        first += CHUNK
    return out, sim


@pytest.fixture(scope='module')
def ring2():
    ex = presets.ring_experiment(2)
    est = StiffnessEstimator(settings_for(ex))
    assert est.builder.wait(60.0, refined=True) and est.builder.refined
    yield ex, est
    est.close()


@pytest.mark.parametrize('nfl', [0.3, 0.5, 0.7, 0.9])
def test_constant_stiffness_levels_recovered(ring2, nfl):
    ex, est = ring2
    est._prior = None
    K = ex.configuration(nfl).stiffness
    out, _ = run(ex, nfl, 0.6, est)
    assert len(out) >= 8                           # 20 Hz over 0.6 s minus the first window
    last = out[-1]
    assert last.valid, last
    sd = np.sqrt(last.stiffness_variance)
    assert abs(last.stiffness - K) <= 3 * sd
    # 5 % of the ring's stiffness range as the accuracy target, with margin
    assert abs(last.stiffness - K) < 0.05 * (ex.ring.stiffness(1.0) - ex.ring.stiffness(0.0))
    assert last.grip_force == pytest.approx(
        presets.ring_experiment(1).ring.full_scale_force * nfl, abs=3 * np.sqrt(last.grip_force_variance) + 1e-3)
    # stamps: the time of each window's last sample, 1/output_rate apart
    stamps = np.array([e.stamp for e in out])
    np.testing.assert_allclose(np.diff(stamps), 0.05, atol=1e-9)
    assert last.stamp == pytest.approx((last.end_index) / FS)


def test_saturated_sensor_flagged_and_still_close(ring2):
    ex, est = ring2
    est._prior = None
    # ring #2 at NFL 0.05 vibrates at ~25 m/s^2 peak: the 1.5 g (14.7 m/s^2) range clips
    out, _ = run(ex, 0.05, 0.5, est, sensor=SensorConfig(axes='x', vibration_axis='x', range_g=1.5))
    last = out[-1]
    assert last.flags & FLAG_SATURATED and not last.valid
    assert last.n_clipped > 0
    K = ex.configuration(0.05).stiffness
    assert abs(last.stiffness - K) <= 3 * np.sqrt(last.stiffness_variance)


def test_gap_flagged_no_crash(ring2):
    ex, est = ring2
    out, _ = run(ex, 0.5, 1.0, est, drop={8}, t0=100.0)
    flagged = [e for e in out if e.flags & FLAG_GAP]
    assert flagged and all(not e.valid for e in flagged)
    assert est.window_stats.gaps >= 1
    assert out[-1].valid                           # recovers once the gap left the window


def test_stiffness_step_converges_within_half_a_second(ring2):
    ex, est = ring2
    est._prior = None
    n0, n1 = 0.4, 0.8
    c0, c1 = ex.configuration(n0), ex.configuration(n1)
    sim = Simulator(c0, sample_rate=FS)
    sim.advance(int(1.0 * FS))
    t_step = sim.time + 0.3
    sim.stiffness = Schedule([0.0, 0.3], [c0.stiffness, c1.stiffness])
    sim.damping = Schedule([0.0, 0.3], [c0.damping, c1.damping])
    sm = SensorModel(SensorConfig(axes='x', vibration_axis='x'), sample_rate=FS)
    out = []
    for k in range(int(1.2 * FS) // CHUNK):
        start = sim.time
        c = sim.advance(CHUNK)
        r = sm.measure_accel(c.acceleration)
        out += est.push(Chunk(int(round(start * FS)), FS, r.x, r.saturated_count, start, 1000 + k, r.range))
    after = [e for e in out if e.stamp >= t_step + 0.5]
    assert after
    for e in after:
        assert e.valid
        assert abs(e.stiffness - c1.stiffness) <= 3 * np.sqrt(e.stiffness_variance) + 0.01 * c1.stiffness
    before = [e for e in out if e.stamp < t_step]
    assert abs(before[-1].stiffness - c0.stiffness) < 0.01 * c0.stiffness + 3 * np.sqrt(before[-1].stiffness_variance)


def test_configuration_change_marks_table_stale_until_rebuilt():
    import threading
    from ring_sensor_estimator.core.inversion import TableBuilder, build_table
    gate = threading.Event()
    gate.set()

    def gated(spec):
        assert gate.wait(30.0)
        return build_table(spec, refine=False)

    ex = presets.ring_experiment(2)
    est = StiffnessEstimator(settings_for(ex, ode_points=0), builder=TableBuilder(builder=gated))
    assert est.builder.wait(60.0)
    out, _ = run(ex, 0.5, 0.3, est, settle=0.5)
    assert out and not any(e.flags & FLAG_TABLE_STALE for e in out)
    gate.clear()                                   # the next build blocks
    est.configure(est.settings.replace(voltage=0.8))
    assert est.builder.stale                       # configure() returned without the table
    out, _ = run(ex, 0.5, 0.3, est, settle=0.5, t0=10.0)
    assert out and all(e.flags & FLAG_TABLE_STALE and not e.valid for e in out)
    gate.set()
    assert est.builder.wait(60.0) and not est.builder.stale
    out, _ = run(presets.ring_experiment(2), 0.5, 0.3, est, settle=0.5, t0=20.0)
    assert not any(e.flags & FLAG_TABLE_STALE for e in out)
    est.close()


def test_motor_state_speed_is_fused_by_inverse_variance():
    ex = presets.ring_experiment(2)
    plain = StiffnessEstimator(settings_for(ex))
    fused = StiffnessEstimator(settings_for(ex, use_motor_state=True))
    assert plain.builder.wait(60.0) and fused.builder.wait(60.0)
    sim = Simulator(ex.configuration(0.6), sample_rate=FS)
    sim.advance(int(1.0 * FS))
    sm = SensorModel(SensorConfig(axes='x', vibration_axis='x'), sample_rate=FS)
    out_p, out_f = [], []
    for k in range(8):
        start = sim.time
        c = sim.advance(CHUNK)
        r = sm.measure_accel(c.acceleration)
        ch = Chunk(int(round(start * FS)), FS, r.x, r.saturated_count, start, k, r.range)
        # a reading as precise as the accelerometer's, biased by +1 rad/s: the fused
        # frequency moves towards it by the inverse-variance weight
        w_true = float(np.mean(c.angular_velocity))
        fused.set_speed_measurement(sim.time, w_true + 1.0, 0.02 ** 2)
        out_p += plain.push(ch)
        out_f += fused.push(ch)
    ep, ef = out_p[-1], out_f[-1]
    assert ef.motor_frequency_variance < ep.motor_frequency_variance
    weight = ep.motor_frequency_variance / (ep.motor_frequency_variance + 0.02 ** 2)
    assert ef.motor_frequency - ep.motor_frequency == pytest.approx(
        weight * (w_true + 1.0 - ep.motor_frequency), abs=0.05)
    # readings with unknown (-1) or zero variance are ignored
    fused.set_speed_measurement(sim.time, 0.0, -1.0)
    fused.set_speed_measurement(sim.time, 0.0, 0.0)
    assert fused._speed[1] == pytest.approx(w_true + 1.0)
    plain.close()
    fused.close()


def test_a_wrong_continuity_prior_is_dropped_when_the_amplitude_contradicts_it(ring2):
    """One bad window must not trap the estimate on the wrong side of the dip: a prior on
    the stiff branch at the soft branch's speed is dropped once the amplitude rules it out."""
    from ring_sensor_estimator.core.inversion import Prior
    ex, est = ring2
    nfl = 0.05                                    # soft side: K = 276 N/m, A ~ 25 m/s^2
    K = ex.configuration(nfl).stiffness
    table = est.builder.table
    c = table.curves[0]
    w = np.interp(K, c.stiffness, c.speed)
    # the stiff-side preimage of the same speed
    ks = [kk for kk, _, _ in __import__('ring_sensor_estimator.core.inversion', fromlist=['invert'])
          .invert(table, w, 0.01).candidates]
    k_wrong = max(ks)
    assert k_wrong > 1000.0
    # the previous estimate: just before the data (run() stamps from the 1 s settle on)
    est._prior = Prior(k_wrong, 25.0, 1.0, 0, int(c.piece[np.searchsorted(c.stiffness, k_wrong)]), w)
    resets = est.counts['prior_resets']
    out, _ = run(ex, nfl, 0.4, est, t0=0.0)
    assert est.counts['prior_resets'] > resets
    assert abs(out[-1].stiffness - K) <= 3 * np.sqrt(out[-1].stiffness_variance)
