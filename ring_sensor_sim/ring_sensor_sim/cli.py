"""``model``: command-line entry to the ring-sensor dynamic model (JSON on stdout).

Subcommands: steady, simulate, sweep, optimize, presets. Run ``model <cmd> --help``.
Errors (bad values and bad command lines alike) print a JSON object
{"error", "field", "value", "allowed"} on stderr, exit code 2.
All keys are documented in ring_sensor_sim/README.md.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from typing import List, Optional

import numpy as np

from .model import (G, RPM_PER_RAD_S, Configuration, ModelParameterError, MotorParams,
                    presets, spin_up, stationary_speeds)
from .model import studies
from .model.dynamics import (DEFAULT_MAX_STEP, DEFAULT_STEPS_PER_REV, MAX_STEPS_PER_REV,
                             Simulator, check_ode_options)
from .model.params import _check
from .model.presets import BeamExperiment, RingExperiment
from .model.studies import to_jsonable

CONFIG_FIELDS = ('voltage', 'off_balance_mass', 'eccentricity', 'system_mass', 'stiffness')
MOTOR_FIELDS = ('back_emf_constant', 'torque_constant', 'viscous_friction', 'resistance',
                'rotor_inertia')

#: [s] longest simulated / spun-up time a command accepts (an hour of ring use)
MAX_DURATION = 3600.0
#: most values one LIST flag may expand to
MAX_LIST_VALUES = 100_000
#: most samples `simulate --output X.npz` keeps in memory (CSV output is streamed)
MAX_NPZ_SAMPLES = 10_000_000
#: samples integrated per Simulator.advance in `simulate` (memory stays O(chunk))
SIM_CHUNK = 1 << 18


class CliError(Exception):
    """A missing flag: ``field`` names it (JSON error with value null)."""

    def __init__(self, message: str, field: Optional[str] = None, allowed: Optional[str] = None):
        super().__init__(message)
        self.field = field
        self.allowed = allowed


class JsonArgumentParser(argparse.ArgumentParser):
    """argparse whose usage errors follow the command's error contract: a JSON object
    {"error", "field", "value", "allowed"} on stderr and exit status 2 (``--help`` is
    unchanged)."""

    def error(self, message):
        payload = {'error': f'{self.prog}: {message}', 'field': None, 'value': None,
                   'allowed': None}
        m = re.match(r'argument ([^:]+): (.*)$', message, re.S)
        if m:
            payload['field'] = _dest(m.group(1))
            detail = m.group(2)
            v = re.search(r"invalid (\w+) value: '(.*)'$", detail, re.S)
            c = re.search(r"invalid choice: '(.*)' \(choose from (.*)\)$", detail, re.S)
            if v:
                payload['value'] = v.group(2)
                payload['allowed'] = {'int': 'an integer', 'float': 'a number'}.get(
                    v.group(1), v.group(1))
            elif c:
                payload['value'] = c.group(1)
                payload['allowed'] = 'one of ' + c.group(2).replace("'", '')
            elif 'expected one argument' in detail:
                payload['allowed'] = 'one value after the flag'
            elif 'not allowed with argument' in detail:
                payload['allowed'] = 'only one of ' + m.group(1) + ', ' + \
                    detail.rsplit('argument', 1)[-1].strip()
        m = re.match(r'the following arguments are required: (.*)$', message)
        if m:
            names = [n.strip() for n in m.group(1).split(',')]
            payload['field'] = _dest(names[0])
            payload['allowed'] = 'required: ' + ', '.join(names)
        m = re.match(r'unrecognized arguments: (.*)$', message)
        if m:
            payload['value'] = m.group(1)
            payload['allowed'] = f'the flags of {self.prog} (see --help)'
        self.exit(2, json.dumps(payload) + '\n')


def _dest(flag: str) -> str:
    """'--nfl-levels' -> 'nfl_levels', '--damping/--x' -> 'damping'."""
    return flag.split('/')[0].strip().lstrip('-').replace('-', '_')


def check_duration(value, name: str = 'duration') -> float:
    return _check(name, value, 0.0, MAX_DURATION, lo_open=True, unit='s')


def check_int(name: str, value, lo: int, hi: int, what: str = '') -> int:
    if not (isinstance(value, int) and lo <= value <= hi):
        raise ModelParameterError(name, value, f'integer {lo} <= value <= {hi}{what}')
    return value


# ------------------------------------------------------------------ helpers
class Progress:
    """Text progress bar on stderr: ``[#####-----]  50% 4800/9600 2.3 s``."""

    def __init__(self, label: str, enabled: bool = True, width: int = 30):
        self.label = label
        self.enabled = enabled
        self.width = width
        self.t0 = time.perf_counter()
        self._last = -1

    def __call__(self, done: int, total: int):
        if not self.enabled or total <= 0:
            return
        pct = int(100 * done / total)
        if pct == self._last and done < total:
            return
        self._last = pct
        k = int(self.width * done / total)
        sys.stderr.write(f'\r{self.label} [{"#" * k}{"-" * (self.width - k)}] {pct:3d}% '
                         f'{done}/{total} {time.perf_counter() - self.t0:.1f} s')
        if done >= total:
            sys.stderr.write('\n')
        sys.stderr.flush()


def parse_values(text: str, name: str) -> np.ndarray:
    """'a,b,c' (list) or 'lo:hi:n' (n values, inclusive) or 'lo:hi:n:log' (geometric).

    Values must be finite; at most MAX_LIST_VALUES of them; log spacing needs lo, hi > 0."""
    allowed = (f"'a,b,c' or 'lo:hi:n' or 'lo:hi:n:log' (finite numbers, "
               f"1 <= n <= {MAX_LIST_VALUES}, log: lo, hi > 0)")
    try:
        if ':' in text:
            parts = text.split(':')
            if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != 'log'):
                raise ValueError
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if not (1 <= n <= MAX_LIST_VALUES and math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError
            if len(parts) == 4:
                if not (lo > 0 and hi > 0):
                    raise ValueError
                return np.geomspace(lo, hi, n)
            return np.linspace(lo, hi, n)
        vals = np.array([float(v) for v in text.split(',') if v.strip()])
        if not (1 <= vals.size <= MAX_LIST_VALUES) or not np.all(np.isfinite(vals)):
            raise ValueError
        return vals
    except (ValueError, IndexError, OverflowError):
        raise ModelParameterError(name, text, allowed) from None


def motor_from_args(args) -> MotorParams:
    ch = {f: getattr(args, f) for f in MOTOR_FIELDS if getattr(args, f, None) is not None}
    return MotorParams(**ch)


def config_from_args(args) -> Configuration:
    """Configuration from --preset (+ --level) and explicit flags (flags win)."""
    motor = motor_from_args(args)
    base = {}
    if args.preset:
        p = presets.get(args.preset)
        if isinstance(p, BeamExperiment):
            K = args.stiffness if args.stiffness is not None else (
                args.level if args.level is not None else 1500.0)
            base = p.configuration(K).as_dict()
        elif isinstance(p, RingExperiment):
            nfl = args.level if args.level is not None else 0.5
            base = p.configuration(nfl).as_dict()
        else:
            base = p.as_dict()
        base.pop('motor', None)
    for f in CONFIG_FIELDS:
        v = getattr(args, f)
        if v is not None:
            base[f] = v
    if args.damping is not None:
        base['damping'] = args.damping
    missing = [f for f in CONFIG_FIELDS if f not in base]
    if missing:
        raise CliError('missing ' + ', '.join('--' + m.replace('_', '-') for m in missing)
                       + ' (or give --preset)', missing[0], 'required unless --preset is given')
    if args.damping_ratio is not None:
        base.pop('damping', None)
        return Configuration.with_damping_ratio(args.damping_ratio, motor=motor, **base)
    if 'damping' not in base:
        raise CliError('missing --damping or --damping-ratio (or give --preset)', 'damping',
                       '--damping or --damping-ratio required unless --preset is given')
    return Configuration(motor=motor, **base)


def config_json(c: Configuration) -> dict:
    d = c.as_dict()
    d['total_mass'] = c.total_mass
    d['natural_frequency'] = c.natural_frequency()
    d['damping_ratio'] = c.damping_ratio()
    d['free_speed'] = c.free_speed()
    d['free_speed_rpm'] = c.free_speed() * RPM_PER_RAD_S
    return d


def add_config_flags(p: argparse.ArgumentParser):
    g = p.add_argument_group('configuration (SI units)')
    g.add_argument('--preset', choices=presets.names(),
                   help='start from a preset (beam*: --stiffness/--level is K [N/m]; '
                        'ring*/optimum: --level is the NFL 0..1)')
    g.add_argument('--level', type=float, help='preset level: beam stiffness [N/m] or ring NFL [0..1]')
    g.add_argument('--voltage', type=float, help='motor voltage V [V]')
    g.add_argument('--off-balance-mass', dest='off_balance_mass', type=float, help='m [kg]')
    g.add_argument('--eccentricity', type=float, help='l [m]')
    g.add_argument('--system-mass', dest='system_mass', type=float,
                   help='M of Eq. 9 [kg]: everything that vibrates except the off-balance mass')
    g.add_argument('--stiffness', type=float, help='K [N/m]')
    d = g.add_mutually_exclusive_group()
    d.add_argument('--damping', type=float, help='C [N s/m]')
    d.add_argument('--damping-ratio', dest='damping_ratio', type=float,
                   help='zeta; C = 2 zeta sqrt(K (M + m))')
    add_motor_flags(p)


def add_motor_flags(p: argparse.ArgumentParser):
    g = p.add_argument_group('motor (defaults: Table 4 with R = 1.5/0.127 ohm, see README)')
    g.add_argument('--back-emf-constant', dest='back_emf_constant', type=float, help='Kb [V s/rad]')
    g.add_argument('--torque-constant', dest='torque_constant', type=float, help='Kt [N m/A]')
    g.add_argument('--viscous-friction', dest='viscous_friction', type=float, help='nu [N m s/rad]')
    g.add_argument('--resistance', type=float, help='R [ohm]')
    g.add_argument('--rotor-inertia', dest='rotor_inertia', type=float, help='J [kg m^2]')


def add_ode_flags(p: argparse.ArgumentParser):
    g = p.add_argument_group('integrator')
    g.add_argument('--steps-per-revolution', type=int, default=DEFAULT_STEPS_PER_REV,
                   help=f'RK4 steps per revolution / vibration period, 8..{MAX_STEPS_PER_REV} '
                        f'(default {DEFAULT_STEPS_PER_REV})')
    g.add_argument('--max-step', type=float, default=DEFAULT_MAX_STEP,
                   help=f'largest RK4 step [s] (default {DEFAULT_MAX_STEP:g})')


def ode_kw(args) -> dict:
    """The integrator flags, validated up front (also where the energy balance answers)."""
    spr, h = check_ode_options(args.steps_per_revolution, args.max_step)
    return {'steps_per_revolution': spr, 'max_step': h}


# ----------------------------------------------------------------- commands
def cmd_steady(args) -> dict:
    c = config_from_args(args)
    check_duration(args.duration)
    kw = ode_kw(args)
    ss = stationary_speeds(c)
    roots = [{'speed': float(w), 'speed_rpm': float(w * RPM_PER_RAD_S), 'stable': bool(s),
              'displacement_amplitude': float(a), 'acceleration_amplitude': float(acc),
              'acceleration_amplitude_g': float(acc / G), 'load_torque': float(h)}
             for w, s, a, acc, h in zip(ss.speeds, ss.stable, ss.displacement_amplitude,
                                        ss.acceleration_amplitude, ss.load_torque)]
    out = {'command': 'steady', 'configuration': config_json(c), 'roots': roots,
           'n_roots': len(roots), 'n_stable': ss.n_stable}
    if not args.no_spin_up:
        su = spin_up(c, duration=args.duration, method='ode' if args.always_ode else 'auto',
                     **kw)
        out['spin_up'] = {**su.as_dict(), 'speed_rpm': su.speed * RPM_PER_RAD_S,
                          'duration': args.duration}
    return out


def cmd_simulate(args) -> dict:
    """Integrate from rest in chunks of SIM_CHUNK samples: memory stays bounded for any
    accepted duration (the CSV output is streamed; .npz keeps <= MAX_NPZ_SAMPLES)."""
    c = config_from_args(args)
    duration = check_duration(args.duration)
    kw = ode_kw(args)
    sim = Simulator(c, sample_rate=args.sample_rate, **kw)
    sr = sim.sample_rate
    n = int(round(duration * sr))
    if n < 2:
        raise ModelParameterError('duration', args.duration,
                                  f'at least 2 samples: value >= {2.0 / sr:g} s at {sr:g} Hz')
    if args.window is None:
        k = max(1, int(round(0.1 * n)))
    else:
        window = _check('window', args.window, 0.0, duration, lo_open=True, unit='s')
        k = int(round(window * sr))
        if k < 1:
            raise ModelParameterError('window', args.window,
                                      f'{1.0 / sr:g} s (one sample) <= value <= duration '
                                      f'({duration:g} s)')
    cols = ['t', 'displacement', 'velocity', 'acceleration', 'angle', 'angular_velocity',
            'current', 'torque', 'stiffness', 'damping', 'voltage']
    npz = bool(args.output) and args.output.endswith('.npz')
    if npz and n > MAX_NPZ_SAMPLES:
        raise ModelParameterError('duration', args.duration,
                                  f'<= {MAX_NPZ_SAMPLES / sr:g} s for .npz output at {sr:g} Hz '
                                  f'({MAX_NPZ_SAMPLES} samples; .csv output is streamed)')
    fh = open(args.output, 'w') if (args.output and not npz) else None
    parts = {c_: [] for c_ in cols} if npz else None
    blk = max(1, int(round(5e-3 * sr)))
    chunk = max(blk, (SIM_CHUNK // blk) * blk)      # chunks start on block boundaries
    tail0 = n - k                                    # first sample of the window
    th_blocks, t_blocks = [], []
    theta_tail0 = None
    amp_x = amp_a = 0.0
    w_min, w_max, cur_sum = math.inf, -math.inf, 0.0
    try:
        if fh is not None:
            fh.write(','.join(cols) + '\n')
        done = 0
        while done < n:
            m = min(chunk, n - done)
            ch = sim.advance(m)
            th_blocks.append(ch.angle[::blk])
            t_blocks.append(ch.t[::blk])
            a, b = max(tail0 - done, 0), m
            if a < b:
                if theta_tail0 is None:
                    theta_tail0 = float(ch.angle[a])
                amp_x = max(amp_x, float(np.max(np.abs(ch.displacement[a:b]))))
                amp_a = max(amp_a, float(np.max(np.abs(ch.acceleration[a:b]))))
                w_min = min(w_min, float(np.min(ch.angular_velocity[a:b])))
                w_max = max(w_max, float(np.max(ch.angular_velocity[a:b])))
                cur_sum += float(np.sum(ch.current[a:b]))
            if fh is not None:
                np.savetxt(fh, np.column_stack([getattr(ch, c_) for c_ in cols]),
                           delimiter=',', fmt='%.9g')
            if parts is not None:
                for c_ in cols:
                    parts[c_].append(getattr(ch, c_))
            done += m
    finally:
        if fh is not None:
            fh.close()
    # mean speed over the window: angle at its first sample to the final state
    settled = (float(sim.state[2]) - theta_tail0) / (k / sr)
    # settling: last time the speed (mean over ~5 ms blocks) is outside +-2 % of settled
    nb = n // blk
    settle = 0.0
    if nb >= 2:
        th = np.concatenate(th_blocks)[:nb]
        tt = np.concatenate(t_blocks)[:nb]
        wb = np.diff(th) / np.diff(tt)
        out_idx = np.where(np.abs(wb - settled) > 0.02 * abs(settled))[0]
        settle = float(tt[out_idx[-1] + 1]) if out_idx.size else 0.0
    ss = stationary_speeds(c)
    st = ss.stable_speeds
    nearest = float(st[np.argmin(np.abs(st - settled))]) if st.size else None
    out = {
        'command': 'simulate', 'configuration': config_json(c), 'duration': duration,
        'sample_rate': sr, 'window': k / sr,
        'settled_speed': settled, 'settled_speed_rpm': settled * RPM_PER_RAD_S,
        'settling_time': settle,
        'displacement_amplitude': amp_x, 'acceleration_amplitude': amp_a,
        'acceleration_amplitude_g': amp_a / G,
        'speed_min': w_min, 'speed_max': w_max, 'mean_current': cur_sum / k,
        'stationary_speeds': ss.speeds.tolist(), 'stationary_stable': ss.stable.tolist(),
        'nearest_stable_speed': nearest, 'output': None,
    }
    if args.output:
        if parts is not None:
            np.savez_compressed(args.output, **{c_: np.concatenate(v) for c_, v in parts.items()})
        out['output'] = args.output
        out['output_columns'] = cols
    return out


#: --experiment values each study accepts (the others ignore the flag)
EXPERIMENTS = {'beam': (1, 2, 3), 'hysteresis': (1, 2, 3), 'ring': (0, 1, 2)}


def cmd_sweep(args) -> dict:
    motor = motor_from_args(args)
    prog = Progress(f'sweep {args.study}', enabled=not args.quiet)
    kw = ode_kw(args)
    check_duration(args.duration)
    study = args.study
    if study in EXPERIMENTS and args.experiment not in EXPERIMENTS[study]:
        raise ModelParameterError('experiment', args.experiment,
                                  f'{study}: one of ' + ', '.join(map(str, EXPERIMENTS[study]))
                                  + (' (0 = Table 8 optimum)' if study == 'ring' else ''))
    if study == 'motor':
        r = studies.motor_curves(motor, voltage=args.voltage if args.voltage is not None else 1.5)
    elif study == 'beam':
        exp = presets.beam_experiment(args.experiment, motor=motor)
        K = parse_values(args.stiffness, 'stiffness') if args.stiffness else None
        r = studies.beam_sweep(exp, K, duration=args.duration, method=args.method,
                               store_trace=args.traces, progress=prog, **kw)
    elif study == 'ring':
        exp = presets.ring_experiment(args.experiment, motor=motor) if args.experiment \
            else presets.optimum(motor=motor)
        nfl = parse_values(args.nfl, 'nfl') if args.nfl else None
        r = studies.ring_sweep(exp, nfl, duration=args.duration, method=args.method,
                               progress=prog, **kw)
    elif study == 'sensitivity':
        if not args.parameter:
            raise CliError('sweep --study sensitivity needs --parameter', 'parameter',
                           'one of ' + ', '.join(f for f in studies.SWEEP_FIELDS if f != 'stiffness'))
        vals = parse_values(args.values, 'values') if args.values else None
        K = parse_values(args.stiffness, 'stiffness') if args.stiffness else None
        base = presets.sensitivity_base(motor=motor)
        r = studies.sensitivity(args.parameter, vals, K, base=base, duration=args.duration,
                                method=args.method, progress=prog, **kw)
    elif study == 'voltage-speed':
        vals = parse_values(args.values, 'values') if args.values else None
        K = parse_values(args.stiffness, 'stiffness') if args.stiffness else (500.0, 1500.0, 3000.0, 6000.0, 10000.0)
        r = studies.voltage_speed(vals, K, base=presets.sensitivity_base(motor=motor),
                                  duration=args.duration, method=args.method, progress=prog,
                                  **kw)
    elif study == 'hysteresis':
        from .model import hysteresis
        if not (args.parameter and args.values):
            raise CliError('sweep --study hysteresis needs --parameter and --values',
                           'values' if args.parameter else 'parameter', 'required for hysteresis')
        exp = presets.beam_experiment(args.experiment, motor=motor)
        c = exp.configuration(args.level if args.level is not None else 1500.0)
        r = hysteresis(c, args.parameter, parse_values(args.values, 'values')).as_dict()
        r['configuration'] = config_json(c)
    else:  # pragma: no cover (argparse choices)
        raise CliError(study)
    if not args.traces:
        for k in ('speed_trace', 'trace_time', 'time_response'):
            r.pop(k, None)
    return {'command': 'sweep', 'study': study, 'result': r}


def cmd_optimize(args) -> dict:
    motor = motor_from_args(args)
    prog = Progress('optimize', enabled=not args.quiet)
    check_duration(args.duration)
    check_int('nfl_levels', args.nfl_levels, 3, 10_000, ' (the linearity fit needs 3 levels)')
    check_int('chunk', args.chunk, 1, 1_000_000)
    _check('min_correlation', args.min_correlation, -1.0, 1.0)
    kw = ode_kw(args)
    V = parse_values(args.voltages, 'voltages') if args.voltages else None
    m = parse_values(args.masses, 'masses') if args.masses else None
    l = parse_values(args.eccentricities, 'eccentricities') if args.eccentricities else None
    nfl = np.linspace(0.0, 1.0, args.nfl_levels)
    r = studies.optimize(V, m, l, nfl=nfl, motor=motor, duration=args.duration,
                         method=args.method, min_correlation=args.min_correlation, fit=args.fit,
                         g_force=args.g_force, progress=prog, chunk=args.chunk, **kw)
    out = {'command': 'optimize', **r.as_dict(curves=args.curves)}
    # the thesis's Table 8 design evaluated the same way, for comparison
    opt = presets.optimum(motor=motor)
    t8 = studies.optimize([opt.voltage], [opt.off_balance_mass], [opt.eccentricity], nfl=nfl,
                          motor=motor, duration=args.duration, method=args.method,
                          min_correlation=args.min_correlation, fit=args.fit,
                          g_force=args.g_force, **kw)
    out['table8'] = t8.design(0)
    return out


def cmd_presets(args) -> dict:
    out = {}
    for name in presets.names():
        p = presets.get(name)
        if isinstance(p, Configuration):
            out[name] = {'kind': 'configuration', **config_json(p)}
        else:
            d = {k: getattr(p, k) for k in ('voltage', 'off_balance_mass', 'eccentricity',
                                              'setting', 'duration')}
            d['kind'] = 'beam' if isinstance(p, BeamExperiment) else 'ring'
            if isinstance(p, BeamExperiment):
                d['stiffness_levels'] = list(p.stiffness_levels)
            else:
                d['system_mass'] = p.system_mass
            out[name] = d
    return {'command': 'presets', 'presets': out}


# -------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    ap = JsonArgumentParser(prog='model', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--indent', type=int, default=None, help='indent the JSON output')
    sub = ap.add_subparsers(dest='cmd', required=True)

    p = sub.add_parser('steady', parents=[common], help='stationary speeds (energy balance) and spin-up speed')
    add_config_flags(p)
    add_ode_flags(p)
    p.add_argument('--duration', type=float, default=2.0, help='spin-up duration [s] (default 2)')
    p.add_argument('--no-spin-up', action='store_true', help='skip the spin-up branch check')
    p.add_argument('--always-ode', action='store_true',
                   help='integrate the spin-up even when there is a single stable speed')
    p.set_defaults(func=cmd_steady)

    p = sub.add_parser('simulate', parents=[common], help='integrate Eq. 9 from rest')
    add_config_flags(p)
    add_ode_flags(p)
    p.add_argument('--duration', type=float, default=2.0,
                   help='[s] (default 2, at most 3600; streamed in chunks)')
    p.add_argument('--sample-rate', type=float, default=10_000.0, help='output rate [Hz] (default 10000)')
    p.add_argument('--window', type=float, default=None,
                   help='averaging window for the settled speed [s] (default 10 %% of duration)')
    p.add_argument('--output', help='write the time series (.csv or .npz)')
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser('sweep', parents=[common], help='thesis analyses: motor, beam, ring, sensitivity, '
                                     'voltage-speed, hysteresis')
    p.add_argument('--study', required=True,
                   choices=['motor', 'beam', 'ring', 'sensitivity', 'voltage-speed', 'hysteresis'])
    p.add_argument('--experiment', type=int, default=1,
                   help='beam 1..3 / ring 1..2 (ring 0 = Table 8 optimum) (default 1)')
    p.add_argument('--parameter', help='sensitivity parameter (voltage, off_balance_mass, '
                                       'eccentricity, system_mass, damping, motor.resistance, '
                                       'motor.back_emf_constant, motor.torque_constant, '
                                       'motor.viscous_friction, motor.rotor_inertia) or '
                                       'hysteresis parameter (the first five or stiffness)')
    p.add_argument('--values', help="parameter values: 'a,b,c' or 'lo:hi:n[:log]'")
    p.add_argument('--stiffness', help="stiffness values [N/m]: 'a,b,c' or 'lo:hi:n[:log]'")
    p.add_argument('--nfl', help="ring NFL values 0..1: 'a,b,c' or 'lo:hi:n'")
    p.add_argument('--level', type=float, help='hysteresis: beam stiffness of the base configuration')
    p.add_argument('--voltage', type=float, help='motor study voltage [V] (default 1.5)')
    p.add_argument('--method', choices=['ode', 'hybrid', 'energy'], default='ode')
    p.add_argument('--duration', type=float, default=2.0, help='spin-up duration [s]')
    p.add_argument('--traces', action='store_true', help='include speed-vs-time traces')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    add_motor_flags(p)
    add_ode_flags(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser('optimize', parents=[common], help='Table 7 design optimization (Eq. 21)')
    p.add_argument('--voltages', help="default 0.5:2.0:8")
    p.add_argument('--masses', help="off-balance masses [kg], default 0.00025:0.002:5")
    p.add_argument('--eccentricities', help="[m], default 0.001:0.003:6")
    p.add_argument('--nfl-levels', type=int, default=40, help='NFL levels 0..1 (default 40)')
    p.add_argument('--method', choices=['ode', 'hybrid', 'energy'], default='ode')
    p.add_argument('--duration', type=float, default=2.0, help='spin-up duration [s]')
    p.add_argument('--min-correlation', type=float, default=0.96, help='linearity filter (default 0.96)')
    p.add_argument('--fit', choices=['post_minimum', 'full'], default='post_minimum')
    p.add_argument('--g-force', dest='g_force', choices=['mean', 'max'], default='mean')
    p.add_argument('--curves', action='store_true', help='include speed/acceleration curves')
    p.add_argument('--chunk', type=int, default=960, help='ODE batch size (progress granularity)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    add_motor_flags(p)
    add_ode_flags(p)
    p.set_defaults(func=cmd_optimize)

    p = sub.add_parser('presets', parents=[common], help='list the presets')
    p.set_defaults(func=cmd_presets)
    return ap


def _fail(payload: dict) -> int:
    sys.stderr.write(json.dumps(payload) + '\n')
    return 2


def main(argv: Optional[List[str]] = None) -> int:
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:     # usage error (JSON already on stderr) or --help
        return e.code if isinstance(e.code, int) else 2
    try:
        out = args.func(args)
    except ModelParameterError as e:
        v = e.value
        if isinstance(v, (float, np.floating)) and not math.isfinite(v):
            v = str(float(v))               # 'nan', 'inf': JSON has no such numbers
        return _fail({'error': str(e), 'field': e.field, 'value': to_jsonable(v),
                      'allowed': e.allowed})
    except CliError as e:
        return _fail({'error': str(e), 'field': e.field, 'value': None, 'allowed': e.allowed})
    except OSError as e:
        return _fail({'error': str(e), 'field': 'output', 'value': None, 'allowed': 'a writable path'})
    try:
        json.dump(to_jsonable(out), sys.stdout, indent=args.indent, allow_nan=False)
        sys.stdout.write('\n')
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. piped into head
        return 0
    return 0


if __name__ == '__main__':
    sys.exit(main())
