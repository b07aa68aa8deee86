"""estimator_node ends cleanly (exit 0, no traceback from the node or its table-builder
process) on SIGINT and SIGTERM sent to its process group, as a terminal's Ctrl-C or a
launch/systemd stop does, also while a model table is being rebuilt in the builder
process (finding 5). SIGINT is exercised at the end of test_node_following.py (same node
pair, to keep the suite short) through :func:`stop_during_rebuild`."""

import signal

from ring_sensor_msgs.msg import StiffnessEstimate

from node_helpers import RING2, Recorder, ros_args, set_parameters, spin_for, wait_for

EST = '/estimator_node'


def stop_during_rebuild(rclpy_node, est, ests, sig):
    """Change the configuration, then send ``sig`` while the builder process computes the
    new table; the node must exit 0 without a traceback."""
    # a new configuration: the builder process computes its table (energy balance, then
    # the ODE refinement, 0.5-3 s) when the signal comes
    assert set_parameters(rclpy_node, EST, {'voltage': 0.8})[0].successful
    wait_for(rclpy_node, lambda: 'parameters applied: voltage=0.8' in est.output(), 10.0,
             'the new configuration to be applied')
    spin_for(rclpy_node, 0.3)
    rc = est.stop(sig, timeout=15.0)
    out = est.output()
    assert rc == 0, f'exit code {rc}; output:\n{out}'
    assert 'Traceback' not in out, out
    assert 'Error' not in out.replace('[ERROR]', ''), out


def test_sigterm_exits_zero_without_traceback(ros_process, rclpy_node):
    ring = ros_process('ring_sensor_sim', 'ring_node',
                       ros_args=ros_args({**RING2, 'normalized_force_level': 0.5}))
    est = ros_process('ring_sensor_estimator', 'estimator_node',
                      ros_args=ros_args({'source_node': '/ring_node'}))
    ests = Recorder(rclpy_node, StiffnessEstimate, 'estimate')
    wait_for(rclpy_node, lambda: any(not e.flags & StiffnessEstimate.FLAG_TABLE_STALE
                                     for e in ests.msgs), 60.0, 'estimates from a ready table')
    stop_during_rebuild(rclpy_node, est, ests, signal.SIGTERM)
    assert ring.alive()

