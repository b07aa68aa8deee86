"""Typed, validated parameter sets of the eccentric-mass ring sensor (SI units).

Sources are the thesis (M. Batalle Lopez, UC Irvine 2012); section/table numbers are
given next to every constant. Modelling choices where the thesis is ambiguous are
documented in ``ring_sensor_sim/README.md`` (resistance, system-mass definition,
Figure 19 damping interpolation).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Tuple

import numpy as np

__all__ = [
    'ModelParameterError', 'MotorParams', 'Configuration', 'BeamParams', 'RingParams',
    'OFF_BALANCE_SETTINGS', 'STIFFNESS_LEVELS', 'G', 'STANDARD_GRAVITY', 'RPM_PER_RAD_S',
    'natural_frequency', 'rotating_inertia',
]

#: the thesis's rounded g, used where the thesis expresses accelerations in g [m/s^2]
#: (g-force of Eq. 21 and the figures), so our numbers compare with its numbers
G = 9.81
#: [m/s^2] standard gravity (CGPM 1901, exact): the "g" of accelerometer data sheets
#: (the MMA7361L's mV/g); used by the sensor model and the DAQ conversion
STANDARD_GRAVITY = 9.80665
#: conversion factor rad/s -> rpm
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


class ModelParameterError(ValueError):
    """Invalid model parameter. ``field``, ``value`` and ``allowed`` name the problem."""

    def __init__(self, field: str, value: Any, allowed: str, detail: str = ''):
        self.field = field
        self.value = value
        self.allowed = allowed
        msg = f'invalid {field}={value!r}: allowed {allowed}'
        if detail:
            msg += f' ({detail})'
        super().__init__(msg)


def _check(field_name: str, value, lo=None, hi=None, lo_open=False, hi_open=False,
           unit: str = '') -> float:
    """Validate one finite real scalar inside [lo, hi] (open ends optional)."""
    allowed = _range_text(lo, hi, lo_open, hi_open, unit)
    if isinstance(value, bool):
        raise ModelParameterError(field_name, value, allowed, 'not a number')
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelParameterError(field_name, value, allowed, 'not a number') from None
    if not math.isfinite(v):
        raise ModelParameterError(field_name, value, allowed, 'not finite')
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ModelParameterError(field_name, value, allowed)
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise ModelParameterError(field_name, value, allowed)
    return v


def _check_array(field_name: str, value, lo=None, hi=None, lo_open=False, hi_open=False,
                 unit: str = '') -> np.ndarray:
    """Vectorized version of :func:`_check` (returns a float ndarray)."""
    allowed = _range_text(lo, hi, lo_open, hi_open, unit)
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelParameterError(field_name, value, allowed, 'not a number') from None
    bad = ~np.isfinite(a)
    if lo is not None:
        bad |= (a < lo) | ((a == lo) if lo_open else False)
    if hi is not None:
        bad |= (a > hi) | ((a == hi) if hi_open else False)
    if np.any(bad):
        first = a[bad].flat[0] if a.ndim else float(a)
        raise ModelParameterError(field_name, float(first), allowed,
                                  f'{int(np.count_nonzero(bad))} bad element(s)')
    return a


def _range_text(lo, hi, lo_open, hi_open, unit):
    u = f' {unit}' if unit else ''
    if lo is not None and hi is not None:
        return (f'{lo:g} {"<" if lo_open else "<="} value {"<" if hi_open else "<="} '
                f'{hi:g}{u}, finite')
    if lo is not None:
        return f'value {">" if lo_open else ">="} {lo:g}{u}, finite'
    if hi is not None:
        return f'value {"<" if hi_open else "<="} {hi:g}{u}, finite'
    return 'a finite number'


# ----------------------------------------------------------------------------- motor
#: Table 4 (thesis): Kb = Kt = 0.00135, nu = 1.71e-8, R = 18 ohm (multimeter), J = 5e-9.
TABLE4_RESISTANCE = 18.0
#: Resistance consistent with Table 5 / Figures 11-13 (stall 127 mA at 1.5 V): 1.5/0.127.
TABLE5_RESISTANCE = 1.5 / 0.127


@dataclass(frozen=True)
class MotorParams:
    """SolarBotics pager DC motor (thesis Table 4, R from Table 5; see README).

    Steady electrical state (no inductance), Eq. 13-15 with Kb = Kt (Eq. 14).
    """

    back_emf_constant: float = 0.00135       # Kb [V s/rad], Table 4
    torque_constant: float = 0.00135         # Kt [N m/A], Table 4 (Kt = Kb, Eq. 14)
    viscous_friction: float = 1.71e-8        # nu [N m s/rad], Table 4
    resistance: float = TABLE5_RESISTANCE    # R [ohm]: 11.81 (Table 5), not Table 4's 18
    rotor_inertia: float = 5e-9              # J [kg m^2], Table 4

    def __post_init__(self):
        self.validate()

    def validate(self) -> 'MotorParams':
        _check('back_emf_constant', self.back_emf_constant, 0.0, 1.0, unit='V s/rad')
        _check('torque_constant', self.torque_constant, 0.0, 1.0, unit='N m/A')
        _check('viscous_friction', self.viscous_friction, 0.0, 1.0, unit='N m s/rad')
        _check('resistance', self.resistance, 0.0, 1e6, lo_open=True, unit='ohm')
        _check('rotor_inertia', self.rotor_inertia, 0.0, 1.0, lo_open=True, unit='kg m^2')
        # a driving motor (Kt > 0) needs a falling torque-speed line, else its free speed
        # V Kt/R / (nu + Kb Kt/R) is infinite and no stationary speed exists. Kt = 0 (the
        # torque removed entirely, e.g. energy-conservation checks) stays allowed.
        if self.torque_constant > 0.0 and not (self.speed_damping() > 0.0):
            raise ModelParameterError(
                'viscous_friction', self.viscous_friction,
                'value > 0 N m s/rad when back_emf_constant = 0 and torque_constant > 0',
                'nu + Kb Kt/R = 0: the free speed would be infinite; set viscous_friction '
                'or back_emf_constant > 0')
        return self

    def replace(self, **changes) -> 'MotorParams':
        return dataclasses.replace(self, **changes)

    # Eq. 9 motor torque: tau = V Kt/R - (nu + Kb Kt/R) * omega  (erratum of Eq. 7 fixed)
    def torque_gain(self) -> float:
        """Kt / R [N m/V]: stall torque per volt."""
        return self.torque_constant / self.resistance

    def speed_damping(self) -> float:
        """nu + Kb Kt / R [N m s/rad]: slope of the torque-speed line."""
        return self.viscous_friction + self.back_emf_constant * self.torque_constant / self.resistance

    def torque(self, voltage, omega):
        """Shaft torque tau [N m] at voltage [V] and speed omega [rad/s] (vectorized)."""
        return np.asarray(voltage) * self.torque_gain() - self.speed_damping() * np.asarray(omega)

    def current(self, voltage, omega):
        """Winding current (V - Kb omega) / R [A] (vectorized)."""
        return (np.asarray(voltage) - self.back_emf_constant * np.asarray(omega)) / self.resistance

    def free_speed(self, voltage: float) -> float:
        """Unloaded steady speed V Kt/R / (nu + Kb Kt/R) [rad/s]."""
        return float(voltage) * self.torque_gain() / self.speed_damping()

    def free_current(self, voltage: float) -> float:
        """Current at the free speed [A]."""
        return float(self.current(voltage, self.free_speed(voltage)))

    def stall_current(self, voltage: float) -> float:
        """Current at zero speed V / R [A]."""
        return float(voltage) / self.resistance

    def stall_torque(self, voltage: float) -> float:
        """Torque at zero speed V Kt / R [N m]."""
        return float(voltage) * self.torque_gain()

    def time_constant(self, extra_inertia: float = 0.0) -> float:
        """Mechanical time constant (J + extra) / (nu + Kb Kt/R) [s] (unloaded: extra=0)."""
        return (self.rotor_inertia + extra_inertia) / self.speed_damping()


# ----------------------------------------------------------- derived quantities
def natural_frequency(stiffness, system_mass, off_balance_mass=0.0):
    """sqrt(K / (M + m)) [rad/s] of the vibrating mass (vectorized; ``system_mass`` is M of
    Eq. 9, without m). The one definition behind :meth:`Configuration.natural_frequency`."""
    K = np.asarray(stiffness, dtype=float)
    Mt = np.asarray(system_mass, dtype=float) + np.asarray(off_balance_mass, dtype=float)
    out = np.sqrt(K / Mt)
    return out if out.ndim else float(out)


def rotating_inertia(off_balance_mass, eccentricity, motor: 'MotorParams' = None):
    """m l^2 + J [kg m^2]: inertia of the rotor with its off-balance mass about the shaft
    (vectorized; J from ``motor``, default MotorParams()). The inertia of the averaged speed
    equation (m l^2 + J) dw/dt = drive(w) - H(w) (model-notes section 7)."""
    J = (motor if motor is not None else MotorParams()).rotor_inertia
    out = np.asarray(off_balance_mass, dtype=float) * np.asarray(eccentricity, dtype=float) ** 2 + J
    return out if out.ndim else float(out)


# --------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class Configuration:
    """One operating point of Eq. 9. ``system_mass`` is M of Eq. 9 (excludes m)."""

    voltage: float = 0.75                 # V [V]
    off_balance_mass: float = 1.01e-3     # m [kg]
    eccentricity: float = 2.11e-3         # l [m]
    system_mass: float = 18.387e-3        # M [kg], everything that vibrates except m
    stiffness: float = 1500.0             # K [N/m]
    damping: float = 0.3                  # C [N s/m]
    motor: MotorParams = field(default_factory=MotorParams)

    def __post_init__(self):
        self.validate()

    def validate(self) -> 'Configuration':
        _check('voltage', self.voltage, 0.0, 24.0, unit='V')
        m = _check('off_balance_mass', self.off_balance_mass, 0.0, 1.0, unit='kg')
        l = _check('eccentricity', self.eccentricity, 0.0, 0.1, unit='m')
        if m > 0.0 and l == 0.0:
            raise ModelParameterError('eccentricity', self.eccentricity,
                                      '0 < value <= 0.1 m when off_balance_mass > 0',
                                      'zero eccentricity with a nonzero off-balance mass')
        _check('system_mass', self.system_mass, 0.0, 100.0, lo_open=True, unit='kg')
        _check('stiffness', self.stiffness, 0.0, 1e8, unit='N/m')
        _check('damping', self.damping, 0.0, 1e5, unit='N s/m')
        if not isinstance(self.motor, MotorParams):
            raise ModelParameterError('motor', self.motor, 'a MotorParams instance')
        return self

    def replace(self, **changes) -> 'Configuration':
        """Copy with changed fields (validated)."""
        return dataclasses.replace(self, **changes)

    @property
    def total_mass(self) -> float:
        """M + m [kg]: all vibrating mass."""
        return self.system_mass + self.off_balance_mass

    def natural_frequency(self) -> float:
        """sqrt(K / (M + m)) [rad/s]."""
        return natural_frequency(self.stiffness, self.system_mass, self.off_balance_mass)

    def damping_ratio(self) -> float:
        """C / (2 sqrt(K (M + m))) (Eq. 19); inf when K == 0 and C > 0."""
        d = 2.0 * math.sqrt(self.stiffness * self.total_mass)
        if d == 0.0:
            return math.inf if self.damping > 0 else 0.0
        return self.damping / d

    def rotating_inertia(self) -> float:
        """m l^2 + J [kg m^2]."""
        return rotating_inertia(self.off_balance_mass, self.eccentricity, self.motor)

    def free_speed(self) -> float:
        """Unloaded motor speed at this voltage [rad/s]."""
        return self.motor.free_speed(self.voltage)

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return d

    @staticmethod
    def with_damping_ratio(damping_ratio: float, **fields) -> 'Configuration':
        """Build a Configuration from a damping ratio instead of C (C = 2 z sqrt(K (M+m)))."""
        z = _check('damping_ratio', damping_ratio, 0.0, 100.0)
        base = Configuration(**{**fields, 'damping': 0.0})
        return base.replace(damping=2.0 * z * math.sqrt(base.stiffness * base.total_mass))


# -------------------------------------------------------------------------- beam
#: Thirteen beam stiffness levels [N/m] (section 2.3.2.1).
STIFFNESS_LEVELS = (250.0, 500.0, 625.0, 750.0, 1000.0, 1500.0, 3000.0, 4500.0, 6000.0,
                    7500.0, 9000.0, 10500.0, 12000.0)
#: Table 6 beam total mass [kg] per level (header "10,000" read as 10,500, see README).
TABLE6_MASS = (34.7e-3, 31.5e-3, 30.7e-3, 30.0e-3, 29.0e-3, 27.8e-3, 26.1e-3, 25.2e-3,
               24.7e-3, 24.4e-3, 24.1e-3, 23.8e-3, 23.6e-3)
#: Figure 19 damping ratio knots (documented reconstruction of the curve's shape: 0.039 at
#: 250 N/m, dip near 1500 N/m, flat 0.019 from 6000 N/m; see README).
FIG19_DAMPING_RATIO = (0.039, 0.034, 0.031, 0.029, 0.025, 0.020, 0.024, 0.021, 0.019,
                       0.019, 0.019, 0.019, 0.019)


@dataclass(frozen=True)
class BeamParams:
    """Brass cantilever of the beam experiment (section 2.3.2, Eq. 16, Table 6, Fig. 19)."""

    youngs_modulus: float = 95753.28e6   # E [Pa]
    width: float = 25.6e-3               # w [m]
    thickness: float = 1.61e-3           # h [m]
    density: float = 8500.0              # [kg/m^3]
    stiffness_levels: Tuple[float, ...] = STIFFNESS_LEVELS
    table_mass: Tuple[float, ...] = TABLE6_MASS
    damping_ratio_knots: Tuple[float, ...] = FIG19_DAMPING_RATIO
    #: Table 6 "total mass" counts the off-balance load (section 2.3.2.2); True: M = Table 6 - m
    table_includes_off_balance_mass: bool = True

    def __post_init__(self):
        _check('youngs_modulus', self.youngs_modulus, 0.0, 1e13, lo_open=True, unit='Pa')
        _check('width', self.width, 0.0, 1.0, lo_open=True, unit='m')
        _check('thickness', self.thickness, 0.0, 1.0, lo_open=True, unit='m')
        _check('density', self.density, 0.0, 1e5, lo_open=True, unit='kg/m^3')
        k = _check_array('stiffness_levels', self.stiffness_levels, 0.0, lo_open=True, unit='N/m')
        _check_array('table_mass', self.table_mass, 0.0, 100.0, lo_open=True, unit='kg')
        _check_array('damping_ratio_knots', self.damping_ratio_knots, 0.0, 10.0)
        if not (len(k) == len(self.table_mass) == len(self.damping_ratio_knots)) or np.any(np.diff(k) <= 0):
            raise ModelParameterError('stiffness_levels', self.stiffness_levels,
                                      'strictly increasing, same length as table_mass and damping_ratio_knots')

    @property
    def flexural_factor(self) -> float:
        """E w h^3 / 4 [N m^2]: K = factor / L^3 (Eq. 16)."""
        return self.youngs_modulus * self.width * self.thickness ** 3 / 4.0

    def stiffness_from_span(self, span):
        """Eq. 16: K = E w h^3 / (4 L^3) [N/m] for span L [m] (vectorized)."""
        L = _check_array('span', span, 0.0, 10.0, lo_open=True, unit='m')
        return self.flexural_factor / L ** 3

    def span_from_stiffness(self, stiffness):
        """Inverse of Eq. 16: L = (E w h^3 / (4 K))^(1/3) [m] (vectorized)."""
        K = _check_array('stiffness', stiffness, 0.0, 1e8, lo_open=True, unit='N/m')
        return np.cbrt(self.flexural_factor / K)

    def total_mass(self, stiffness):
        """Table 6 beam total mass [kg] at stiffness K, including the off-balance load.

        Interpolated (and extrapolated) linearly in K^(-1/3), i.e. linearly in the span,
        as the beam's equivalent mass grows with its length."""
        K = _check_array('stiffness', stiffness, 0.0, 1e8, lo_open=True, unit='N/m')
        u = np.asarray(self.stiffness_levels) ** (-1.0 / 3.0)
        mass = np.asarray(self.table_mass)
        order = np.argsort(u)
        u, mass = u[order], mass[order]
        x = K ** (-1.0 / 3.0)
        out = np.interp(x, u, mass)
        lo = x < u[0]
        hi = x > u[-1]
        out = np.where(lo, mass[0] + (x - u[0]) * (mass[1] - mass[0]) / (u[1] - u[0]), out)
        out = np.where(hi, mass[-1] + (x - u[-1]) * (mass[-1] - mass[-2]) / (u[-1] - u[-2]), out)
        return out if np.ndim(stiffness) else float(out)

    def system_mass(self, stiffness, off_balance_mass: float = 0.0):
        """M of Eq. 9 [kg]: Table 6 mass minus the off-balance mass m (when the table
        includes it, the default). With the default m = 0 this is the Table 6 value."""
        m = _check('off_balance_mass', off_balance_mass, 0.0, 1.0, unit='kg')
        tm = self.total_mass(stiffness)
        M = tm - m if self.table_includes_off_balance_mass else tm
        if np.any(np.asarray(M) <= 0):
            raise ModelParameterError('off_balance_mass', off_balance_mass,
                                      'smaller than the Table 6 mass')
        return M

    def damping_ratio(self, stiffness):
        """Figure 19 damping ratio at K: piecewise linear in log10(K) through the knots,
        constant beyond the first and last levels (vectorized)."""
        K = _check_array('stiffness', stiffness, 0.0, 1e8, lo_open=True, unit='N/m')
        z = np.interp(np.log10(K), np.log10(self.stiffness_levels), self.damping_ratio_knots)
        return z if np.ndim(stiffness) else float(z)

    def damping(self, stiffness, mass):
        """Eq. 19: C = 2 zeta(K) sqrt(K M) [N s/m] with M the vibrating mass [kg]."""
        K = np.asarray(stiffness, dtype=float)
        Mv = _check_array('mass', mass, 0.0, 100.0, lo_open=True, unit='kg')
        c = 2.0 * np.asarray(self.damping_ratio(stiffness)) * np.sqrt(K * Mv)
        return c if (np.ndim(stiffness) or np.ndim(mass)) else float(c)


# -------------------------------------------------------------------------- ring
@dataclass(frozen=True)
class RingParams:
    """Ring worn on the index finger (sections 2.2.1-2.2.3, Table 1, Figure 5)."""

    motor_mass: float = 2.4e-3            # M_DC [kg], Table 1
    ring_mass: float = 12.0e-3            # M_Ring [kg], Table 1
    finger_mass: float = 6.9e-3           # M_Finger [kg], Table 1
    finger_mass_factor: float = 0.23      # Eq. 11 cantilever kinetic-energy equivalence
    skin_mass: float = 2.4e-3             # M_2 [kg], section 2.2.2
    skin_stiffness_range: Tuple[float, float] = (25.0, 4200.0)    # N/m, NFL 0 -> 1
    muscle_stiffness_range: Tuple[float, float] = (1.0, 816.1)    # N/m, Figure 5
    skin_damping_range: Tuple[float, float] = (1.0, 17.0)         # N s/m, section 2.2.2
    full_scale_force: float = 8.0         # grip force at NFL = 1 [N] (section 3.2.3)

    def __post_init__(self):
        for name in ('motor_mass', 'ring_mass', 'finger_mass', 'skin_mass'):
            _check(name, getattr(self, name), 0.0, 10.0, unit='kg')
        _check('finger_mass_factor', self.finger_mass_factor, 0.0, 1.0)
        _check('full_scale_force', self.full_scale_force, 0.0, 1e4, lo_open=True, unit='N')
        for name, unit in (('skin_stiffness_range', 'N/m'), ('muscle_stiffness_range', 'N/m'),
                           ('skin_damping_range', 'N s/m')):
            lo, hi = getattr(self, name)
            _check(name + '[0]', lo, 0.0, 1e8, unit=unit)
            _check(name + '[1]', hi, lo, 1e8, unit=unit)
        if self.system_mass <= 0:
            raise ModelParameterError('motor_mass', self.motor_mass, 'total system mass > 0')

    @property
    def system_mass(self) -> float:
        """M of Eq. 9 [kg] = M_DC + M_Ring + 0.23 M_Finger + M_skin (Eq. 11-12), without m."""
        return (self.motor_mass + self.ring_mass + self.finger_mass_factor * self.finger_mass
                + self.skin_mass)

    @staticmethod
    def _nfl(nfl):
        a = _check_array('nfl', nfl, 0.0, 1.0, unit='(fraction)')
        return a

    @staticmethod
    def _lin(rng, nfl):
        lo, hi = rng
        out = lo + (hi - lo) * RingParams._nfl(nfl)
        return out if np.ndim(nfl) else float(out)

    def skin_stiffness(self, nfl):
        """Skin stiffness [N/m], linear in NFL (fraction 0..1)."""
        return self._lin(self.skin_stiffness_range, nfl)

    def muscle_stiffness(self, nfl):
        """Muscle stiffness [N/m], linear in NFL (Figure 5, subject B of [4])."""
        return self._lin(self.muscle_stiffness_range, nfl)

    def stiffness(self, nfl):
        """Total stiffness K = K_skin + K_muscle [N/m] (in parallel)."""
        lo = self.skin_stiffness_range[0] + self.muscle_stiffness_range[0]
        hi = self.skin_stiffness_range[1] + self.muscle_stiffness_range[1]
        return self._lin((lo, hi), nfl)

    def skin_damping(self, nfl):
        """Skin damping C [N s/m], linear in NFL."""
        return self._lin(self.skin_damping_range, nfl)

    damping = skin_damping

    def nfl_from_stiffness(self, stiffness):
        """Inverse of :meth:`stiffness` (linear, not clipped: values outside the ring's
        stiffness range give NFL outside 0..1)."""
        K = _check_array('stiffness', stiffness, 0.0, 1e8, unit='N/m')
        lo = self.skin_stiffness_range[0] + self.muscle_stiffness_range[0]
        hi = self.skin_stiffness_range[1] + self.muscle_stiffness_range[1]
        out = (K - lo) / (hi - lo)
        return out if np.ndim(stiffness) else float(out)

    def nfl_from_muscle_stiffness(self, muscle_stiffness):
        K = _check_array('muscle_stiffness', muscle_stiffness, 0.0, 1e8, unit='N/m')
        lo, hi = self.muscle_stiffness_range
        out = (K - lo) / (hi - lo)
        return out if np.ndim(muscle_stiffness) else float(out)

    def grip_force(self, nfl):
        """Grip force [N] = NFL * full_scale_force (force linear in stiffness, [4])."""
        out = self._nfl(nfl) * self.full_scale_force
        return out if np.ndim(nfl) else float(out)

    def nfl_from_grip_force(self, force):
        """NFL fraction from a grip force [N] (linear, not clipped)."""
        F = _check_array('grip_force', force, -1e6, 1e6, unit='N')
        out = F / self.full_scale_force
        return out if np.ndim(force) else float(out)


#: Table 3 off-balance settings: {setting: (off_balance_mass [kg], eccentricity [m])}
OFF_BALANCE_SETTINGS = {1: (1.89e-3, 4.25e-3), 2: (1.01e-3, 2.11e-3)}
