"""ROS-free dynamic model of the eccentric-mass ring sensor (thesis Eq. 9).

The single home of the physics: parameters and presets, the Eq. 9 streaming integrator,
the energy-balance steady state and the thesis's analyses. See ring_sensor_sim/README.md.
"""

from . import presets
from .params import (G, STANDARD_GRAVITY, OFF_BALANCE_SETTINGS, RPM_PER_RAD_S, STIFFNESS_LEVELS, BeamParams,
                     Configuration, ModelParameterError, MotorParams, RingParams,
                     natural_frequency, rotating_inertia)
from .schedule import Schedule
from .dynamics import (SimChunk, Simulator, SpinUpResult, mechanical_energy, rhs,
                       spin_up_batch)
from .steady import (Hysteresis, SpinUp, SteadyMap, SteadyState, drive_torque, hysteresis,
                     load_torque, response_amplitude, spin_up, spin_up_speed,
                     stationary_speeds, steady_map)
from .presets import BeamExperiment, RingExperiment

__all__ = [
    'ModelParameterError', 'MotorParams', 'Configuration', 'BeamParams', 'RingParams',
    'OFF_BALANCE_SETTINGS', 'STIFFNESS_LEVELS', 'G', 'STANDARD_GRAVITY', 'RPM_PER_RAD_S', 'presets',
    'BeamExperiment', 'RingExperiment', 'Schedule', 'Simulator', 'SimChunk',
    'SpinUpResult', 'spin_up_batch', 'rhs', 'mechanical_energy', 'stationary_speeds',
    'steady_map', 'spin_up_speed', 'spin_up', 'SpinUp', 'SteadyState', 'SteadyMap',
    'hysteresis', 'Hysteresis', 'response_amplitude', 'load_torque', 'drive_torque',
    'natural_frequency', 'rotating_inertia',
]

from . import studies  # noqa: E402  (analyses: motor curves, sweeps, optimization)
from .studies import (beam_sweep, grid_sweep, motor_curves, optimize, ring_sweep,  # noqa: E402
                      sensitivity, time_series, voltage_speed)

__all__ += ['studies', 'beam_sweep', 'grid_sweep', 'motor_curves', 'optimize', 'ring_sweep',
            'sensitivity', 'time_series', 'voltage_speed']
