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
