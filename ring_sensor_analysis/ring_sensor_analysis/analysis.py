"""ROS-free extraction of the thesis's quantities from a bag (plain numpy arrays).

:func:`load` reads one bag into time series per message type (topics are found by
type, so namespaced topics and DAQ bags work the same):

* ``accel``: samples of the vibration axis on the exact sample grid (missing chunks
  become NaN), the sensor range and saturation counts;
* ``motor``: motor_state (speed, its variance, voltage, current, torque);
* ``truth``: ground_truth (stiffness, damping, damping ratio, masses, NFL, grip force);
* ``wrench``: the handgrip load cell (``geometry_msgs/WrenchStamped``, force along +z);

and :func:`segments` / :func:`level_results` cut a beam recording into its stiffness
levels and measure, for each level, the motor speed and the vibration amplitude from the
accelerometer with the estimator's spectral module (the same code the online estimator
runs), as the thesis did from its accelerometer and stroboscope.

Everything missing from a bag is ``None``; callers say so and skip what needs it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import yaml

from . import bagio

ACCEL_T = 'ring_sensor_msgs/msg/AccelChunk'
MOTOR_T = 'ring_sensor_msgs/msg/MotorState'
TRUTH_T = 'ring_sensor_msgs/msg/GroundTruth'
PROGRESS_T = 'ring_sensor_msgs/msg/ScheduleProgress'
ESTIMATE_T = 'ring_sensor_msgs/msg/StiffnessEstimate'
WRENCH_T = 'geometry_msgs/msg/WrenchStamped'


class MissingData(LookupError):
    """A figure needs a topic/field the bag does not have (message says which)."""


def _ns(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass
class AccelSeries:
    topic: str
    t: np.ndarray            # [s] time of every sample (bag-relative, see Recording.t0)
    a: np.ndarray            # [m/s^2] vibration-axis samples (NaN = missing)
    sample_rate: float       # [Hz]
    range: float             # [m/s^2] full scale (0 = unknown)
    axis: int
    saturated: int           # samples at/beyond range (sum of saturated_count)
    gaps: int                # chunk-sequence jumps
    frame_id: str = ''


@dataclass
class Recording:
    path: pathlib.Path
    name: str
    custom: dict
    topics: dict
    t0: float                                   # [s] absolute time of t = 0
    accel: Optional[AccelSeries] = None
    motor: Optional[dict] = None
    truth: Optional[dict] = None
    wrench: Optional[dict] = None
    progress: Optional[dict] = None
    notes: list = field(default_factory=list)

    @property
    def experiment(self):
        return self.custom.get('experiment', '')

    @property
    def simulated(self):
        return str(self.custom.get('simulated', '')).lower() == 'true'

    def config(self):
        """Experiment configuration stored by the runner (JSON in custom_data), or {}."""
        raw = self.custom.get('configuration')
        return json.loads(raw) if raw else {}

    def require(self, *what):
        missing = [w for w in what if getattr(self, w) is None]
        if missing:
            kinds = {'accel': ACCEL_T, 'motor': MOTOR_T, 'truth': TRUTH_T, 'wrench': WRENCH_T,
                     'progress': PROGRESS_T}
            raise MissingData(f'bag {self.name} has no ' + ', '.join(
                f'{w} topic ({kinds[w]})' for w in missing))


def _pick(topics, msgtype, prefer=None, namespace=None):
    cands = sorted(t for t, (ty, n) in topics.items() if ty == msgtype and n > 0)
    if namespace:
        ns = '/' + namespace.strip('/') + '/'
        cands = [t for t in cands if t.startswith(ns)]
    if prefer:
        pref = [t for t in cands if t.endswith(prefer)]
        if pref:
            return pref[0], cands
        return None, cands
    return (cands[0] if cands else None), cands


def _custom_data(path):
    meta = path / 'metadata.yaml'
    if not meta.is_file():
        return {}
    info = yaml.safe_load(meta.read_text()).get('rosbag2_bagfile_information', {})
    return dict(info.get('custom_data') or {})


def load(path, namespace=None):
    """Read a bag into a :class:`Recording` (only the types the figures use)."""
    path = pathlib.Path(path)
    topics = bagio.bag_topics(path)
    rec = Recording(path=path, name=path.name, custom=_custom_data(path), topics=topics, t0=0.0)
    accel_topic, accel_all = _pick(topics, ACCEL_T, namespace=namespace)
    motor_topic, _ = _pick(topics, MOTOR_T, namespace=namespace)
    truth_topic, _ = _pick(topics, TRUTH_T, namespace=namespace)
    wrench_topic, wrench_all = _pick(topics, WRENCH_T, prefer='handgrip/wrench',
                                     namespace=namespace)
    progress_topic, _ = _pick(topics, PROGRESS_T, namespace=namespace)
    if len(accel_all) > 1:
        rec.notes.append(f'{len(accel_all)} accel topics; using {accel_topic} '
                         '(choose another with --namespace)')
    wanted = [t for t in (accel_topic, motor_topic, truth_topic, wrench_topic, progress_topic)
              if t]
    chunks, motor, truth, wrench, progress = [], [], [], [], []
    for topic, _, _, m in bagio.read_messages(path, topics=wanted):
        if topic == accel_topic:
            chunks.append(m)
        elif topic == motor_topic:
            motor.append((_ns(m.header.stamp), m.angular_velocity, m.angular_velocity_variance,
                          m.angle, m.voltage, m.current, m.torque))
        elif topic == truth_topic:
            truth.append((_ns(m.header.stamp), m.stiffness, m.skin_stiffness, m.muscle_stiffness,
                          m.damping, m.damping_ratio, m.system_mass, m.normalized_force_level,
                          m.grip_force))
        elif topic == wrench_topic:
            wrench.append((_ns(m.header.stamp), m.wrench.force.z))
        elif topic == progress_topic:
            progress.append((_ns(m.header.stamp), m.segment_index, m.segment_count,
                             m.stiffness, m.damping, m.elapsed, m.running))
    starts = [s[0][0] for s in (motor, truth, wrench) if s]
    if chunks:
        starts.append(_ns(chunks[0].header.stamp))
    t0_ns = min(starts) if starts else 0
    rec.t0 = t0_ns * 1e-9

    def rel(ns):
        return (np.asarray(ns, dtype=np.int64) - t0_ns) * 1e-9

    if chunks:
        rec.accel = _accel_series(accel_topic, chunks, t0_ns)
    if motor:
        a = np.array([r[1:] for r in motor], dtype=float)
        rec.motor = dict(topic=motor_topic, t=rel([r[0] for r in motor]), speed=a[:, 0],
                         speed_variance=a[:, 1], angle=a[:, 2], voltage=a[:, 3],
                         current=a[:, 4], torque=a[:, 5])
    if truth:
        a = np.array([r[1:] for r in truth], dtype=float)
        rec.truth = dict(topic=truth_topic, t=rel([r[0] for r in truth]), stiffness=a[:, 0],
                         skin_stiffness=a[:, 1], muscle_stiffness=a[:, 2], damping=a[:, 3],
                         damping_ratio=a[:, 4], system_mass=a[:, 5], nfl=a[:, 6],
                         grip_force=a[:, 7])
    if wrench:
        rec.wrench = dict(topic=wrench_topic, t=rel([r[0] for r in wrench]),
                          force=np.array([r[1] for r in wrench], dtype=float))
    if progress:
        rec.progress = dict(topic=progress_topic, t=rel([r[0] for r in progress]),
                            segment=np.array([r[1] for r in progress]),
                            stiffness=np.array([r[3] for r in progress], dtype=float))
    return rec


def _accel_series(topic, chunks, t0_ns):
    first = chunks[0]
    fs = float(first.sample_rate)
    axis = int(first.vibration_axis)
    name = 'xyz'[axis] if axis < 3 else 'x'

    def samples(m):
        arr = getattr(m, name)
        if len(arr) == 0:             # vibration axis not measured: first measured axis
            for other in (m.x, m.y, m.z):
                if len(other):
                    return other
        return arr

    base_index = int(first.first_sample_index)
    end = max(int(m.first_sample_index) + len(samples(m)) for m in chunks) - base_index
    a = np.full(end, np.nan, dtype=np.float64)
    gaps = 0
    prev_seq = None
    for m in chunks:
        s = np.asarray(samples(m), dtype=np.float64)
        i = int(m.first_sample_index) - base_index
        a[i:i + len(s)] = s
        if prev_seq is not None and int(m.sequence) != prev_seq + 1:
            gaps += 1
        prev_seq = int(m.sequence)
    t_first = (_ns(first.header.stamp) - t0_ns) * 1e-9
    t = t_first + np.arange(end) / fs
    return AccelSeries(topic=topic, t=t, a=a, sample_rate=fs, range=float(first.range),
                       axis=axis, saturated=int(sum(int(m.saturated_count) for m in chunks)),
                       gaps=gaps, frame_id=first.header.frame_id)


# --------------------------------------------------------------------------- levels
@dataclass
class Segment:
    index: int
    t_start: float
    t_end: float
    stiffness: float
    damping: float
    damping_ratio: float
    system_mass: float


def segments(rec, min_duration=0.5):
    """Constant-stiffness stretches of a recording (from ground_truth, else progress)."""
    if rec.truth is not None:
        t, K = rec.truth['t'], rec.truth['stiffness']
        extra = rec.truth
    elif rec.progress is not None:
        t, K = rec.progress['t'], rec.progress['stiffness']
        extra = None
    else:
        raise MissingData(f'bag {rec.name} has neither ground_truth ({TRUTH_T}) nor '
                          f'schedule_progress ({PROGRESS_T}): the stiffness levels are unknown')
    change = np.flatnonzero(np.abs(np.diff(K)) > 1e-9 * np.maximum(np.abs(K[1:]), 1.0)) + 1
    bounds = np.concatenate([[0], change, [len(K)]])
    out = []
    t_end_all = t[-1] + (np.median(np.diff(t)) if len(t) > 1 else 0.0)
    for j in range(len(bounds) - 1):
        i0, i1 = bounds[j], bounds[j + 1]
        t_start = t[i0]
        t_end = t[i1] if i1 < len(t) else t_end_all
        if t_end - t_start < min_duration:
            continue
        sel = slice(i0, i1)
        out.append(Segment(
            index=len(out), t_start=float(t_start), t_end=float(t_end), stiffness=float(K[i0]),
            damping=float(np.median(extra['damping'][sel])) if extra else math.nan,
            damping_ratio=float(np.median(extra['damping_ratio'][sel])) if extra else math.nan,
            system_mass=float(np.median(extra['system_mass'][sel])) if extra else math.nan))
    if not out:
        raise MissingData(f'bag {rec.name}: no stiffness level lasts {min_duration} s or more')
    return out


def spectral_config(w_max, w_min=2 * math.pi * 10.0, **kw):
    """Spectral settings for offline analysis. ``harmonic_order=1``: the strongest line in
    [w_min, w_max] is the motor fundamental (the eccentric mass forces at 1x the speed;
    clipping harmonics are weaker). The estimator's sub-harmonic search (order 4) can
    pick a line ~45 dB below the fundamental at f/2 on the ring recordings, so it is off."""
    from ring_sensor_estimator.core.spectral import SpectralConfig
    kw.setdefault('harmonic_order', 1)
    return SpectralConfig(w_min=float(w_min), w_max=float(w_max), **kw)


def tone_track(acc, t_start, t_end, window, w_max, hop=None, w_min=2 * math.pi * 10.0):
    """Windowed estimates over [t_start, t_end): arrays t_mid, frequency [rad/s],
    amplitude [m/s^2], clipped fraction. Uses ring_sensor_estimator.core.spectral."""
    from ring_sensor_estimator.core.spectral import estimate_tone
    cfg = spectral_config(w_max=w_max, w_min=max(w_min, 2 * 2 * math.pi / window * 1.01))
    hop = hop or window
    fs = acc.sample_rate
    n = int(round(window * fs))
    i0 = max(int(np.searchsorted(acc.t, t_start)), 0)
    i1 = min(int(np.searchsorted(acc.t, t_end)), len(acc.a))
    step = max(int(round(hop * fs)), 1)
    # Readings at the range come out of the DAQ quantizer up to one LSB *below* the range
    # (USB-6009, 13 bit over +-10 V: 0.2 % of the 6 g range), so treat everything within
    # 0.5 % of the range as clipped.
    clip = 0.995 * acc.range if acc.range > 0 else None
    rows = []
    for i in range(i0, i1 - n + 1, step):
        x = acc.a[i:i + n]
        valid = np.isfinite(x)
        if valid.sum() < 0.5 * n:
            continue
        est = estimate_tone(np.where(valid, x, 0.0), fs, cfg, clip_level=clip, valid=valid)
        if not est.ok:
            continue
        rows.append((acc.t[i] + 0.5 * n / fs, est.frequency, est.amplitude,
                     est.n_clipped / max(est.n_samples, 1), math.sqrt(max(est.frequency_variance, 0))))
    if not rows:
        return dict(t=np.empty(0), frequency=np.empty(0), amplitude=np.empty(0),
                    clipped=np.empty(0), frequency_std=np.empty(0))
    a = np.array(rows)
    return dict(t=a[:, 0], frequency=a[:, 1], amplitude=a[:, 2], clipped=a[:, 3],
                frequency_std=a[:, 4])


@dataclass
class LevelResult:
    segment: Segment
    speed: float                 # [rad/s] from the accelerometer (spectral fit), steady part
    speed_std: float
    amplitude: float             # [m/s^2] acceleration amplitude of the fundamental
    peak_accel: float            # [m/s^2] max |a| in the steady part (what a scope shows)
    clipped_fraction: float
    strobe_speed: float          # [rad/s] mean motor_state speed in the steady part (NaN: none)
    true_speed: float = math.nan # [rad/s] (same as strobe when the bag's speed is exact)

    @property
    def displacement(self):
        """|X| = |Acc| / w^2 (thesis Eq. 20) [m]."""
        return self.amplitude / self.speed ** 2 if self.speed > 0 else math.nan


def level_results(rec, w_max, settle=2.0, window=0.5, hop=1.0, progress=None):
    """Per stiffness level: speed and amplitude over the part after ``settle`` seconds."""
    rec.require('accel')
    out = []
    for seg in segments(rec):
        t_a = seg.t_start + min(settle, 0.5 * (seg.t_end - seg.t_start))
        tr = tone_track(rec.accel, t_a, seg.t_end, window, w_max, hop=hop)
        sel = (rec.accel.t >= t_a) & (rec.accel.t < seg.t_end)
        peak = float(np.nanmax(np.abs(rec.accel.a[sel]))) if sel.any() else math.nan
        strobe = math.nan
        if rec.motor is not None:
            ms = (rec.motor['t'] >= t_a) & (rec.motor['t'] < seg.t_end)
            vals = rec.motor['speed'][ms]
            vals = vals[np.isfinite(vals)]
            if vals.size:
                strobe = float(np.mean(vals))
        if tr['frequency'].size:
            out.append(LevelResult(seg, float(np.median(tr['frequency'])),
                                   float(np.std(tr['frequency'])),
                                   float(np.median(tr['amplitude'])), peak,
                                   float(np.mean(tr['clipped'])), strobe))
        else:
            out.append(LevelResult(seg, math.nan, math.nan, math.nan, peak, math.nan, strobe))
        if progress:
            progress()
    return out


def as_table(results):
    """List of dicts (for JSON) of level results."""
    rows = []
    for r in results:
        d = dataclasses.asdict(r.segment)
        d.update(speed=r.speed, speed_std=r.speed_std, amplitude=r.amplitude,
                 peak_accel=r.peak_accel, clipped_fraction=r.clipped_fraction,
                 strobe_speed=r.strobe_speed, displacement=r.displacement)
        rows.append(d)
    return rows
