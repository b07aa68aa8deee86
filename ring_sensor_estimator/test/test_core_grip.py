"""Grip mapping via RingParams, calibration fit and YAML round trip, bad files."""

import numpy as np
import pytest
import yaml

from ring_sensor_sim.model import RingParams
from ring_sensor_estimator.core.flags import FLAG_OUT_OF_RANGE
from ring_sensor_estimator.core.grip import (Calibration, CalibrationError, GripMapping,
                                             align_to_estimates, fit_calibration)


def test_mapping_follows_ring_params_and_full_scale_force():
    ring = RingParams()
    gm = GripMapping(full_scale_force=8.0)
    for nfl in (0.0, 0.25, 0.5, 1.0):
        K = ring.stiffness(nfl)
        g = gm.from_stiffness(K, 100.0)
        assert g.nfl == pytest.approx(nfl, abs=1e-12)
        assert g.skin_stiffness == pytest.approx(ring.skin_stiffness(nfl))
        assert g.muscle_stiffness == pytest.approx(ring.muscle_stiffness(nfl))
        assert g.skin_stiffness + g.muscle_stiffness == pytest.approx(K)
        assert g.grip_force == pytest.approx(8.0 * nfl)
        assert g.flags == 0
    # variances: linear maps, var scales with the squared slope
    span = ring.stiffness(1.0) - ring.stiffness(0.0)
    g = gm.from_stiffness(ring.stiffness(0.5), 100.0)
    assert g.nfl_variance == pytest.approx(100.0 / span ** 2, rel=1e-6)
    assert g.grip_force_variance == pytest.approx(64.0 * 100.0 / span ** 2, rel=1e-6)
    musc = ring.muscle_stiffness_range[1] - ring.muscle_stiffness_range[0]
    assert g.muscle_stiffness_variance == pytest.approx(100.0 * (musc / span) ** 2, rel=1e-6)
    # full scale is configurable
    assert GripMapping(full_scale_force=20.0).from_stiffness(ring.stiffness(0.5)).grip_force == pytest.approx(10.0)
    with pytest.raises(ValueError, match='full_scale_force'):
        GripMapping(full_scale_force=-1.0)


def test_mapping_outside_the_ring_range_is_flagged():
    gm = GripMapping()
    g = gm.from_stiffness(2 * RingParams().stiffness(1.0))
    assert g.flags & FLAG_OUT_OF_RANGE and g.grip_force == pytest.approx(8.0)
    # K = 0 is 26 N/m below the NFL-0 stiffness: NFL -0.5 %, inside the default noise
    # tolerance of 2 %, outside a tolerance of 0.1 %
    assert gm.from_stiffness(0.0).flags == 0
    g = GripMapping(nfl_tolerance=0.001).from_stiffness(0.0)
    assert g.flags & FLAG_OUT_OF_RANGE and g.grip_force == 0.0 and g.nfl < 0


def synthetic(n=300, seed=0, noise=0.05):
    rng = np.random.default_rng(seed)
    w = rng.uniform(200.0, 300.0, n)
    a = 14.0 - 0.03 * (w - 200.0) + rng.normal(0, 0.3, n)
    f = 0.0005 * (w - 200.0) ** 2 + 0.02 * (w - 200.0) + 0.4 * (a - 12.0) + rng.normal(0, noise, n)
    return w, a, f


def test_calibration_fit_recovers_the_map_and_yaml_round_trip(tmp_path):
    w, a, f = synthetic()
    cal = fit_calibration(w, f, amplitude=a, degree=2, amplitude_degree=1, subject='S1',
                          setting={'model': 'ring', 'voltage': 0.75})
    assert np.sqrt(cal.residual_variance) == pytest.approx(0.05, rel=0.2)
    wt, at, ft = synthetic(n=200, seed=1, noise=0.0)
    pred, var = cal.force(wt, at)
    assert np.sqrt(np.mean((pred - ft) ** 2)) < 3 * 0.05 / np.sqrt(300) * 5 + 0.01
    assert np.all(var >= cal.residual_variance)
    p = tmp_path / 'cal.yaml'
    cal.save(str(p))
    back = Calibration.load(str(p))
    pb, vb = back.force(wt, at)
    np.testing.assert_allclose(pb, pred, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(vb, var, rtol=1e-9)
    assert back.subject == 'S1' and back.setting['voltage'] == 0.75
    assert back.in_range(250.0, 12.5) and not back.in_range(400.0, 12.5)
    # input variance is propagated: more frequency uncertainty, more force variance
    _, v0 = back.force(250.0, 12.5)
    _, v1 = back.force(250.0, 12.5, frequency_variance=4.0)
    assert v1 > v0


def test_frequency_only_calibration(tmp_path):
    w, a, f = synthetic()
    cal = fit_calibration(w, f, degree=3, amplitude_degree=0)
    assert cal.amplitude is None and all(j == 0 for _, j in cal.terms)
    cal.save(str(tmp_path / 'c.yaml'))
    d = yaml.safe_load((tmp_path / 'c.yaml').read_text())
    assert d['inputs']['vibration_amplitude'] is None
    back = Calibration.load(str(tmp_path / 'c.yaml'))
    assert back.force(250.0)[0] == pytest.approx(cal.force(250.0)[0])


def test_fit_rejects_bad_arrays():
    with pytest.raises(CalibrationError, match='force'):
        fit_calibration(np.arange(10.0), np.arange(9.0))
    with pytest.raises(CalibrationError, match='usable samples'):
        fit_calibration(np.arange(3.0), np.arange(3.0))
    with pytest.raises(CalibrationError, match='same frequency'):
        fit_calibration(np.ones(50), np.arange(50.0), degree=1)
    with pytest.raises(CalibrationError, match='degree'):
        fit_calibration(np.arange(50.0), np.arange(50.0), degree=9)


def _good(tmp_path):
    w, a, f = synthetic()
    cal = fit_calibration(w, f, amplitude=a, degree=2, amplitude_degree=1)
    return cal.to_dict()


@pytest.mark.parametrize('mutate,field', [
    (lambda d: d.pop('coefficients'), 'coefficients'),
    (lambda d: d.update(format='something'), 'format'),
    (lambda d: d.update(version=7), 'version'),
    (lambda d: d['coefficients'].pop(), 'coefficients'),
    (lambda d: d['coefficients'].__setitem__(0, 'abc'), 'coefficients[0]'),
    (lambda d: d['inputs']['motor_frequency'].update(scale=0.0), 'inputs.motor_frequency.scale'),
    (lambda d: d['inputs'].pop('vibration_amplitude'), 'inputs.vibration_amplitude'),
    (lambda d: d['terms'].__setitem__(0, [1, 'x']), 'terms[0]'),
    (lambda d: d.update(coefficient_covariance=[[1.0]]), 'coefficient_covariance'),
    (lambda d: d.update(residual_variance=-1.0), 'residual_variance'),
])
def test_bad_calibration_files_name_the_field(tmp_path, mutate, field):
    d = _good(tmp_path)
    mutate(d)
    p = tmp_path / 'bad.yaml'
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(CalibrationError) as ei:
        Calibration.load(str(p))
    assert ei.value.field == field
    assert str(p) in str(ei.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(CalibrationError, match='no such file'):
        Calibration.load(str(tmp_path / 'missing.yaml'))
    p = tmp_path / 'syntax.yaml'
    p.write_text('a: [1, 2\n')
    with pytest.raises(CalibrationError, match='not valid YAML'):
        Calibration.load(str(p))
    p.write_text('- just\n- a list\n')
    with pytest.raises(CalibrationError, match='mapping'):
        Calibration.load(str(p))


def test_align_does_not_interpolate_across_truth_holes():
    tt = np.concatenate([np.arange(0, 1, 0.01), np.arange(2, 3, 0.01)])
    tv = tt * 2.0
    te = np.array([-0.5, 0.505, 1.5, 2.5, 3.5])
    v, m = align_to_estimates(te, tt, tv, max_gap=0.05)
    np.testing.assert_array_equal(m, [False, True, False, True, False])
    assert v[1] == pytest.approx(1.01) and v[3] == pytest.approx(5.0)
