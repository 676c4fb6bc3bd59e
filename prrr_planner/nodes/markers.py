"""The nodes' RViz markers: the planner's plan (path, optimization points, discs) and the controller's robot."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from prrr_planner.core.kinematics.robot import Robot

CHAIN_COLOURS = ((0.85, 0.2, 0.2), (0.2, 0.7, 0.2), (0.2, 0.35, 0.9))
GREY, DARK, RAIL = (0.3, 0.3, 0.3, 1.0), (0.1, 0.1, 0.1, 1.0), (0.5, 0.5, 0.5, 1.0)


def _marker(ns: str, mid: int, kind: int, frame_id: str, stamp, scale, rgba, points=()) -> Marker:
    """One ADD marker at the identity pose; ``scale`` (x, y, z), ``rgba`` colour, ``points`` (n, 2) in m."""
    m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
    m.header.frame_id, m.header.stamp = frame_id, stamp
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in rgba)
    m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in points]
    return m


def plan_markers(robot: Robot, plan, disc_floor: float, frame_id: str, stamp) -> MarkerArray:
    """A plan as markers: the path, its optimization points with their discs, the robot at the first pose.

    ``disc_floor`` (m) is the smallest disc diameter drawn (the map's grid spacing), so a zero radius shows.
    """
    out = [Marker(action=Marker.DELETEALL),
           _marker("path", 0, Marker.LINE_STRIP, frame_id, stamp, (0.003, 0, 0), (0, 0.8, 0, 1.0),
                   plan.trajectory_points[:, :2]),
           _marker("optimization_points", 0, Marker.SPHERE_LIST, frame_id, stamp, (0.008,) * 3, (1.0, 0, 0, 1.0),
                   plan.optimization_points[:, :2])]
    for i, ((x, y, _), rho) in enumerate(zip(plan.optimization_points, plan.optimization_radii)):
        d = max(2 * rho, disc_floor)
        disc = _marker("discs", i, Marker.CYLINDER, frame_id, stamp, (d, d, 0.001), (0, 0, 1.0, 0.25))
        disc.pose.position.x, disc.pose.position.y = float(x), float(y)
        out.append(disc)
    link = robot.linkage(plan.trajectory_points[:1], plan.lambdas, plan.theta[:1])
    lines = []
    for i in range(3):
        lines += [link.base[0, i], link.elbow[0, i], link.elbow[0, i], link.platform[0, i],
                  link.platform[0, i], link.platform[0, (i + 1) % 3]]
    out.append(_marker("robot", 0, Marker.LINE_LIST, frame_id, stamp, (0.006, 0, 0), GREY, lines))
    return MarkerArray(markers=out)


def robot_markers(robot: Robot, pose, joints, frame_id: str, stamp) -> MarkerArray:
    """The robot as markers: per chain the rail, G-M-P (one colour per chain), and the platform triangle."""
    cfg = robot.config
    link = robot.linkage(np.asarray(pose)[None], joints[:3], joints[3:][None])
    out = []
    for i, colour in enumerate(CHAIN_COLOURS):
        g0 = cfg.base_joints[i]
        rail = [g0 + cfg.stroke_min[i] * cfg.rail_directions[i], g0 + cfg.stroke_max[i] * cfg.rail_directions[i]]
        chain = [link.base[0, i], link.elbow[0, i], link.platform[0, i]]
        out += [_marker("rails", i, Marker.LINE_LIST, frame_id, stamp, (0.004,) * 3, RAIL, rail),
                _marker("chains", i, Marker.LINE_STRIP, frame_id, stamp, (0.008,) * 3, (*colour, 1.0), chain),
                _marker("joints", i, Marker.SPHERE_LIST, frame_id, stamp, (0.02,) * 3, (*colour, 1.0), chain)]
    tri = link.platform[0]
    out.append(_marker("platform", 0, Marker.LINE_STRIP, frame_id, stamp, (0.008,) * 3, DARK,
                       [tri[0], tri[1], tri[2], tri[0]]))
    return MarkerArray(markers=out)
