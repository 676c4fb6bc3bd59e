"""N robots, each a planner and (unless start_controller:=false) a controller, in namespaces robot1..robotN.

    ros2 launch prrr_planner multi_robot.launch.py robots:=3
    ros2 topic pub --once /robot2/prrr_planner/path nav_msgs/msg/Path "{...}"   # moves robot2 only

Every robot is one include of prrr.launch.py (in its own scope), so both files start the same nodes with
the same arguments; params_file, variant, map_file, hardware, velocity_state, start_controller and log_level
apply to all robots.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare

PACKAGE = "prrr_planner"
# Next to this file, in the source tree and in share/prrr_planner/launch alike.
SINGLE_ROBOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "prrr.launch.py")

ARGUMENTS = (
    ("robots", "2", "number of robots N, started in the namespaces robot1..robotN"),
    ("params_file", PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "planner.yaml"]),
     "parameters of every robot's nodes (keyed /**/prrr_planner and /**/prrr_controller)"),
    ("variant", "", "planner variant u/s, c/s, u/m or c/m ('' = the params file's value, c/m in the shipped one)"),
    ("map_file", "", "radius map .npz ('' = the params file's value)"),
    ("hardware", "", "every simulated controller's hardware model: ideal, lag or mock ('' = the params file's value)"),
    ("velocity_state", "", "whether the simulated hardware has a velocity state interface: true or false ('' = the "
     "params file's value)"),
    ("start_controller", "true", "start a simulated controller per robot"),
    ("log_level", "info", "log level of every node's logger (not rcl's): debug, info, warn, error or fatal"),
)
FORWARDED = ("params_file", "variant", "map_file", "hardware", "velocity_state", "start_controller", "log_level")


def _robots(context):
    text = LaunchConfiguration("robots").perform(context)
    try:
        count = int(text)
    except ValueError:
        count = 0
    if count < 1:
        raise ValueError(f"robots:={text!r}: give the number of robots as a positive integer, e.g. robots:=2")
    forwarded = [(name, LaunchConfiguration(name)) for name in FORWARDED]
    return [
        GroupAction([IncludeLaunchDescription(PythonLaunchDescriptionSource(SINGLE_ROBOT),
                                              launch_arguments=[("namespace", f"robot{i}"), *forwarded])],
                    scoped=True)
        for i in range(1, count + 1)
    ]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in ARGUMENTS),
        OpaqueFunction(function=_robots),
    ])
