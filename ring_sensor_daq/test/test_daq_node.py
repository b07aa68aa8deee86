"""daq_node through the real ROS graph: lifecycle transitions by the ChangeState service,
parameter validation by SetParameters, data on accel from a replay file and from the
serial emulator over a pty, device loss and recovery seen on /diagnostics.

The node runs in its own process group (conftest ros_process: SIGINT, then SIGKILL)."""

import os
import signal
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from ring_sensor_msgs.msg import AccelChunk, MotorState  # noqa: E402

from ring_sensor_conftest import spin_until  # noqa: E402
from ring_sensor_daq.conversion import STANDARD_GRAVITY, ConversionError  # noqa: E402
from ring_sensor_daq.emulator import sine_accel  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from test_serial_pty import AMPLITUDE, FREQUENCY, LSB_SI, Emulator  # noqa: E402

RATE = 2000.0
SENS6 = 0.206          # MMA7361L V/g at 6 g (data sheet)


class Client:
    def __init__(self, node, ns):
        self.node, self.ns = node, ns
        self.change = node.create_client(ChangeState, f'{ns}/daq_node/change_state')
        self.get = node.create_client(GetState, f'{ns}/daq_node/get_state')
        self.setp = node.create_client(SetParameters, f'{ns}/daq_node/set_parameters')
        self.accel, self.diag, self.motor = [], [], []
        node.create_subscription(AccelChunk, f'{ns}/accel', self.accel.append,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        node.create_subscription(MotorState, f'{ns}/motor_state', self.motor.append,
                                 qos_profile_sensor_data)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 50)
        assert self.change.wait_for_service(timeout_sec=20), 'daq_node did not come up'

    def _diag(self, msg):
        for st in msg.status:
            if st.name.startswith(f'{self.ns}/daq_node'):
                self.diag.append((time.monotonic(), st))

    def call(self, client, req, timeout=10):
        fut = client.call_async(req)
        assert spin_until(self.node, fut.done, timeout), 'service call timed out'
        return fut.result()

    def transition(self, tid):
        return self.call(self.change, ChangeState.Request(transition=Transition(id=tid))).success

    def state(self):
        return self.call(self.get, GetState.Request()).current_state.id

    def set(self, name, value):
        if isinstance(value, bool):
            pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        elif isinstance(value, float):
            pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        elif isinstance(value, int):
            pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
        else:
            pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        res = self.call(self.setp, SetParameters.Request(
            parameters=[Parameter(name=name, value=pv)]))
        return res.results[0]

    def spin(self, seconds):
        spin_until(self.node, lambda: False, seconds)

    def last_diag(self):
        return self.diag[-1][1] if self.diag else None


def values(st):
    return {kv.key: kv.value for kv in st.values}


@pytest.fixture
def replay_csv(tmp_path):
    k = np.arange(int(RATE * 30))        # 30 s of data at 2 kHz
    volts = 1.65 + 0.5 * np.sin(2 * np.pi * 37.0 * k / RATE)
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write(f'# sample_rate: {RATE}\n# units: V\nz\n')
        f.write(''.join(f'{float(v)!r}\n' for v in volts))
    return str(path), volts


def test_lifecycle_through_change_state(ros_process, rclpy_node, replay_csv):
    path, volts = replay_csv
    ns = '/lc'
    proc = ros_process('ring_sensor_daq', 'daq_node', ros_args=[
        '-r', f'__ns:={ns}', '-p', 'backend:=replay', '-p', f'replay.file:={path}',
        '-p', 'sample_rate:=0.0', '-p', 'chunk_size:=100', '-p', 'accel_range_g:=6.0',
        '-p', 'diagnostics_period:=0.2', '-p', 'accel_frame_id:=ring_accel'])
    c = Client(rclpy_node, ns)
    assert c.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert c.transition(Transition.TRANSITION_CONFIGURE)
    assert c.state() == State.PRIMARY_STATE_INACTIVE
    c.spin(0.8)
    assert c.accel == []                                 # inactive: nothing published
    assert spin_until(rclpy_node, lambda: c.last_diag() is not None and
                      values(c.last_diag())['lifecycle_state'] == 'inactive', 5)
    st = c.last_diag()          # the replay is held: nothing of the file consumed unseen
    assert values(st)['samples'] == '0' and values(st)['not_published_inactive'] == '0'
    assert 'held' in st.message and st.level == DiagnosticStatus.OK, st.message

    assert c.transition(Transition.TRANSITION_ACTIVATE)
    assert c.state() == State.PRIMARY_STATE_ACTIVE
    assert spin_until(rclpy_node, lambda: len(c.accel) >= 15, 10), proc.output()
    msgs = list(c.accel)
    assert msgs[0].first_sample_index == 0 and msgs[0].sequence == 0   # the file's start
    for a, b in zip(msgs, msgs[1:]):
        assert b.sequence == a.sequence + 1
        assert b.first_sample_index == a.first_sample_index + len(a.z)
        ta = a.header.stamp.sec + a.header.stamp.nanosec * 1e-9
        tb = b.header.stamp.sec + b.header.stamp.nanosec * 1e-9
        # stamps follow the sample clock (slew limit 1 ms per chunk)
        assert tb - ta == pytest.approx(len(a.z) / RATE, abs=1.1e-3)
    m = msgs[0]
    assert m.header.frame_id == 'ring_accel' and m.sample_rate == RATE
    assert m.vibration_axis == AccelChunk.AXIS_Z and len(m.x) == 0 and len(m.y) == 0
    assert m.range == pytest.approx(6 * STANDARD_GRAVITY, rel=1e-6)
    for msg in msgs:
        idx = msg.first_sample_index
        expect = ((volts[idx:idx + len(msg.z)] - 1.65) / SENS6 * STANDARD_GRAVITY)
        np.testing.assert_allclose(np.asarray(msg.z), expect, rtol=1e-6, atol=1e-5)
        assert msg.saturated_count == 0

    assert spin_until(rclpy_node, lambda: len(c.motor) > 2, 5)
    assert np.isnan(c.motor[-1].angular_velocity) and c.motor[-1].voltage == 0.0

    assert c.transition(Transition.TRANSITION_DEACTIVATE)
    assert c.state() == State.PRIMARY_STATE_INACTIVE
    c.spin(0.3)
    n = len(c.accel)
    c.spin(0.7)
    assert len(c.accel) == n                             # stopped publishing
    # re-activation continues with the next sample of the file: nothing skipped while
    # inactive, the index contiguous, the stamps caught up with the pause
    assert c.transition(Transition.TRANSITION_ACTIVATE)
    t_act = rclpy_node.get_clock().now().nanoseconds * 1e-9
    assert spin_until(rclpy_node, lambda: len(c.accel) >= n + 5, 10)
    msgs = list(c.accel)
    for a, b in zip(msgs, msgs[1:]):
        assert b.sequence == a.sequence + 1
        assert b.first_sample_index == a.first_sample_index + len(a.z)
        assert (b.header.stamp.sec, b.header.stamp.nanosec) > \
            (a.header.stamp.sec, a.header.stamp.nanosec)
    resumed = msgs[n]
    idx = resumed.first_sample_index
    np.testing.assert_allclose(np.asarray(resumed.z),
                               (volts[idx:idx + len(resumed.z)] - 1.65) / SENS6 *
                               STANDARD_GRAVITY, rtol=1e-6, atol=1e-5)
    t_resumed = resumed.header.stamp.sec + resumed.header.stamp.nanosec * 1e-9
    assert t_resumed == pytest.approx(t_act, abs=0.3)    # not the ~1.3 s old clock
    assert c.transition(Transition.TRANSITION_DEACTIVATE)
    n = len(c.accel)
    assert c.transition(Transition.TRANSITION_CLEANUP)
    assert c.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert c.transition(Transition.TRANSITION_CONFIGURE)   # configurable again
    assert c.transition(Transition.TRANSITION_ACTIVATE)
    assert spin_until(rclpy_node, lambda: len(c.accel) > n + 5, 10)
    assert c.accel[-1].sequence > c.accel[n - 1].sequence
    assert c.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert c.state() == State.PRIMARY_STATE_FINALIZED
    assert proc.alive()


def test_invalid_transitions_are_refused_and_the_node_keeps_running(ros_process, rclpy_node,
                                                                   replay_csv):
    """A transition the current state does not have (by id or by label) is answered
    success=False; the process stays up and valid transitions still work (rclpy 7.1.x
    raised RCLError 'Transition is not registered' out of spin and the node died)."""
    path, _ = replay_csv
    ns = '/it'
    proc = ros_process('ring_sensor_daq', 'daq_node', ros_args=[
        '-r', f'__ns:={ns}', '-p', 'backend:=replay', '-p', f'replay.file:={path}',
        '-p', 'sample_rate:=0.0'])
    c = Client(rclpy_node, ns)
    by_label = ChangeState.Request(transition=Transition(label='activate'))
    for tid in (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE,
                Transition.TRANSITION_CLEANUP, Transition.TRANSITION_ACTIVE_SHUTDOWN,
                Transition.TRANSITION_ON_CONFIGURE_SUCCESS, 99):
        assert not c.transition(tid), tid
        assert proc.alive(), (tid, proc.output())
        assert c.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert not c.call(c.change, by_label).success
    assert not c.call(c.change, ChangeState.Request(
        transition=Transition(label='no_such_transition'))).success
    assert c.transition(Transition.TRANSITION_CONFIGURE)
    assert not c.transition(Transition.TRANSITION_CONFIGURE)        # already configured
    assert not c.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
    assert c.state() == State.PRIMARY_STATE_INACTIVE
    assert c.call(c.change, by_label).success                       # label of a valid one
    assert c.state() == State.PRIMARY_STATE_ACTIVE
    assert not c.transition(Transition.TRANSITION_CLEANUP)          # active: not allowed
    assert c.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert c.state() == State.PRIMARY_STATE_FINALIZED
    assert not c.transition(Transition.TRANSITION_CONFIGURE)
    assert proc.alive(), proc.output()
    assert 'not available' in proc.output()                          # logged with the reason


def test_parameters_are_validated_and_applied_live(ros_process, rclpy_node, replay_csv):
    path, volts = replay_csv
    ns = '/pv'
    ros_process('ring_sensor_daq', 'daq_node', ros_args=[
        '-r', f'__ns:={ns}', '-p', 'backend:=replay', '-p', f'replay.file:={path}',
        '-p', 'sample_rate:=0.0', '-p', 'motor_voltage_max:=3.0'])
    c = Client(rclpy_node, ns)
    assert c.transition(Transition.TRANSITION_CONFIGURE)
    r = c.set('port', '/dev/ttyUSB9')
    assert not r.successful and 'structural' in r.reason and 'port' in r.reason
    r = c.set('voltage', 4.0)
    assert not r.successful and 'voltage' in r.reason and 'motor_voltage_max' in r.reason
    r = c.set('vibration_axis', 'w')
    assert not r.successful and 'vibration_axis' in r.reason
    r = c.set('accel_range_g', 3.0)
    assert not r.successful and 'accel_range_g' in r.reason
    r = c.set('z.sensitivity', 1e-5)
    assert not r.successful and 'z.sensitivity' in r.reason
    assert c.set('voltage', 2.5).successful
    assert c.transition(Transition.TRANSITION_ACTIVATE)
    assert spin_until(rclpy_node, lambda: len(c.accel) >= 3, 10)
    # live calibration: a new zero-g offset shifts every reading by -0.1 V / 0.206 V/g * g
    assert c.set('z.zero_g_offset', 1.75).successful
    t_set = len(c.accel)
    assert spin_until(rclpy_node, lambda: len(c.accel) >= t_set + 8, 10)
    late = c.accel[-1]
    idx = late.first_sample_index
    expect = (volts[idx:idx + len(late.z)] - 1.75) / SENS6 * STANDARD_GRAVITY
    np.testing.assert_allclose(np.asarray(late.z), expect, rtol=1e-6, atol=1e-5)
    assert spin_until(rclpy_node, lambda: c.motor and c.motor[-1].voltage == 2.5, 5)


def test_bad_replay_file_fails_configure_with_the_reason_on_diagnostics(ros_process,
                                                                         rclpy_node, tmp_path):
    ns = '/br'
    files = {}
    for name, line in (('abc', 'abc'), ('zero', '0'), ('negative', '-100')):
        files[name] = str(tmp_path / f'{name}.csv')
        with open(files[name], 'w') as f:
            f.write(f'# sample_rate: {line}\nz\n' + '1.65\n' * 50)
    proc = ros_process('ring_sensor_daq', 'daq_node', ros_args=[
        '-r', f'__ns:={ns}', '-p', 'backend:=replay', '-p', f"replay.file:={files['abc']}",
        '-p', 'sample_rate:=0.0', '-p', 'replay.rate:=20.0', '-p', 'chunk_size:=1000',
        '-p', 'diagnostics_period:=0.1'])
    c = Client(rclpy_node, ns)
    for name, path in files.items():
        assert c.set('replay.file', path).successful
        c.diag.clear()
        assert not c.transition(Transition.TRANSITION_CONFIGURE), name
        assert c.state() == State.PRIMARY_STATE_UNCONFIGURED
        assert spin_until(rclpy_node, lambda: c.last_diag() is not None, 5)
        st = c.last_diag()
        assert st.level == DiagnosticStatus.ERROR, (name, st.message)
        assert 'sample_rate' in st.message and path in st.message, st.message
        assert path in values(st)['last_error']
        assert c.accel == []
    assert proc.alive()
    log = proc.output()
    assert all(f'configure failed: replay file {p!r}' in log for p in files.values()), log

    # a NaN beyond the first parsed block (configure reads only that): every sample
    # before it is published, none after, and the reason is on diagnostics and in the log
    bad_row, late = 40000, str(tmp_path / 'late_nan.csv')
    rows = [f'{1.65 + 1e-3 * (k % 100)!r}' for k in range(bad_row + 3000)]
    rows[bad_row] = 'nan'
    with open(late, 'w') as f:
        f.write(f'# sample_rate: {RATE}\nz\n' + '\n'.join(rows) + '\n')
    assert sum(len(r) + 1 for r in rows[:bad_row]) > 2 ** 18      # beyond the first block
    assert c.set('replay.file', late).successful
    assert c.transition(Transition.TRANSITION_CONFIGURE), proc.output()
    assert c.transition(Transition.TRANSITION_ACTIVATE)
    assert spin_until(rclpy_node, lambda: c.last_diag() is not None and
                      'replay stopped' in c.last_diag().message, 10), \
        [st.message for _, st in c.diag[-3:]]
    st = c.last_diag()
    assert st.level == DiagnosticStatus.ERROR
    assert f'line {bad_row + 3}' in st.message and 'not finite' in st.message, st.message
    c.spin(0.3)
    assert [m.sequence for m in c.accel] == list(range(len(c.accel)))    # none lost
    got = np.concatenate([np.asarray(m.z) for m in c.accel])
    assert got.size == bad_row and np.all(np.isfinite(got))
    expect = (np.array([float(r) for r in rows[:bad_row]]) - 1.65) / SENS6 * STANDARD_GRAVITY
    np.testing.assert_allclose(got, expect, rtol=1e-6, atol=1e-5)
    assert 'replay stopped' in proc.output()


def test_unexpected_backend_exception_fails_configure_with_a_reason(rclpy_node, tmp_path,
                                                                    monkeypatch):
    """Defence in depth: an exception that is not a DeviceError (a backend bug) is logged
    and put on diagnostics, not turned into a silent ERROR transition by rclpy."""
    import rclpy.parameter
    import ring_sensor_daq.daq_node as daq_node

    class Broken:
        channel_axes = ('z',)
        is_open = False

        def open(self):
            return 1 / 0

        def close(self):
            pass

    monkeypatch.setattr(daq_node, 'make_device', lambda backend, **kw: Broken())
    p = rclpy.parameter.Parameter
    node = daq_node.DaqNode(parameter_overrides=[
        p('backend', value='replay'), p('replay.file', value=str(tmp_path / 'r.csv'))])
    try:
        assert node.trigger_configure() == daq_node.TransitionCallbackReturn.FAILURE
        assert node._state_machine.current_state[1] == 'unconfigured'
        assert 'ZeroDivisionError' in node._last_error, node._last_error
    finally:
        node.destroy_node()


def test_default_sensitivity_is_the_data_sheet_value_of_the_range(rclpy_node):
    """x/y/z.sensitivity 0 = the MMA7361L data-sheet value of accel_range_g (800 mV/g at
    1.5 g, 206 mV/g at 6 g); a range without one is an error, never a silent 206 mV/g."""
    from ring_sensor_daq.daq_node import DaqNode
    node = DaqNode()
    try:
        v = node._values()
        for rng, sens in ((1.5, 0.800), (6.0, SENS6)):
            cfg = node._conversion_config(dict(v, accel_range_g=rng))
            for axis in 'xyz':
                assert cfg.calibration[axis].sensitivity == pytest.approx(sens, rel=1e-12)
        cfg = node._conversion_config(dict(v, accel_range_g=6.0, **{'y.sensitivity': -0.21}))
        assert cfg.calibration['y'].sensitivity == -0.21         # a calibration wins
        with pytest.raises(ConversionError, match='accel_range_g'):
            node._conversion_config(dict(v, accel_range_g=3.0))
        errors = node._validate(dict(v, accel_range_g=3.0))
        assert len(errors) == 1 and 'accel_range_g' in errors[0], errors
    finally:
        node.destroy_node()


def test_configure_fails_clearly_without_device(ros_process, rclpy_node, tmp_path):
    ns = '/nf'
    missing = str(tmp_path / 'no-such-tty')
    ros_process('ring_sensor_daq', 'daq_node', ros_args=[
        '-r', f'__ns:={ns}', '-p', 'backend:=serial', '-p', f'port:={missing}',
        '-p', 'diagnostics_period:=0.2'])
    c = Client(rclpy_node, ns)
    assert not c.transition(Transition.TRANSITION_CONFIGURE)
    assert c.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert spin_until(rclpy_node, lambda: c.last_diag() is not None and
                      c.last_diag().level == DiagnosticStatus.ERROR, 5)
    assert missing in c.last_diag().message


def test_nidaqmx_without_driver_fails_configure_naming_it(ros_process, rclpy_node):
    nidaqmx = pytest.importorskip('nidaqmx')
    try:
        nidaqmx.system.System.local().devices.device_names
        pytest.skip('an NI-DAQmx driver is installed here')
    except nidaqmx.errors.DaqNotFoundError:
        pass
    ns = '/ring1'          # the shipped example parameter file (README bring-up)
    params = os.path.join(os.path.dirname(HERE), 'config', 'usb6009_ring.yaml')
    ros_process('ring_sensor_daq', 'daq_node', ros_args=[
        '-r', f'__ns:={ns}', '--params-file', params, '-p', 'diagnostics_period:=0.2'])
    c = Client(rclpy_node, ns)
    assert not c.transition(Transition.TRANSITION_CONFIGURE)
    assert c.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert spin_until(rclpy_node, lambda: c.last_diag() is not None and
                      'NI-DAQmx driver' in c.last_diag().message, 5)
    assert c.last_diag().level == DiagnosticStatus.ERROR


def test_serial_device_loss_is_diagnosed_and_recovered(ros_process, rclpy_node, tmp_path):
    emu = Emulator(tmp_path, '--axes', 'z', '--duration', '60', '--unplug-for', '1.5',
                   '--bad-crc-rate', '0.03', '--garbage-rate', '0.05', '--seed', '3')
    ns = '/sr'
    try:
        proc = ros_process('ring_sensor_daq', 'daq_node', ros_args=[
            '-r', f'__ns:={ns}', '-p', 'backend:=serial', '-p', f'port:={emu.link}',
            '-p', 'sample_rate:=5000.0', '-p', 'accel_range_g:=1.5',
            '-p', 'diagnostics_period:=0.25', '-p', 'reconnect.initial_backoff:=0.05',
            '-p', 'reconnect.max_backoff:=0.4', '-p', 'voltage:=1.2'])
        c = Client(rclpy_node, ns)
        assert c.transition(Transition.TRANSITION_CONFIGURE), proc.output()
        assert c.transition(Transition.TRANSITION_ACTIVATE)
        assert spin_until(rclpy_node, lambda: len(c.accel) > 20, 10)
        assert spin_until(rclpy_node, lambda: c.last_diag() is not None and
                          c.last_diag().level != DiagnosticStatus.ERROR, 5)
        # corrupt frames are counted and diagnosed, never published: every sample before
        # the unplug is the emulator's sine (device index = published index until then)
        assert spin_until(rclpy_node, lambda: any(
            'corrupt' in st.message for _, st in c.diag), 5)
        for m in list(c.accel):
            k = np.arange(m.first_sample_index, m.first_sample_index + len(m.z))
            truth = sine_accel(k, 5000.0, ('z',), AMPLITUDE, FREQUENCY)[:, 0]
            assert np.max(np.abs(np.asarray(m.z) - truth)) <= 0.5 * LSB_SI + 1e-4
        os.kill(emu.proc.pid, signal.SIGUSR1)              # unplug for 1.5 s
        assert spin_until(rclpy_node, lambda: any(
            st.level == DiagnosticStatus.ERROR and 'lost' in st.message for _, st in c.diag), 8)
        t_err = next(t for t, st in c.diag if st.level == DiagnosticStatus.ERROR)
        n_at_loss = len(c.accel)
        assert spin_until(rclpy_node, lambda: len(c.accel) > n_at_loss + 20 and any(
            t > t_err and st.level != DiagnosticStatus.ERROR for t, st in c.diag), 10), \
            (proc.output(), [st.message for _, st in c.diag[-3:]], emu.proc.poll(), emu.proc.stderr.read() if emu.proc.poll() is not None else '')
        assert c.state() == State.PRIMARY_STATE_ACTIVE      # no transition, no restart
        assert proc.alive()
        msgs = list(c.accel)
        seqs = [m.sequence for m in msgs]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))   # every chunk published
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))       # never backwards
        jumps = [(b.first_sample_index - a.first_sample_index - len(a.z), a, b)
                 for a, b in zip(msgs, msgs[1:])]
        big = [j for j in jumps if j[0] != 0]
        assert all(j[0] > 0 for j in big)                  # index never goes back
        outage = max(j[0] for j in big) / 5000.0
        assert 1.0 <= outage <= 3.0                        # unplugged 1.5 s: a visible gap
        c.spin(1.0)
        after = values(c.diag[-1][1])
        assert c.diag[-1][1].level != DiagnosticStatus.ERROR
        assert int(after['losses']) >= 1 and int(after['device_resets']) >= 1
        # achieved rate over the last diagnostics period (0.25 s) while streaming again
        assert float(after['achieved_sample_rate']) == pytest.approx(5000, rel=0.3)
    finally:
        emu.stop()
    stats = emu.summary()
    # the motor voltage was sent at activation and again after the re-plug: one command
    # per attach (the emulator records every 'V' line it receives, in order)
    assert stats['unplugs'] >= 1
    assert stats['commands'].count(1.2) >= 2, stats['commands']


def test_autostart_waits_for_the_device_then_publishes(ros_process, rclpy_node, tmp_path):
    ns = '/as'
    link = str(tmp_path / 'ttyRING0')          # the emulator creates it later
    proc = ros_process('ring_sensor_daq', 'daq_node', ros_args=[
        '-r', f'__ns:={ns}', '-p', 'backend:=serial', '-p', f'port:={link}',
        '-p', 'sample_rate:=5000.0', '-p', 'autostart:=true',
        '-p', 'reconnect.max_backoff:=0.5', '-p', 'diagnostics_period:=0.2'])
    c = Client(rclpy_node, ns)
    assert spin_until(rclpy_node, lambda: c.last_diag() is not None and
                      c.last_diag().level == DiagnosticStatus.ERROR, 10)
    assert c.state() == State.PRIMARY_STATE_UNCONFIGURED
    emu = Emulator(tmp_path, '--axes', 'z', '--duration', '30')
    try:
        assert spin_until(rclpy_node, lambda: len(c.accel) > 10, 15), proc.output()
        assert c.state() == State.PRIMARY_STATE_ACTIVE
    finally:
        emu.stop()
