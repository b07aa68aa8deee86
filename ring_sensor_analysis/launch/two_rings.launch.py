"""Two rings side by side (index and middle finger), each with its own estimator, under
their own namespaces and frame ids. Topics: /index/estimate, /middle/estimate, ...

    ros2 launch ring_sensor_analysis two_rings.launch.py
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def ring(finger, params_file, preset):
    frames = {'accel_frame_id': f'{finger}_ring_accel',
              'motor_frame_id': f'{finger}_ring_motor',
              'handgrip_frame_id': f'{finger}_handgrip'}
    return [
        Node(package='ring_sensor_sim', executable='ring_node', name='ring_node',
             namespace=finger, output='screen',
             parameters=[params_file, dict(frames, preset=preset)]),
        Node(package='ring_sensor_estimator', executable='estimator_node',
             name='estimator_node', namespace=finger, output='screen',
             parameters=[params_file, {'model': 'ring',
                                       'source_node': f'/{finger}/ring_node',
                                       'grip_frame_id': frames['handgrip_frame_id']}]),
    ]


def generate_launch_description():
    share = get_package_share_directory('ring_sensor_sim')
    index_params = LaunchConfiguration('index_params_file')
    middle_params = LaunchConfiguration('middle_params_file')
    return LaunchDescription([
        DeclareLaunchArgument('index_params_file',
                              default_value=os.path.join(share, 'config',
                                                         'ring_experiment_1.yaml')),
        DeclareLaunchArgument('middle_params_file',
                              default_value=os.path.join(share, 'config',
                                                         'ring_experiment_2.yaml')),
        DeclareLaunchArgument('preset', default_value='ring_grip'),
        *ring('index', index_params, LaunchConfiguration('preset')),
        *ring('middle', middle_params, LaunchConfiguration('preset')),
    ])
