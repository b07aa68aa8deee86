"""``calibrate``: fit the speed/amplitude -> grip force map of one subject and setting.

    ros2 run ring_sensor_estimator calibrate BAG -o subject01.yaml --subject S01

Reads a rosbag2 bag (MCAP or sqlite3, via ``rosbags``) that holds the force transducer
(``ground_truth`` GroundTruth.grip_force, or a WrenchStamped topic such as
``handgrip/wrench`` with the force along +z) and either the estimator's ``estimate``
topic (motor_frequency, vibration_amplitude) or the raw ``accel`` chunks (then the
estimator's spectral front end is run offline). Both are time-aligned by header stamps
(the truth interpolated at each estimate's stamp, never across holes longer than
``--max-gap``), fitted with :func:`ring_sensor_estimator.core.grip.fit_calibration` and
saved as YAML (schema in core/grip.py and the README). Load it with the node parameter
``calibration_file``.

Only estimates whose inputs were clean are used: windows flagged NO_SIGNAL, GAP,
SATURATED or TABLE_STALE are dropped (AMBIGUOUS ones are kept: the calibration maps the
measured frequency/amplitude directly and does not use the model inversion).

Exit codes: 0 ok, 2 bad input (message names the topic/field).
"""

import argparse
import pathlib
import sys

import numpy as np

from .core.flags import FLAG_GAP, FLAG_NO_SIGNAL, FLAG_SATURATED, FLAG_TABLE_STALE
from .core.grip import CalibrationError, align_to_estimates, fit_calibration
from .core.spectral import SpectralConfig, estimate_tone
from .core.window import Chunk, SlidingWindow

__all__ = ['read_bag_series', 'calibrate_bag', 'main']

_MSG_DIR = pathlib.Path(__file__).resolve().parents[2] / 'ring_sensor_msgs' / 'msg'
REJECT = FLAG_NO_SIGNAL | FLAG_GAP | FLAG_SATURATED | FLAG_TABLE_STALE


def _msg_dirs():
    import os
    dirs = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(pathlib.Path(prefix, 'share', 'ring_sensor_msgs', 'msg'))
    dirs.append(_MSG_DIR)
    return dirs


def typestore():
    """ROS 2 Jazzy typestore with ring_sensor_msgs registered from their .msg files."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    for d in _msg_dirs():
        files = sorted(d.glob('*.msg'))
        if files:
            types = {}
            for f in files:
                types.update(get_types_from_msg(f.read_text(), f'ring_sensor_msgs/msg/{f.stem}'))
            store.register(types)
            return store
    raise CalibrationError('ring_sensor_msgs', 'no .msg files found (source scripts/env.sh)')


def _stamp(h):
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def _norm(topic):
    return topic if topic.startswith('/') else '/' + topic


def read_bag_series(bag, estimate_topic='estimate', truth_topic='ground_truth', accel_topic='accel',
                    namespace=''):
    """Arrays from a bag: {'truth': (t, force), 'estimate': (t, w, A, flags) or None,
    'accel': list of Chunk or None}. Raises CalibrationError naming a missing topic."""
    from rosbags.highlevel import AnyReader
    path = pathlib.Path(bag)
    if not path.exists():
        raise CalibrationError('bag', f'{str(path)!r} does not exist')
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    topics = {k: ns + _norm(v) for k, v in
              (('estimate', estimate_topic), ('truth', truth_topic), ('accel', accel_topic))}
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types
        raise CalibrationError('bag', f'{str(path)!r} is not a readable rosbag2 bag ({exc})') from exc
    try:
        have = {c.topic: c.msgtype for c in reader.connections}
        if topics['truth'] not in have:
            raise CalibrationError('truth_topic', f'{topics["truth"]!r} not in the bag; topics: '
                                   + ', '.join(sorted(have)))
        if topics['estimate'] not in have and topics['accel'] not in have:
            raise CalibrationError('estimate_topic', f'neither {topics["estimate"]!r} nor '
                                   f'{topics["accel"]!r} in the bag; topics: ' + ', '.join(sorted(have)))
        truth_type = have[topics['truth']]
        if truth_type not in ('ring_sensor_msgs/msg/GroundTruth', 'geometry_msgs/msg/WrenchStamped'):
            raise CalibrationError('truth_topic', f'{topics["truth"]} is {truth_type}; allowed: '
                                   'ring_sensor_msgs/msg/GroundTruth or geometry_msgs/msg/WrenchStamped')
        use_est = topics['estimate'] in have
        want = [c for c in reader.connections
                if c.topic == topics['truth'] or (use_est and c.topic == topics['estimate'])
                or (not use_est and c.topic == topics['accel'])]
        tt, tf, et, ew, ea, ef, chunks = [], [], [], [], [], [], []
        for conn, _, data in reader.messages(connections=want):
            msg = reader.deserialize(data, conn.msgtype)
            if conn.topic == topics['truth']:
                tt.append(_stamp(msg.header))
                tf.append(msg.grip_force if truth_type.endswith('GroundTruth') else msg.wrench.force.z)
            elif conn.topic == topics['estimate']:
                et.append(_stamp(msg.header))
                ew.append(msg.motor_frequency)
                ea.append(msg.vibration_amplitude)
                ef.append(msg.flags)
            else:
                axis = (msg.x, msg.y, msg.z)[msg.vibration_axis]
                chunks.append(Chunk(int(msg.first_sample_index), float(msg.sample_rate),
                                    np.asarray(axis, dtype=float), int(msg.saturated_count),
                                    _stamp(msg.header), int(msg.sequence), float(msg.range)))
    finally:
        reader.close()
    out = {'truth': (np.array(tt), np.array(tf)), 'estimate': None, 'accel': None}
    if use_est:
        out['estimate'] = (np.array(et), np.array(ew), np.array(ea), np.array(ef, dtype=np.int64))
    else:
        out['accel'] = chunks
    return out


def estimates_from_chunks(chunks, window_duration=0.2, output_rate=20.0, w_min=10.0, w_max=2000.0):
    """(t, w, A, flags) from raw chunks with the estimator's window and spectral front end."""
    sw = SlidingWindow(window_duration, 1.0 / output_rate)
    cfg = SpectralConfig(w_min=w_min, w_max=w_max)
    t, w, a, f = [], [], [], []
    for c in sorted(chunks, key=lambda c: c.first_sample_index):
        for win in sw.push(c):
            tone = estimate_tone(win.samples, win.sample_rate, cfg,
                                 clip_level=win.clip_level if win.clip_level > 0 else None)
            t.append(win.end_stamp if win.end_stamp is not None else win.end_index / win.sample_rate)
            w.append(tone.frequency_end if np.isfinite(tone.frequency_end) else tone.frequency)
            a.append(tone.amplitude)
            f.append((win.flags | tone.flags) & 0x7F)
    return np.array(t), np.array(w), np.array(a), np.array(f, dtype=np.int64)


def calibrate_bag(bag, degree=3, amplitude_degree=0, subject='', setting=None, max_gap=0.05,
                  window_duration=0.2, w_range=(10.0, 2000.0), **topics):
    """Calibration from a bag (see module doc); returns (Calibration, info dict)."""
    series = read_bag_series(bag, **topics)
    tt, tf = series['truth']
    if series['estimate'] is not None:
        t, w, a, flags = series['estimate']
        source = 'estimate'
    else:
        t, w, a, flags = estimates_from_chunks(series['accel'], window_duration,
                                               w_min=w_range[0], w_max=w_range[1])
        source = 'accel'
    if t.size == 0:
        raise CalibrationError('estimate_topic', 'no estimates/accelerometer windows in the bag')
    force, ok = align_to_estimates(t, tt, tf, max_gap=max_gap)
    clean = ok & ((flags & REJECT) == 0) & np.isfinite(w) & np.isfinite(a)
    cal = fit_calibration(w[clean], force[clean], amplitude=a[clean] if amplitude_degree else None,
                          degree=degree, amplitude_degree=amplitude_degree, subject=subject,
                          setting=setting)
    pred, _ = cal.force(w[clean], a[clean])
    info = {'source': source, 'windows': int(t.size), 'used': int(clean.sum()),
            'rejected_flags': int((ok & ((flags & REJECT) != 0)).sum()),
            'unaligned': int((~ok).sum()),
            'rms_residual': float(np.sqrt(np.mean((pred - force[clean]) ** 2)))}
    return cal, info


def main(argv=None):
    p = argparse.ArgumentParser(prog='calibrate', description=__doc__.split('\n\n')[0])
    p.add_argument('bag', help='rosbag2 directory (MCAP or sqlite3)')
    p.add_argument('-o', '--output', required=True, help='calibration YAML to write')
    p.add_argument('--subject', default='', help='subject id stored in the file')
    p.add_argument('--namespace', default='', help='namespace of the ring (prefix of the topics)')
    p.add_argument('--estimate-topic', default='estimate')
    p.add_argument('--truth-topic', default='ground_truth',
                   help='GroundTruth (grip_force) or WrenchStamped (force.z) topic')
    p.add_argument('--accel-topic', default='accel', help='used when there is no estimate topic')
    p.add_argument('--degree', type=int, default=3, help='polynomial degree in frequency (1..4)')
    p.add_argument('--amplitude-degree', type=int, default=0,
                   help='degree of amplitude terms (0 = frequency only, the default: the '
                        'amplitude lags a changing grip differently from the speed, so amplitude '
                        'terms fitted on one squeeze generalise badly, see README)')
    p.add_argument('--max-gap', type=float, default=0.05,
                   help='[s] do not interpolate the truth across holes longer than this')
    p.add_argument('--setting', action='append', default=[], metavar='KEY=VALUE',
                   help='setting stored in the file, e.g. --setting voltage=0.75 (repeatable)')
    p.add_argument('--overwrite', action='store_true', help='replace an existing output file')
    args = p.parse_args(argv)
    setting = {}
    for kv in args.setting:
        if '=' not in kv:
            print(f'calibrate: --setting {kv!r}: expected KEY=VALUE', file=sys.stderr)
            return 2
        k, v = kv.split('=', 1)
        try:
            setting[k] = float(v)
        except ValueError:
            setting[k] = v
    out = pathlib.Path(args.output)
    if out.exists() and not args.overwrite:
        print(f'calibrate: {out} exists; not overwriting (use --overwrite)', file=sys.stderr)
        return 2
    try:
        cal, info = calibrate_bag(args.bag, degree=args.degree, amplitude_degree=args.amplitude_degree,
                                  subject=args.subject, setting=setting, max_gap=args.max_gap,
                                  estimate_topic=args.estimate_topic, truth_topic=args.truth_topic,
                                  accel_topic=args.accel_topic, namespace=args.namespace)
    except CalibrationError as e:
        print(f'calibrate: {e}', file=sys.stderr)
        return 2
    cal.save(str(out))
    print(f'calibrate: wrote {out}: {info["used"]} of {info["windows"]} windows from '
          f'{info["source"]} ({info["rejected_flags"]} flagged, {info["unaligned"]} without truth), '
          f'residual RMS {info["rms_residual"]:.3f} N, force {cal.force_range[0]:.2f}..'
          f'{cal.force_range[1]:.2f} N')
    return 0


if __name__ == '__main__':
    sys.exit(main())
