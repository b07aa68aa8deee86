"""Experiment runners: the thesis's procedures on the simulated rig, recorded to bags.

    ros2 run ring_sensor_analysis run_experiment all            # every experiment -> bags/
    ros2 run ring_sensor_analysis run_experiment beam1 --out bags/ --overwrite
    ros2 run ring_sensor_analysis run_experiment list

One command per experiment of the thesis (section 2.3):

* ``beam1`` / ``beam2`` / ``beam3``: cantilever beam, 13 stiffness levels
  (250 ... 12,000 N/m), 10 s each, the motor starting **from rest at each level** (the
  thesis switched the motor on after sliding the beam to each span), sensor model on
  (MMA7361L 6 g range and noise, USB-6009 quantization, stroboscope).
  #1: 0.75 V, setting #2; #2: 1.5 V, setting #1; #3: 2.0 V, setting #2.
* ``motor``: motor characterization (Table 5, Figures 11-13): unloaded motor (m = 0)
  spinning up from rest at 1.5 V, 3.0 V and 5.0 V (the datasheet voltages of Table 2),
  1 s each, exact speed/current/torque at 1 kHz (the thesis's curves are simulations).
* ``ring1`` / ``ring2``: ring on the finger at 0.75 V (settings #2 and #1): 2 s of the
  motor running on the relaxed finger, then the handgrip squeezed over 10 s (NFL
  0 -> 100 % in 4 s, held 2 s, relaxed in 4 s; the rig's ``ring_grip`` preset), with the
  force transducer (``handgrip/wrench``) recorded.

The rig is :mod:`ring_sensor_sim.rig` (ROS-free, the same object the simulator nodes
stream), run faster than real time; its chunks become the very messages a node publishes
(:mod:`ring_sensor_sim.nodes.messages`: ``accel``, ``motor_state``, ``ground_truth``,
``handgrip/wrench``, ``schedule_progress``, ``/clock``; the nodes' default frame ids),
serialized with rclpy and written as raw CDR with :mod:`.bagio`. Log time = simulated time (what a
recorder with ``use_sim_time`` logs). Each bag carries in its metadata ``custom_data``
that it is simulated, the experiment and its configuration (JSON).
"""

import argparse
import json
import math
import pathlib
import subprocess
import sys
import time

import numpy as np

from . import bagio
from .progress import Progress

EXPERIMENTS = {
    'beam1': 'beam experiment #1: 0.75 V, setting #2, 13 levels x 10 s from rest',
    'beam2': 'beam experiment #2: 1.5 V, setting #1, 13 levels x 10 s from rest',
    'beam3': 'beam experiment #3: 2.0 V, setting #2, 13 levels x 10 s from rest',
    'motor': 'motor characterization: unloaded spin-ups at 1.5, 3.0, 5.0 V, 1 s each',
    'ring1': 'ring experiment #1: 0.75 V, setting #2, 2 s relaxed + 10 s grip',
    'ring2': 'ring experiment #2: 0.75 V, setting #1, 2 s relaxed + 10 s grip',
}
MOTOR_VOLTAGES = (1.5, 3.0, 5.0)


def _git_commit():
    try:
        return subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True,
                              text=True, cwd=pathlib.Path(__file__).parent,
                              timeout=5).stdout.strip()
    except Exception:
        return ''


class MessageWriter:
    """RigChunk -> exactly the messages a simulator node publishes -> bag.

    The messages come from :class:`ring_sensor_sim.nodes.messages.MessageBuilder`, the one
    implementation the nodes publish with (same topics, fields, frame ids, stamps,
    schedule_progress rate); they are serialized with rclpy's
    ``serialize_message`` and written as raw CDR. Topics are those of a node in the root
    namespace (``/accel``, ``/motor_state``, ...); log time = stamp = simulated time."""

    def __init__(self, writer, kind, sample_rate, wrench=False):
        from rclpy.serialization import serialize_message
        from ring_sensor_sim.nodes.messages import FRAMES, TOPICS, MessageBuilder
        self.w = writer
        self.builder = MessageBuilder(FRAMES[kind], float(sample_rate), wrench=wrench)
        self._serialize = serialize_message
        rel = bagio.qos_profile(reliable=True, depth=10)
        qos = {'accel': bagio.qos_profile(True, 50), 'motor_state': bagio.qos_profile(False, 5)}
        self.topics = {}
        for rel_name, msgtype in TOPICS.items():
            if rel_name == 'handgrip/wrench' and not wrench:
                continue
            self.topics[rel_name] = '/' + rel_name.lstrip('/')
            writer.add_topic(self.topics[rel_name], msgtype, qos.get(rel_name, rel))

    def write_chunk(self, ch, progress_override=None, configuration=None):
        """Write chunk ``ch``; ``progress_override``: the runner's procedure state (a
        ScheduleState) instead of the rig's schedule; ``configuration``: the rig's, for
        schedule_progress while no schedule is loaded (as the node reports it)."""
        built = self.builder.build(ch, progress=progress_override, configuration=configuration)
        ser, write, names = self._serialize, self.w.write_raw, self.topics
        for topic, ns, msg in built.items():
            write(names[topic], ns, ser(msg))
        return built


def _open_bag(out_dir, name, overwrite, compression, custom):
    path = pathlib.Path(out_dir) / name
    custom = dict(custom)
    custom.update(simulated='true', generator='ring_sensor_analysis run_experiment',
                  source_commit=_git_commit(),
                  created=time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()))
    store = bagio.make_typestore()
    writer = bagio.BagWriter(path, overwrite=overwrite, compression=compression, typestore=store,
                             custom_data=custom)
    writer.open()
    return writer, store


def _sensor_params(axis, enabled=True, seed=0, strobe=True):
    return {'sensor.enabled': bool(enabled), 'sensor.axes': axis, 'sensor.vibration_axis': axis,
            'sensor.seed': int(seed), 'sensor.strobe_enabled': bool(strobe)}


def run_beam(number, out_dir, overwrite=False, compression='zstd', levels=None,
             level_duration=10.0, sensor=True, seed=0, sample_rate=10_000.0, name=None,
             quiet=False):
    """Beam experiment #number: each stiffness level from rest for ``level_duration`` s."""
    from ring_sensor_sim.model import presets
    from ring_sensor_sim.rig import BeamRig, ScheduleState
    exp = presets.beam_experiment(number)
    levels = list(exp.stiffness_levels if levels is None else levels)
    rig = BeamRig.from_experiment(number, params=_sensor_params('z', sensor, seed),
                                  sample_rate=float(sample_rate))
    config = dict(experiment=f'beam{number}', voltage=exp.voltage, setting=exp.setting,
                  off_balance_mass=exp.off_balance_mass, eccentricity=exp.eccentricity,
                  stiffness_levels=levels, level_duration=level_duration, from_rest=True,
                  sample_rate=rig.sample_rate, state_rate=rig.state_rate,
                  sensor_model=bool(sensor), accelerometer_axes='z', vibration_axis='z',
                  range_g=rig.parameters['sensor.range_g'], seed=seed,
                  motor={k[6:]: v for k, v in rig.parameters.items() if k.startswith('motor.')})
    name = name or f'beam{number}'
    writer, store = _open_bag(out_dir, name, overwrite, compression, {
        'experiment': f'beam{number}', 'sensor_model': 'on' if sensor else 'off',
        'configuration': json.dumps(config), 'procedure': EXPERIMENTS[f'beam{number}']})
    mw = MessageWriter(writer, 'beam', rig.sample_rate)
    total = len(levels) * level_duration
    bar = Progress(f'{name}', total=len(levels) * int(round(level_duration * rig.sample_rate)
                                                      / rig.chunk_size + 0.999), quiet=quiet)
    try:
        for j, K in enumerate(levels):
            rig.set_parameters(stiffness=float(K))
            rig.reset()                                   # motor from rest at each level
            t_level = rig.time
            for ch in rig.run(level_duration):
                cfg = rig.configuration
                elapsed = j * level_duration + (ch.t0 + ch.duration - t_level)
                prog = ScheduleState(name=f'beam{number}_levels_from_rest', loaded=True,
                                     running=True, repeat=False, elapsed=elapsed, duration=total,
                                     segment_index=j, segment_count=len(levels), cycle=0,
                                     stiffness=cfg.stiffness, damping=cfg.damping)
                mw.write_chunk(ch, prog)
                bar.update()
    finally:
        writer.close()      # a complete bag even when interrupted
    bar.close()
    return writer.path


def run_motor(out_dir, overwrite=False, compression='zstd', voltages=MOTOR_VOLTAGES,
              duration=1.0, sample_rate=10_000.0, name='motor', quiet=False):
    """Unloaded motor (m = 0) spin-ups from rest, exact motor state at 1 kHz."""
    from ring_sensor_sim.rig import BeamRig, ScheduleState
    params = _sensor_params('z', enabled=True, strobe=False)
    params.update(off_balance_mass=0.0, eccentricity=0.0, voltage=float(voltages[0]),
                  stiffness=1000.0)
    rig = BeamRig(params, sample_rate=float(sample_rate), state_rate=1000.0)
    config = dict(experiment='motor', voltages=list(voltages), duration=duration,
                  off_balance_mass=0.0, eccentricity=0.0, sample_rate=rig.sample_rate,
                  state_rate=rig.state_rate, strobe=False,
                  motor={k[6:]: v for k, v in rig.parameters.items() if k.startswith('motor.')})
    writer, store = _open_bag(out_dir, name, overwrite, compression, {
        'experiment': 'motor', 'sensor_model': 'accelerometer on, strobe off (exact speed)',
        'configuration': json.dumps(config), 'procedure': EXPERIMENTS['motor']})
    mw = MessageWriter(writer, 'beam', rig.sample_rate)
    bar = Progress(name, total=len(voltages) * int(math.ceil(duration * rig.sample_rate
                                                            / rig.chunk_size)), quiet=quiet)
    try:
        for j, V in enumerate(voltages):
            rig.set_parameters(voltage=float(V))
            rig.reset()
            t_run = rig.time
            for ch in rig.run(duration):
                prog = ScheduleState(name='motor_spin_ups', loaded=True, running=True,
                                     elapsed=j * duration + ch.t0 + ch.duration - t_run,
                                     duration=len(voltages) * duration, segment_index=j,
                                     segment_count=len(voltages), stiffness=math.nan,
                                     damping=math.nan)
                mw.write_chunk(ch, prog)
                bar.update()
    finally:
        writer.close()      # a complete bag even when interrupted
    bar.close()
    return writer.path


def run_ring(number, out_dir, overwrite=False, compression='zstd', preroll=2.0, sensor=True,
             seed=0, sample_rate=10_000.0, name=None, quiet=False):
    """Ring experiment #number: motor on the relaxed finger, then the 10 s grip preset."""
    from ring_sensor_sim.model import presets
    from ring_sensor_sim.rig import RingRig
    exp = presets.ring_experiment(number)
    rig = RingRig.from_experiment(number, params=_sensor_params('x', sensor, seed + 100),
                                  sample_rate=float(sample_rate))
    config = dict(experiment=f'ring{number}', voltage=exp.voltage, setting=exp.setting,
                  off_balance_mass=exp.off_balance_mass, eccentricity=exp.eccentricity,
                  system_mass=exp.system_mass, preroll=preroll,
                  grip='NFL 0 -> 1 linear over 4 s, hold 2 s, 1 -> 0 over 4 s',
                  sample_rate=rig.sample_rate, state_rate=rig.state_rate,
                  sensor_model=bool(sensor), accelerometer_axes='x', vibration_axis='x',
                  range_g=rig.parameters['sensor.range_g'], seed=seed + 100,
                  full_scale_force=exp.ring.full_scale_force,
                  motor={k[6:]: v for k, v in rig.parameters.items() if k.startswith('motor.')})
    name = name or f'ring{number}'
    writer, store = _open_bag(out_dir, name, overwrite, compression, {
        'experiment': f'ring{number}', 'sensor_model': 'on' if sensor else 'off',
        'configuration': json.dumps(config), 'procedure': EXPERIMENTS[f'ring{number}']})
    mw = MessageWriter(writer, 'ring', rig.sample_rate, wrench=True)
    n_pre = int(math.ceil(preroll * rig.sample_rate / rig.chunk_size))
    bar = Progress(name, total=n_pre + int(math.ceil(10.0 * rig.sample_rate / rig.chunk_size)),
                   quiet=quiet)
    try:
        rig.set_parameters(normalized_force_level=0.0)
        for ch in rig.run(preroll):
            mw.write_chunk(ch, configuration=rig.configuration)
            bar.update()
        duration = rig.load_preset('ring_grip')
        mw.builder.progress_now()          # as the node does after load_preset
        for ch in rig.run(duration):
            mw.write_chunk(ch, configuration=rig.configuration)
            bar.update()
    finally:
        writer.close()      # a complete bag even when interrupted
    bar.close()
    return writer.path


def run(name, out_dir='bags', overwrite=False, compression='zstd', quiet=False, **kw):
    if name.startswith('beam'):
        return run_beam(int(name[4:]), out_dir, overwrite, compression, quiet=quiet, **kw)
    if name == 'motor':
        return run_motor(out_dir, overwrite, compression, quiet=quiet, **kw)
    if name.startswith('ring'):
        return run_ring(int(name[4:]), out_dir, overwrite, compression, quiet=quiet, **kw)
    raise ValueError(f'experiment must be one of {", ".join(EXPERIMENTS)} or all, got {name!r}')


def main(argv=None):
    ap = argparse.ArgumentParser(prog='run_experiment', description=__doc__.split('\n')[0])
    ap.add_argument('experiment', choices=list(EXPERIMENTS) + ['all', 'list'])
    ap.add_argument('--out', default='bags', help='directory of the bags (default bags/)')
    ap.add_argument('--overwrite', action='store_true', help='replace existing bags')
    ap.add_argument('--compression', choices=bagio.COMPRESSION_CHOICES, default='zstd')
    ap.add_argument('--levels', help='beam only: comma-separated stiffness levels [N/m] '
                                     '(default: the 13 of the thesis)')
    ap.add_argument('--level-duration', type=float, default=10.0,
                    help='beam only: [s] per level (default 10, as the thesis recorded)')
    ap.add_argument('--sensor', choices=('on', 'off'), default='on',
                    help='sensor model (noise, range, quantization, strobe); default on')
    ap.add_argument('--seed', type=int, default=0, help='sensor noise seed')
    ap.add_argument('--name', help='bag name (default: the experiment name)')
    ap.add_argument('--quiet', action='store_true', help='no progress bar')
    args = ap.parse_args(argv)
    if args.experiment == 'list':
        for k, v in EXPERIMENTS.items():
            print(f'{k:6s} {v}')
        return 0
    names = list(EXPERIMENTS) if args.experiment == 'all' else [args.experiment]
    if args.name and len(names) > 1:
        ap.error('--name needs a single experiment')
    t_all = time.perf_counter()
    for name in names:
        kw = {}
        if name.startswith('beam'):
            kw.update(level_duration=args.level_duration, sensor=args.sensor == 'on',
                      seed=args.seed)
            if args.levels:
                try:
                    kw['levels'] = [float(v) for v in args.levels.split(',') if v.strip()]
                except ValueError:
                    ap.error(f'--levels must be comma-separated numbers [N/m], got {args.levels!r}')
        elif name.startswith('ring'):
            kw.update(sensor=args.sensor == 'on', seed=args.seed)
        if args.name:
            kw['name'] = args.name
        t0 = time.perf_counter()
        try:
            path = run(name, args.out, args.overwrite, args.compression, quiet=args.quiet, **kw)
        except bagio.BagExistsError as exc:
            print(f'run_experiment: {exc}', file=sys.stderr)
            return 2
        except ValueError as exc:        # ModelParameterError names field and range
            print(f'run_experiment: {exc}', file=sys.stderr)
            return 2
        size = sum(f.stat().st_size for f in pathlib.Path(path).iterdir()) / 1e6
        print(f'{name}: wrote {path} ({size:.1f} MB) in {time.perf_counter() - t0:.1f} s',
              flush=True)
    if len(names) > 1:
        print(f'all experiments in {time.perf_counter() - t_all:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
