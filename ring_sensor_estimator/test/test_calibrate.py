"""Calibration workflow: simulated grip -> bag (MCAP) -> calibrate -> YAML -> estimator.

The bag is written with rosbags (as the recorder would), from an offline closed loop of
the model's simulator, the sensor model and the estimator core."""

import math

import numpy as np
import pytest

from ring_sensor_sim.model import RingParams, Schedule, Simulator, presets
from ring_sensor_sim.sensor import SensorConfig, SensorModel
from ring_sensor_estimator import calibrate
from ring_sensor_estimator.core.estimator import EstimatorSettings, StiffnessEstimator
from ring_sensor_estimator.core.flags import FLAG_CALIBRATED
from ring_sensor_estimator.core.grip import Calibration, CalibrationError
from ring_sensor_estimator.core.window import Chunk

FULL_SCALE = RingParams().full_scale_force     # [N] at NFL 1 (the model's, section 3.2.3)

FS = 10_000.0
EX = presets.ring_experiment(2)


def simulate(nfl_times, nfl_values, duration, interpolation='linear', seed=0):
    """Chunks, ground truth (t, nfl) and the config, for an NFL schedule."""
    ring = EX.ring
    sim = Simulator(EX.configuration(nfl_values[0]), sample_rate=FS)
    sim.advance(int(0.8 * FS))
    t0 = sim.time
    nfl = Schedule(nfl_times, nfl_values, interpolation=interpolation)
    ks = Schedule(nfl_times, [ring.stiffness(v) for v in nfl_values], interpolation=interpolation)
    cs = Schedule(nfl_times, [ring.skin_damping(v) for v in nfl_values], interpolation=interpolation)
    sim.stiffness, sim.damping = ks, cs
    sm = SensorModel(SensorConfig(axes='x', vibration_axis='x', seed=seed), sample_rate=FS)
    chunks, tt, tn = [], [], []
    for k in range(int(duration * FS) // 500):
        start = sim.time
        c = sim.advance(500)
        r = sm.measure_accel(c.acceleration)
        chunks.append(Chunk(int(round(start * FS)), FS, r.x, r.saturated_count, start, k, r.range))
        tk = start + np.arange(0, 500, 100) / FS          # 100 Hz truth
        tt += list(tk)
        tn += list(nfl.value_at(tk - t0))
    return chunks, np.array(tt), np.array(tn)


def run_estimator(chunks, calibration=None):
    est = StiffnessEstimator(EstimatorSettings(voltage=EX.voltage, off_balance_mass=EX.off_balance_mass,
                                               eccentricity=EX.eccentricity), calibration=calibration)
    assert est.builder.wait(60.0, refined=True)
    out = []
    for c in chunks:
        out += est.push(c)
    est.close()
    return out


def write_bag(path, estimates=None, chunks=None, truth=None, wrench=False):
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = calibrate.typestore()
    T = store.types
    Time, Header = T['builtin_interfaces/msg/Time'], T['std_msgs/msg/Header']

    def hdr(t, frame='ring'):
        sec = math.floor(t)
        return Header(stamp=Time(sec=int(sec), nanosec=int((t - sec) * 1e9)), frame_id=frame)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        items = []
        if truth is not None:
            if wrench:
                c = w.add_connection('/handgrip/wrench', 'geometry_msgs/msg/WrenchStamped', typestore=store)
                V, W = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Wrench']
                for t, f in zip(*truth):
                    m = T['geometry_msgs/msg/WrenchStamped'](header=hdr(t), wrench=W(
                        force=V(x=0.0, y=0.0, z=float(f)), torque=V(x=0.0, y=0.0, z=0.0)))
                    items.append((t, c, 'geometry_msgs/msg/WrenchStamped', m))
            else:
                c = w.add_connection('/ground_truth', 'ring_sensor_msgs/msg/GroundTruth', typestore=store)
                for i, (t, f) in enumerate(zip(*truth)):
                    m = T['ring_sensor_msgs/msg/GroundTruth'](
                        header=hdr(t), sequence=i, stiffness=0.0, skin_stiffness=0.0,
                        muscle_stiffness=0.0, damping=0.0, damping_ratio=0.0, system_mass=0.0,
                        normalized_force_level=float(f) / FULL_SCALE, grip_force=float(f))
                    items.append((t, c, 'ring_sensor_msgs/msg/GroundTruth', m))
        if estimates is not None:
            c = w.add_connection('/estimate', 'ring_sensor_msgs/msg/StiffnessEstimate', typestore=store)
            S = T['ring_sensor_msgs/msg/StiffnessEstimate']
            names = [n for n, _ in store.fielddefs['ring_sensor_msgs/msg/StiffnessEstimate'][1]]
            for e in estimates:
                kw = {n: getattr(e, n) for n in names if n not in ('header',)}
                kw = {k: (int(v) if k in ('sequence', 'branch', 'flags') else
                          bool(v) if k == 'valid' else float(v)) for k, v in kw.items()}
                items.append((e.stamp, c, 'ring_sensor_msgs/msg/StiffnessEstimate', S(header=hdr(e.stamp), **kw)))
        if chunks is not None:
            c = w.add_connection('/accel', 'ring_sensor_msgs/msg/AccelChunk', typestore=store)
            A = T['ring_sensor_msgs/msg/AccelChunk']
            for ch in chunks:
                m = A(header=hdr(ch.stamp), sequence=ch.sequence, first_sample_index=ch.first_sample_index,
                      sample_rate=ch.sample_rate, x=np.asarray(ch.samples, np.float32),
                      y=np.zeros(0, np.float32), z=np.zeros(0, np.float32), vibration_axis=0,
                      range=float(ch.range), saturated_count=int(ch.saturated_count))
                items.append((ch.stamp, c, 'ring_sensor_msgs/msg/AccelChunk', m))
        items.sort(key=lambda it: it[0])
        for t, c, typ, m in items:
            w.write(c, int(t * 1e9), store.serialize_cdr(m, typ))


@pytest.fixture(scope='module')
def squeeze():
    # one squeeze on the monotone part of ring #2 (NFL 0.15 -> 1 -> 0.15 over 6 s)
    chunks, tt, tn = simulate([0.0, 3.0, 6.0], [0.15, 1.0, 0.15], 6.0)
    return chunks, tt, FULL_SCALE * tn, run_estimator(chunks)


@pytest.mark.parametrize('source', ['estimate', 'accel', 'wrench'])
def test_calibration_round_trip_from_a_bag(tmp_path, squeeze, source):
    chunks, tt, force, ests = squeeze
    bag = tmp_path / 'squeeze'
    if source == 'estimate':
        write_bag(bag, estimates=ests, truth=(tt, force))
        topics = {}
    elif source == 'accel':
        write_bag(bag, chunks=chunks, truth=(tt, force))
        topics = {}
    else:
        write_bag(bag, estimates=ests, truth=(tt, force), wrench=True)
        topics = {'truth_topic': 'handgrip/wrench'}
    out = tmp_path / 'cal.yaml'
    argv = [str(bag), '-o', str(out), '--subject', 'S01', '--setting', 'voltage=0.75']
    if topics:
        argv += ['--truth-topic', topics['truth_topic']]
    assert calibrate.main(argv) == 0
    cal = Calibration.load(str(out))
    assert cal.subject == 'S01' and cal.setting['voltage'] == 0.75
    # the squeeze spans 1.2 .. 8 N; the first window ends 0.2 s into the ramp (2.3 N/s)
    assert 1.2 <= cal.force_range[0] < 2.0 and cal.force_range[1] > 7.5
    # a different grip (2 Hz modulation) measured with the calibration: force error small
    chunks2, tt2, tn2 = simulate(list(np.arange(0, 3.01, 0.05)),
                                 list(0.55 + 0.3 * np.sin(2 * np.pi * 2.0 * np.arange(0, 3.01, 0.05))),
                                 3.0, seed=1)
    ests2 = run_estimator(chunks2, calibration=cal)
    assert all(e.flags & FLAG_CALIBRATED for e in ests2)
    t2 = np.array([e.stamp for e in ests2])
    # estimates describe the window's last sample (sweep fit + motor-lag correction)
    f_true = np.interp(t2, tt2, FULL_SCALE * tn2)
    f_est = np.array([e.grip_force for e in ests2])
    use = t2 > t2[0] + 0.5
    rms = float(np.sqrt(np.mean((f_est[use] - f_true[use]) ** 2)))
    print(f'{source}: calibrated grip force RMS error {rms:.3f} N (2 Hz modulation, 8 N full scale)')
    # static calibration residual ~0.1 N; tracking 2 Hz through the motor's lag costs more
    # (README: ~0.35-0.5 N, the physics limit of a first-order lag correction)
    assert rms < 0.5


def test_calibrate_errors(tmp_path, squeeze, capsys):
    chunks, tt, force, ests = squeeze
    assert calibrate.main([str(tmp_path / 'missing'), '-o', str(tmp_path / 'c.yaml')]) == 2
    assert 'does not exist' in capsys.readouterr().err
    bag = tmp_path / 'only_truth'
    write_bag(bag, truth=(tt, force))
    assert calibrate.main([str(bag), '-o', str(tmp_path / 'c.yaml')]) == 2
    assert 'estimate_topic' in capsys.readouterr().err
    bag2 = tmp_path / 'no_truth'
    write_bag(bag2, estimates=ests)
    assert calibrate.main([str(bag2), '-o', str(tmp_path / 'c.yaml')]) == 2
    assert 'truth_topic' in capsys.readouterr().err
    out = tmp_path / 'exists.yaml'
    out.write_text('x: 1\n')
    bag3 = tmp_path / 'ok'
    write_bag(bag3, estimates=ests, truth=(tt, force))
    assert calibrate.main([str(bag3), '-o', str(out)]) == 2
    assert out.read_text() == 'x: 1\n'                # never overwritten silently
    with pytest.raises(CalibrationError):
        calibrate.calibrate_bag(str(bag3), degree=7)
