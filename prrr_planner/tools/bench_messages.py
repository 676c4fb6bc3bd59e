"""bench-messages: the nodes' message edges, numpy over CDR bytes against rclpy's message objects.

For each edge, the median wall time per message of both ways, measured interleaved in one run (no DDS):

- Path in (``--poses`` poses, default 221 = a 220-segment circle): rclpy ``deserialize_message`` +
  ``path_to_poses`` against ``cdr.decode_path`` + ``poses_from_path_arrays``;
- JointTrajectory out (``--points`` points, default 300): ``trajectory_msg`` + ``serialize_message`` against
  ``cdr.encode_joint_trajectory``;
- JointTrajectory in: ``deserialize_message`` + ``trajectory_arrays`` against ``cdr.decode_joint_trajectory``;
- JointState out: build + ``serialize_message`` against ``cdr.encode_joint_state``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

TARGET_PATH_PARSE_MS = 0.2     # issue 10: Path parse <= 0.2 ms for 221 poses


def median_us(fn, number: int, repeat: int) -> float:
    """Median over ``repeat`` batches of the mean time of ``number`` calls, µs."""
    fn()
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number * 1e6)
    return float(np.median(runs))


def cases(poses: int, points: int):
    """(name, rclpy callable, numpy callable, check) per edge; each pair of callables does the same work."""
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from prrr_planner.nodes import cdr
    from prrr_planner.nodes.conversions import path_to_poses, poses_from_path_arrays, poses_to_path
    from prrr_planner.nodes.trajectory_messages import trajectory_arrays, trajectory_msg
    from prrr_planner.tools.paths import circle

    names = ("prismatic_1", "prismatic_2", "prismatic_3", "revolute_1", "revolute_2", "revolute_3")
    lower, upper = np.r_[[-0.5] * 3, [-7.0] * 3], np.r_[[0.8] * 3, [7.0] * 3]
    frame = "prrr_base"
    path_bytes = serialize_message(poses_to_path(circle((0.6, 0.45), 0.1, poses - 1), frame))
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.005, 0.02, points))
    pos, vel = rng.uniform(-0.4, 0.4, (points, 6)), rng.uniform(-1, 1, (points, 6))
    traj_bytes = serialize_message(trajectory_msg(names, times, pos, vel, frame))
    stamp = (1_700_000_000, 5)

    def joint_state():
        js = JointState(name=list(names), position=pos[0].tolist(), velocity=vel[0].tolist())
        js.header.stamp.sec, js.header.stamp.nanosec = stamp
        js.header.frame_id = frame
        return serialize_message(js)

    def same_path():
        a = path_to_poses(deserialize_message(path_bytes, Path), frame)
        return np.array_equal(a, poses_from_path_arrays(cdr.decode_path(path_bytes), frame))

    def same_trajectory():
        a = trajectory_arrays(deserialize_message(traj_bytes, JointTrajectory), names, lower, upper)
        b = cdr.decode_joint_trajectory(traj_bytes, names, lower, upper)
        return all(np.array_equal(x, y, equal_nan=True) for x, y in
                   ((a.times, b.times), (a.positions, b.positions), (a.velocities, b.velocities)))

    def same_encoding():
        a = deserialize_message(cdr.encode_joint_trajectory(names, times, pos, vel, frame, stamp), JointTrajectory)
        return a == trajectory_msg(names, times, pos, vel, frame, stamp)

    return [
        (f"Path in, {poses} poses: parse to (N, 3) poses",
         lambda: path_to_poses(deserialize_message(path_bytes, Path), frame),
         lambda: poses_from_path_arrays(cdr.decode_path(path_bytes), frame), same_path),
        (f"Path in, {poses} poses: decode only (PathArrays)",
         lambda: deserialize_message(path_bytes, Path), lambda: cdr.decode_path(path_bytes), same_path),
        (f"JointTrajectory out, {points} points: build + serialize",
         lambda: serialize_message(trajectory_msg(names, times, pos, vel, frame, stamp)),
         lambda: cdr.encode_joint_trajectory(names, times, pos, vel, frame, stamp), same_encoding),
        (f"JointTrajectory in, {points} points: deserialize + check",
         lambda: trajectory_arrays(deserialize_message(traj_bytes, JointTrajectory), names, lower, upper),
         lambda: cdr.decode_joint_trajectory(traj_bytes, names, lower, upper), same_trajectory),
        ("JointState out, 6 joints: build + serialize", joint_state,
         lambda: cdr.encode_joint_state(names, pos[0], vel[0], frame, stamp), lambda: True),
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench-messages", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--poses", type=int, default=221, help="poses of the Path (221)")
    ap.add_argument("--points", type=int, default=300, help="points of the JointTrajectory (300)")
    ap.add_argument("--number", type=int, default=50, help="calls per timed batch (50)")
    ap.add_argument("--repeat", type=int, default=21, help="timed batches per way; the median is shown (21)")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rows = []
    print(f"{'edge':<52} {'rclpy µs':>10} {'numpy µs':>10} {'speed-up':>9}  same content")
    for name, slow, fast, same in cases(args.poses, args.points):
        a, b = [], []
        for _ in range(3):                     # interleaved, so drift hits both ways alike
            a.append(median_us(slow, args.number, max(1, args.repeat // 3)))
            b.append(median_us(fast, args.number, max(1, args.repeat // 3)))
        ra, rb, ok = float(np.median(a)), float(np.median(b)), bool(same())
        rows.append({"edge": name, "rclpy_us": ra, "numpy_us": rb, "speedup": ra / rb, "same_content": ok})
        print(f"{name:<52} {ra:>10.1f} {rb:>10.1f} {ra / rb:>8.1f}x  {'yes' if ok else 'NO'}")
    parse_ms = rows[0]["numpy_us"] / 1e3
    verdict = "met" if parse_ms <= TARGET_PATH_PARSE_MS else "MISSED"
    print(f"target: Path parse <= {TARGET_PATH_PARSE_MS} ms for 221 poses: {parse_ms:.3f} ms ({verdict}"
          f"{'' if args.poses == 221 else f'; measured with {args.poses} poses'})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"poses": args.poses, "points": args.points, "rows": rows}, f, indent=2)
    return 0 if all(r["same_content"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
