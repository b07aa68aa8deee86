"""The `model` command: JSON keys, errors naming the field, module execution."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ring_sensor_sim import cli

PKG = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(capsys, *argv):
    rc = cli.main(list(argv))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_steady_reports_all_roots_and_spin_up(capsys):
    rc, out, _ = run(capsys, 'steady', '--voltage', '0.75', '--off-balance-mass', '0.00101',
                     '--eccentricity', '0.00211', '--system-mass', '0.02509', '--stiffness',
                     '3000', '--damping-ratio', '0.024')
    assert rc == 0
    d = json.loads(out)
    assert d['n_roots'] == 3 and d['n_stable'] == 2
    speeds = [r['speed'] for r in d['roots']]
    assert speeds == sorted(speeds)
    assert [r['stable'] for r in d['roots']] == [True, False, True]
    for r in d['roots']:
        assert set(r) >= {'speed', 'speed_rpm', 'stable', 'displacement_amplitude',
                          'acceleration_amplitude', 'acceleration_amplitude_g', 'load_torque'}
    su = d['spin_up']
    assert su['method'] == 'ode' and su['speed'] in [r['speed'] for r in d['roots'] if r['stable']]
    assert d['configuration']['damping_ratio'] == pytest.approx(0.024)


def test_simulate_writes_time_series(capsys, tmp_path):
    f = tmp_path / 'ts.csv'
    rc, out, _ = run(capsys, 'simulate', '--preset', 'ring1', '--level', '0.5', '--duration',
                     '1.0', '--sample-rate', '5000', '--output', str(f))
    assert rc == 0
    d = json.loads(out)
    data = np.genfromtxt(f, delimiter=',', names=True)
    assert data.size == 5000 and 'acceleration' in data.dtype.names
    assert d['settled_speed'] == pytest.approx(d['nearest_stable_speed'], rel=0.01)
    assert 0 < d['settling_time'] < 1.0


def test_errors_are_json_and_name_the_field(capsys):
    rc, out, err = run(capsys, 'steady', '--voltage', '0.75', '--off-balance-mass', '-1',
                       '--eccentricity', '0.002', '--system-mass', '0.02', '--stiffness', '100',
                       '--damping', '0.1')
    assert rc == 2 and out == ''
    e = json.loads(err)
    assert e['field'] == 'off_balance_mass' and '0 <=' in e['allowed']
    rc, _, err = run(capsys, 'steady', '--voltage', '0.75')
    assert rc == 2 and '--system-mass' in json.loads(err)['error']
    rc, _, err = run(capsys, 'sweep', '--study', 'beam', '--stiffness', 'a:b', '--quiet')
    assert rc == 2 and json.loads(err)['field'] == 'stiffness'


def test_sweep_and_optimize(capsys):
    rc, out, _ = run(capsys, 'sweep', '--study', 'beam', '--experiment', '1', '--quiet')
    d = json.loads(out)['result']
    assert rc == 0 and len(d['speed']) == 13
    rc, out, err = run(capsys, 'optimize', '--method', 'hybrid', '--nfl-levels', '20')
    assert rc == 0
    d = json.loads(out)
    assert d['n_designs'] == 240 and 'best' in d and len(d['pareto']) >= 1
    assert set(d['table8']) >= {'sensitivity_rpm_per_newton', 'g_force', 'correlation'}
    assert '100%' in err                                     # progress bar on stderr


def test_runs_as_module():
    env = dict(os.environ, PYTHONPATH=PKG + os.pathsep + os.environ.get('PYTHONPATH', ''))
    p = subprocess.run([sys.executable, '-m', 'ring_sensor_sim.cli', 'steady', '--preset',
                        'beam2', '--stiffness', '1000', '--no-spin-up'],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)['n_roots'] >= 1


RING = ('--preset', 'ring1')


@pytest.mark.parametrize('argv, field', [
    (('simulate', *RING, '--window', 'nan'), 'window'),
    (('simulate', *RING, '--window', '-1'), 'window'),
    (('simulate', *RING, '--duration', '1', '--window', '1.5'), 'window'),   # was clamped
    (('simulate', *RING, '--duration', '1e12'), 'duration'),               # was MemoryError
    (('simulate', *RING, '--duration', 'inf'), 'duration'),
    (('simulate', *RING, '--max-step', 'inf'), 'max_step'),
    (('steady', *RING, '--duration', '-1'), 'duration'),
    (('steady', *RING, '--no-spin-up', '--duration', 'nan'), 'duration'),
    (('steady', *RING, '--steps-per-revolution', '100000000'), 'steps_per_revolution'),
    (('steady', *RING, '--steps-per-revolution', '1e8'), 'steps_per_revolution'),
    (('steady', *RING, '--viscous-friction', '0', '--back-emf-constant', '0'),
     'viscous_friction'),
    (('optimize', '--nfl-levels', '0'), 'nfl_levels'),
    (('optimize', '--nfl-levels', '2'), 'nfl_levels'),
    (('optimize', '--chunk', '0'), 'chunk'),
    (('optimize', '--min-correlation', 'nan'), 'min_correlation'),
    (('optimize', '--min-correlation', '1.5'), 'min_correlation'),
    (('optimize', '--duration', '-2'), 'duration'),
    (('sweep', '--study', 'ring', '--experiment', '7'), 'experiment'),    # ran the optimum
    (('sweep', '--study', 'beam', '--experiment', '0'), 'experiment'),
    (('sweep', '--study', 'hysteresis', '--experiment', '4', '--parameter', 'stiffness',
      '--values', '100:1000:5'), 'experiment'),
    (('sweep', '--study', 'beam', '--stiffness', '100:1000:1000000000'), 'stiffness'),
    (('sweep', '--study', 'beam', '--stiffness', '100,nan'), 'stiffness'),
    (('sweep', '--study', 'beam', '--duration', '0'), 'duration'),
    # argparse's own errors follow the same contract
    (('optimize', '--nfl-levels', '0.5'), 'nfl_levels'),
    (('sweep', '--study', 'nope'), 'study'),
    (('sweep',), 'study'),
    (('steady', '--voltage'), 'voltage'),
    (('steady', *RING, '--damping', '1', '--damping-ratio', '0.1'), 'damping_ratio'),
    (('frobnicate',), 'cmd'),
    # missing flags name the flag too
    (('steady', '--voltage', '0.75'), 'off_balance_mass'),
    (('sweep', '--study', 'sensitivity'), 'parameter'),
    (('sweep', '--study', 'hysteresis', '--parameter', 'stiffness'), 'values'),
])
def test_bad_inputs_give_a_json_error_naming_the_field(capsys, argv, field):
    rc, out, err = run(capsys, *argv, '--quiet') if argv[0] in ('optimize', 'sweep') and \
        len(argv) > 1 else run(capsys, *argv)
    assert rc == 2 and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1, err                        # one JSON object, no usage text
    e = json.loads(lines[0])
    assert set(e) == {'error', 'field', 'value', 'allowed'}
    assert e['field'] == field, e
    assert e['allowed'], e


def test_unknown_flag_is_a_json_error_and_help_still_works(capsys):
    rc, out, err = run(capsys, 'steady', *RING, '--bogus', '3')
    assert rc == 2 and out == '' and json.loads(err)['value'] == '--bogus 3'
    rc, out, err = run(capsys, 'optimize', '--help')
    assert rc == 0 and '--nfl-levels' in out


def test_non_finite_value_is_reported_as_text(capsys):
    rc, _, err = run(capsys, 'simulate', *RING, '--window', 'nan')
    assert rc == 2 and json.loads(err)['value'] == 'nan'


def test_simulate_streams_in_chunks_with_the_same_result(capsys, tmp_path, monkeypatch):
    argv = ('simulate', '--preset', 'beam2', '--stiffness', '3000', '--duration', '0.6',
            '--sample-rate', '4000')
    f1, f2 = tmp_path / 'a.csv', tmp_path / 'b.csv'
    rc, out1, _ = run(capsys, *argv, '--output', str(f1))
    assert rc == 0
    # chunks of 100 samples (not a multiple of the 20-sample settling block): the window
    # and the blocks straddle chunk boundaries
    monkeypatch.setattr(cli, 'SIM_CHUNK', 100)
    rc, out2, _ = run(capsys, *argv, '--output', str(f2))
    assert rc == 0
    d1, d2 = json.loads(out1), json.loads(out2)
    for k in ('settled_speed', 'settling_time', 'displacement_amplitude',
              'acceleration_amplitude', 'speed_min', 'speed_max', 'mean_current', 'window'):
        assert d2[k] == pytest.approx(d1[k], rel=1e-12), k
    assert f1.read_text() == f2.read_text()
    # the window may be the whole run; the settled speed is then the mean speed over it
    rc, out, _ = run(capsys, *argv, '--window', '0.6', '--output', str(f1))
    d = json.loads(out)
    data = np.genfromtxt(f1, delimiter=',', names=True)
    assert rc == 0 and d['window'] == pytest.approx(0.6)
    assert d['mean_current'] == pytest.approx(data['current'].mean(), rel=1e-8)   # CSV: 9 digits
    assert d['speed_max'] == pytest.approx(data['angular_velocity'].max(), rel=1e-8)


@pytest.mark.parametrize('argv', [
    ('sweep', '--study', 'beam', '--experiment', '2', '--method', 'hybrid'),
    ('sweep', '--study', 'ring', '--nfl', '0:1:6', '--duration', '0.5'),
    ('sweep', '--study', 'voltage-speed', '--values', '0.5,1.0', '--stiffness', '1000,3000',
     '--duration', '0.5'),
    ('sweep', '--study', 'sensitivity', '--parameter', 'voltage', '--values', '0.5,1.0',
     '--stiffness', '1000,3000', '--duration', '0.5'),
])
def test_long_sweeps_show_a_progress_bar_on_stderr(capsys, argv):
    rc, out, err = run(capsys, *argv)
    assert rc == 0 and json.loads(out)['command'] == 'sweep'
    assert f'sweep {argv[2]} [' in err and '100%' in err
    rc, out, err = run(capsys, *argv, '--quiet')
    assert rc == 0 and err == ''
