"""Beam experiment: beam_node playing the thesis's 13 stiffness levels, and the recorder.

    ros2 launch ring_sensor_analysis beam_experiment.launch.py \
        params_file:=$(ros2 pkg prefix ring_sensor_sim)/share/ring_sensor_sim/config/beam_experiment_1.yaml \
        namespace:=beam record:=true bag_path:=/tmp/beam1
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('ring_sensor_sim'), 'config',
                                  'beam_experiment_1.yaml')
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the rig (e.g. beam)'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='parameter file of the thesis setting'),
        DeclareLaunchArgument('preset', default_value='beam_levels',
                              description='schedule started at start-up ("" = none)'),
        DeclareLaunchArgument('clock_mode', default_value='real_time',
                              description='real_time | fast (fast publishes /clock)'),
        DeclareLaunchArgument('max_real_time_factor', default_value='0.0',
                              description='fast mode: at most this many times real time '
                                          '(0 = unlimited)'),
        DeclareLaunchArgument('record', default_value='true', description='record a bag'),
        DeclareLaunchArgument('bag_path', default_value='beam_experiment_bag',
                              description='output bag directory (must not exist)'),
        Node(package='ring_sensor_sim', executable='beam_node', name='beam_node',
             namespace=namespace, output='screen',
             parameters=[params_file, {
                 'preset': LaunchConfiguration('preset'),
                 'clock_mode': LaunchConfiguration('clock_mode'),
                 'max_real_time_factor': LaunchConfiguration('max_real_time_factor'),
                 # with the recorder on, stream only once it listens: the bag starts at sample 0
                 'wait_for_subscribers': PythonExpression(
                     ["1 if '", LaunchConfiguration('record'), "'.lower() == 'true' else 0"])}]),
        Node(package='ring_sensor_analysis', executable='record', name='recorder',
             namespace=namespace, output='screen',
             condition=IfCondition(LaunchConfiguration('record')),
             arguments=['--output', LaunchConfiguration('bag_path')],
             parameters=[{'use_sim_time': PythonExpression(
                 ["'", LaunchConfiguration('clock_mode'), "' == 'fast'"])}]),
    ])
