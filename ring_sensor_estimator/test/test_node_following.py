"""Finding 7 (source following), over DDS: identical values from the source's parameter
events must not rebuild the estimator's table or reset it (core side:
test_core_configure.py)."""

import signal

from rcl_interfaces.msg import ParameterEvent
from ring_sensor_msgs.msg import StiffnessEstimate

from node_helpers import RING2, Recorder, ros_args, set_parameters, wait_for
from test_node_shutdown import stop_during_rebuild


def test_source_event_with_identical_values_keeps_table(ros_process, rclpy_node):
    """Finding 7: the source re-publishes its shared parameters with the same values (a
    parameter event): the estimator follows it without rebuilding its table (no
    TABLE_STALE estimate, nothing 'following' in its log) and keeps estimating validly."""
    ring = ros_process('ring_sensor_sim', 'ring_node',
                       ros_args=ros_args({**RING2, 'normalized_force_level': 0.7}))
    est = ros_process('ring_sensor_estimator', 'estimator_node',
                      ros_args=ros_args({**RING2, 'source_node': '/ring_node'}))
    ests = Recorder(rclpy_node, StiffnessEstimate, 'estimate')
    events = Recorder(rclpy_node, ParameterEvent, '/parameter_events')
    wait_for(rclpy_node, lambda: sum(e.valid for e in ests.msgs) >= 20, 60.0, 'valid estimates')
    n0 = len(ests)
    assert set_parameters(rclpy_node, '/ring_node', dict(RING2))[0].successful
    wait_for(rclpy_node, lambda: any(ev.node == '/ring_node' and ev.changed_parameters
                                     for ev in events.msgs), 10.0, 'the source\'s parameter event')
    wait_for(rclpy_node, lambda: len(ests) >= n0 + 40, 15.0, '2 s of estimates after the event')
    after = ests.msgs[n0:]
    assert not any(e.flags & StiffnessEstimate.FLAG_TABLE_STALE for e in after)
    assert sum(e.valid for e in after) >= 0.9 * len(after)
    assert 'following /ring_node' not in est.output(), est.output()
    assert ring.alive() and est.alive()
    # and Ctrl-C (SIGINT to the group) during the rebuild a real change causes: clean exit
    stop_during_rebuild(rclpy_node, est, ests, signal.SIGINT)
