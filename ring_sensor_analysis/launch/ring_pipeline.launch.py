"""Ring pipeline: a source (the simulator ring_node, or the DAQ driver on a real rig), the
estimator, and optionally the recorder, all in one namespace and configured by ONE
parameter file (its `/**` section is the configuration both source and estimator load).

    ros2 launch ring_sensor_analysis ring_pipeline.launch.py source:=sim namespace:=index
    ros2 launch ring_sensor_analysis ring_pipeline.launch.py source:=daq \
        daq_params_file:=/path/to/my_rig.yaml
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    sim_share = get_package_share_directory('ring_sensor_sim')
    daq_share = get_package_share_directory('ring_sensor_daq')
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    source = LaunchConfiguration('source')
    is_sim = IfCondition(PythonExpression(["'", source, "' == 'sim'"]))
    is_daq = IfCondition(PythonExpression(["'", source, "' == 'daq'"]))
    source_node = PythonExpression(
        ["'/' + '/'.join([p for p in ['", namespace, "', ('ring_node' if '", source,
         "' == 'sim' else 'daq_node')] if p])"])
    return LaunchDescription([
        DeclareLaunchArgument('source', default_value='sim', choices=['sim', 'daq'],
                              description='sim: ring_node; daq: the hardware driver'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of this ring (e.g. index)'),
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(sim_share, 'config',
                                                         'ring_experiment_1.yaml'),
                              description='configuration shared by source and estimator'),
        DeclareLaunchArgument('daq_params_file',
                              default_value=os.path.join(daq_share, 'config', 'usb6009_ring.yaml'),
                              description='driver settings (source:=daq)'),
        DeclareLaunchArgument('preset', default_value='ring_grip',
                              description='simulator schedule started at start-up'),
        DeclareLaunchArgument('record', default_value='false', description='record a bag'),
        DeclareLaunchArgument('bag_path', default_value='ring_pipeline_bag',
                              description='output bag directory (must not exist)'),
        Node(package='ring_sensor_sim', executable='ring_node', name='ring_node',
             namespace=namespace, output='screen', condition=is_sim,
             parameters=[params_file, {
                 'preset': LaunchConfiguration('preset'),
                 # with the recorder on, stream only once it listens: the bag starts at sample 0
                 'wait_for_subscribers': PythonExpression(
                     ["1 if '", LaunchConfiguration('record'), "'.lower() == 'true' else 0"])}]),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(os.path.join(daq_share, 'launch',
                                                       'daq_bringup.launch.py')),
            condition=is_daq,
            launch_arguments={'namespace': namespace,
                              'params_file': params_file,
                              'daq_params_file': LaunchConfiguration('daq_params_file')}.items()),
        Node(package='ring_sensor_estimator', executable='estimator_node',
             name='estimator_node', namespace=namespace, output='screen',
             parameters=[params_file, {'model': 'ring', 'source_node': source_node}]),
        Node(package='ring_sensor_analysis', executable='record', name='recorder',
             namespace=namespace, output='screen',
             condition=IfCondition(LaunchConfiguration('record')),
             arguments=['--output', LaunchConfiguration('bag_path')]),
    ])
