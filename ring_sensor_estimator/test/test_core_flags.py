"""The core's flag constants must equal the message definition's."""

import pathlib
import re

from ring_sensor_estimator.core import flags

MSG = pathlib.Path(__file__).resolve().parents[2] / 'ring_sensor_msgs' / 'msg' / 'StiffnessEstimate.msg'


def test_flags_match_stiffness_estimate_msg():
    text = MSG.read_text()
    consts = dict((m.group(1), int(m.group(2)))
                  for m in re.finditer(r'^\s*u?int\d+\s+((?:FLAG|BRANCH)_\w+)\s*=\s*(\d+)', text, re.M))
    assert len(consts) >= 10
    for name, value in consts.items():
        assert getattr(flags, name) == value, name
    assert flags.flag_names(flags.FLAG_GAP | flags.FLAG_SATURATED) == ['saturated', 'gap']
    assert not flags.is_valid(flags.FLAG_GAP) and flags.is_valid(flags.FLAG_CALIBRATED)
