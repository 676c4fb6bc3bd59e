"""One robot: the planner and (unless start_controller:=false) the simulated controller, in one namespace.

    ros2 launch prrr_planner prrr.launch.py
    ros2 launch prrr_planner prrr.launch.py namespace:=robot1 variant:=u/m log_level:=debug
    ros2 launch prrr_planner prrr.launch.py hardware:=lag velocity_state:=false   # a lagging servo, position state
    ros2 launch prrr_planner prrr.launch.py start_controller:=false   # next to a real joint_trajectory_controller

With ``start_controller:=false`` the planner sends its trajectories to ``<controller_name>/joint_trajectory``
in the same namespace; set ``controller_name`` in a copy of ``config/planner.yaml`` passed as
``params_file`` (the planner confirms every take-over from the joint states, so it needs nothing else from
the controller). ``variant`` and ``map_file`` override the
params file only when given: their default '' keeps the params file's value, so an edited params file is
never silently overridden by a launch default. The same holds for the simulated controller's
``hardware`` (ideal, lag, mock) and ``velocity_state`` (true: state interfaces position and velocity;
false: position only, so joint_states carry NaN velocities as joint_state_broadcaster publishes them).

A ``params_file`` that is missing or unreadable stops the launch before any node starts (launch_ros
would only warn and start the nodes on their defaults); if either node exits with an error (it refused
its configuration, or crashed), the whole launch ends. ``log_level`` sets this package's node loggers
only (``--log-level <namespace>.<node>:=<level>``), not rcl's and the middleware's.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare
from launch_ros.utilities import make_namespace_absolute, prefix_namespace

PACKAGE = "prrr_planner"
SHIPPED = f"the shipped planner.yaml in share/{PACKAGE}/config"

# (name, default, description); the default of params_file is a substitution, resolved at launch time.
ARGUMENTS = (
    ("namespace", "", "ROS namespace of this robot's nodes, e.g. robot1 ('' = the root)"),
    ("params_file", PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "planner.yaml"]),
     "parameters of both nodes (keyed /**/prrr_planner and /**/prrr_controller)"),
    ("variant", "", "planner variant u/s, c/s, u/m or c/m ('' = the params file's value, c/m in the shipped one)"),
    ("map_file", "", "radius map .npz ('' = the params file's value; '' there = the shipped map for the robot's r)"),
    ("hardware", "", "the simulated controller's hardware model: ideal, lag or mock ('' = the params file's value)"),
    ("velocity_state", "", "whether the simulated hardware has a velocity state interface: true or false ('' = the "
     "params file's value)"),
    ("start_controller", "true",
     "start the simulated controller; false to run next to a real ros2_control joint_trajectory_controller"),
    ("log_level", "info", "log level of both nodes' loggers (not rcl's): debug, info, warn, error or fatal"),
)


def _overrides(context):
    """The planner parameters the launch arguments set (see the docstring), as a list of at most one dict."""
    values = {name: LaunchConfiguration(name).perform(context) for name in ("variant", "map_file")}
    overrides = {name: value for name, value in values.items() if value}
    return [overrides] if overrides else []


HARDWARE = ("ideal", "lag", "mock")
VELOCITY_STATE = {"true": ["position", "velocity"], "false": ["position"]}


def controller_overrides(context) -> list[dict]:
    """The controller parameters ``hardware:=`` and ``velocity_state:=`` set, as a list of at most one dict.

    Raises ValueError (one line) for a value outside the choices, before any node starts.
    """
    hardware = LaunchConfiguration("hardware").perform(context)
    velocity = LaunchConfiguration("velocity_state").perform(context).lower()
    overrides = {}
    if hardware:
        if hardware not in HARDWARE:
            raise ValueError(f"hardware:={hardware}: give one of {', '.join(HARDWARE)}")
        overrides["hardware"] = hardware
    if velocity:
        if velocity not in VELOCITY_STATE:
            raise ValueError(f"velocity_state:={velocity}: give true or false")
        overrides["state_interfaces"] = VELOCITY_STATE[velocity]
    return [overrides] if overrides else []


def params_file_problem(path: str) -> str:
    """Why ``params_file:=path`` cannot be read, in one line; '' if it can."""
    if not os.path.exists(path):
        return f"params_file:={path}: no such file; give an existing one, e.g. {SHIPPED}"
    if not os.path.isfile(path):
        return f"params_file:={path}: not a file; give a params file (YAML), e.g. {SHIPPED}"
    try:
        with open(path, "rb"):
            pass
    except OSError as exc:
        return f"params_file:={path}: cannot read it ({exc.strerror}); check its permissions"
    return ""


def logger_name(context, namespace: str, name: str) -> str:
    """The rcl logger of node ``name`` in ``namespace`` (inside any PushRosNamespace): ``robot1.prrr_planner``."""
    full = make_namespace_absolute(prefix_namespace(context.launch_configurations.get("ros_namespace"), namespace))
    return ".".join([*(part for part in full.split("/") if part), name])


def _stop_on_error(event, context):
    """End the launch when a node exits with an error (not when the launch itself stops it).

    Raised, not a ``Shutdown`` action: launch then prints the reason as one error line, stops the other
    nodes and exits 1 (after a ``Shutdown`` action it exits 0, and says nothing of why).
    """
    if event.returncode == 0 or context.is_shutdown:
        return None
    raise RuntimeError(f"{event.action.name} exited with code {event.returncode}; stopping the launch "
                       "(its own log lines above say why)")


def _nodes(context):
    params_file = LaunchConfiguration("params_file").perform(context)
    problem = params_file_problem(params_file)
    if problem:
        raise ValueError(problem)            # launch prints it as one line and exits 1, starting nothing
    namespace = LaunchConfiguration("namespace").perform(context)
    level = LaunchConfiguration("log_level").perform(context)
    planner = Node(package=PACKAGE, executable="planner_node", name="prrr_planner", namespace=namespace,
                   parameters=[params_file, *_overrides(context)], output="screen", emulate_tty=True,
                   ros_arguments=["--log-level", f"{logger_name(context, namespace, 'prrr_planner')}:={level}"])
    controller = Node(package=PACKAGE, executable="controller_node", name="prrr_controller", namespace=namespace,
                      parameters=[params_file, *controller_overrides(context)], output="screen", emulate_tty=True,
                      ros_arguments=["--log-level", f"{logger_name(context, namespace, 'prrr_controller')}:={level}"],
                      condition=IfCondition(LaunchConfiguration("start_controller")))
    actions = []
    for node in (planner, controller):
        # Registered before the node starts, so the node's own exit handlers (they flush its last output)
        # come first: launch runs the newest handlers first, and this one raises.
        actions += [RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_stop_on_error)), node]
    return actions


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
