"""Every thesis parameter file loads into every node that uses it (simulator, estimator and
the DAQ driver) (real processes started
with ``--ros-args --params-file``), and each node reports, through the real
``GetParameters`` service, the values of the thesis setting as the model library's presets
define them. Source and estimator load the same file, so they agree by construction; this
test makes sure the file says what the thesis says."""
import pathlib
import time

import pytest

rclpy = pytest.importorskip('rclpy')
from rcl_interfaces.srv import GetParameters  # noqa: E402
from ring_sensor_sim.model import MotorParams, presets  # noqa: E402

from conftest import spin_until  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'install' / 'ring_sensor_sim' / 'share' / 'ring_sensor_sim' / 'config'


def _expected(setting):
    motor = MotorParams()
    common = {
        'voltage': setting.voltage,
        'off_balance_mass': setting.off_balance_mass,
        'eccentricity': setting.eccentricity,
        'motor.back_emf_constant': motor.back_emf_constant,
        'motor.torque_constant': motor.torque_constant,
        'motor.viscous_friction': motor.viscous_friction,
        'motor.resistance': motor.resistance,
        'motor.rotor_inertia': motor.rotor_inertia,
    }
    return common


CASES = [
    ('beam_experiment_1.yaml', presets.beam_experiment(1), 'ring_sensor_sim', 'beam_node', 'beam'),
    ('beam_experiment_2.yaml', presets.beam_experiment(2), 'ring_sensor_sim', 'beam_node', 'beam'),
    ('beam_experiment_3.yaml', presets.beam_experiment(3), 'ring_sensor_sim', 'beam_node', 'beam'),
    ('ring_experiment_1.yaml', presets.ring_experiment(1), 'ring_sensor_sim', 'ring_node', 'ring'),
    ('ring_experiment_2.yaml', presets.ring_experiment(2), 'ring_sensor_sim', 'ring_node', 'ring'),
    ('optimum.yaml', presets.optimum(), 'ring_sensor_sim', 'ring_node', 'ring'),
]


def test_one_file_per_thesis_setting():
    names = sorted(p.name for p in (ROOT / 'ring_sensor_sim' / 'config').glob('*.yaml'))
    assert names == sorted(c[0] for c in CASES)
    for c in CASES:
        assert (CONFIG / c[0]).exists(), f'{c[0]} not installed to share/ring_sensor_sim/config'


def _get(node, fqn, names, timeout=20.0):
    client = node.create_client(GetParameters, f'{fqn}/get_parameters')
    try:
        if not spin_until(node, client.service_is_ready, timeout):
            return None
        future = client.call_async(GetParameters.Request(names=list(names)))
        if not spin_until(node, future.done, timeout):
            return None
        values = future.result().values
        out = {}
        for name, v in zip(names, values):
            out[name] = {1: v.bool_value, 2: v.integer_value, 3: v.double_value,
                         4: v.string_value}.get(v.type)
        return out
    finally:
        node.destroy_client(client)


@pytest.mark.ros
def test_every_params_file_loads_into_source_and_estimator(ros_process, rclpy_node):
    # All nodes at once, each in its own namespace (the files match nodes in any namespace).
    procs = []
    for i, (fname, setting, pkg, exe, model) in enumerate(CASES):
        params = str(CONFIG / fname)
        for p, e in ((pkg, exe), ('ring_sensor_estimator', 'estimator_node'),
                     ('ring_sensor_daq', 'daq_node')):
            ns = f'/pf{i}'
            proc = ros_process(p, e, ros_args=['--params-file', params, '-r', f'__ns:={ns}'])
            procs.append((fname, setting, model, f'{ns}/{e}', proc))
    failures = []
    for fname, setting, model, fqn, proc in procs:
        expected = dict(_expected(setting))
        if fqn.endswith('estimator_node'):
            expected['model'] = model
        got = _get(rclpy_node, fqn, list(expected))
        if got is None:
            failures.append(f'{fname} -> {fqn}: no GetParameters answer '
                            f'(alive={proc.alive()}):\n{proc.output()[-2000:]}')
            continue
        for name, want in expected.items():
            have = got[name]
            ok = (have == pytest.approx(want, rel=1e-12)) if isinstance(want, float) else have == want
            if not ok:
                failures.append(f'{fname} -> {fqn}: {name} = {have!r}, thesis/preset says {want!r}')
    assert not failures, '\n'.join(failures)
