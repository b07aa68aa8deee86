"""rclpy test-client helpers for the simulator node tests (real processes over DDS)."""

from conftest import (BEST_EFFORT, RELIABLE, Recorder, call, get_parameters,  # noqa: F401
                      set_parameters, spin_for, spin_until, stamp_s, wait_for)


def check_clean_stop(ros_process, rclpy_node, exe, sig, clock_mode, topic='/accel'):
    """Start ``exe`` streaming to a reliable subscriber, send ``sig`` to its process group
    mid-stream (what ``ros2 launch`` / Ctrl-C / ``kill`` do) and check it stops cleanly:
    exit code 0, no traceback (rclpy's own SIGINT handler used to shut the context down
    under a publishing timer: "RCLError: Failed to publish: publisher's context is
    invalid"), and the stop logged."""
    from ring_sensor_msgs.msg import AccelChunk
    accel = Recorder(rclpy_node, AccelChunk, topic, RELIABLE)
    proc = ros_process('ring_sensor_sim', exe, ros_args=['-p', f'clock_mode:={clock_mode}'])
    wait_for(rclpy_node, lambda: len(accel) >= 5, 30.0, f'{exe} accel chunks')
    spin_for(rclpy_node, 0.3)                  # mid-stream, reader attached
    assert proc.alive(), proc.output()
    rc = proc.stop(sig, timeout=10.0)
    out = proc.output()
    assert rc == 0, f'{exe} exit code {rc} after {sig.name}:\n{out}'
    assert 'Traceback' not in out and 'RCLError' not in out, out
    assert f'{sig.name}: stopped after' in out, out
