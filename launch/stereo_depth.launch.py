"""Launch stereo_depth_node with the package's parameter file (for a ROS 2 install with `launch`).

    ros2 launch ddl_ros stereo_depth.launch.py [params_file:=...] [checkpoint:=...] [namespace:=stereo]
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory('ddl_ros')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=os.path.join(share, 'config', 'stereo_depth.yaml')),
        DeclareLaunchArgument('checkpoint', default_value='', description="'' = the shipped checkpoint"),
        DeclareLaunchArgument('namespace', default_value=''),
        # Large images at best effort need the shared-memory profile (32 MiB segments).
        SetEnvironmentVariable('FASTRTPS_DEFAULT_PROFILES_FILE',
                               os.path.join(share, 'config', 'fastdds_loopback.xml')),
        Node(package='ddl_ros', executable='stereo_depth_node', name='stereo_depth_node',
             namespace=LaunchConfiguration('namespace'), output='screen',
             parameters=[LaunchConfiguration('params_file'), {'checkpoint': LaunchConfiguration('checkpoint')}]),
    ])
