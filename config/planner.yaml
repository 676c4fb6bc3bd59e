# Parameters of the prrr_planner and prrr_controller nodes (ros2 run ... --ros-args --params-file, or
# ros2 launch prrr_planner prrr.launch.py params_file:=...).
# Keyed /**/<node name> so one file applies to the nodes under any namespace (/robot1/prrr_planner, ...);
# a plain "prrr_planner:" key would match only the node at the root and be ignored silently elsewhere.
# Units in the names: _ms milliseconds, _mps metres per second, _hz hertz; the rest is SI.
/**/prrr_planner:
  ros__parameters:
    robot_id: ""                  # "" = the namespace, or "prrr" at the root; names this robot in diagnostics hardware_id
    robot_config: ""              # "" = share/prrr_planner/config/robot.yaml
    map_file: ""                  # "" = share/prrr_planner/config/maps/radius_map_r<r>.npz for the config's r
    variant: "c/m"                # u/s, c/s, u/m or c/m (paper Table II)
    swarm_size: 40
    max_evaluations: 50000        # FEs per plan
    time_budget_ms: 50.0
    stagnation: 8                 # iterations without improvement; 0 = off
    stagnation_tolerance: 0.01    # smallest improvement of F that counts (= epsilon / 5 of the maps)
    seed: 0
    cartesian_speed_mps: 0.1
    reconfiguration_speed_mps: 0.05
    min_dexterity: 0.05           # plans and reconfigurations below this are refused
    stroke_margin_m: 0.005        # the planned q_r keeps this far inside both stroke ends [m]
    motion_substeps: 4            # samples of the continuous motion checked between waypoints
    reconfiguration_budget_ms: 50.0   # search for a safe reconfiguration when no straight line is safe
    takeover_lead_ms: 100.0       # a new trajectory takes over this long after it is planned
    max_state_age_s: 0.5          # joint states older than this are never used
    state_tolerance: 0.001        # m, rad: joint states may differ this much from the commanded motion
    state_lag_ms: 20.0            # and trail it this long (a servo's lag up to about half of it)
    max_clock_offset_ms: 20.0     # the controller's clock against the planner's; also the early stamp
    confirm_timeout_s: 3.0        # no joint states this long after a take-over: the path is an error
    controller_name: "prrr_controller"
    frame_id: "prrr_base"
    max_poses: 10000
    max_path_length_m: 100.0      # longer paths are refused (bounds the work per path)
    # Joint limits over robot.yaml's joint_limits (named as ros2_control's), for this robot's drives:
    # joint_limits.<joint>.<key> for prismatic_1..3 (m/s, m/s^2, m/s^3) and revolute_1..3 (rad/s, ...),
    # keys has_velocity_limits, max_velocity, has_acceleration_limits, max_acceleration, has_jerk_limits,
    # max_jerk. Unset keys keep robot.yaml's value; a bad value is refused at start and at runtime.
    # joint_limits.revolute_1.max_velocity: 1.5
    # joint_limits.prismatic_2.max_acceleration: 0.5
    # joint_limits.revolute_3.has_jerk_limits: false
/**/prrr_controller:
  ros__parameters:
    robot_id: ""                  # "" = the namespace, or "prrr" at the root; names this robot in diagnostics hardware_id
    robot_config: ""
    frame_id: "prrr_base"
    max_waypoints: 25000          # longer trajectories are refused before the controller validates them
    # joint_trajectory_controller (jazzy), with its own parameter names: the same keys configure a
    # ros2_control JTC next to a real robot (README "Next to a real robot").
    joints: [prismatic_1, prismatic_2, prismatic_3, revolute_1, revolute_2, revolute_3]
    command_interfaces: [position]
    state_interfaces: [position, velocity]   # [position]: joint_states carry NaN velocities
    update_rate: 100              # the controller manager cycle (read -> update -> write) and joint_states [Hz]
    interpolation_method: splines
    allow_partial_joints_goal: false
    allow_nonzero_velocity_at_trajectory_end: false
    interpolate_from_desired_state: false
    open_loop_control: false
    cmd_timeout: 0.0              # s; 0 = never
    constraints.stopped_velocity_tolerance: 0.01
    constraints.goal_time: 0.0    # s; 0 = the goal is not checked
    # constraints.<joint>.trajectory / .goal: path and goal position tolerances, 0 = not checked, e.g.
    # constraints.revolute_1.trajectory: 0.05
    # The hardware under the controller: ideal (state = command), lag (first-order servo), mock
    # (velocity state reads 0, as ros2_control's mock components without calculate_dynamics).
    hardware: ideal
    hardware_time_constant_ms: 10.0
    position_noise: 0.0           # m, rad (standard deviation of the reading)
    velocity_noise: 0.0           # m/s, rad/s
    noise_seed: 0
    clock_offset_ms: 0.0          # test knob: the controller's clock = ROS time + this
    receipt_delay_ms: 0.0         # test knob: a trajectory reaches the controller this long after it arrived
