"""Schedules of time for stiffness, damping and voltage."""
import numpy as np
import pytest

from ring_sensor_sim.model import ModelParameterError, Schedule


def test_step_schedule():
    s = Schedule([0.0, 1.0, 2.0], [10.0, 20.0, 30.0])
    assert s.value_at(0.5) == 10.0 and s.value_at(1.0) == 20.0 and s.value_at(5.0) == 30.0
    np.testing.assert_array_equal(s.value_at(np.array([0.0, 1.5, 2.5])), [10, 20, 30])
    assert s.duration == 2.0
    assert s.segment_index(1.5) == 1


def test_linear_schedule_and_repeat_with_hold():
    s = Schedule([0.0, 1.0], [0.0, 100.0], interpolation='linear', repeat=True, hold_last=1.0)
    assert s.duration == 2.0
    assert s.value_at(0.25) == pytest.approx(25.0)
    assert s.value_at(1.5) == pytest.approx(100.0)
    assert s.value_at(2.25) == pytest.approx(25.0)   # repeats
    assert s.cycle(4.1) == 2
    assert not s.finished(1e6)


def test_bad_schedules_name_the_field():
    for kwargs, field in (({'times': [0, 1], 'values': [1]}, 'values'),
                          ({'times': [1, 0], 'values': [1, 2]}, 'times'),
                          ({'times': [0], 'values': [float('nan')]}, 'values'),
                          ({'times': [0, 1], 'values': [1, 2], 'interpolation': 'cubic'},
                           'interpolation')):
        with pytest.raises(ModelParameterError) as ei:
            Schedule(**kwargs)
        assert ei.value.field == field


def test_helpers():
    r = Schedule.ramp(100.0, 200.0, 2.0)
    assert r.value_at(1.0) == pytest.approx(150.0)
    st = Schedule.steps([1, 2, 3], 0.5)
    assert st.value_at(0.75) == 2 and st.duration == 1.5
