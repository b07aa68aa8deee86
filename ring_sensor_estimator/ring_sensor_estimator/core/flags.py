"""Flag and branch constants of ``ring_sensor_msgs/StiffnessEstimate``, as plain ints.

The core is ROS-free, so it cannot import the generated message class; these values
mirror ``ring_sensor_msgs/msg/StiffnessEstimate.msg`` and a unit test
(``test_core_flags.py``) parses that file and checks that they agree.
"""

BRANCH_UNKNOWN = 0
BRANCH_SUBCRITICAL = 1    # motor slower than the natural frequency (stiff side)
BRANCH_SUPERCRITICAL = 2  # motor faster than the natural frequency (soft side)

FLAG_AMBIGUOUS = 1
FLAG_SATURATED = 2
FLAG_GAP = 4
FLAG_OUT_OF_RANGE = 8
FLAG_NO_SIGNAL = 16
FLAG_TABLE_STALE = 32
FLAG_CALIBRATED = 64

#: Flags that make an estimate invalid (FLAG_CALIBRATED only says what it carries).
INVALIDATING_FLAGS = (FLAG_AMBIGUOUS | FLAG_SATURATED | FLAG_GAP | FLAG_OUT_OF_RANGE
                      | FLAG_NO_SIGNAL | FLAG_TABLE_STALE)

_NAMES = {
    FLAG_AMBIGUOUS: 'ambiguous', FLAG_SATURATED: 'saturated', FLAG_GAP: 'gap',
    FLAG_OUT_OF_RANGE: 'out_of_range', FLAG_NO_SIGNAL: 'no_signal',
    FLAG_TABLE_STALE: 'table_stale', FLAG_CALIBRATED: 'calibrated',
}


def flag_names(flags):
    """Names of the bits set in ``flags`` (for logs and diagnostics)."""
    return [name for bit, name in sorted(_NAMES.items()) if flags & bit]


def is_valid(flags):
    """True when no invalidating flag is set."""
    return not (flags & INVALIDATING_FLAGS)
