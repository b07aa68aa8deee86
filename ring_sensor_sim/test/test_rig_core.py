"""BeamRig / RingRig (ROS-free): bookkeeping, parameters, schedules, ground truth.

Expected values come from the model library (stationary_speeds, BeamExperiment,
RingParams, Eq. 16) or from the schedule definitions, never from the rig's own output."""

import math

import numpy as np
import pytest

from ring_sensor_sim.model import (STIFFNESS_LEVELS, BeamParams, ModelParameterError,
                                   RingParams, presets, stationary_speeds)
from ring_sensor_sim.rig import PARAMETERS, BeamRig, RingRig, parameter_specs

IDEAL = {'sensor.enabled': False}


def _cat(chunks, part, field):
    return np.concatenate([getattr(getattr(c, part), field) for c in chunks])


def test_chunk_bookkeeping_is_gap_free():
    rig = BeamRig({'sample_rate': 2000.0, 'chunk_size': 150, 'state_rate': 100.0})
    assert rig.decimation == 20 and rig.chunk_size == 150
    chunks = list(rig.run(1.234))
    assert sum(len(c) for c in chunks) == round(1.234 * 2000)      # last chunk shorter
    assert [c.sequence for c in chunks] == list(range(len(chunks)))
    first = [c.first_sample_index for c in chunks]
    assert first == list(np.cumsum([0] + [len(c) for c in chunks[:-1]]))
    for c in chunks:
        assert c.t0 == c.first_sample_index / 2000.0
        assert np.allclose(c.sim.t, (c.first_sample_index + np.arange(len(c))) / 2000.0)
        assert len(c.accel.z) == len(c.accel.x) == len(c.accel.y) == len(c)
    idx = _cat(chunks, 'motor', 'sample_index')
    assert np.array_equal(idx, np.arange(0, round(1.234 * 2000), 20))   # every 20th sample
    assert np.array_equal(_cat(chunks, 'motor', 'sequence'), np.arange(len(idx)))
    assert np.array_equal(_cat(chunks, 'truth', 'sequence'), np.arange(len(idx)))
    assert rig.sample_index == round(1.234 * 2000) and rig.sequence == len(chunks)


def test_default_chunk_rate_and_structure_checks():
    assert BeamRig().chunk_size == 500                       # 10 kHz / 20 chunks/s
    with pytest.raises(ModelParameterError) as e:
        BeamRig({'sample_rate': 1000.0, 'state_rate': 300.0})
    assert e.value.field == 'state_rate'
    with pytest.raises(ModelParameterError) as e:
        BeamRig({'sample_rate': 20000.0})                    # 3 axes > 48 kS/s USB-6009
    assert e.value.field == 'sample_rate'
    BeamRig({'sample_rate': 20000.0, 'sensor.axes': 'z'})
    with pytest.raises(ModelParameterError) as e:
        BeamRig({'normalized_force_level': 0.5})             # a ring parameter
    assert e.value.field == 'normalized_force_level'


def test_ideal_accel_is_the_model_acceleration():
    rig = BeamRig(IDEAL, sample_rate=2000.0)
    c = rig.step()
    assert np.array_equal(c.accel.z, c.sim.acceleration.astype(np.float32))
    assert c.accel.range == 0.0 and c.accel.saturated_count == 0
    assert np.array_equal(c.motor.angular_velocity, c.motor.angular_velocity_truth)


def test_voltage_change_continues_from_the_state_to_the_stationary_speed():
    """Like turning the supply knob: the speed continues (no jump) and settles at the
    model's stationary speed (single stable root at 250 N/m)."""
    rig = BeamRig(IDEAL)
    chunks = list(rig.run(1.5))
    e = presets.beam_experiment(1)
    w_before = stationary_speeds(e.configuration(250.0)).stable_speeds
    assert len(w_before) == 1
    assert chunks[-1].sim.angular_velocity[-1] == pytest.approx(w_before[0], rel=0.01)
    rig.set_parameters(voltage=1.5)
    after = list(rig.run(1.0))
    w_last = chunks[-1].sim.angular_velocity[-1]
    w_next = after[0].sim.angular_velocity[0]
    # one sample (0.1 ms) at the stall torque's acceleration changes omega by < 2 rad/s
    assert abs(w_next - w_last) < 2.0
    assert np.all(after[0].sim.voltage == 1.5)
    target = stationary_speeds(e.configuration(250.0).replace(voltage=1.5)).stable_speeds
    assert len(target) == 1
    w_end = _cat(after, 'sim', 'angular_velocity')[-2000:]
    assert np.all(np.abs(w_end / target[0] - 1) < 0.02)


@pytest.mark.parametrize('changes,field', [
    ({'voltage': float('nan')}, 'voltage'),
    ({'voltage': 25.0}, 'voltage'),
    ({'voltage': 'high'}, 'voltage'),
    ({'voltage': True}, 'voltage'),
    ({'sample_rate': 20000.0}, 'sample_rate'),            # read-only
    ({'no_such_thing': 1.0}, 'no_such_thing'),
    ({'eccentricity': 0.0}, 'eccentricity'),              # model: m > 0 needs l > 0
    ({'sensor.range_g': 2.0}, 'sensor.range_g'),
    ({'damping_mode': 'magic'}, 'damping_mode'),
    ({'motor.resistance': 0.0}, 'motor.resistance'),
    ({'sensor.daq_bits': 1.5}, 'sensor.daq_bits'),
])
def test_invalid_changes_rejected_and_nothing_applied(changes, field):
    rig = BeamRig()
    before = rig.parameters
    with pytest.raises(ModelParameterError) as e:
        rig.set_parameters(changes)
    assert e.value.field == field
    assert field.split('.')[-1] in str(e.value)
    assert rig.parameters == before


def test_span_length_and_inconsistent_stiffness():
    rig = BeamRig(IDEAL)
    rig.set_parameters(span_length=0.1194)       # the thesis's 1500 N/m span (2.3.2)
    assert rig.configuration.stiffness == pytest.approx(1500.0, rel=0.005)
    beam = BeamParams()
    assert rig.configuration.stiffness == pytest.approx(
        beam.flexural_factor / 0.1194 ** 3, rel=1e-12)
    with pytest.raises(ModelParameterError) as e:
        rig.set_parameters(stiffness=3000.0)
    assert e.value.field == 'stiffness' and 'span_length' in str(e.value)
    rig.set_parameters(span_length=0.0, stiffness=3000.0)
    assert rig.configuration.stiffness == 3000.0


def test_damping_modes_and_mass_override():
    rig = BeamRig(IDEAL, sample_rate=1000.0)
    e = presets.beam_experiment(1)
    c = rig.step()
    cfg = e.configuration(250.0)
    assert c.truth.damping[0] == pytest.approx(cfg.damping, rel=1e-12)
    assert c.truth.system_mass[0] == pytest.approx(cfg.system_mass, rel=1e-12)
    rig.set_parameters({'damping_mode': 'damping', 'damping': 0.5})
    assert np.all(rig.step().truth.damping == 0.5)
    rig.set_parameters({'damping_mode': 'damping_ratio', 'damping_ratio': 0.05})
    assert rig.step().truth.damping_ratio == pytest.approx(0.05, rel=1e-12)
    rig.set_parameters({'system_mass': 0.02})
    t = rig.step().truth
    assert np.all(t.system_mass == 0.02)
    assert t.damping[0] == pytest.approx(2 * 0.05 * math.sqrt(250.0 * (0.02 + 1.01e-3)),
                                         rel=1e-9)   # Eq. 19 with M + m


@pytest.mark.parametrize('chunk_size', [100, 333])
def test_beam_preset_exact_levels_and_truth(chunk_size):
    """13 levels of 10 s from the sample the preset starts at, whatever the chunk size;
    truth at every state sample is BeamExperiment.configuration(level) of the model."""
    fs = 1000.0
    rig = BeamRig({'sample_rate': fs, 'chunk_size': chunk_size, 'stiffness': 5000.0,
                   'sensor.enabled': False})
    list(rig.run(0.5))
    i_start = rig.sample_index
    assert rig.load_preset('beam_levels') == 130.0
    chunks = list(rig.run(131.0))
    K = _cat(chunks, 'sim', 'stiffness')
    idx = i_start + np.arange(K.size)
    for k, level in enumerate(STIFFNESS_LEVELS):
        seg = (idx >= i_start + k * 10_000) & (idx < i_start + (k + 1) * 10_000)
        assert np.all(K[seg] == level), level
    assert np.all(K[idx >= i_start + 130_000] == STIFFNESS_LEVELS[-1])     # holds the last
    e = presets.beam_experiment(1)
    tk = _cat(chunks, 'truth', 'stiffness')
    for field in ('system_mass', 'damping'):
        vals = _cat(chunks, 'truth', field)
        expect = np.array([getattr(e.configuration(k), field) for k in tk])
        assert np.allclose(vals, expect, rtol=1e-12)
    span = _cat(chunks, 'truth', 'span_length')
    assert np.allclose(BeamParams().stiffness_from_span(span), tk, rtol=1e-9)
    p = chunks[-1].progress
    assert p.name == 'beam_levels' and not p.running and p.segment_index == 12
    assert p.segment_count == 13 and p.duration == 130.0


def test_ring_grip_preset_follows_the_figure5_mapping():
    rig = RingRig(IDEAL, sample_rate=1000.0)
    rig.load_preset('ring_grip')
    chunks = list(rig.run(11.0))
    t = _cat(chunks, 'truth', 't')
    nfl = _cat(chunks, 'truth', 'normalized_force_level')
    assert np.allclose(nfl, np.interp(t, [0, 4, 6, 10], [0, 1, 1, 0]), atol=1e-12)
    ring = RingParams()
    assert np.allclose(_cat(chunks, 'truth', 'stiffness'), ring.stiffness(nfl), rtol=1e-12)
    assert np.allclose(_cat(chunks, 'truth', 'skin_stiffness'), ring.skin_stiffness(nfl))
    assert np.allclose(_cat(chunks, 'truth', 'muscle_stiffness'), ring.muscle_stiffness(nfl))
    assert np.allclose(_cat(chunks, 'truth', 'damping'), ring.skin_damping(nfl), rtol=1e-12)
    assert np.allclose(_cat(chunks, 'truth', 'grip_force'), ring.grip_force(nfl))
    assert np.all(_cat(chunks, 'truth', 'system_mass') == ring.system_mass)
    # the model integrates the ramps sample by sample (linear between state samples)
    K = _cat(chunks, 'sim', 'stiffness')
    ts = _cat(chunks, 'sim', 't')
    assert np.allclose(K, ring.stiffness(np.interp(ts, [0, 4, 6, 10], [0, 1, 1, 0])),
                       rtol=1e-9)


def test_ring_full_scale_force_scales_grip_force_live():
    """full_scale_force [N] (shared parameter name: grip force at NFL 1) sets the ground
    truth's grip force (F = NFL x full scale, RingParams.grip_force), live from the next
    chunk, without touching the mechanics; the beam has no such parameter."""
    spec = {p.name: p for p in parameter_specs('ring')}['full_scale_force']
    assert spec.unit == 'N' and spec.default == RingParams().full_scale_force
    assert not spec.read_only and spec.lo > 0
    rig = RingRig(IDEAL, sample_rate=1000.0, normalized_force_level=0.5, full_scale_force=20.0)
    a = rig.step()
    assert np.allclose(a.truth.grip_force, 0.5 * 20.0, rtol=1e-12)
    rig.set_parameters(full_scale_force=12.0)
    b = rig.step()
    assert np.allclose(b.truth.grip_force, 0.5 * 12.0, rtol=1e-12)
    assert np.array_equal(a.truth.stiffness, b.truth.stiffness)
    assert np.array_equal(a.truth.damping, b.truth.damping)
    for bad in (0.0, -1.0, math.nan, 'x'):
        with pytest.raises(ModelParameterError, match='full_scale_force'):
            rig.set_parameters(full_scale_force=bad)
    assert rig.parameters['full_scale_force'] == 12.0
    with pytest.raises(ModelParameterError, match='full_scale_force'):
        BeamRig(full_scale_force=8.0)


def test_schedule_stop_start_reset():
    rig = BeamRig(IDEAL, sample_rate=1000.0, chunk_size=50)
    assert not rig.start() and not rig.stop()
    rig.load_schedule([0.0, 1.0], stiffness=[1000.0, 2000.0], interpolation='linear',
                      hold_last=1.0, start=False)
    assert rig.step().truth.stiffness[0] == 1000.0           # loaded, not playing
    rig.start()
    list(rig.run(0.5))
    rig.stop()
    held = [rig.step().truth.stiffness for _ in range(5)]
    assert np.all(np.concatenate(held) == held[0][0]) and 1400 < held[0][0] < 1600
    w = rig.step().sim.angular_velocity[-1]
    assert w > 100
    rig.reset()
    c = rig.step()
    assert c.sim.angular_velocity[0] == 0.0 and c.sim.displacement[0] == 0.0
    assert c.truth.stiffness[0] == 1000.0                    # schedule rewound
    rig.set_parameters(stiffness=700.0)                      # the knob takes over
    assert rig.progress().loaded is False and rig.step().truth.stiffness[0] == 700.0


@pytest.mark.parametrize('kwargs,field', [
    ({'times': [0.0, 2.0, 1.0], 'stiffness': [1, 2, 3]}, 'times'),
    ({'times': [0.5, 1.0], 'stiffness': [100.0, 200.0]}, 'times'),
    ({'times': [0.0, 1.0], 'stiffness': [100.0]}, 'stiffness'),
    ({'times': [0.0, 1.0], 'stiffness': [100.0, -1.0]}, 'stiffness'),
    ({'times': [0.0], 'stiffness': [100.0], 'damping': [1.0, 2.0]}, 'damping'),
    ({'times': [0.0], 'stiffness': [100.0], 'interpolation': 'cubic'}, 'interpolation'),
    ({'times': [0.0], 'stiffness': [100.0], 'hold_last': -1.0}, 'hold_last'),
    ({'times': [0.0], 'normalized_force_level': [0.5]}, 'normalized_force_level'),
])
def test_invalid_beam_schedules(kwargs, field):
    rig = BeamRig()
    with pytest.raises(ModelParameterError) as e:
        rig.load_schedule(**kwargs)
    assert e.value.field == field
    assert rig.progress().loaded is False


def test_ring_stiffness_schedule_maps_to_nfl_and_range():
    ring = RingParams()
    rig = RingRig(IDEAL, sample_rate=1000.0)
    with pytest.raises(ModelParameterError) as e:
        rig.load_schedule([0.0], stiffness=[ring.stiffness(1.0) * 1.5])
    assert e.value.field == 'stiffness'
    with pytest.raises(ModelParameterError):
        rig.load_schedule([0.0], normalized_force_level=[1.2])
    rig.load_schedule([0.0], stiffness=[ring.stiffness(0.4)], hold_last=1.0)
    t = rig.step().truth
    assert t.normalized_force_level[0] == pytest.approx(0.4)
    assert t.grip_force[0] == pytest.approx(0.4 * ring.full_scale_force)


def test_sensor_on_by_default_with_the_thesis_axes():
    beam, ring = BeamRig(), RingRig()
    assert beam.step().accel.vibration_axis == 2       # z along the vibration (2.3.2)
    assert ring.step().accel.vibration_axis == 0       # x along the vibration (2.3.3.1)
    assert beam.sensor.config.enabled and beam.sensor.config.range_g == 6.0


def test_parameter_table_is_complete_and_consistent():
    names = {p.name for p in PARAMETERS}
    for n in ('voltage', 'off_balance_mass', 'eccentricity', 'system_mass', 'stiffness',
              'span_length', 'damping', 'damping_ratio', 'motor.resistance', 'sample_rate',
              'sensor.range_g', 'sensor.noise_density', 'normalized_force_level'):
        assert n in names
    for kind in ('beam', 'ring'):
        for p in parameter_specs(kind):
            assert p.description and (p.kind in ('str', 'bool') or p.lo is not None)
            p.check(p.default)         # defaults are valid


def test_explicit_damping_and_repeating_schedule():
    """Damping given per breakpoint overrides damping_mode (linear between knots); a
    repeating step schedule cycles with period times[-1] + hold_last."""
    rig = BeamRig(IDEAL, sample_rate=1000.0, chunk_size=50)
    rig.load_schedule([0.0, 1.0], stiffness=[1000.0, 1000.0], damping=[0.5, 1.5],
                      interpolation='linear')
    chunks = list(rig.run(1.0))
    t = _cat(chunks, 'truth', 't')
    assert np.allclose(_cat(chunks, 'truth', 'damping'), 0.5 + t, rtol=1e-12)
    rig = BeamRig(IDEAL, sample_rate=1000.0, chunk_size=70)
    rig.load_schedule([0.0, 1.0], stiffness=[500.0, 1000.0], repeat=True, hold_last=1.0)
    chunks = list(rig.run(5.0))
    K = _cat(chunks, 'sim', 'stiffness')
    ts = np.arange(K.size) / 1000.0
    assert np.array_equal(K, np.where(np.mod(np.arange(K.size), 2000) < 1000, 500.0, 1000.0))
    p = rig.progress()
    assert p.repeat and p.cycle == 2 and p.running and p.elapsed == pytest.approx(1.0)
    assert ts[-1] == pytest.approx(4.999)
