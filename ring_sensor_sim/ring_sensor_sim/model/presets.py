"""Presets of the thesis's experiments and studies.

``beam_experiment(n)`` (n = 1, 2, 3; section 2.3.2.1), ``ring_experiment(n)`` (n = 1, 2;
section 2.3.3.1), ``optimum()`` (Table 8), ``sensitivity_base()`` (section 2.4.1.2).
``names()`` lists the names accepted by :func:`get`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np

from .params import (OFF_BALANCE_SETTINGS, BeamParams, Configuration, ModelParameterError,
                     MotorParams, RingParams)

__all__ = ['BeamExperiment', 'RingExperiment', 'beam_experiment', 'ring_experiment', 'optimum',
           'sensitivity_base', 'names', 'get', 'SENSITIVITY_TOTAL_MASS']

#: "system total mass 19.5 g" of the sensitivity analyses (section 2.4.1.2), incl. m
SENSITIVITY_TOTAL_MASS = 19.5e-3


@dataclass(frozen=True)
class BeamExperiment:
    """Cantilever beam experiment: motor at the free end of a brass beam."""

    name: str
    number: int
    voltage: float
    setting: int                      # Table 3 off-balance setting
    off_balance_mass: float
    eccentricity: float
    beam: BeamParams = field(default_factory=BeamParams)
    motor: MotorParams = field(default_factory=MotorParams)
    duration: float = 2.0             # s, simulated spin-up (section 2.4.1.1)
    record_duration: float = 10.0     # s of data per stiffness in the experiment

    @property
    def stiffness_levels(self) -> Tuple[float, ...]:
        return self.beam.stiffness_levels

    def configuration(self, stiffness: float) -> Configuration:
        """Configuration at beam stiffness K [N/m]: M = Table 6 mass - m, C from Fig. 19
        with the Table 6 (total vibrating) mass."""
        K = float(stiffness)
        total = self.beam.total_mass(K)
        M = self.beam.system_mass(K, self.off_balance_mass)
        return Configuration(voltage=self.voltage, off_balance_mass=self.off_balance_mass,
                             eccentricity=self.eccentricity, system_mass=float(M),
                             stiffness=K, damping=float(self.beam.damping(K, total)),
                             motor=self.motor)

    def configurations(self, stiffness=None) -> List[Configuration]:
        ks = self.stiffness_levels if stiffness is None else np.atleast_1d(stiffness)
        return [self.configuration(k) for k in ks]

    def arrays(self, stiffness=None) -> dict:
        """Broadcastable parameter arrays (for steady_map / spin_up_batch) over stiffness."""
        K = np.asarray(self.stiffness_levels if stiffness is None else stiffness, dtype=float)
        total = self.beam.total_mass(K)
        return dict(voltage=self.voltage, off_balance_mass=self.off_balance_mass,
                    eccentricity=self.eccentricity,
                    system_mass=self.beam.system_mass(K, self.off_balance_mass),
                    stiffness=K, damping=self.beam.damping(K, total))


@dataclass(frozen=True)
class RingExperiment:
    """Ring worn on the finger: stiffness and damping follow the NFL (fraction 0..1)."""

    name: str
    number: Optional[int]
    voltage: float
    setting: Optional[int]
    off_balance_mass: float
    eccentricity: float
    ring: RingParams = field(default_factory=RingParams)
    motor: MotorParams = field(default_factory=MotorParams)
    duration: float = 2.0
    record_duration: float = 10.0

    @property
    def system_mass(self) -> float:
        return self.ring.system_mass

    def configuration(self, nfl: float) -> Configuration:
        """Configuration at normalized force level ``nfl`` (0..1)."""
        return Configuration(voltage=self.voltage, off_balance_mass=self.off_balance_mass,
                             eccentricity=self.eccentricity, system_mass=self.ring.system_mass,
                             stiffness=float(self.ring.stiffness(nfl)),
                             damping=float(self.ring.skin_damping(nfl)), motor=self.motor)

    def arrays(self, nfl) -> dict:
        nfl = np.asarray(nfl, dtype=float)
        return dict(voltage=self.voltage, off_balance_mass=self.off_balance_mass,
                    eccentricity=self.eccentricity, system_mass=self.ring.system_mass,
                    stiffness=self.ring.stiffness(nfl), damping=self.ring.skin_damping(nfl))


_BEAM = {1: (0.75, 2), 2: (1.5, 1), 3: (2.0, 2)}   # voltage, Table 3 setting
_RING = {1: 2, 2: 1}                               # ring experiment -> setting, 0.75 V


def beam_experiment(n: int, motor: Optional[MotorParams] = None,
                    beam: Optional[BeamParams] = None) -> BeamExperiment:
    """Beam experiment #n (1: 0.75 V, setting #2; 2: 1.5 V, setting #1; 3: 2.0 V, #2)."""
    if n not in _BEAM:
        raise ModelParameterError('beam_experiment', n, '1, 2 or 3')
    V, s = _BEAM[n]
    m, l = OFF_BALANCE_SETTINGS[s]
    return BeamExperiment(f'beam{n}', n, V, s, m, l, beam or BeamParams(), motor or MotorParams())


def ring_experiment(n: int, motor: Optional[MotorParams] = None,
                    ring: Optional[RingParams] = None) -> RingExperiment:
    """Ring experiment #n at 0.75 V (1: setting #2, smaller load; 2: setting #1)."""
    if n not in _RING:
        raise ModelParameterError('ring_experiment', n, '1 or 2')
    s = _RING[n]
    m, l = OFF_BALANCE_SETTINGS[s]
    return RingExperiment(f'ring{n}', n, 0.75, s, m, l, ring or RingParams(), motor or MotorParams())


def optimum(motor: Optional[MotorParams] = None, ring: Optional[RingParams] = None) -> RingExperiment:
    """Table 8 optimal ring design: 0.5 V, 2 g, 2.5 mm."""
    return RingExperiment('optimum', None, 0.5, None, 2.0e-3, 2.5e-3, ring or RingParams(),
                          motor or MotorParams())


def sensitivity_base(motor: Optional[MotorParams] = None) -> Configuration:
    """Base of the sensitivity analyses (section 2.4.1.2): 1.5 V, 1.01 g, 2.11 mm, total
    mass 19.5 g (so M = 19.5 g - m), stiffness 1500 N/m with the Fig. 19 damping."""
    m, l = OFF_BALANCE_SETTINGS[2]
    beam = BeamParams()
    K = 1500.0
    return Configuration(voltage=1.5, off_balance_mass=m, eccentricity=l,
                         system_mass=SENSITIVITY_TOTAL_MASS - m, stiffness=K,
                         damping=float(beam.damping(K, SENSITIVITY_TOTAL_MASS)),
                         motor=motor or MotorParams())


_ALL = {'beam1': lambda: beam_experiment(1), 'beam2': lambda: beam_experiment(2),
        'beam3': lambda: beam_experiment(3), 'ring1': lambda: ring_experiment(1),
        'ring2': lambda: ring_experiment(2), 'optimum': optimum,
        'sensitivity': sensitivity_base}


def names() -> List[str]:
    """Names accepted by :func:`get`."""
    return list(_ALL)


def get(name: str):
    """Preset by name (see :func:`names`)."""
    if name not in _ALL:
        raise ModelParameterError('preset', name, 'one of ' + ', '.join(_ALL))
    return _ALL[name]()
