"""``ring_node``: the ring on the index finger squeezing a handgrip (thesis 2.3.3).

    ros2 run ring_sensor_sim ring_node --ros-args -p preset:=ring_grip
    ros2 param set /ring_node normalized_force_level 0.5

Publishes, besides the common topics, ``handgrip/wrench`` (geometry_msgs/WrenchStamped):
the load-cell handgrip's grip force along +z of ``handgrip_frame_id``.
Topics, parameters and services: ring_sensor_sim/doc/nodes.md.
"""

import sys

from ..rig import RingRig
from .common import SimNode, run_node


class RingNode(SimNode):
    """Ring sensor on a finger; stiffness and damping from the grip's force level."""

    kind = 'ring'
    rig_class = RingRig
    default_name = 'ring_node'
    has_wrench = True
    frames = {
        'accel_frame_id': 'frame of the accelerometer glued next to the motor '
                          '(x along the vibration, section 2.3.3.1)',
        'motor_frame_id': 'frame of the eccentric-mass motor',
        'body_frame_id': 'frame of the vibrating ring/finger (ground_truth)',
        'handgrip_frame_id': 'frame of the load-cell handgrip; grip force along +z',
    }

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)


def main(args=None):
    sys.exit(run_node(RingNode, args))


if __name__ == '__main__':
    main()
