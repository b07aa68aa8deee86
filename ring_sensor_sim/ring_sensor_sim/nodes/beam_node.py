"""``beam_node``: the cantilever-beam bench of thesis section 2.3.2, streamed live.

    ros2 run ring_sensor_sim beam_node
    ros2 param set /beam_node voltage 1.5
    ros2 service call /beam_node/load_preset ring_sensor_msgs/srv/LoadPreset \
        "{name: beam_levels, start: true}"

Topics, parameters and services: ring_sensor_sim/doc/nodes.md.
"""

import sys

from ..rig import BeamRig
from .common import SimNode, run_node


class BeamNode(SimNode):
    """Motor on the brass cantilever; stiffness from ``stiffness``/``span_length``."""

    kind = 'beam'
    rig_class = BeamRig
    default_name = 'beam_node'
    frames = {
        'accel_frame_id': 'frame of the accelerometer at the beam tip (z along the vibration, '
                          'section 2.3.2)',
        'motor_frame_id': 'frame of the eccentric-mass motor',
        'body_frame_id': 'frame of the vibrating beam tip (ground_truth)',
    }

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)


def main(args=None):
    sys.exit(run_node(BeamNode, args))


if __name__ == '__main__':
    main()
