"""rclpy test-client helpers for the estimator node tests (real processes over DDS)."""

from conftest import (RELIABLE, Recorder, call, get_parameters, set_parameters,  # noqa: F401
                      spin_for, spin_until, stamp_s, wait_for)
from ring_sensor_sim.model import presets

# ring experiment #2 (thesis 2.3.3.1): 0.75 V, setting #1 (1.89 g, 4.25 mm); its speed
# rises monotonically with stiffness above ~500 N/m (NFL > 0.1)
_EX2 = presets.ring_experiment(2)
RING2 = {'voltage': _EX2.voltage, 'off_balance_mass': _EX2.off_balance_mass,
         'eccentricity': _EX2.eccentricity}


def ros_args(values):
    out = []
    for k, v in values.items():
        out += ['-p', f'{k}:={v!r}' if isinstance(v, float) else f'{k}:={v}']
    return out
