"""DAQ bringup: starts the lifecycle driver and takes it to ACTIVE by itself
(configure, then activate once it is inactive), as a real rig needs no hand-holding;
optionally records its topics (record:=true bag_path:=...).

    ros2 launch ring_sensor_daq daq_bringup.launch.py \
        daq_params_file:=/path/to/rig.yaml namespace:=index
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, ExecuteProcess, RegisterEventHandler
from launch.conditions import IfCondition
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackagePrefix
from launch_ros.actions import LifecycleNode
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition


def generate_launch_description():
    share = get_package_share_directory('ring_sensor_daq')
    setting = os.path.join(get_package_share_directory('ring_sensor_sim'), 'config',
                           'ring_experiment_1.yaml')
    driver = LifecycleNode(
        package='ring_sensor_daq', executable='daq_node', name='daq_node',
        namespace=LaunchConfiguration('namespace'), output='screen',
        parameters=[LaunchConfiguration('params_file'),
                    LaunchConfiguration('daq_params_file')])
    configure = EmitEvent(event=ChangeState(
        lifecycle_node_matcher=matches_action(driver),
        transition_id=Transition.TRANSITION_CONFIGURE))
    activate_when_inactive = RegisterEventHandler(OnStateTransition(
        target_lifecycle_node=driver, goal_state='inactive',
        entities=[EmitEvent(event=ChangeState(
            lifecycle_node_matcher=matches_action(driver),
            transition_id=Transition.TRANSITION_ACTIVATE))]))
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value=''),
        DeclareLaunchArgument('params_file', default_value=setting,
                              description='rig configuration shared with the estimator '
                                          '(voltage, masses, motor constants)'),
        DeclareLaunchArgument('daq_params_file',
                              default_value=os.path.join(share, 'config', 'usb6009_ring.yaml'),
                              description='driver settings (backend, channels, calibration)'),
        DeclareLaunchArgument('record', default_value='false',
                              description='record the driver topics to a bag'),
        DeclareLaunchArgument('bag_path', default_value='daq_bag',
                              description='output bag directory (must not exist)'),
        activate_when_inactive,
        driver,
        configure,
        # The recorder is an ament_python executable of ring_sensor_analysis; it is started
        # as a process so this package needs no launch-time dependency on analysis.
        ExecuteProcess(
            cmd=[PathJoinSubstitution([FindPackagePrefix('ring_sensor_analysis'), 'lib',
                                       'ring_sensor_analysis', 'record']),
                 '--output', LaunchConfiguration('bag_path'),
                 '--ros-args', '-r', ['__ns:=/', LaunchConfiguration('namespace')]],
            condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
