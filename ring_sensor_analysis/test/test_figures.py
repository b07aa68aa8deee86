"""figures command on small bags recorded in the test: files, and numbers vs the model.

Tolerances come from the physics, not from this code's output:
* speed: the energy-balance stationary speed agrees with the ODE's settled speed to ~1 %
  (model-notes section 7) and the spectral fit over >= 1 s is far more precise than that,
  so the bag speed must be within 1.5 % of a stable stationary speed;
* amplitude: the MMA7361L's single-pole low-pass at fc (300 Hz on z, 400 Hz on x) passes
  1/sqrt(1 + (f/fc)^2) of the amplitude; noise and 13-bit quantization add < 1 %, so
  3 % around model amplitude x filter gain;
* unloaded motor: free speed V Kt / R / (nu + Kb Kt / R), stall current V / R.
"""
import json
import math

import numpy as np
import pytest

from ring_sensor_analysis import bagio, experiments, figures

pytest.importorskip('matplotlib')
model = pytest.importorskip('ring_sensor_sim.model')
from ring_sensor_sim.model import MotorParams, RingParams, presets, stationary_speeds  # noqa

LEVELS = [250.0, 3000.0, 12000.0]


def lowpass_gain(w, fc):
    return 1.0 / math.sqrt(1.0 + (w / (2 * math.pi * fc)) ** 2)


@pytest.fixture(scope='module')
def beam_run(tmp_path_factory):
    d = tmp_path_factory.mktemp('beam')
    bags = d / 'bags'
    experiments.run_beam(1, bags, levels=LEVELS, level_duration=3.0, quiet=True)
    out = d / 'fig'
    rc = figures.main(['--bags', str(bags), '--out', str(out), '--quiet',
                       '--only', 'fig19,fig22,fig23,fig24,fig25,fig26,fig27,fig28'])
    return rc, out, json.loads((out / 'results.json').read_text())


def test_beam_figures_written_as_png_and_svg_with_labels(beam_run):
    rc, out, res = beam_run
    assert rc == 0
    ids = ['fig19_beam_damping_ratio', 'fig22_exp1_speed_vs_stiffness', 'fig23_exp1_speed_vs_time',
           'fig24_exp1_resonance', 'fig25_exp1_displacement', 'fig26_exp1_natural_frequency',
           'fig27_exp1_accel_vs_stiffness', 'fig28_exp1_accel_traces']
    for fid in ids:
        png = (out / f'{fid}.png').read_bytes()
        assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 10_000, fid
        svg = (out / f'{fid}.svg').read_text()
        assert '<svg' in svg
    svg = (out / 'fig22_exp1_speed_vs_stiffness.svg').read_text()
    assert 'beam stiffness K [N/m]' in svg and 'motor speed [rad/s]' in svg
    assert 'simulated rig' in svg          # the experiment side says it is simulated
    assert res['skipped'] == []
    report = (out / 'report.md').read_text()
    assert 'exp. #1 minimum motor speed' in report and 'simulated' in report


def test_beam_speeds_and_amplitudes_match_the_model(beam_run):
    _, _, res = beam_run
    b = res['beam']['beam1']
    assert b['stiffness'] == LEVELS
    exp = presets.beam_experiment(1)
    for K, w, amp, peak in zip(b['stiffness'], b['speed'], b['amplitude'], b['peak_accel']):
        ss = stationary_speeds(exp.configuration(K))
        stable = ss.speeds[ss.stable]
        j = int(np.argmin(abs(stable - w)))
        assert abs(w - stable[j]) <= 0.015 * stable[j], (K, w, stable)
        expected = ss.acceleration_amplitude[ss.stable][j] * lowpass_gain(w, 300.0)
        assert amp == pytest.approx(expected, rel=0.03), K
        # the 6 g range clips the reading exactly when the filtered amplitude exceeds it
        rng = b['accel_range']
        if expected > 1.02 * rng:
            assert peak >= 0.99 * rng and K in b['saturated_levels']
        elif expected < 0.95 * rng:
            assert peak < rng and K not in b['saturated_levels']
    # the Sommerfeld dip: the slowest of the three levels is the one near resonance
    assert b['min_speed_stiffness'] == 3000.0
    wn = math.sqrt(3000.0 / (exp.configuration(3000.0).system_mass + exp.off_balance_mass))
    assert b['natural_frequency'][1] == pytest.approx(wn, rel=1e-6)


def test_motor_bag_gives_the_motor_law(tmp_path):
    bags = tmp_path / 'bags'
    experiments.run_motor(bags, voltages=(1.5, 3.0), duration=0.5, quiet=True)
    out = tmp_path / 'fig'
    assert figures.main(['--bags', str(bags), '--out', str(out), '--quiet', '--only', 'fig11']) == 0
    res = json.loads((out / 'results.json').read_text())
    mp = MotorParams()
    for r in res['motor']:
        V = r['voltage']
        w_free = V * mp.torque_constant / mp.resistance / (
            mp.viscous_friction + mp.back_emf_constant * mp.torque_constant / mp.resistance)
        assert r['free_speed'] == pytest.approx(w_free, rel=5e-3)
        assert r['stall_current'] == pytest.approx(V / mp.resistance, rel=1e-2)
        tau = mp.rotor_inertia / (mp.viscous_friction
                                  + mp.back_emf_constant * mp.torque_constant / mp.resistance)
        assert r['time_constant'] == pytest.approx(tau, rel=0.1)      # 1 kHz state samples
    for fid in ('fig11_motor_speed_vs_time', 'fig12_motor_torque_power',
                'fig13_motor_efficiency_current'):
        assert (out / f'{fid}.png').is_file() and (out / f'{fid}.svg').is_file()


def test_ring_bag_speeds_follow_the_grip(tmp_path):
    bags = tmp_path / 'bags'
    experiments.run_ring(1, bags, quiet=True)
    out = tmp_path / 'fig'
    assert figures.main(['--bags', str(bags), '--out', str(out), '--quiet',
                         '--only', 'fig39,fig40,fig41']) == 0
    res = json.loads((out / 'results.json').read_text())
    r = res['ring']['ring1']
    exp = presets.ring_experiment(1)
    for nfl, w in ((0.0, r['speed_relaxed']), (1.0, r['speed_at_full_grip'])):
        ss = stationary_speeds(exp.configuration(nfl))
        stable = ss.speeds[ss.stable]
        assert np.min(abs(stable - w) / stable) <= 0.015, (nfl, w, stable)
    assert r['max_force'] == pytest.approx(RingParams().full_scale_force, rel=1e-6)
    for fid in ('fig39_ring1_force_accel', 'fig40_ring1_nfl_vs_frequency', 'fig41_ring1_sim_vs_exp'):
        assert (out / f'{fid}.svg').is_file()


def test_missing_topics_are_reported_and_skipped(tmp_path, capsys):
    """A DAQ-like bag (accelerometer only) named beam1: beam figures need ground truth."""
    store = bagio.make_typestore()
    bags = tmp_path / 'bags'
    fs, n = 10_000.0, 500
    with bagio.BagWriter(bags / 'beam1_daq', typestore=store) as w:
        w.add_topic('/ring_a/accel', 'ring_sensor_msgs/msg/AccelChunk')
        for k in range(40):
            t = (k * n + np.arange(n)) / fs
            hdr = bagio.new_message(store, 'std_msgs/msg/Header',
                                    stamp=bagio.stamp_from_ns(store, int(k * n / fs * 1e9)))
            w.write('/ring_a/accel', int(k * n / fs * 1e9), bagio.new_message(
                store, 'ring_sensor_msgs/msg/AccelChunk', header=hdr, sequence=k,
                first_sample_index=k * n, sample_rate=fs, vibration_axis=2,
                z=(20.0 * np.sin(400.0 * t)).astype(np.float32)))
    out = tmp_path / 'fig'
    assert figures.main(['--bags', str(bags), '--out', str(out), '--quiet',
                         '--only', 'fig22,fig27,fig39']) == 0
    err = capsys.readouterr().err
    assert 'skipped fig22_exp1_speed_vs_stiffness' in err and 'ground_truth' in err
    assert 'no ring1 bag' in err
    res = json.loads((out / 'results.json').read_text())
    reasons = {s['id']: s['reason'] for s in res['skipped']}
    assert 'ground_truth' in reasons['fig22_exp1_speed_vs_stiffness']
    assert 'fig22_exp1_speed_vs_stiffness' in (out / 'report.md').read_text()
    # renamed: no known experiment -> the generic accelerometer figure, speed from the fit
    (bags / 'beam1_daq').rename(bags / 'daq_run')
    out2 = tmp_path / 'fig2'
    assert figures.main(['--bags', str(bags), '--out', str(out2), '--quiet',
                         '--only', 'bag_']) == 0
    assert (out2 / 'bag_daq_run.png').is_file()


def test_bad_input_paths(tmp_path, capsys):
    assert figures.main(['--bags', str(tmp_path / 'nope'), '--out', str(tmp_path / 'o')]) == 2
    assert 'not a bag' in capsys.readouterr().err
