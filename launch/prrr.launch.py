"""One robot: the planner and (unless start_controller:=false) the simulated controller, in one namespace.

    ros2 launch prrr_planner prrr.launch.py
    ros2 launch prrr_planner prrr.launch.py namespace:=robot1 variant:=u/m log_level:=debug
    ros2 launch prrr_planner prrr.launch.py start_controller:=false   # next to a real joint_trajectory_controller

With ``start_controller:=false`` the planner sends its trajectories to ``<controller_name>/joint_trajectory``
in the same namespace; set ``controller_name`` in a copy of ``config/planner.yaml`` passed as
``params_file``. A ros2_control controller publishes none of the simulated controller's diagnostics, so
then the planner also gets ``confirm_with_controller: false``. ``variant`` and ``map_file`` override the
params file only when given: their default '' keeps the params file's value, so an edited params file is
never silently overridden by a launch default.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "prrr_planner"

# (name, default, description); the default of params_file is a substitution, resolved at launch time.
ARGUMENTS = (
    ("namespace", "", "ROS namespace of this robot's nodes, e.g. robot1 ('' = the root)"),
    ("params_file", PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "planner.yaml"]),
     "parameters of both nodes (keyed /**/prrr_planner and /**/prrr_controller)"),
    ("variant", "", "planner variant u/s, c/s, u/m or c/m ('' = the params file's value, c/m in the shipped one)"),
    ("map_file", "", "radius map .npz ('' = the params file's value; '' there = the shipped map for the robot's r)"),
    ("start_controller", "true",
     "start the simulated controller; false to run next to a real ros2_control joint_trajectory_controller"),
    ("log_level", "info", "log level of both nodes: debug, info, warn, error or fatal"),
)


def _overrides(context):
    """The planner parameters the launch arguments set (see the docstring), as a list of at most one dict."""
    values = {name: LaunchConfiguration(name).perform(context) for name in ("variant", "map_file")}
    overrides = {name: value for name, value in values.items() if value}
    if not IfCondition(LaunchConfiguration("start_controller")).evaluate(context):
        overrides["confirm_with_controller"] = False
    return [overrides] if overrides else []


def _nodes(context):
    namespace = LaunchConfiguration("namespace")
    params_file = LaunchConfiguration("params_file")
    log_level = ["--log-level", LaunchConfiguration("log_level")]
    return [
        Node(package=PACKAGE, executable="planner_node", name="prrr_planner", namespace=namespace,
             parameters=[params_file, *_overrides(context)], ros_arguments=log_level, output="screen",
             emulate_tty=True),
        Node(package=PACKAGE, executable="controller_node", name="prrr_controller", namespace=namespace,
             parameters=[params_file], ros_arguments=log_level, output="screen", emulate_tty=True,
             condition=IfCondition(LaunchConfiguration("start_controller"))),
    ]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
