"""ROS-free simulated rigs of the thesis (section 2.3): the cantilever beam and the ring.

A rig owns a model :class:`~ring_sensor_sim.model.Simulator`, the parameters a user turns
(voltage, off-balance load, stiffness or span / force level, damping, motor constants,
sensor settings), the active schedule and the :class:`~ring_sensor_sim.sensor.SensorModel`,
and produces one plain-data :class:`RigChunk` per :meth:`Rig.step`: accelerometer samples,
motor state and ground truth at ``state_rate``, schedule progress, with gap-free sample
bookkeeping. The ROS nodes (``ring_sensor_sim.nodes``) and offline experiment runners use
it the same way::

    from ring_sensor_sim.rig import BeamRig
    rig = BeamRig(sample_rate=10_000.0)
    rig.load_preset('beam_levels')           # 13 stiffness levels, 10 s each
    for chunk in rig.run(130.0):             # faster than real time
        chunk.accel.z, chunk.truth.stiffness, chunk.motor.angular_velocity, ...

Timing: sample ``i`` (``first_sample_index + k`` of a chunk) is at simulated time
``i / sample_rate`` [s] from the rig's start; chunks are consecutive, never overlap and
never skip. Motor state and ground truth are taken at the samples whose index is a
multiple of ``sample_rate / state_rate``; their ``sequence`` is that index divided by
the decimation, so they are gap-free too.

Physics comes only from :mod:`ring_sensor_sim.model`: the beam's configuration at a
stiffness is :meth:`BeamExperiment.configuration` (Table 6 mass, Figure 19 damping, Eq. 16
span), the ring's is :meth:`RingExperiment.configuration` (Figure 5 stiffness and skin
damping from the normalized force level). Parameter changes take effect at the start of the
next chunk and continue from the current mechanical state.

Bad values raise :class:`~ring_sensor_sim.model.ModelParameterError` naming the field, the
value and the allowed range (or the inconsistency).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Dict, Iterator, List, Optional, Sequence

import numpy as np

from .model import (STIFFNESS_LEVELS, BeamParams, Configuration, ModelParameterError,
                    MotorParams, RingParams, Schedule, SimChunk, Simulator)
from .model.presets import BeamExperiment, RingExperiment
from .sensor import AccelReading, SensorConfig, SensorModel

__all__ = ['ParamSpec', 'PARAMETERS', 'parameter_specs', 'MotorSamples', 'TruthSamples',
           'ScheduleState', 'RigChunk', 'Rig', 'BeamRig', 'RingRig', 'PRESETS',
           'ModelParameterError']

_CFG = Configuration()
_MOTOR = MotorParams()
_SENSOR = SensorConfig()
_TWO_PI = 2.0 * math.pi


# ------------------------------------------------------------------ parameter table
@dataclass(frozen=True)
class ParamSpec:
    """One user parameter of a rig (also a ROS parameter of the nodes, same name).

    ``kind`` is 'float', 'int', 'bool' or 'str'; ``lo``/``hi`` the allowed range (floats
    and ints); ``choices`` the allowed values (str, or numbers with a discrete set);
    ``read_only`` marks structural parameters fixed at construction."""

    name: str
    kind: str
    default: Any
    unit: str
    description: str
    lo: Optional[float] = None
    hi: Optional[float] = None
    choices: Optional[tuple] = None
    read_only: bool = False
    rigs: tuple = ('beam', 'ring')

    def allowed(self) -> str:
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        u = f' {self.unit}' if self.unit and self.unit != '1' else ''
        if self.kind == 'bool':
            return 'true or false'
        if self.kind == 'str':
            return 'a string'
        kind = 'integer' if self.kind == 'int' else 'finite number'
        return f'{kind} {self.lo:g} <= value <= {self.hi:g}{u}'

    def check(self, value):
        """Return the value converted to the parameter's type or raise."""
        if self.kind == 'bool':
            if not isinstance(value, (bool, np.bool_)):
                raise ModelParameterError(self.name, value, self.allowed(), 'wrong type')
            return bool(value)
        if self.kind == 'str':
            if not isinstance(value, str):
                raise ModelParameterError(self.name, value, self.allowed(), 'wrong type')
            if self.choices is not None and value not in self.choices:
                raise ModelParameterError(self.name, value, self.allowed())
            return value
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                         np.floating)):
            raise ModelParameterError(self.name, value, self.allowed(), 'wrong type')
        if self.kind == 'int':
            if isinstance(value, (float, np.floating)) and not float(value).is_integer():
                raise ModelParameterError(self.name, value, self.allowed(), 'not an integer')
            v = int(value)
        else:
            v = float(value)
            if not math.isfinite(v):
                raise ModelParameterError(self.name, value, self.allowed(), 'not finite')
        if self.choices is not None:
            if v not in self.choices:
                raise ModelParameterError(self.name, value, self.allowed())
        elif (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise ModelParameterError(self.name, value, self.allowed())
        return v


def _motor_specs():
    units = {'back_emf_constant': ('V s/rad', 'back-EMF constant Kb (thesis Table 4)', 0.0, 1.0),
             'torque_constant': ('N m/A', 'torque constant Kt (Table 4; Eq. 14: Kt = Kb)', 0.0, 1.0),
             'viscous_friction': ('N m s/rad', 'viscous friction nu (Table 4)', 0.0, 1.0),
             'resistance': ('ohm', 'winding resistance R (11.81 from Table 5; Table 4 says 18)',
                            1e-3, 1e6),
             'rotor_inertia': ('kg m^2', 'rotor inertia J (Table 4)', 1e-15, 1.0)}
    return [ParamSpec(f'motor.{k}', 'float', getattr(_MOTOR, k), u, f'[{u}] {d}', lo, hi)
            for k, (u, d, lo, hi) in units.items()]


def _sensor_specs():
    s = _SENSOR
    return [
        ParamSpec('sensor.enabled', 'bool', s.enabled, '',
                  'measurement model on (range, noise, bandwidth, DAQ quantization, strobe); '
                  'false = ideal: exact acceleration and speed'),
        ParamSpec('sensor.axes', 'str', s.axes, '',
                  "accelerometer axes wired to the DAQ (subset of 'xyz'); others publish empty "
                  'arrays', read_only=True),
        ParamSpec('sensor.vibration_axis', 'str', None, '',
                  "accelerometer axis aligned with the vibration (beam 'z', section 2.3.2; "
                  "ring 'x', section 2.3.3.1)", choices=('x', 'y', 'z')),
        ParamSpec('sensor.range_g', 'float', s.range_g, 'g',
                  '[g] MMA7361L g-Select range: 1.5 (800 mV/g) or 6 (206 mV/g); readings clip at '
                  '+-range', 1.5, 6.0, choices=(1.5, 6.0)),
        ParamSpec('sensor.noise_density', 'float', s.noise_density, 'm/s^2/sqrt(Hz)',
                  '[m/s^2/sqrt(Hz)] accelerometer noise density (MMA7361L: 350 ug/sqrt(Hz))',
                  0.0, 1.0),
        ParamSpec('sensor.bandwidth_xy', 'float', s.bandwidth_xy, 'Hz',
                  '[Hz] low-pass bandwidth of the x and y axes (MMA7361L: 400; 0 = none)', 0.0, 1e5),
        ParamSpec('sensor.bandwidth_z', 'float', s.bandwidth_z, 'Hz',
                  '[Hz] low-pass bandwidth of the z axis (MMA7361L: 300; 0 = none)', 0.0, 1e5),
        ParamSpec('sensor.filter_order', 'int', s.filter_order, '1',
                  'order of the accelerometer low-pass (1 = single pole, 2 = Butterworth)', 1, 2),
        ParamSpec('sensor.zero_g_voltage', 'float', s.zero_g_voltage, 'V',
                  '[V] accelerometer zero-g output (MMA7361L: Vdd/2 = 1.65)', -10.0, 10.0),
        ParamSpec('sensor.daq_bits', 'int', s.daq_bits, 'bit',
                  '[bit] DAQ resolution (NI USB-6009: 13 single-ended, 14 differential; 0 = none)',
                  0, 24),
        ParamSpec('sensor.daq_input_range', 'float', s.daq_input_range, 'V',
                  '[V] DAQ input range +-value (USB-6009 single-ended: 10); readings at a rail '
                  'count as saturated', 0.01, 100.0),
        ParamSpec('sensor.strobe_enabled', 'bool', s.strobe_enabled, '',
                  'motor_state speed from a stroboscope reading (false: exact speed)'),
        ParamSpec('sensor.strobe_rate', 'float', s.strobe_rate, 'Hz',
                  '[Hz] stroboscope readings per second', 0.01, 1e4),
        ParamSpec('sensor.strobe_noise', 'float', s.strobe_noise, '1',
                  '[1] relative standard deviation of a stroboscope reading', 0.0, 1.0),
        ParamSpec('sensor.seed', 'int', s.seed, '1', 'seed of the sensor noise (reproducible)',
                  0, 2 ** 31 - 1, read_only=True),
    ]


#: Every user parameter of the rigs; ``rigs`` says which rig has it.
PARAMETERS: List[ParamSpec] = [
    ParamSpec('sample_rate', 'float', 10_000.0, 'Hz',
              '[Hz] accelerometer (DAQ) sample rate; the model is integrated at this rate with '
              'substeps', 1.0, 1e6, read_only=True),
    ParamSpec('chunk_size', 'int', 0, 'samples',
              '[samples] accelerometer samples per chunk (0 = sample_rate / 20, i.e. 20 chunks/s)',
              0, 10_000_000, read_only=True),
    ParamSpec('state_rate', 'float', 100.0, 'Hz',
              '[Hz] rate of motor_state and ground_truth (sample_rate must be an integer '
              'multiple)', 1.0, 1e6, read_only=True),
    ParamSpec('voltage', 'float', _CFG.voltage, 'V', '[V] motor supply voltage (the power-supply '
              'knob, section 2.3.1.1)', 0.0, 24.0),
    ParamSpec('off_balance_mass', 'float', _CFG.off_balance_mass, 'kg',
              '[kg] off-balance mass m (Table 3: setting #2 = 1.01 g, #1 = 1.89 g)', 0.0, 1.0),
    ParamSpec('eccentricity', 'float', _CFG.eccentricity, 'm',
              '[m] eccentricity l of the off-balance mass (Table 3: 2.11 mm, 4.25 mm)', 0.0, 0.1),
    ParamSpec('system_mass', 'float', 0.0, 'kg',
              '[kg] vibrating mass M of Eq. 9 without m; 0 = model (beam: Table 6 at the '
              'stiffness minus m; ring: Eq. 11-12)', 0.0, 100.0),
    ParamSpec('stiffness', 'float', STIFFNESS_LEVELS[0], 'N/m',
              '[N/m] beam stiffness K (ignored while span_length > 0)', 1e-3, 1e8, rigs=('beam',)),
    ParamSpec('span_length', 'float', 0.0, 'm',
              '[m] beam span L; > 0 sets K = E w h^3 / (4 L^3) (Eq. 16); 0 = use stiffness',
              0.0, 10.0, rigs=('beam',)),
    ParamSpec('normalized_force_level', 'float', 0.0, '1',
              '[1] grip normalized force level NFL 0..1; sets skin + muscle stiffness and skin '
              'damping (Figure 5)', 0.0, 1.0, rigs=('ring',)),
    ParamSpec('full_scale_force', 'float', RingParams().full_scale_force, 'N',
              '[N] grip force at normalized force level 1 (section 3.2.3; the load-cell '
              'handgrip reads NFL x this): ground_truth.grip_force and handgrip/wrench',
              1e-3, 1e4, rigs=('ring',)),
    ParamSpec('damping_mode', 'str', 'model', '',
              "where damping C comes from: 'model' (beam: Figure 19 damping ratio, Eq. 19; "
              "ring: skin damping of the NFL), 'damping' (the damping parameter) or "
              "'damping_ratio' (C = 2 zeta sqrt(K (M + m)))",
              choices=('model', 'damping', 'damping_ratio')),
    ParamSpec('damping', 'float', _CFG.damping, 'N s/m',
              "[N s/m] damping C (used when damping_mode = 'damping')", 0.0, 1e5),
    ParamSpec('damping_ratio', 'float', 0.02, '1',
              "[1] damping ratio zeta (used when damping_mode = 'damping_ratio')", 0.0, 100.0),
] + _motor_specs() + _sensor_specs()

_STRUCTURAL = ('sample_rate', 'chunk_size', 'state_rate', 'sensor.axes', 'sensor.seed')


def parameter_specs(kind: str) -> List[ParamSpec]:
    """The parameters of rig ``kind`` ('beam' or 'ring') with that rig's defaults."""
    out = []
    for p in PARAMETERS:
        if kind not in p.rigs:
            continue
        if p.name == 'sensor.vibration_axis':
            p = dataclasses.replace(p, default='z' if kind == 'beam' else 'x')
        out.append(p)
    return out


# ------------------------------------------------------------------- plain outputs
@dataclass
class MotorSamples:
    """Motor state at the state-rate samples of a chunk (arrays of equal length)."""

    sequence: np.ndarray                  # uint64, +1 per state sample since the start
    sample_index: np.ndarray              # int64, index of the accel sample it belongs to
    t: np.ndarray                         # s, simulated time
    angular_velocity: np.ndarray          # rad/s, as measured (strobe) or exact
    angular_velocity_variance: np.ndarray  # rad^2/s^2; 0 exact, -1 unknown
    angular_velocity_truth: np.ndarray    # rad/s, exact
    angle: np.ndarray                     # rad, wrapped to [0, 2 pi)
    voltage: np.ndarray                   # V
    current: np.ndarray                   # A
    torque: np.ndarray                    # N m
    #: speed from the stroboscope (sensor model and strobe on): the rig has no encoder or
    #: torque sensor, so a message leaves angle and torque unmeasured (NaN)
    strobe: bool = False

    def __len__(self):
        return self.t.shape[0]


@dataclass
class TruthSamples:
    """Ground truth at the same samples as :class:`MotorSamples` (GroundTruth fields)."""

    sequence: np.ndarray
    sample_index: np.ndarray
    t: np.ndarray                         # s
    stiffness: np.ndarray                 # N/m, total K used by the model
    skin_stiffness: np.ndarray            # N/m (ring; NaN for the beam)
    muscle_stiffness: np.ndarray          # N/m (ring; NaN for the beam)
    damping: np.ndarray                   # N s/m
    damping_ratio: np.ndarray             # 1, Configuration.damping_ratio()
    system_mass: np.ndarray               # kg, M of Eq. 9
    normalized_force_level: np.ndarray    # 1 (ring; NaN for the beam)
    grip_force: np.ndarray                # N (ring; NaN for the beam)
    span_length: np.ndarray               # m (beam, Eq. 16; NaN for the ring)

    def __len__(self):
        return self.t.shape[0]


@dataclass
class ScheduleState:
    """Schedule progress (ScheduleProgress fields) at the end of a chunk."""

    name: str = ''
    loaded: bool = False
    running: bool = False
    repeat: bool = False
    elapsed: float = 0.0                  # s within the current cycle
    duration: float = 0.0                 # s of one cycle
    segment_index: int = 0
    segment_count: int = 0
    cycle: int = 0
    stiffness: float = math.nan           # N/m commanded now
    damping: float = math.nan             # N s/m commanded now
    normalized_force_level: float = math.nan


@dataclass
class RigChunk:
    """Everything one :meth:`Rig.step` produced."""

    sequence: int                         # chunk counter, +1 per chunk
    first_sample_index: int               # index of the chunk's first sample
    sample_rate: float                    # Hz
    t0: float                             # s, simulated time of the first sample
    accel: AccelReading                   # x, y, z [m/s^2] float32, range, saturated_count
    motor: MotorSamples
    truth: TruthSamples
    progress: ScheduleState
    sim: SimChunk                         # the model's raw output for these samples

    def __len__(self):
        return len(self.sim)

    @property
    def duration(self) -> float:
        return len(self) / self.sample_rate


# ------------------------------------------------------------------------ schedules
@dataclass
class _LoadedSchedule:
    name: str
    quantity: str                  # 'stiffness' (beam) or 'normalized_force_level' (ring)
    value: Schedule                # of `quantity`
    damping: Optional[Schedule]    # explicit damping [N s/m] or None (damping_mode)
    running: bool = False
    played: int = 0                # samples of schedule time played (all cycles)
    elapsed: float = 0.0           # s = played / sample_rate (exact on the sample grid)

    @property
    def duration(self) -> float:
        return self.value.duration

    @property
    def linear(self) -> bool:
        return self.value.interpolation == 'linear'

    def finished(self) -> bool:
        return self.value.finished(self.elapsed)

    def knots(self):
        return self.value.times


#: Presets of :meth:`Rig.load_preset` per rig kind: name -> description.
PRESETS = {
    'beam': {'beam_levels': 'the 13 stiffness levels of section 2.3.2.1 (250 ... 12,000 N/m), '
                            'each held 10 s, from long spans to short ones (130 s)'},
    'ring': {'ring_grip': 'one squeeze of the handgrip (section 2.3.3.1): NFL rising linearly '
                          '0 -> 100 % over 4 s, holding 2 s, relaxing to 0 over 4 s (10 s)'},
}
#: the thesis records 10 s per stiffness level (section 2.3.2.1) and per squeeze (2.3.3.1)
_RECORD = 10.0


# ------------------------------------------------------------------------------ rig
class Rig:
    """Base of :class:`BeamRig` and :class:`RingRig` (not used directly).

    Args:
        params: initial values of any :data:`PARAMETERS` of this rig (others default).
        **kwargs: same, as keywords (``sample_rate=20000.0``; dotted names via ``params``).
    """

    kind = ''

    def __init__(self, params: Optional[Dict[str, Any]] = None, **kwargs):
        self._specs = {p.name: p for p in parameter_specs(self.kind)}
        values = {n: p.default for n, p in self._specs.items()}
        given = dict(params or {})
        given.update(kwargs)
        unknown = sorted(set(given) - set(values))
        if unknown:
            raise ModelParameterError(unknown[0], given[unknown[0]],
                                      'one of ' + ', '.join(sorted(values)), 'unknown parameter')
        for n, v in given.items():
            values[n] = self._specs[n].check(v)
        self._values = values
        self._cache = {}
        fs = values['sample_rate']
        self._fs = fs
        decim = fs / values['state_rate']
        if abs(decim - round(decim)) > 1e-9 * decim or round(decim) < 1:
            raise ModelParameterError('state_rate', values['state_rate'],
                                      f'sample_rate / state_rate a positive integer '
                                      f'(sample_rate = {fs:g} Hz)')
        self._decim = int(round(decim))
        n = values['chunk_size'] or max(1, int(fs // 20))
        self._chunk = int(n)
        self._params_state = self._derive(values)     # validates via the model
        self._sensor = SensorModel(self._sensor_config(values), fs)
        self._sim = Simulator(self._configuration(self._params_state, None, 0.0), fs)
        self._sequence = 0
        self._index = 0
        self._schedule: Optional[_LoadedSchedule] = None
        self._last_cfg = None

    # ------------------------------------------------------------ properties
    @property
    def sample_rate(self) -> float:
        """[Hz] accelerometer sample rate."""
        return self._fs

    @property
    def chunk_size(self) -> int:
        """Samples per chunk."""
        return self._chunk

    @property
    def chunk_duration(self) -> float:
        """[s] simulated time per chunk."""
        return self._chunk / self._fs

    @property
    def state_rate(self) -> float:
        """[Hz] rate of motor state and ground truth."""
        return self._fs / self._decim

    @property
    def decimation(self) -> int:
        """Accel samples per state sample."""
        return self._decim

    @property
    def sample_index(self) -> int:
        """Index of the next sample to be produced (= samples produced so far)."""
        return self._index

    @property
    def sequence(self) -> int:
        """Sequence number the next chunk will carry."""
        return self._sequence

    @property
    def time(self) -> float:
        """[s] simulated time of the next sample."""
        return self._index / self._fs

    @property
    def simulator(self) -> Simulator:
        """The model integrator (read it; change parameters through :meth:`set_parameters`)."""
        return self._sim

    @property
    def sensor(self) -> SensorModel:
        return self._sensor

    @property
    def parameters(self) -> Dict[str, Any]:
        """Current parameter values (a copy)."""
        return dict(self._values)

    @property
    def configuration(self) -> Configuration:
        """The model Configuration the next chunk starts with."""
        return self._config_now()

    def specs(self) -> List[ParamSpec]:
        """This rig's parameter table (names, types, units, ranges, defaults)."""
        return list(self._specs.values())

    # ------------------------------------------------------------ parameters
    def check_parameters(self, changes: Dict[str, Any]) -> Dict[str, Any]:
        """Validate a set of changes as one atomic update; return the converted changes.

        Raises ModelParameterError (field, value, allowed) for an unknown name, a read-only
        parameter, a wrong type, NaN, a value out of range or an inconsistent combination
        (e.g. ``stiffness`` while ``span_length`` > 0). Nothing is applied."""
        conv = {}
        for n, v in changes.items():
            spec = self._specs.get(n)
            if spec is None:
                raise ModelParameterError(n, v, 'one of ' + ', '.join(sorted(self._specs)),
                                          'unknown parameter')
            conv[n] = spec.check(v)
            if spec.read_only and conv[n] != self._values[n]:
                raise ModelParameterError(n, v, f'{self._values[n]!r} (read-only: fixed at start)')
        merged = dict(self._values)
        merged.update(conv)
        self._check_combination(conv, merged)
        self._derive(merged)
        self._sensor_config(merged).validate(self._fs)
        return conv

    def set_parameters(self, changes: Dict[str, Any] = None, **kwargs) -> Dict[str, Any]:
        """Validate (see :meth:`check_parameters`) and apply; effective from the next chunk,
        continuing from the current state. Setting the beam's ``stiffness``/``span_length``
        or the ring's ``normalized_force_level`` unloads a schedule (manual control)."""
        changes = dict(changes or {})
        changes.update(kwargs)
        conv = self.check_parameters(changes)
        self._values.update(conv)
        self._params_state = self._derive(self._values)
        if any(n.startswith('sensor.') for n in conv):
            self._sensor.configure(self._sensor_config(self._values))
        if self._schedule is not None and set(conv) & set(self._manual_keys()):
            self._schedule = None
        return conv

    def _manual_keys(self):
        return ()

    def _check_combination(self, changes, merged):
        pass

    def _sensor_config(self, v) -> SensorConfig:
        return SensorConfig(**{k[len('sensor.'):]: v[k] for k in v if k.startswith('sensor.')})

    def _derive(self, v) -> dict:
        """Model objects of a parameter set (validated by the model)."""
        motor = MotorParams(**{k[len('motor.'):]: v[k] for k in v if k.startswith('motor.')})
        base = Configuration(voltage=v['voltage'], off_balance_mass=v['off_balance_mass'],
                             eccentricity=v['eccentricity'], motor=motor)
        d = {'motor': motor, 'base': base}
        d['experiment'] = self._experiment(v, motor)
        # a configuration at the manual operating point validates the whole set
        self._configuration(d, None, 0.0, values=v)
        return d

    # --------------------------------------------------------- configuration
    def _experiment(self, v, motor):
        raise NotImplementedError

    def _configuration(self, d, sched, tau, values=None) -> Configuration:
        """Configuration at schedule time ``tau`` (or of the parameters, no schedule),
        memoized per parameter set (step schedules and constant parameters hit the cache)."""
        v = values if values is not None else self._values
        q, damping = self._point(sched, tau, v)
        if values is not None:
            return self._build(d, q, damping, v)
        key = (id(d), q, damping)
        cfg = self._cache.get(key)
        if cfg is None:
            if len(self._cache) > 256:
                self._cache.clear()
            cfg = self._cache[key] = self._build(d, q, damping, v)
        return cfg

    def _point(self, sched, tau, v):
        """(stiffness or NFL, explicit damping or None) at schedule time tau."""
        if sched is None:
            return self._manual_point(v), None
        damping = float(sched.damping.value_at(tau)) if sched.damping is not None else None
        return float(sched.value.value_at(tau)), damping

    def _manual_point(self, v):
        raise NotImplementedError

    def _build(self, d, q, damping, v) -> Configuration:
        raise NotImplementedError

    def _apply_damping(self, cfg: Configuration, v, damping_override) -> Configuration:
        if damping_override is not None:
            return cfg.replace(damping=float(damping_override))
        mode = v['damping_mode']
        if mode == 'damping':
            return cfg.replace(damping=v['damping'])
        if mode == 'damping_ratio':
            fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
            return Configuration.with_damping_ratio(v['damping_ratio'], **fields)
        return cfg

    def _config_now(self) -> Configuration:
        s = self._schedule
        return self._configuration(self._params_state, s, s.elapsed if s else 0.0)

    # -------------------------------------------------------------- schedules
    def load_schedule(self, times: Sequence[float], stiffness: Sequence[float] = (),
                      damping: Sequence[float] = (), normalized_force_level: Sequence[float] = (),
                      interpolation: str = 'step', repeat: bool = False, hold_last: float = 0.0,
                      start: bool = True, name: str = 'custom') -> float:
        """Load a schedule (LoadSchedule.srv semantics); returns the cycle duration [s].

        ``times`` [s] from the schedule start, strictly increasing, first 0; ``stiffness``
        [N/m] or (ring only) ``normalized_force_level`` [0..1] per knot; ``damping``
        [N s/m] per knot or empty (= damping_mode). ``interpolation`` 'step' or 'linear'.
        The schedule starts at once if ``start``, else on :meth:`start`. Replaces any
        previous schedule; on error nothing changes."""
        t = np.asarray(times, dtype=float).ravel()
        if t.size == 0:
            raise ModelParameterError('times', list(times), 'at least one breakpoint')
        if not np.all(np.isfinite(t)) or t[0] != 0.0:
            raise ModelParameterError('times', t.tolist(), 'finite, first breakpoint 0 s')
        if np.any(np.diff(t) <= 0):
            raise ModelParameterError('times', t.tolist(), 'strictly increasing')
        if interpolation not in ('step', 'linear'):
            raise ModelParameterError('interpolation', interpolation, "'step' or 'linear'")
        if isinstance(hold_last, bool) or not (math.isfinite(float(hold_last)) and hold_last >= 0):
            raise ModelParameterError('hold_last', hold_last, 'finite, >= 0 s')
        if repeat and t[-1] + hold_last <= 0:
            raise ModelParameterError('hold_last', hold_last, '> 0 s when repeat and one breakpoint')
        quantity, values = self._schedule_values(t, np.asarray(stiffness, dtype=float).ravel(),
                                                 np.asarray(normalized_force_level,
                                                            dtype=float).ravel())
        dmp = np.asarray(damping, dtype=float).ravel()
        dsched = None
        if dmp.size:
            if dmp.size != t.size:
                raise ModelParameterError('damping', dmp.tolist(),
                                          f'empty or {t.size} values (one per breakpoint)')
            if not np.all(np.isfinite(dmp)) or np.any(dmp < 0) or np.any(dmp > 1e5):
                raise ModelParameterError('damping', dmp.tolist(), '0 <= value <= 1e5 N s/m, finite')
            dsched = Schedule(t, dmp, interpolation, repeat=repeat, hold_last=hold_last)
        sched = _LoadedSchedule(name=str(name), quantity=quantity,
                                value=Schedule(t, values, interpolation, repeat=repeat,
                                               hold_last=hold_last), damping=dsched)
        # every knot must give a valid configuration
        for tau in t:
            self._configuration(self._params_state, sched, float(tau))
        sched.running = bool(start)
        self._schedule = sched
        return sched.duration

    def _schedule_values(self, t, stiffness, nfl):
        raise NotImplementedError

    def load_preset(self, name: str, start: bool = True) -> float:
        """Load a named preset (see :data:`PRESETS`); returns its duration [s]."""
        presets = PRESETS[self.kind]
        if name not in presets:
            raise ModelParameterError('name', name, 'one of ' + ', '.join(sorted(presets)))
        return self._load_preset(name, start)

    def _load_preset(self, name, start):
        raise NotImplementedError

    def unload_schedule(self):
        """Drop the schedule; the parameters rule again."""
        self._schedule = None

    def start(self) -> bool:
        """Start/resume the schedule (from 0 if it had finished). False if none loaded."""
        s = self._schedule
        if s is None:
            return False
        if s.finished():
            s.played, s.elapsed = 0, 0.0
        s.running = True
        return True

    def stop(self) -> bool:
        """Pause the schedule (its current value holds). False if none loaded."""
        if self._schedule is None:
            return False
        self._schedule.running = False
        return True

    def reset(self):
        """Mechanism back to rest (motor stopped, no vibration) at the current time; the
        schedule rewinds to its start (running or not as before); sample numbering and
        time continue."""
        self._sim.reset()
        self._sensor.reset()
        if self._schedule is not None:
            self._schedule.played, self._schedule.elapsed = 0, 0.0

    def progress(self) -> ScheduleState:
        """Schedule state now."""
        s = self._schedule
        if s is None:
            return ScheduleState(name='', loaded=False)
        cfg = self._config_now()
        tau = s.elapsed
        sch = s.value
        local = (tau % sch.duration) if (sch.repeat and sch.duration > 0) else min(tau, sch.duration)
        nfl = float(sch.value_at(tau)) if s.quantity == 'normalized_force_level' else math.nan
        return ScheduleState(
            name=s.name, loaded=True, running=s.running and not s.finished(), repeat=sch.repeat,
            elapsed=float(local), duration=sch.duration,
            segment_index=max(0, int(sch.segment_index(tau))), segment_count=int(sch.times.size),
            cycle=int(sch.cycle(tau)), stiffness=cfg.stiffness, damping=cfg.damping,
            normalized_force_level=nfl)

    # ------------------------------------------------------------- streaming
    def _set_sim(self, cfg0: Configuration, cfg1: Optional[Configuration], seg_dt: float):
        if cfg0 != self._last_cfg or cfg1 is not None:
            self._sim.set_configuration(cfg0)
            self._last_cfg = cfg0
        if cfg1 is not None:
            self._last_cfg = None    # ramps below change the schedules
            for q in ('stiffness', 'damping'):
                a, b = getattr(cfg0, q), getattr(cfg1, q)
                if a != b:
                    self._sim.set_schedule(q, Schedule([0.0, seg_dt], [a, b], 'linear'))

    def _segments(self, i0: int, n: int):
        """Split [i0, i0 + n) at schedule knots (and at the end of a schedule). Inside a
        segment the configuration is constant, or, while a linear schedule plays, the
        model ramps stiffness and damping linearly from the segment's start to its end
        (the system mass, which for the beam follows the stiffness, is the start's)."""
        bounds = set()
        s = self._schedule
        if s is not None and s.running and not s.finished():
            # schedule time of each sample of the chunk
            tau = (s.played + np.arange(n + 1)) / self._fs
            seg = np.asarray(s.value.segment_index(tau))
            cyc = np.asarray(s.value.cycle(tau))
            key = seg + cyc * (s.value.times.size + 1)
            if not s.value.repeat:
                key = np.where(tau >= s.duration, -1, key)   # end of the schedule
            change = np.nonzero(np.diff(key))[0] + 1          # first sample of a new segment
            bounds.update(int(i0 + c) for c in change if 0 < c < n)
        edges = [i0] + sorted(bounds) + [i0 + n]
        return list(zip(edges[:-1], edges[1:]))

    def step(self, n_samples: Optional[int] = None) -> RigChunk:
        """Simulate and measure the next chunk: ``chunk_size`` samples, or ``n_samples``
        (e.g. a shorter last chunk)."""
        n = self._chunk if n_samples is None else int(n_samples)
        if n < 1 or n != (self._chunk if n_samples is None else n_samples):
            raise ModelParameterError('n_samples', n_samples, 'integer >= 1')
        return self._produce(n)

    def run(self, duration: float) -> Iterator[RigChunk]:
        """Chunks covering ``duration`` [s] of simulated time (the last one may be shorter
        so exactly round(duration * sample_rate) samples are produced)."""
        total = int(round(float(duration) * self._fs))
        if total < 0:
            raise ModelParameterError('duration', duration, '>= 0 s')
        done = 0
        while done < total:
            n = min(self._chunk, total - done)
            yield self._produce(n)
            done += n

    def _produce(self, n: int) -> RigChunk:
        i0 = self._index
        pieces = []
        truth_rows = []
        d = self._params_state
        for a, b in self._segments(i0, n):
            s = self._schedule
            playing = s is not None and s.running and not s.finished()
            tau0 = s.elapsed if s is not None else 0.0
            seg_dt = (b - a) / self._fs
            cfg0 = self._configuration(d, s, tau0)
            cfg1 = None
            if playing and s.linear:
                end_tau = tau0 + seg_dt
                if not s.value.repeat:
                    end_tau = min(end_tau, s.duration)
                c1 = self._configuration(d, s, end_tau)
                if (c1.stiffness, c1.damping) != (cfg0.stiffness, cfg0.damping):
                    cfg1 = c1
            self._set_sim(cfg0, cfg1, seg_dt)
            piece = self._sim.advance(b - a)
            pieces.append(piece)
            # truth rows at state samples inside [a, b)
            first = -(-a // self._decim) * self._decim
            for idx in range(first, b, self._decim):
                k = idx - a
                tau = (s.played + k) / self._fs if playing else tau0
                truth_rows.append((idx, k, len(pieces) - 1, tau, cfg0, cfg1 is not None and k > 0))
            if playing:
                s.played += b - a
                s.elapsed = s.played / self._fs
        sim = _concat(pieces, self._fs)
        accel = self._sensor.measure_accel(sim.acceleration)
        w_meas, w_var = self._sensor.measure_speed(i0, sim.angular_velocity)
        sel = np.array([r[0] - i0 for r in truth_rows], dtype=np.int64)
        idx = sel + i0
        seq = (idx // self._decim).astype(np.uint64)
        t = idx / self._fs
        motor = MotorSamples(
            sequence=seq, sample_index=idx, t=t, angular_velocity=w_meas[sel],
            angular_velocity_variance=w_var[sel], angular_velocity_truth=sim.angular_velocity[sel],
            angle=np.mod(sim.angle[sel], _TWO_PI), voltage=sim.voltage[sel],
            current=sim.current[sel], torque=sim.torque[sel],
            strobe=bool(self._sensor.config.enabled and self._sensor.config.strobe_enabled))
        truth = self._truth(truth_rows, sim, sel, seq, idx, t)
        chunk = RigChunk(sequence=self._sequence, first_sample_index=i0, sample_rate=self._fs,
                         t0=i0 / self._fs, accel=accel, motor=motor, truth=truth,
                         progress=self.progress(), sim=sim)
        self._sequence += 1
        self._index += n
        return chunk

    def _truth(self, rows, sim, sel, seq, idx, t) -> TruthSamples:
        K = sim.stiffness[sel]
        C = sim.damping[sel]
        M = np.array([r[4].system_mass for r in rows])
        # K, C of a state sample are those of its segment's configuration, or inside a ramp
        # the values the model integrated with
        zeta = np.array([(r[4].replace(stiffness=float(k), damping=float(c)) if r[5] else r[4])
                         .damping_ratio() for r, k, c in zip(rows, K, C)])
        extra = self._truth_extra(rows, K)
        return TruthSamples(sequence=seq, sample_index=idx, t=t, stiffness=K.copy(),
                            damping=C.copy(), damping_ratio=zeta, system_mass=M, **extra)

    def _truth_extra(self, rows, K) -> dict:
        raise NotImplementedError


def _concat(pieces: List[SimChunk], fs: float) -> SimChunk:
    if len(pieces) == 1:
        return pieces[0]
    names = [f.name for f in dataclasses.fields(SimChunk) if f.name != 'sample_rate']
    return SimChunk(sample_rate=fs, **{n: np.concatenate([getattr(p, n) for p in pieces])
                                       for n in names})


def _nan(n):
    return np.full(n, math.nan)


# ------------------------------------------------------------------------- beam
class BeamRig(Rig):
    """Motor at the free end of the brass cantilever (section 2.3.2).

    Stiffness from ``stiffness`` or ``span_length`` (Eq. 16) or a schedule; the mass M
    follows the span (Table 6, ``system_mass`` = 0) and damping Figure 19
    (``damping_mode`` = 'model'), both through :class:`BeamExperiment`."""

    kind = 'beam'

    @classmethod
    def from_experiment(cls, number: int, params: Optional[Dict[str, Any]] = None, **kwargs):
        """Rig with voltage and off-balance load of beam experiment #number (1-3)."""
        from .model import presets
        e = presets.beam_experiment(number)
        p = {'voltage': e.voltage, 'off_balance_mass': e.off_balance_mass,
             'eccentricity': e.eccentricity}
        p.update(params or {})
        return cls(p, **kwargs)

    def _manual_keys(self):
        return ('stiffness', 'span_length')

    def _check_combination(self, changes, merged):
        L = merged['span_length']
        if 'stiffness' in changes and L > 0:
            k_span = float(self._experiment(merged, None).beam.stiffness_from_span(L))
            if 'span_length' not in changes:
                raise ModelParameterError(
                    'stiffness', changes['stiffness'],
                    f'settable only with span_length = 0 (now span_length = {L:g} m sets '
                    f'K = {k_span:.6g} N/m by Eq. 16): set span_length to 0 in the same request, '
                    'or set span_length instead', 'inconsistent combination')
            if abs(k_span - changes['stiffness']) > 1e-6 * k_span:
                raise ModelParameterError(
                    'stiffness', changes['stiffness'],
                    f'{k_span:.6g} N/m (Eq. 16 at span_length = {L:g} m) or span_length = 0',
                    'inconsistent combination')

    def _experiment(self, v, motor):
        return BeamExperiment(name='beam_node', number=0, voltage=v['voltage'], setting=0,
                              off_balance_mass=v['off_balance_mass'],
                              eccentricity=v['eccentricity'], beam=BeamParams(),
                              motor=motor or MotorParams(**{k[6:]: v[k] for k in v
                                                            if k.startswith('motor.')}))

    def _manual_point(self, v):
        L = v['span_length']
        return float(BeamParams().stiffness_from_span(L)) if L > 0 else v['stiffness']

    def _build(self, d, K, damping, v) -> Configuration:
        e = d['experiment']
        if not (K > 0):
            raise ModelParameterError('stiffness', K, 'value > 0 N/m for the beam')
        cfg = e.configuration(K)
        if v['system_mass'] > 0:
            M = v['system_mass']
            cfg = cfg.replace(system_mass=M,
                              damping=float(e.beam.damping(K, M + cfg.off_balance_mass)))
        return self._apply_damping(cfg, v, damping)

    def _schedule_values(self, t, stiffness, nfl):
        if nfl.size:
            raise ModelParameterError('normalized_force_level', nfl.tolist(),
                                      'empty for the beam (give stiffness)')
        if stiffness.size != t.size:
            raise ModelParameterError('stiffness', stiffness.tolist(),
                                      f'{t.size} values (one per breakpoint)')
        if not np.all(np.isfinite(stiffness)) or np.any(stiffness <= 0) or np.any(stiffness > 1e8):
            raise ModelParameterError('stiffness', stiffness.tolist(), '0 < value <= 1e8 N/m, finite')
        return 'stiffness', stiffness

    def _load_preset(self, name, start):
        levels = self._params_state['experiment'].stiffness_levels
        times = np.arange(len(levels)) * _RECORD
        return self.load_schedule(times, stiffness=levels, interpolation='step',
                                  hold_last=_RECORD, start=start, name=name)

    def _truth_extra(self, rows, K):
        beam = self._params_state['experiment'].beam
        n = len(rows)
        span = np.asarray(beam.span_from_stiffness(K)) if n else np.zeros(0)
        return dict(skin_stiffness=_nan(n), muscle_stiffness=_nan(n),
                    normalized_force_level=_nan(n), grip_force=_nan(n),
                    span_length=np.atleast_1d(span).astype(float))


# ------------------------------------------------------------------------- ring
class RingRig(Rig):
    """Ring on the index finger squeezing a handgrip (section 2.3.3).

    The grip's normalized force level (parameter or schedule) sets skin + muscle stiffness
    and skin damping (Figure 5) through :class:`RingExperiment`; grip force and the
    handgrip's load cell follow :meth:`RingParams.grip_force`."""

    kind = 'ring'

    @classmethod
    def from_experiment(cls, number: int, params: Optional[Dict[str, Any]] = None, **kwargs):
        """Rig with the off-balance load and voltage of ring experiment #number (1-2)."""
        from .model import presets
        e = presets.ring_experiment(number)
        p = {'voltage': e.voltage, 'off_balance_mass': e.off_balance_mass,
             'eccentricity': e.eccentricity}
        p.update(params or {})
        return cls(p, **kwargs)

    def _manual_keys(self):
        return ('normalized_force_level',)

    def _experiment(self, v, motor):
        return RingExperiment(name='ring_node', number=None, voltage=v['voltage'], setting=None,
                              off_balance_mass=v['off_balance_mass'],
                              eccentricity=v['eccentricity'],
                              ring=RingParams(full_scale_force=v['full_scale_force']),
                              motor=motor or MotorParams(**{k[6:]: v[k] for k in v
                                                            if k.startswith('motor.')}))

    def _manual_point(self, v):
        return v['normalized_force_level']

    def _build(self, d, nfl, damping, v) -> Configuration:
        e = d['experiment']
        cfg = e.configuration(min(1.0, max(0.0, nfl)))
        if v['system_mass'] > 0:
            cfg = cfg.replace(system_mass=v['system_mass'])
        return self._apply_damping(cfg, v, damping)

    def _schedule_values(self, t, stiffness, nfl):
        ring = self._params_state['experiment'].ring
        if stiffness.size and nfl.size:
            raise ModelParameterError('stiffness', stiffness.tolist(),
                                      'empty when normalized_force_level is given (not both)')
        if nfl.size:
            if nfl.size != t.size:
                raise ModelParameterError('normalized_force_level', nfl.tolist(),
                                          f'{t.size} values (one per breakpoint)')
            if not np.all(np.isfinite(nfl)) or np.any(nfl < 0) or np.any(nfl > 1):
                raise ModelParameterError('normalized_force_level', nfl.tolist(),
                                          '0 <= value <= 1, finite')
            return 'normalized_force_level', nfl
        if stiffness.size != t.size:
            raise ModelParameterError('stiffness', stiffness.tolist(),
                                      f'{t.size} values (one per breakpoint) or give '
                                      'normalized_force_level')
        k0, k1 = float(ring.stiffness(0.0)), float(ring.stiffness(1.0))
        if not np.all(np.isfinite(stiffness)) or np.any(stiffness < k0) or np.any(stiffness > k1):
            raise ModelParameterError('stiffness', stiffness.tolist(),
                                      f'{k0:g} <= value <= {k1:g} N/m (the finger: skin + muscle '
                                      'at NFL 0..1, Figure 5)')
        # the Figure 5 mapping is linear, so a linear stiffness schedule is linear in NFL
        return 'normalized_force_level', np.clip(ring.nfl_from_stiffness(stiffness), 0.0, 1.0)

    def _load_preset(self, name, start):
        # rise 0 -> 1 over 4 s, hold 2 s, relax over 4 s: 10 s as recorded in 2.3.3.1
        return self.load_schedule([0.0, 4.0, 6.0, _RECORD], normalized_force_level=[0, 1, 1, 0],
                                  interpolation='linear', start=start, name=name)

    def _truth_extra(self, rows, K):
        ring = self._params_state['experiment'].ring
        n = len(rows)
        s = self._schedule
        if not n:
            nfl = np.zeros(0)
        elif s is None:
            nfl = np.full(n, float(self._values['normalized_force_level']))
        else:           # one vectorized schedule lookup for the chunk's state samples
            nfl = np.asarray(s.value.value_at(np.array([r[3] for r in rows], dtype=float)),
                             dtype=float).reshape(n)
        nfl = np.clip(nfl, 0.0, 1.0)
        return dict(skin_stiffness=np.asarray(ring.skin_stiffness(nfl), dtype=float),
                    muscle_stiffness=np.asarray(ring.muscle_stiffness(nfl), dtype=float),
                    normalized_force_level=nfl,
                    grip_force=np.asarray(ring.grip_force(nfl), dtype=float),
                    span_length=_nan(n))
