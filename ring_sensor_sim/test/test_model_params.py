"""Parameters, presets and validation against the thesis's numbers (sections 2.2-2.4)."""
import math

import numpy as np
import pytest

from ring_sensor_sim.model import (OFF_BALANCE_SETTINGS, STIFFNESS_LEVELS, BeamParams,
                                   Configuration, ModelParameterError, MotorParams,
                                   RingParams, presets)

RPM = 60.0 / (2.0 * math.pi)


def test_default_motor_reproduces_table5_and_figures_11_to_13():
    mo = MotorParams()
    # Table 5: 9553 rpm and 127 mA stall at 1.5 V
    assert mo.free_speed(1.5) * RPM == pytest.approx(9553.0, rel=1e-3)
    assert mo.stall_current(1.5) == pytest.approx(0.127, rel=1e-3)
    # Figure 12: maximum torque 0.1716 N mm; power peak (stall torque x free speed / 4) 43 mW
    assert mo.stall_torque(1.5) == pytest.approx(0.1716e-3, rel=2e-3)
    assert mo.stall_torque(1.5) * mo.free_speed(1.5) / 4 == pytest.approx(43e-3, rel=1e-2)


def test_table4_resistance_gives_the_contradicting_numbers():
    mo = MotorParams(resistance=18.0)
    assert mo.free_speed(1.5) * RPM == pytest.approx(9077.0, rel=1e-3)
    assert mo.stall_current(1.5) == pytest.approx(0.0833, rel=1e-2)


def test_motor_torque_line_and_current():
    mo = MotorParams()
    w = 400.0
    assert mo.torque(1.0, w) == pytest.approx(1.0 * 0.00135 / mo.resistance
                                              - (1.71e-8 + 0.00135 ** 2 / mo.resistance) * w)
    assert mo.current(1.0, w) == pytest.approx((1.0 - 0.00135 * w) / mo.resistance)
    assert mo.time_constant() == pytest.approx(5e-9 / (1.71e-8 + 0.00135 ** 2 / mo.resistance))


@pytest.mark.parametrize('field,value,word', [
    ('off_balance_mass', -1e-3, 'off_balance_mass'),
    ('system_mass', 0.0, 'system_mass'),
    ('stiffness', float('nan'), 'stiffness'),
    ('damping', -0.1, 'damping'),
    ('voltage', float('inf'), 'voltage'),
    ('eccentricity', -1e-3, 'eccentricity'),
])
def test_invalid_configuration_names_field_and_range(field, value, word):
    with pytest.raises(ModelParameterError) as ei:
        Configuration(**{field: value})
    err = ei.value
    assert isinstance(err, ValueError)
    assert err.field == field
    assert word in str(err) and 'allowed' in str(err) and str(err.allowed) in str(err)


def test_zero_eccentricity_with_load_rejected_but_unloaded_ok():
    with pytest.raises(ModelParameterError) as ei:
        Configuration(off_balance_mass=1e-3, eccentricity=0.0)
    assert ei.value.field == 'eccentricity'
    Configuration(off_balance_mass=0.0, eccentricity=0.0)


def test_invalid_motor_and_replace_validates():
    with pytest.raises(ModelParameterError) as ei:
        MotorParams(resistance=0.0)
    assert ei.value.field == 'resistance'
    with pytest.raises(ModelParameterError):
        Configuration().replace(stiffness=-5.0)
    with pytest.raises(ModelParameterError):
        Configuration(voltage='abc')


def test_motor_without_speed_damping_is_rejected():
    # nu = 0 and Kb = 0 with Kt > 0: the torque line never falls, the free speed
    # V Kt/R / (nu + Kb Kt/R) is infinite, there is no stationary speed
    with pytest.raises(ModelParameterError) as ei:
        MotorParams(viscous_friction=0.0, back_emf_constant=0.0)
    assert ei.value.field == 'viscous_friction' and '> 0' in ei.value.allowed
    with pytest.raises(ModelParameterError):
        Configuration(motor=MotorParams().replace(viscous_friction=0.0, back_emf_constant=0.0))
    # either term alone gives a finite free speed; Kt = 0 (no torque at all) stays allowed
    assert math.isfinite(MotorParams(viscous_friction=0.0).free_speed(1.0))
    assert math.isfinite(MotorParams(back_emf_constant=0.0).free_speed(1.0))
    MotorParams(back_emf_constant=0.0, torque_constant=0.0, viscous_friction=0.0)


def test_configuration_derived_quantities():
    c = Configuration(off_balance_mass=1e-3, eccentricity=2e-3, system_mass=19e-3,
                      stiffness=2000.0, damping=0.5)
    assert c.natural_frequency() == pytest.approx(math.sqrt(2000.0 / 20e-3))
    assert c.damping_ratio() == pytest.approx(0.5 / (2 * math.sqrt(2000.0 * 20e-3)))
    z = Configuration.with_damping_ratio(0.02, off_balance_mass=1e-3, eccentricity=2e-3,
                                         system_mass=19e-3, stiffness=2000.0)
    assert z.damping_ratio() == pytest.approx(0.02)
    # rotating inertia m l^2 + J, and the vectorized forms other packages import
    assert c.rotating_inertia() == pytest.approx(1e-3 * 2e-3 ** 2 + 5e-9, rel=1e-12)
    from ring_sensor_sim.model import natural_frequency, rotating_inertia
    K = np.array([100.0, 2000.0, 5000.0])
    np.testing.assert_allclose(natural_frequency(K, 19e-3, 1e-3), np.sqrt(K / 20e-3), rtol=1e-15)
    assert natural_frequency(2000.0, 19e-3, 1e-3) == c.natural_frequency()
    np.testing.assert_allclose(rotating_inertia([1e-3, 2e-3], 2e-3, MotorParams(rotor_inertia=1e-8)),
                               [1e-3 * 4e-6 + 1e-8, 2e-3 * 4e-6 + 1e-8], rtol=1e-15)
    assert rotating_inertia(1e-3, 2e-3) == c.rotating_inertia()


def test_beam_eq16_matches_the_thesis_span_list():
    beam = BeamParams()
    ks = [1500, 3000, 4500, 6000, 7500, 9000, 10500, 12000]
    spans_mm = [119.4, 94.77, 82.79, 75.22, 69.828, 65.71, 62.419, 59.70]
    got = beam.span_from_stiffness(np.array(ks, float)) * 1e3
    np.testing.assert_allclose(got, spans_mm, rtol=2e-3)
    np.testing.assert_allclose(beam.stiffness_from_span(got / 1e3), ks, rtol=1e-12)


def test_beam_table6_and_figure19():
    beam = BeamParams()
    table6 = [34.7, 31.5, 30.7, 30, 29, 27.8, 26.1, 25.2, 24.7, 24.4, 24.1, 23.8, 23.6]
    np.testing.assert_allclose(beam.total_mass(np.array(STIFFNESS_LEVELS)) * 1e3, table6, rtol=1e-12)
    k = np.geomspace(250, 12000, 200)
    assert np.all(np.diff(beam.total_mass(k)) <= 0)          # shorter beam, lighter
    assert beam.system_mass(1500.0, 1.01e-3) == pytest.approx(27.8e-3 - 1.01e-3)
    # Figure 19: 0.039 at the low end, 0.019 flat after 6000 N/m, dip near 1500 N/m
    assert beam.damping_ratio(250.0) == pytest.approx(0.039)
    for kk in (6000.0, 9000.0, 12000.0):
        assert beam.damping_ratio(kk) == pytest.approx(0.019)
    assert beam.damping_ratio(1500.0) < beam.damping_ratio(1000.0)
    assert beam.damping_ratio(1500.0) < beam.damping_ratio(3000.0)
    assert beam.damping(1500.0, 0.0278) == pytest.approx(
        2 * beam.damping_ratio(1500.0) * math.sqrt(1500 * 0.0278))


def test_ring_masses_and_nfl_maps():
    ring = RingParams()
    # Table 1 + Eq. 11-12: 2.4 + 12 + 0.23 * 6.9 = 16.0 g; + skin 2.4 g (M excludes m)
    assert ring.system_mass == pytest.approx((2.4 + 12 + 0.23 * 6.9 + 2.4) * 1e-3)
    # with the setting #2 off-balance mass this is the 19.5 g of section 2.4.1.2 (+-0.2 g)
    assert ring.system_mass + OFF_BALANCE_SETTINGS[2][0] == pytest.approx(19.5e-3, abs=0.2e-3)
    assert ring.stiffness(0.0) == pytest.approx(26.0)
    assert ring.stiffness(1.0) == pytest.approx(5016.1)
    assert ring.muscle_stiffness(1.0) == pytest.approx(816.1)
    assert ring.skin_damping(0.0) == pytest.approx(1.0)
    assert ring.skin_damping(1.0) == pytest.approx(17.0)
    assert ring.grip_force(1.0) == pytest.approx(8.0)
    nfl = np.linspace(0, 1, 11)
    np.testing.assert_allclose(ring.nfl_from_stiffness(ring.stiffness(nfl)), nfl, atol=1e-12)
    np.testing.assert_allclose(ring.nfl_from_grip_force(ring.grip_force(nfl)), nfl, atol=1e-12)
    with pytest.raises(ModelParameterError) as ei:
        ring.stiffness(1.5)
    assert ei.value.field == 'nfl'


def test_presets_follow_the_thesis():
    e1, e2, e3 = (presets.beam_experiment(n) for n in (1, 2, 3))
    assert (e1.voltage, e1.off_balance_mass, e1.eccentricity) == (0.75, 1.01e-3, 2.11e-3)
    assert (e2.voltage, e2.off_balance_mass, e2.eccentricity) == (1.5, 1.89e-3, 4.25e-3)
    assert (e3.voltage, e3.off_balance_mass, e3.eccentricity) == (2.0, 1.01e-3, 2.11e-3)
    assert len(e1.stiffness_levels) == 13
    c = e2.configuration(3000.0)
    assert c.system_mass + c.off_balance_mass == pytest.approx(26.1e-3)
    assert c.damping_ratio() == pytest.approx(BeamParams().damping_ratio(3000.0))
    r1, r2 = presets.ring_experiment(1), presets.ring_experiment(2)
    assert r1.voltage == r2.voltage == 0.75
    assert r1.off_balance_mass == 1.01e-3 and r2.off_balance_mass == 1.89e-3
    opt = presets.optimum()
    assert (opt.voltage, opt.off_balance_mass, opt.eccentricity) == (0.5, 2e-3, 2.5e-3)
    assert opt.configuration(1.0).stiffness == pytest.approx(5016.1)
    assert set(presets.names()) >= {'beam1', 'beam2', 'beam3', 'ring1', 'ring2', 'optimum'}
    with pytest.raises(ModelParameterError):
        presets.beam_experiment(4)
