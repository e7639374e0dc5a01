"""Launch stereo_depth_node with the package's parameter file (for a ROS 2 install with `launch`).

    ros2 launch ddl_ros stereo_depth.launch.py [params_file:=...] [checkpoint:=...] [namespace:=stereo] \
        [left_image:=/cam/left/image_rect] [right_image:=...] [left_info:=...] [right_info:=...] \
        [dds_profile:=<share>/ddl_ros/config/fastdds_loopback.xml]

The DDS profile is opt-in: by default the node uses your middleware settings (so RViz on another
machine sees it). ``fastdds_loopback.xml`` is the project's test and demo profile: shared memory
with large segments plus UDP to 127.0.0.1 only, nothing leaves this machine.
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription

#: (launch argument, the node's topic it remaps)
REMAPS = (('left_image', 'left/image_rect'), ('right_image', 'right/image_rect'),
          ('left_info', 'left/camera_info'), ('right_info', 'right/camera_info'),
          ('depth_image', 'depth/image'), ('points', 'points'))


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory('ddl_ros')
    profile = LaunchConfiguration('dds_profile')
    arguments = [
        DeclareLaunchArgument('params_file', default_value=os.path.join(share, 'config', 'stereo_depth.yaml')),
        DeclareLaunchArgument('checkpoint', default_value='', description="'' = the shipped checkpoint"),
        DeclareLaunchArgument('namespace', default_value=''),
        DeclareLaunchArgument('dds_profile', default_value='',
                              description="a Fast DDS profile to use (e.g. the loopback test profile); '' = yours"),
    ] + [DeclareLaunchArgument(name, default_value=topic, description=f'the topic the node calls {topic}')
         for name, topic in REMAPS]
    return LaunchDescription([
        *arguments,
        SetEnvironmentVariable('FASTRTPS_DEFAULT_PROFILES_FILE', profile,
                               condition=IfCondition(PythonExpression(["'", profile, "' != ''"]))),
        Node(package='ddl_ros', executable='stereo_depth_node', name='stereo_depth_node',
             namespace=LaunchConfiguration('namespace'), output='screen',
             parameters=[LaunchConfiguration('params_file'), {'checkpoint': LaunchConfiguration('checkpoint')}],
             remappings=[(topic, LaunchConfiguration(name)) for name, topic in REMAPS]),
    ])
