"""Time-domain Eq. 9: physics checks with tolerances from the physics, not the code."""
import math

import numpy as np
import pytest
from scipy.integrate import ode

from ring_sensor_sim.model import (Configuration, ModelParameterError, MotorParams,
                                   Schedule, Simulator, mechanical_energy, presets,
                                   spin_up_batch)


def eq9(t, y, p):
    """Independent transcription of thesis Eq. 9 (erratum of Eq. 7 fixed)."""
    V, m, l, M, K, C, Kb, Kt, nu, R, J = p
    x, v, th, om = y
    tau = V * Kt / R - (nu + Kb * Kt / R) * om
    inertia = m * l ** 2 + J
    ax = ((m * l * math.sin(th) / inertia) * tau + m * l * om ** 2 * math.cos(th) - K * x - C * v) \
        / (m + M - (m * l * math.sin(th)) ** 2 / inertia)
    al = (tau + m * l * math.sin(th) * ax) / inertia
    return [v, ax, om, al]


def dop853_settled_speed(c, duration=2.0, window=0.2):
    mo = c.motor
    p = (c.voltage, c.off_balance_mass, c.eccentricity, c.system_mass, c.stiffness, c.damping,
         mo.back_emf_constant, mo.torque_constant, mo.viscous_friction, mo.resistance,
         mo.rotor_inertia)
    r = ode(eq9).set_integrator('dop853', rtol=1e-10, atol=1e-12, nsteps=10 ** 7)
    r.set_initial_value([0.0, 0.0, 0.0, 0.0], 0.0).set_f_params(p)
    th1 = r.integrate(duration - window)[2]
    assert r.successful()
    th2 = r.integrate(duration)[2]
    return (th2 - th1) / window


def test_unloaded_motor_speed_and_time_constant():
    mo = MotorParams()
    V = 1.5
    c = Configuration(voltage=V, off_balance_mass=0.0, eccentricity=0.0, system_mass=20e-3,
                      stiffness=1000.0, damping=0.1, motor=mo)
    b = mo.viscous_friction + mo.back_emf_constant * mo.torque_constant / mo.resistance
    w_free = V * mo.torque_constant / mo.resistance / b
    tau = mo.rotor_inertia / b
    sim = Simulator(c, sample_rate=100_000.0)
    ch = sim.run(0.5)
    w, t = ch.angular_velocity, ch.t
    assert w[-1] == pytest.approx(w_free, rel=1e-3)
    target = w_free * (1 - math.exp(-1))
    i = int(np.argmax(w >= target))
    t63 = t[i - 1] + (target - w[i - 1]) / (w[i] - w[i - 1]) * (t[i] - t[i - 1])
    assert t63 == pytest.approx(tau, rel=1e-3)
    # current and torque outputs follow the motor equations
    np.testing.assert_allclose(ch.current, (V - mo.back_emf_constant * w) / mo.resistance, rtol=1e-12)
    np.testing.assert_allclose(ch.torque, V * mo.torque_constant / mo.resistance - b * w,
                               rtol=1e-9, atol=1e-15)
    assert np.all(ch.displacement == 0.0)


def _energy_drift(sample_rate, duration=20.0):
    mo = MotorParams(back_emf_constant=0.0, torque_constant=0.0, viscous_friction=0.0)
    c = Configuration(voltage=1.0, off_balance_mass=1.89e-3, eccentricity=4.25e-3,
                      system_mass=25e-3, stiffness=1500.0, damping=0.0, motor=mo)
    sim = Simulator(c, sample_rate=sample_rate, state=(0.0, 0.0, 0.0, 400.0))
    ch = sim.run(duration)
    E = mechanical_energy(c, ch.displacement, ch.velocity, ch.angle, ch.angular_velocity)
    return np.max(np.abs(E / E[0] - 1.0)), ch


def test_energy_conserved_without_torque_and_damping():
    # 20 s, ~1200 revolutions, strongly coupled (m = 1.89 g, l = 4.25 mm): the exact
    # solution conserves T + V; RK4 at the 10 kHz sample step (>150 steps/revolution)
    # must keep the relative drift below 1e-5.
    drift, ch = _energy_drift(10_000.0)
    assert drift < 1e-5
    assert np.ptp(ch.angular_velocity) > 10.0      # energy really sloshes between x and theta
    # and the error is that of a 4th-order method: halving the step cuts it >= 8x
    d1, _ = _energy_drift(2_000.0, 5.0)
    d2, _ = _energy_drift(4_000.0, 5.0)
    assert d1 / d2 > 8.0


@pytest.mark.parametrize('n', [1, 2, 3])
def test_settled_speed_matches_dop853_reference_at_all_13_levels(n):
    exp = presets.beam_experiment(n)
    configs = exp.configurations()
    res = spin_up_batch(configs=configs, duration=2.0, window=0.2)
    ref = np.array([dop853_settled_speed(c) for c in configs])
    np.testing.assert_allclose(res.settled_speed, ref, rtol=1e-3)


def test_small_mass_matches_linear_forced_response():
    # m l tiny: the motor runs at its free speed and x is the linear forced response
    m, l, M, K, C = 1e-5, 1e-3, 20e-3, 3000.0, 0.3
    c = Configuration(voltage=0.75, off_balance_mass=m, eccentricity=l, system_mass=M,
                      stiffness=K, damping=C)
    sim = Simulator(c, sample_rate=50_000.0)
    sim.run(1.5)                                    # spin-up and decay of the transient
    ch = sim.run(0.5)
    w = ch.angular_velocity.mean()
    # the unloaded motor law, written out (not the library's free_speed)
    mo = c.motor
    w_free = c.voltage * mo.torque_constant / mo.resistance / (
        mo.viscous_friction + mo.back_emf_constant * mo.torque_constant / mo.resistance)
    assert w == pytest.approx(w_free, rel=1e-3)
    A_lin = m * l * w ** 2 / math.sqrt((K - (M + m) * w ** 2) ** 2 + (C * w) ** 2)
    assert np.max(np.abs(ch.displacement)) == pytest.approx(A_lin, rel=1e-2)
    assert np.max(np.abs(ch.acceleration)) == pytest.approx(A_lin * w ** 2, rel=1e-2)


def test_streaming_chunks_equal_one_run_and_state_continues():
    c = presets.beam_experiment(1).configuration(1500.0)
    a = Simulator(c, sample_rate=10_000.0)
    one = a.advance(3000)
    b = Simulator(c, sample_rate=10_000.0)
    parts = [b.advance(n) for n in (1, 999, 1000, 1000)]
    for name in ('t', 'displacement', 'angular_velocity', 'acceleration', 'angle'):
        np.testing.assert_allclose(np.concatenate([getattr(p, name) for p in parts]),
                                   getattr(one, name), rtol=1e-13, atol=1e-15)
    assert b.time == pytest.approx(0.3)
    assert b.state == a.state


def test_schedules_and_live_changes():
    c = presets.beam_experiment(1).configuration(1500.0)
    sim = Simulator(c, sample_rate=1000.0)
    sim.stiffness = Schedule([0.0, 0.5], [1500.0, 3000.0])
    ch = sim.run(1.0)
    assert ch.stiffness[0] == 1500.0 and ch.stiffness[-1] == 3000.0
    assert sim.stiffness == 3000.0
    sim.voltage = Schedule.ramp(0.75, 0.0, 0.5)
    ch = sim.run(0.5)
    assert ch.voltage[0] == pytest.approx(0.75) and ch.voltage[-1] < 0.01
    w_before = sim.state[3]
    sim.set_configuration(c.replace(voltage=1.5))
    assert sim.state[3] == w_before and sim.voltage == 1.5
    ch = sim.run(1.0)
    assert ch.angular_velocity[-1] > w_before
    sim.reset()
    assert sim.state == (0.0, 0.0, 0.0, 0.0) and sim.time == pytest.approx(2.5)
    sim.reset(time=0.0)
    assert sim.time == 0.0
    with pytest.raises(ModelParameterError) as ei:
        sim.stiffness = -1.0
    assert ei.value.field == 'stiffness'
    with pytest.raises(ModelParameterError):
        sim.advance(-1)
    with pytest.raises(ModelParameterError):
        Simulator(c, sample_rate=0.0)


def test_spin_up_batch_broadcasts_and_validates():
    K = np.array([500.0, 3000.0])
    r = spin_up_batch(voltage=0.75, off_balance_mass=1.01e-3, eccentricity=2.11e-3,
                      system_mass=25e-3, stiffness=K, damping=0.3, duration=1.0)
    assert r.settled_speed.shape == (2,)
    assert np.all(r.settled_speed > 0)
    with pytest.raises(ModelParameterError) as ei:
        spin_up_batch(voltage=0.75, off_balance_mass=-1.0, eccentricity=2e-3,
                      system_mass=25e-3, stiffness=K, damping=0.3)
    assert ei.value.field == 'off_balance_mass'


@pytest.mark.parametrize('kw, field', [
    ({'steps_per_revolution': 100_000_000}, 'steps_per_revolution'),
    ({'steps_per_revolution': 7}, 'steps_per_revolution'),
    ({'steps_per_revolution': 24.5}, 'steps_per_revolution'),
    ({'max_step': float('inf')}, 'max_step'),
    ({'max_step': float('nan')}, 'max_step'),
    ({'max_step': 0.0}, 'max_step'),
])
def test_integrator_knobs_are_bounded(kw, field):
    c = presets.beam_experiment(1).configuration(1500.0)
    with pytest.raises(ModelParameterError) as ei:
        Simulator(c, **kw)
    assert ei.value.field == field
    with pytest.raises(ModelParameterError) as ei:
        spin_up_batch(configs=[c], duration=0.1, **kw)
    assert ei.value.field == field
