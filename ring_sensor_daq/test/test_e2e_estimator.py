"""End to end without hardware: emulated MCU (the model library's beam at K = 1500 N/m)
-> pty -> daq_node -> estimator_node. The estimator, which cannot tell that the data
came from daq_node instead of a simulator node, must recover the stiffness."""

import os
import sys

import pytest

pytest.importorskip('rclpy')
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from ring_sensor_msgs.msg import AccelChunk, StiffnessEstimate  # noqa: E402

from ring_sensor_conftest import find_executable, spin_until  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_serial_pty import Emulator  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
STIFFNESS = 1500.0   # [N/m] beam experiment 1 level (Table 6)


def test_estimator_recovers_stiffness_from_daq_node(ros_process, rclpy_node, tmp_path):
    try:
        find_executable('ring_sensor_estimator', 'estimator_node')
    except FileNotFoundError:
        pytest.skip('estimator_node is not installed')
    pytest.importorskip('ring_sensor_sim.model')
    # Emulator's base args play a sine; the later --signal overrides them (argparse: last wins)
    emu = Emulator(tmp_path, '--axes', 'z', '--signal', 'model', '--range-g', '6',
                   '--sample-rate', '10000', '--frame-samples', '100',
                   '--stiffness', str(STIFFNESS), '--noise', '0.05', '--duration', '120')
    ns = '/e2e'
    try:
        ros_process('ring_sensor_daq', 'daq_node', ros_args=[
            '-r', f'__ns:={ns}', '-p', 'backend:=serial', '-p', f'port:={emu.link}',
            '-p', 'axes:=z', '-p', 'sample_rate:=10000.0', '-p', 'accel_range_g:=6.0',
            '-p', 'autostart:=true', '-p', 'voltage:=0.75', '-p', 'motor_voltage_max:=3.0'])
        ros_process('ring_sensor_estimator', 'estimator_node', ros_args=[
            '-r', f'__ns:={ns}', '-p', 'model:=beam', '-p', 'voltage:=0.75',
            '-p', f'source_node:={ns}/daq_node'])
        est, acc = [], []
        rclpy_node.create_subscription(StiffnessEstimate, f'{ns}/estimate', est.append, 10)
        rclpy_node.create_subscription(AccelChunk, f'{ns}/accel', acc.append,
                                       qos_profile_sensor_data)
        # the emulated motor spins up from rest (about a second); then the estimates settle
        assert spin_until(rclpy_node, lambda: sum(e.valid for e in est) >= 20, 90), \
            f'{len(acc)} accel chunks, {len(est)} estimates'
        valid = [e for e in est if e.valid][-10:]
        for e in valid:
            # end-to-end acceptance: 12-bit quantization at 6 g (0.04 m/s^2 per code) and
            # 0.05 m/s^2 noise on a 24 m/s^2 vibration move the fitted speed by far less
            # than 1 %; 5 % leaves room for the estimator's model table resolution
            assert e.stiffness == pytest.approx(STIFFNESS, rel=0.05)
            assert e.header.frame_id == 'accel'
    finally:
        emu.stop()
