# Geometry of the kinematically redundant 3(P)RRR planar parallel robot: Table I of
# Niemann et al., AIM 2013 (signs and strokes as in the paper's Fig. 1 and Table I).
# Units: m and degrees (angles below are the only degree values; everything else is SI).
# Numbers only: this file is read with yaml.safe_load and validated by Robot.from_yaml.
robot:
  name: 3PRRR
  base_frame: prrr_base
  # Working mode shared by all three chains: elbow_right (theta = atan2 - acos) or elbow_left.
  working_mode: elbow_right
  # Characteristic length L of J_h = diag(1, 1, L) J: the platform circumradius 0.2/sqrt(3) m.
  characteristic_length: 0.11547005383792516
  # Redundancy r: the first r actuators of `redundant_actuators` are free, the others locked at 0.
  redundancy: 3
  redundant_actuators: [1, 2, 3]
  # Workspace box of the radius map, m.
  workspace:
    x: [0.0, 1.2]
    y: [0.0, 1.1]
  # Platform pose the controller starts at and the reconfiguration starts from: x, y [m], phi [rad].
  home_pose: [0.6, 0.45, 0.0]
  # Range of every active revolute joint theta_i, rad: trajectories keep theta continuous (unwrapped).
  revolute_limits: [-6.283185307179586, 6.283185307179586]
  chains:
    - base_joint: [0.6, 1.08]          # G_1^0, m
      rail_angle_deg: 0.0              # alpha_1
      stroke: [-0.5, 0.5]              # lambda_1 min, max, m
      link_lengths: [0.6, 0.6]         # l_11, l_12, m
      platform_joint: [0.0, 0.11547005383792516]      # p_1 = (0, 0.2/sqrt(3)), m
      prismatic_joint: prismatic_1
      revolute_joint: revolute_1
    - base_joint: [0.0, 0.0]
      rail_angle_deg: 90.0
      stroke: [-0.2, 0.8]
      link_lengths: [0.6, 0.6]
      platform_joint: [-0.1, -0.05773502691896258]    # (-0.1, -0.1/sqrt(3))
      prismatic_joint: prismatic_2
      revolute_joint: revolute_2
    - base_joint: [1.2, 0.0]
      rail_angle_deg: 90.0
      stroke: [-0.2, 0.8]
      link_lengths: [0.6, 0.6]
      platform_joint: [0.1, -0.05773502691896258]     # (0.1, -0.1/sqrt(3))
      prismatic_joint: prismatic_3
      revolute_joint: revolute_3
  # Velocity, acceleration and jerk limits of every joint, named as ros2_control's joint_limits
  # (m/s, m/s^2, m/s^3 for the rails; rad/s, rad/s^2, rad/s^3 for the revolute joints). Trajectories are
  # timed to be as fast as these allow and no faster; a joint with no velocity or acceleration limit does
  # not move (write has_velocity_limits: false to allow it). Example values for the shipped robot: a geared
  # servo on 0.6 m links (2 rad/s is 1.2 m/s at the elbow, 10 rad/s^2 about 0.6 g there) and ball-screw
  # rails (0.25 m/s, 1 m/s^2). Override them per robot from the planner's params file (joint_limits.*).
  joint_limits:
    prismatic_1: {has_velocity_limits: true, max_velocity: 0.25, has_acceleration_limits: true,
                  max_acceleration: 1.0, has_jerk_limits: true, max_jerk: 50.0}
    prismatic_2: {has_velocity_limits: true, max_velocity: 0.25, has_acceleration_limits: true,
                  max_acceleration: 1.0, has_jerk_limits: true, max_jerk: 50.0}
    prismatic_3: {has_velocity_limits: true, max_velocity: 0.25, has_acceleration_limits: true,
                  max_acceleration: 1.0, has_jerk_limits: true, max_jerk: 50.0}
    revolute_1: {has_velocity_limits: true, max_velocity: 2.0, has_acceleration_limits: true,
                 max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 1000.0}
    revolute_2: {has_velocity_limits: true, max_velocity: 2.0, has_acceleration_limits: true,
                 max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 1000.0}
    revolute_3: {has_velocity_limits: true, max_velocity: 2.0, has_acceleration_limits: true,
                 max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 1000.0}
