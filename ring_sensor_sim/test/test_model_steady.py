"""Energy-balance stationary speeds: roots, stability, agreement with the ODE."""
import math

import numpy as np
import pytest

from ring_sensor_sim.model import (Configuration, ModelParameterError, hysteresis, presets,
                                   spin_up, spin_up_batch, spin_up_speed, stationary_speeds,
                                   steady_map)


def balance(c, w):
    """drive - load of model-notes section 7, written out independently."""
    mo = c.motor
    drive = c.voltage * mo.torque_constant / mo.resistance - (
        mo.viscous_friction + mo.back_emf_constant * mo.torque_constant / mo.resistance) * w
    A = c.off_balance_mass * c.eccentricity * w ** 2 / math.sqrt(
        (c.stiffness - (c.system_mass + c.off_balance_mass) * w ** 2) ** 2 + (c.damping * w) ** 2)
    return drive - c.damping * w * A ** 2 / 2


def test_roots_solve_the_balance_and_stability_is_the_slope_sign():
    for n in (1, 2, 3):
        for c in presets.beam_experiment(n).configurations():
            ss = stationary_speeds(c)
            assert ss.speeds.size in (1, 3)
            assert np.all(np.diff(ss.speeds) > 0)
            for w, st, A, acc, H in zip(ss.speeds, ss.stable, ss.displacement_amplitude,
                                        ss.acceleration_amplitude, ss.load_torque):
                scale = c.voltage * c.motor.torque_gain()
                assert abs(balance(c, w)) < 1e-9 * scale
                dw = 1e-6 * w
                slope = (balance(c, w + dw) - balance(c, w - dw)) / (2 * dw)
                assert st == (slope < 0)
                assert acc == pytest.approx(A * w ** 2)
            # the balance has no other root: dense sign scan of the independent formula
            grid = np.linspace(1e-3, c.free_speed() * 0.999999, 20001)
            f = np.array([balance(c, w) for w in grid])
            assert np.count_nonzero(np.diff(np.sign(f)) != 0) == ss.speeds.size
            # outer roots are stable (odd number of crossings of a + to - function)
            assert ss.stable[0] and ss.stable[-1]


def test_unloaded_motor_has_the_free_speed():
    c = Configuration(off_balance_mass=0.0, eccentricity=0.0)
    ss = stationary_speeds(c)
    mo = c.motor
    w_free = c.voltage * mo.torque_constant / mo.resistance / (
        mo.viscous_friction + mo.back_emf_constant * mo.torque_constant / mo.resistance)
    assert ss.speeds.tolist() == pytest.approx([w_free], rel=1e-12)
    assert ss.stable.tolist() == [True]


def test_energy_balance_agrees_with_ode_within_1_percent():
    configs = [c for n in (1, 2, 3) for c in presets.beam_experiment(n).configurations()]
    configs += [presets.ring_experiment(n).configuration(nfl) for n in (1, 2)
                for nfl in np.linspace(0, 1, 9)]
    res = spin_up_batch(configs=configs, duration=2.0)
    n_single = n_multi = 0
    for c, w in zip(configs, res.settled_speed):
        ss = stationary_speeds(c)
        st = ss.stable_speeds
        if st.size == 1:
            n_single += 1
            assert w == pytest.approx(st[0], rel=1e-2)
        else:
            n_multi += 1
            assert np.min(np.abs(st / w - 1)) < 1e-2
    assert n_single > 20 and n_multi >= 3


def test_spin_up_speed_picks_the_branch_the_ode_reaches():
    c = presets.beam_experiment(1).configuration(3000.0)      # three roots (Sommerfeld)
    ss = stationary_speeds(c)
    assert ss.n_stable == 2
    su = spin_up(c)
    assert su.method == 'ode' and su.branch >= 0
    assert su.speed in ss.stable_speeds
    assert su.ode_speed == pytest.approx(su.speed, rel=1e-2)
    c1 = presets.beam_experiment(1).configuration(250.0)
    assert spin_up_speed(c1) == pytest.approx(stationary_speeds(c1).stable_speeds[0])


def test_steady_map_broadcasts_and_pads():
    K = np.linspace(250, 12000, 50)[:, None]
    V = np.array([0.75, 1.5, 2.0])[None, :]
    mp = steady_map(voltage=V, off_balance_mass=1.01e-3, eccentricity=2.11e-3,
                    system_mass=25e-3, stiffness=K, damping_ratio=0.02)
    assert mp.speeds.shape == (50, 3, 3) and mp.n_roots.shape == (50, 3)
    i, j = 20, 1
    c = Configuration(voltage=1.5, off_balance_mass=1.01e-3, eccentricity=2.11e-3,
                      system_mass=25e-3, stiffness=float(K[i, 0]),
                      damping=2 * 0.02 * math.sqrt(K[i, 0] * 26.01e-3))
    ss = stationary_speeds(c)
    assert mp.n_roots[i, j] == ss.speeds.size
    np.testing.assert_allclose(mp.speeds[i, j, :ss.speeds.size], ss.speeds, rtol=1e-10)
    assert np.all(np.isnan(mp.speeds[i, j, ss.speeds.size:]))
    with pytest.raises(ModelParameterError):
        steady_map(voltage=1.0, off_balance_mass=1e-3, eccentricity=1e-3, system_mass=0.02,
                   stiffness=100.0)


def test_hysteresis_of_slow_stiffness_sweep():
    # beam #2 motor and load, mass and damping frozen at their 1000 N/m values
    c = presets.beam_experiment(2).configuration(1000.0)
    K = np.geomspace(100, 1e5, 300)
    h = hysteresis(c, 'stiffness', K)
    mp = steady_map(voltage=c.voltage, off_balance_mass=c.off_balance_mass,
                    eccentricity=c.eccentricity, system_mass=c.system_mass, stiffness=K,
                    damping=c.damping, max_roots=5)
    multi = mp.n_stable >= 2
    band = K[multi]
    assert band.size > 10
    # outside the two-stable-speed band both sweeps sit on the unique stable root
    np.testing.assert_allclose(h.up[~multi], mp.lowest_stable()[~multi], rtol=1e-12)
    np.testing.assert_allclose(h.down[~multi], mp.lowest_stable()[~multi], rtol=1e-12)
    # inside it, the up sweep (coming from the soft, supercritical side) stays on the
    # upper branch and the down sweep on the lower one: a hysteresis loop
    np.testing.assert_allclose(h.up[multi], mp.highest_stable()[multi], rtol=1e-12)
    np.testing.assert_allclose(h.down[multi], mp.lowest_stable()[multi], rtol=1e-12)
    # one Sommerfeld jump each way, at the two ends of the band
    assert h.jumps_up.size == 1 and h.jumps_down.size == 1
    assert band.max() < h.jumps_up[0] < K[K > band.max()][0]
    assert K[K < band.min()][-1] < h.jumps_down[0] < band.min()


def test_hysteresis_up_means_increasing_parameter_whatever_the_input_order():
    # 'up' is the sweep towards larger values: giving the values descending (or shuffled)
    # must not swap the branches
    c = presets.beam_experiment(2).configuration(1000.0)
    K = np.geomspace(100, 1e5, 120)
    mp = steady_map(voltage=c.voltage, off_balance_mass=c.off_balance_mass,
                    eccentricity=c.eccentricity, system_mass=c.system_mass, stiffness=K,
                    damping=c.damping, max_roots=5)
    multi = mp.n_stable >= 2
    assert multi.sum() > 3
    rng = np.random.default_rng(1)
    for vals in (K[::-1], rng.permutation(K)):
        h = hysteresis(c, 'stiffness', vals)
        np.testing.assert_array_equal(h.values, K)
        # coming from the soft side the up sweep stays on the upper branch in the band
        np.testing.assert_allclose(h.up[multi], mp.highest_stable()[multi], rtol=1e-12)
        np.testing.assert_allclose(h.down[multi], mp.lowest_stable()[multi], rtol=1e-12)
    with pytest.raises(ModelParameterError) as ei:
        hysteresis(c, 'stiffness', [1000.0, 1000.0])
    assert ei.value.field == 'values'


def test_slow_ode_sweep_follows_the_quasi_static_hysteresis():
    """A slow stiffness ramp up and back down through the Eq. 9 ODE traces both
    branches and jumps near the saddle-nodes of the energy balance."""
    from ring_sensor_sim.model import Schedule, Simulator
    c = presets.beam_experiment(2).configuration(1000.0)
    K0, K1, T = 200.0, 12000.0, 20.0
    h = hysteresis(c, 'stiffness', np.linspace(K0, K1, 1000))
    (k_up,), (k_down,) = h.jumps_up, h.jumps_down
    sim = Simulator(c.replace(stiffness=K0), sample_rate=1000.0)
    sim.run(2.0)
    sim.stiffness = Schedule.ramp(K0, K1, T)
    up = sim.run(T)
    sim.stiffness = Schedule.ramp(K1, K0, T, hold_last=2.0)
    down = sim.run(T + 2.0)

    def blocks(ch, n=50):
        m = len(ch) // n
        th = ch.angle[:m * n].reshape(m, n)
        return ch.stiffness[:m * n].reshape(m, n).mean(1), (th[:, -1] - th[:, 0]) / ((n - 1) / 1000.0)

    for ch, ref, kj in ((up, h.up, k_up), (down, h.down, k_down)):
        k, w = blocks(ch)
        q = np.interp(k, h.values, ref)
        # q (quasi-static) jumps at the saddle-node kj; the ODE stays on its branch up to
        # there (within 2 %), and within 1 s (20 blocks of 50 ms) after it has jumped to
        # the other branch too (the finite ramp rate only delays the jump a little)
        j = int(np.argmax(np.abs(w / q - 1) > 0.2))
        assert k[j] == pytest.approx(kj, rel=0.05)
        np.testing.assert_allclose(w[:j - 3], q[:j - 3], rtol=0.02)   # (steep near kj)
        np.testing.assert_allclose(w[j + 20:], q[j + 20:], rtol=0.02)
        assert abs(w[j + 20] - w[j - 1]) > 0.3 * max(w[j - 1], w[j + 20])


@pytest.mark.parametrize('duration', [-1.0, 0.0, float('nan'), float('inf')])
def test_spin_up_rejects_a_bad_duration_even_without_integrating(duration):
    # a single stable speed answers by energy balance; the duration must still be valid
    c = presets.ring_experiment(1).configuration(0.5)
    assert spin_up(c).method == 'energy'
    with pytest.raises(ModelParameterError) as ei:
        spin_up(c, duration=duration)
    assert ei.value.field == 'duration'
