"""The thesis's analyses: checked against the thesis's statements and analytic limits."""
import math

import numpy as np
import pytest

from ring_sensor_sim.model import RPM_PER_RAD_S, MotorParams, presets, studies


def test_motor_curves_table5_figures_11_to_13():
    mo = MotorParams()
    r = studies.motor_curves(mo, voltage=1.5)
    assert r['free_speed_rpm'] == pytest.approx(9553, rel=1e-3)          # Table 5 / Fig. 11
    assert r['stall_current'] == pytest.approx(0.127, rel=1e-3)           # Fig. 13
    assert r['stall_torque'] == pytest.approx(0.1716e-3, rel=2e-3)        # Fig. 12
    # linear torque-speed line: peak power tau_s w_f / 4 at w_f / 2 (Fig. 12: 43 mW)
    assert r['max_power'] == pytest.approx(r['stall_torque'] * r['free_speed'] / 4, rel=1e-4)
    assert r['max_power'] == pytest.approx(43e-3, rel=1e-2)
    assert r['speed_at_max_power'] == pytest.approx(r['free_speed'] / 2, rel=1e-2)
    assert r['max_efficiency'] == pytest.approx(0.52, abs=0.01)            # Fig. 13
    # first-order response: within 2 % after tau ln 50
    assert r['settling_time_2pct'] == pytest.approx(mo.time_constant() * math.log(50), rel=0.01)


def test_beam_experiment_1_minimum_at_3000_n_per_m():
    r = studies.beam_sweep(1)
    K = r['stiffness']
    i = int(np.argmin(r['speed']))
    # section 3.1.1: the speed drops after 1500 N/m to a lowest speed at 3000 N/m,
    # about 3000 rpm in the simulation, near the beam's natural frequency (Fig. 26)
    assert K[i] == 3000.0
    assert r['speed_rpm'][i] == pytest.approx(3000, rel=0.05)
    assert 0.85 < r['frequency_ratio'][i] < 1.0
    np.testing.assert_allclose(r['natural_frequency'],
                               np.sqrt(K / (r['system_mass'] + r['off_balance_mass'])))
    # "past this point it gently goes up"
    assert np.all(np.diff(r['speed'][i:]) > 0)
    # low stiffness: nearly the free speed of 0.75 V (supercritical, little load)
    assert r['speed'][0] == pytest.approx(MotorParams().free_speed(0.75), rel=0.01)
    assert r['speed_trace'].shape[0] == K.size


def test_sensitivity_trends_of_figures_35_to_37():
    v = studies.sensitivity('voltage', [0.75, 1.0, 1.5, 2.0])
    assert np.all(np.diff(v['stiffness_at_min_speed']) > 0)   # moves right with voltage
    m = studies.sensitivity('off_balance_mass', [0.5e-3, 1.01e-3, 1.5e-3, 2.0e-3])
    assert np.all(np.diff(m['stiffness_at_min_speed']) <= 0)  # moves left with load
    assert m['stiffness_at_min_speed'][-1] < m['stiffness_at_min_speed'][0]
    s = studies.sensitivity('system_mass', [10e-3, 18.49e-3, 26e-3])
    assert np.all(np.diff(s['stiffness_at_min_speed']) > 0)   # moves right with mass


def test_voltage_speed_linear_far_from_resonance():
    r = studies.voltage_speed(voltages=np.linspace(0.25, 2.0, 8), stiffness=(500.0, 10000.0))
    mo = MotorParams()
    # very stiff mount at low voltage and soft mount at high voltage: unloaded line
    assert r['speed'][1, 0] == pytest.approx(mo.free_speed(0.25), rel=0.01)
    assert r['speed'][0, -1] == pytest.approx(mo.free_speed(2.0), rel=0.01)
    # near resonance the speed falls below the line (Fig. 38)
    assert np.min(r['speed'] / (mo.free_speed(1.0) * r['voltages'])) < 0.8


def test_ring_sweep_speed_rises_with_nfl_after_the_minimum():
    for n in (1, 2):
        r = studies.ring_sweep(n)
        i = int(np.argmin(r['speed']))
        assert 0 < i < r['nfl'].size - 1
        assert np.all(np.diff(r['speed'][i:]) > 0)
        np.testing.assert_allclose(r['stiffness'] - r['muscle_stiffness'],
                                   25 + (4200 - 25) * r['nfl'])


def test_linearity_metrics_on_known_curves():
    K = np.linspace(0, 10, 11)
    w = 3.0 * K + 1.0
    m = studies.linearity_metrics(K, w, np.full(11, 9.81))
    assert m['slope'] == pytest.approx(3.0) and m['correlation'] == pytest.approx(1.0)
    assert m['g_force'] == pytest.approx(1.0)
    v = np.abs(K - 4.0) * 2.0                                  # V shape, minimum at K = 4
    m = studies.linearity_metrics(K, v, np.full(11, 9.81))
    assert m['fit_start'] == 4 and m['slope'] == pytest.approx(2.0)
    full = studies.linearity_metrics(K, v, np.full(11, 9.81), fit='full')
    assert full['correlation'] < 0.9


def test_pareto_front_is_the_nondominated_set():
    rng = np.random.default_rng(1)
    s, g = rng.random(200), rng.random(200)
    front = set(studies.pareto_front(s, g).tolist())
    for i in range(200):
        dominated = np.any((s >= s[i]) & (g <= g[i]) & ((s > s[i]) | (g < g[i])))
        assert (i in front) == (not dominated)


def test_optimization_on_table7_grid():
    r = studies.optimize(method='hybrid')
    assert r.n_designs == 240 and r.speed.shape == (240, 40)
    b = r.design(r.best)
    # the optimum is linear and has the best Eq. 21 trade-off among linear designs
    assert r.linear[r.best]
    assert r.tradeoff[r.best] == np.nanmax(np.where(r.linear, r.tradeoff, -np.inf))
    # section 3.2.3 / Table 8: lowest voltage, largest off-balance mass, an increase of
    # about 1005 rpm from the minimum to 100 % NFL, 125.6 rpm/N for 8 N full scale
    assert b['voltage'] == 0.5 and b['off_balance_mass'] == pytest.approx(2e-3)
    assert b['sensitivity_rpm_per_newton'] == pytest.approx(125.6, rel=0.15)
    assert b['sensitivity_rpm_per_newton'] == pytest.approx(b['speed_increase_rpm'] / 8.0)
    # the best design lies on the Pareto front of sensitivity vs g-force
    assert r.best in set(r.pareto.tolist())
    assert np.all(np.diff(r.g_force[r.pareto]) >= 0) and np.all(np.diff(r.slope[r.pareto]) > 0)


def test_optimization_ode_and_hybrid_agree_on_a_small_grid():
    kw = dict(voltages=[0.5, 1.0], off_balance_masses=[1e-3, 2e-3], eccentricities=[2e-3, 3e-3],
              nfl=np.linspace(0, 1, 12))
    a = studies.optimize(method='ode', **kw)
    b = studies.optimize(method='hybrid', **kw)
    np.testing.assert_allclose(a.speed, b.speed, rtol=0.01)
    assert a.best == b.best


def test_time_series_acceleration_is_the_second_derivative_of_displacement():
    c = presets.beam_experiment(1).configuration(1500.0)
    ts = studies.time_series(c, duration=0.5, sample_rate=50_000.0)
    x, a, dt = ts['displacement'], ts['acceleration'], 1 / 50_000.0
    fd = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt ** 2
    np.testing.assert_allclose(fd[-5000:], a[1:-1][-5000:], atol=2e-3 * np.max(np.abs(a)))


def test_grid_sweep_over_motor_constants_follows_the_motor_law():
    # negligible load (m l = 1e-8 kg m): each point runs at its own motor's free speed
    # V Kt/R / (nu + Kb Kt/R), written out here for every (R, Kt) of the grid
    from ring_sensor_sim.model import Configuration
    base = Configuration(voltage=1.0, off_balance_mass=1e-5, eccentricity=1e-3,
                         system_mass=20e-3, stiffness=2000.0, damping=0.3)
    R = [6.0, 12.0, 24.0]
    Kt = [0.001, 0.002]
    mo = base.motor
    r = studies.grid_sweep(base, {'motor.resistance': R, 'stiffness': [1000.0, 3000.0],
                                  'motor.torque_constant': Kt}, duration=1.0)
    assert r['speed'].shape == (3, 2, 2) and r['ode'].all()
    for i, Ri in enumerate(R):
        for k, Kti in enumerate(Kt):
            w_free = base.voltage * Kti / Ri / (mo.viscous_friction + mo.back_emf_constant * Kti / Ri)
            np.testing.assert_allclose(r['speed'][i, :, k], w_free, rtol=1e-3)
    assert list(r['axes']) == ['motor.resistance', 'stiffness', 'motor.torque_constant']
    # a bad motor value names its field
    from ring_sensor_sim.model import ModelParameterError
    with pytest.raises(ModelParameterError) as ei:
        studies.grid_sweep(base, {'motor.resistance': [0.0, 10.0]}, method='energy')
    assert ei.value.field == 'resistance'
    with pytest.raises(ModelParameterError) as ei:
        studies.grid_sweep(base, {'motor.inductance': [1e-3]})
    assert ei.value.field == 'grid'


def test_sensitivity_to_a_motor_constant():
    # higher winding resistance: weaker drive, so every speed falls (energy balance)
    r = studies.sensitivity('motor.resistance', method='energy')
    R0 = MotorParams().resistance
    np.testing.assert_allclose(r['values'], R0 * np.array([0.5, 0.75, 1.0, 1.5, 2.0]))
    assert r['speed'].shape == (5, 40)
    assert np.all(np.diff(r['speed'], axis=0) < 0)
    # the R0 row is the ordinary sensitivity base
    base = studies.sensitivity('voltage', values=[presets.sensitivity_base().voltage],
                               method='energy')
    np.testing.assert_allclose(r['speed'][2], base['speed'][0], rtol=1e-12)


def test_bad_batch_size_correlation_and_nfl_name_their_field():
    from ring_sensor_sim.model import ModelParameterError
    for kw, field in (({'chunk': 0}, 'chunk'), ({'min_correlation': float('nan')}, 'min_correlation'),
                      ({'nfl': []}, 'nfl'), ({'nfl': [0.0, 1.0]}, 'nfl'),
                      ({'voltages': []}, 'voltages')):
        with pytest.raises(ModelParameterError) as ei:
            studies.optimize(method='energy', **kw)
        assert ei.value.field == field


def test_sweeps_report_progress_in_steps():
    calls = []
    r = studies.beam_sweep(1, np.linspace(300.0, 12000.0, 160), duration=0.3,
                           store_trace=False, progress=lambda d, n: calls.append((d, n)))
    done = [d for d, _ in calls]
    assert all(n == 160 for _, n in calls) and done[0] == 0 and done[-1] == 160
    assert np.all(np.diff(done) > 0) and len(calls) >= 10     # the bar moves, ~1/50 steps
    assert np.isfinite(r['speed']).all()
    calls.clear()
    studies.ring_sweep(1, np.linspace(0, 1, 5), method='energy',
                       progress=lambda d, n: calls.append((d, n)))
    assert calls == [(5, 5)]                                   # nothing to integrate
