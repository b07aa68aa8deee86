#!/usr/bin/env python3
"""Demo of the ring-sensor workspace (interim: brings up what exists).

Until the simulator and estimator land, it proves the ROS plumbing: it publishes one of
each ring_sensor_msgs message over DDS and reads it back, and lists which nodes exist.
"""
import importlib
import sys
import time


def main():
    import rclpy
    import ring_sensor_msgs.msg as m

    rclpy.init()
    pub_node = rclpy.create_node('demo_publisher')
    sub_node = rclpy.create_node('demo_subscriber')
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor()
    ex.add_node(pub_node)
    ex.add_node(sub_node)
    got = []
    sub_node.create_subscription(m.AccelChunk, 'accel', got.append, 10)
    pub = pub_node.create_publisher(m.AccelChunk, 'accel', 10)
    chunk = m.AccelChunk(sequence=1, sample_rate=10000.0, x=[0.0] * 500)
    t0 = time.monotonic()
    while not got and time.monotonic() - t0 < 10:
        pub.publish(chunk)
        ex.spin_once(timeout_sec=0.2)
    print(f'demo: AccelChunk over DDS: {"received" if got else "NOT received"} '
          f'({len(got[0].x) if got else 0} samples)')
    for mod in ['ring_sensor_sim.nodes.ring_node', 'ring_sensor_estimator.estimator_node']:
        try:
            importlib.import_module(mod)
            print(f'demo: {mod}: present')
        except ImportError as exc:
            print(f'demo: {mod}: not implemented yet ({exc})')
    rclpy.shutdown()
    return 0 if got else 1


if __name__ == '__main__':
    sys.exit(main())
