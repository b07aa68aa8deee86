"""RigChunk -> the architecture contract's ROS messages: the one implementation.

Used by the simulator nodes (which publish the messages) and by the experiment runners
of ``ring_sensor_analysis`` (which serialize them with
``rclpy.serialization.serialize_message`` and write the CDR bytes to a bag), so a bag
made offline holds exactly what a node would have published for the same rig chunks:
same topics, fields, frame ids, stamps and rates.

Plain message objects only (no rclpy node, no context)::

    from ring_sensor_sim.nodes.messages import FRAMES, MessageBuilder
    b = MessageBuilder(FRAMES['ring'], sample_rate=rig.sample_rate, wrench=True)
    out = b.build(rig.step(), configuration=rig.configuration)
    out.accel, out.motor, out.truth, out.wrench, out.progress, out.clock   # messages
    out.accel_ns, out.state_ns, out.end_ns                                  # stamps [ns]

Stamps: sample ``i`` is stamped ``stamp_base_ns + i / sample_rate`` (exact integer
nanoseconds); the base is 0 (simulated time, fast mode and bags) or the ROS time at
sample 0 (real-time mode). ``/clock`` carries the simulated time of the end of the chunk.
``schedule_progress`` goes out at most every ``progress_period`` s of simulated time
(stamped at the end of the chunk); :meth:`MessageBuilder.progress_now` forces the next.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Dict, List, Optional

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock

from ring_sensor_msgs.msg import AccelChunk, GroundTruth, MotorState, ScheduleProgress

__all__ = ['FRAMES', 'TOPICS', 'BuiltChunk', 'MessageBuilder', 'ns_to_time']

#: default frame ids per rig kind (the nodes prefix them with their namespace)
FRAMES: Dict[str, Dict[str, str]] = {
    'beam': {'accel_frame_id': 'beam_accel', 'motor_frame_id': 'beam_motor',
             'body_frame_id': 'beam_tip'},
    'ring': {'accel_frame_id': 'ring_accel', 'motor_frame_id': 'ring_motor',
             'body_frame_id': 'ring_finger', 'handgrip_frame_id': 'handgrip'},
}

#: topic (relative name) -> message type name, of what a sim node publishes
TOPICS = {
    'accel': 'ring_sensor_msgs/msg/AccelChunk',
    'motor_state': 'ring_sensor_msgs/msg/MotorState',
    'ground_truth': 'ring_sensor_msgs/msg/GroundTruth',
    'handgrip/wrench': 'geometry_msgs/msg/WrenchStamped',
    'schedule_progress': 'ring_sensor_msgs/msg/ScheduleProgress',
    '/clock': 'rosgraph_msgs/msg/Clock',
}

#: [s] of simulated time between schedule_progress messages
PROGRESS_PERIOD = 0.1


def ns_to_time(ns: int) -> Time:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def _f32(a) -> array.array:
    out = array.array('f')
    # through the buffer (byte view): one copy, no per-sample loop, no bytes temporary
    out.frombytes(memoryview(np.ascontiguousarray(a, dtype=np.float32)).cast('B'))
    return out


@dataclass
class BuiltChunk:
    """The messages of one rig chunk and their stamps [ns] (the bag log times)."""

    accel: AccelChunk
    accel_ns: int
    motor: List[MotorState]
    truth: List[GroundTruth]
    wrench: List[WrenchStamped]        # empty unless the builder has wrench=True
    state_ns: List[int]                # stamp of motor[k], truth[k], wrench[k]
    progress: Optional[ScheduleProgress]   # None when not due this chunk
    clock: Clock
    end_ns: int                        # stamp of progress and clock (end of the chunk)
    saturated_count: int = 0

    def items(self):
        """``(topic, stamp_ns, message)`` of every message, topics as the node names them."""
        yield 'accel', self.accel_ns, self.accel
        for ns, m in zip(self.state_ns, self.motor):
            yield 'motor_state', ns, m
        for ns, m in zip(self.state_ns, self.truth):
            yield 'ground_truth', ns, m
        for ns, m in zip(self.state_ns, self.wrench):
            yield 'handgrip/wrench', ns, m
        if self.progress is not None:
            yield 'schedule_progress', self.end_ns, self.progress
        yield '/clock', self.end_ns, self.clock


@dataclass
class MessageBuilder:
    """Builds the contract's messages of consecutive :class:`~ring_sensor_sim.rig.RigChunk`.

    ``frames``: ``accel_frame_id``, ``motor_frame_id``, ``body_frame_id`` (and
    ``handgrip_frame_id`` with ``wrench``); ``sample_rate`` [Hz] of the rig;
    ``stamp_base_ns``: ROS time [ns] of sample 0 (0 = simulated time)."""

    frames: Dict[str, str]
    sample_rate: float
    stamp_base_ns: int = 0
    wrench: bool = False
    progress_period: float = PROGRESS_PERIOD
    _last_progress_t: float = field(default=-math.inf, init=False, repr=False)

    def __post_init__(self):
        self._fs = Fraction(self.sample_rate)     # exact: stamps in integer ns
        need = ['accel_frame_id', 'motor_frame_id', 'body_frame_id']
        if self.wrench:
            need.append('handgrip_frame_id')
        missing = [k for k in need if k not in self.frames]
        if missing:
            raise ValueError(f'frames: missing {", ".join(missing)} (have {sorted(self.frames)})')

    # -------------------------------------------------------------------- time
    def sim_ns(self, sample_index: int) -> int:
        """Simulated time of a sample in integer nanoseconds (exact, no float drift)."""
        f = self._fs
        return (int(sample_index) * 1_000_000_000 * f.denominator) // f.numerator

    def stamp_ns(self, sample_index: int) -> int:
        return self.stamp_base_ns + self.sim_ns(sample_index)

    def stamp(self, sample_index: int) -> Time:
        return ns_to_time(self.stamp_ns(sample_index))

    def progress_now(self):
        """The next chunk carries a schedule_progress message (after a schedule change)."""
        self._last_progress_t = -math.inf

    # ------------------------------------------------------------------- build
    def build(self, c, progress=None, configuration=None) -> BuiltChunk:
        """Messages of chunk ``c``. ``progress``: a ScheduleState replacing the chunk's
        own (a runner's procedure); ``configuration``: the rig's Configuration now, whose
        stiffness/damping the progress message reports while no schedule is loaded."""
        fr = self.frames
        n0 = c.first_sample_index
        n = len(c)
        # ---- accel
        a = c.accel
        accel_ns = self.stamp_ns(n0)
        m = AccelChunk()
        h = m.header                      # fill the default header (no second Header())
        h.stamp = ns_to_time(accel_ns)
        h.frame_id = fr['accel_frame_id']
        m.sequence = int(c.sequence)
        m.first_sample_index = int(n0)
        m.sample_rate = float(c.sample_rate)
        m.x, m.y, m.z = _f32(a.x), _f32(a.y), _f32(a.z)
        m.vibration_axis = int(a.vibration_axis)
        m.range = float(a.range)
        m.saturated_count = int(a.saturated_count)

        # ---- motor_state, ground_truth, wrench at the state samples (one Time each)
        mo, tr = c.motor, c.truth
        base = self.stamp_base_ns
        state_ns = [base + self.sim_ns(i) for i in mo.sample_index.tolist()]
        stamps = [ns_to_time(ns) for ns in state_ns]
        no_encoder = bool(getattr(mo, 'strobe', False))   # strobe: angle, torque unmeasured
        cols = zip(stamps, mo.sequence.tolist(), mo.angular_velocity.tolist(),
                   mo.angular_velocity_variance.tolist(), mo.angle.tolist(),
                   mo.voltage.tolist(), mo.current.tolist(), mo.torque.tolist())
        mframe = fr['motor_frame_id']
        motor = []
        for st, seq, w, wv, ang, volt, cur, tq in cols:
            ms = MotorState()
            h = ms.header
            h.stamp = st                  # one Time per state sample, shared by its messages
            h.frame_id = mframe
            ms.sequence = seq
            ms.angular_velocity = w
            ms.angular_velocity_variance = wv
            ms.angle = math.nan if no_encoder else ang
            ms.voltage = volt
            ms.current = cur
            ms.torque = math.nan if no_encoder else tq
            motor.append(ms)
        bframe = fr['body_frame_id']
        grip = tr.grip_force.tolist()
        truth = []
        for st, seq, k, ks, km, cd, z, mm, nfl, f in zip(
                stamps, tr.sequence.tolist(), tr.stiffness.tolist(),
                tr.skin_stiffness.tolist(), tr.muscle_stiffness.tolist(), tr.damping.tolist(),
                tr.damping_ratio.tolist(), tr.system_mass.tolist(),
                tr.normalized_force_level.tolist(), grip):
            g = GroundTruth()
            h = g.header
            h.stamp = st
            h.frame_id = bframe
            g.sequence = seq
            g.stiffness = k
            g.skin_stiffness = ks
            g.muscle_stiffness = km
            g.damping = cd
            g.damping_ratio = z
            g.system_mass = mm
            g.normalized_force_level = nfl
            g.grip_force = f
            truth.append(g)
        wrench = []
        if self.wrench:
            hframe = fr['handgrip_frame_id']
            for st, f in zip(stamps, grip):
                w = WrenchStamped()
                h = w.header
                h.stamp = st
                h.frame_id = hframe
                w.wrench.force.z = f        # load-cell handgrip: grip force along +z
                wrench.append(w)

        # ---- schedule_progress (at most every progress_period s), /clock
        end_ns = self.stamp_ns(n0 + n)
        sp = None
        t_end = (n0 + n) / float(c.sample_rate)
        if t_end - self._last_progress_t >= self.progress_period - 1e-9:
            self._last_progress_t = t_end
            p = progress if progress is not None else c.progress
            sp = ScheduleProgress()
            sp.header.stamp = ns_to_time(end_ns)
            sp.name = p.name
            sp.running = bool(p.running)
            sp.repeat = bool(p.repeat)
            sp.elapsed = float(p.elapsed)
            sp.duration = float(p.duration)
            sp.segment_index = int(p.segment_index)
            sp.segment_count = int(p.segment_count)
            sp.cycle = int(p.cycle)
            if p.loaded or configuration is None:
                sp.stiffness, sp.damping = float(p.stiffness), float(p.damping)
            else:
                sp.stiffness = float(configuration.stiffness)
                sp.damping = float(configuration.damping)
        clock = Clock(clock=ns_to_time(self.sim_ns(n0 + n)))
        return BuiltChunk(accel=m, accel_ns=accel_ns, motor=motor, truth=truth, wrench=wrench,
                          state_ns=state_ns, progress=sp, clock=clock, end_ns=end_ns,
                          saturated_count=int(a.saturated_count))
