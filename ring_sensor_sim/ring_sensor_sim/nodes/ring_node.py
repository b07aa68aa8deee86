"""``ring_node``: the ring on the index finger squeezing a handgrip (thesis 2.3.3).

    ros2 run ring_sensor_sim ring_node --ros-args -p preset:=ring_grip
    ros2 param set /ring_node normalized_force_level 0.5

Publishes, besides the common topics, ``handgrip/wrench`` (geometry_msgs/WrenchStamped):
the load-cell handgrip's grip force along +z of ``handgrip_frame_id``.
Topics, parameters and services: ring_sensor_sim/doc/nodes.md.
"""

import sys

from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Header

from ..rig import RingRig
from .common import RELIABLE_50, SimNode, run_node


class RingNode(SimNode):
    """Ring sensor on a finger; stiffness and damping from the grip's force level."""

    kind = 'ring'
    rig_class = RingRig
    default_name = 'ring_node'
    frames = {
        'accel_frame_id': ('ring_accel', 'frame of the accelerometer glued next to the motor '
                           '(x along the vibration, section 2.3.3.1)'),
        'motor_frame_id': ('ring_motor', 'frame of the eccentric-mass motor'),
        'body_frame_id': ('ring_finger', 'frame of the vibrating ring/finger (ground_truth)'),
        'handgrip_frame_id': ('handgrip', 'frame of the load-cell handgrip; grip force along +z'),
    }

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)

    def _extra_publishers(self):
        self._pub_wrench = self.create_publisher(WrenchStamped, 'handgrip/wrench',
                                                 self.data_qos(RELIABLE_50))

    def _extra_reliable(self):
        return [self._pub_wrench]

    def _publish_extra(self, stamp, chunk, k):
        w = WrenchStamped()
        w.header = Header(stamp=stamp, frame_id=self._frames['handgrip_frame_id'])
        w.wrench.force.z = float(chunk.truth.grip_force[k])
        self._pub_wrench.publish(w)


def main(args=None):
    sys.exit(run_node(RingNode, args))


if __name__ == '__main__':
    main()
