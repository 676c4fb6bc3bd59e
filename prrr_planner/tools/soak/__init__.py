"""soak: a long run of the planner and the controller over DDS, with the controller executing.

Starts planner_node and controller_node as processes (loopback DDS, their own ROS_DOMAIN_ID), waits
for the first plan (numba compiles on a cold cache), then publishes ``--paths`` valid paths (or for
``--duration`` s) at ``--rate`` Hz: random small circles, arcs and lines around the middle of the
workspace, yaw 0, from a seeded numpy Generator. Optional faults: the controller killed (SIGKILL)
mid-motion and restarted every ``--kill-controller-every`` s, and bursts of ``--burst`` paths
published back to back every ``--burst-every`` s.

At the end it prints: the planner's outcomes per kind (ok / error by reason class / superseded /
missing = no outcome within ``--outcome-timeout`` s after the end, and any path answered twice); how
many of the trajectories reported ok the controller accepted (matched on ``trajectory_stamp``) and
its refusals by reason; the resident memory of both node processes (sampled every second with
psutil); the gaps between consecutive ``joint_states`` (arrival at this client, and the controller's
own stamps); the machine's load. Exit 0 only if every path got an outcome.

Modules: ``run`` drives the nodes and records (:class:`~prrr_planner.tools.soak.summary.Recording`),
``summary`` turns a recording into figures (a JSON-ready dict), ``report`` prints them, ``cli`` is the
command line (``ros2 run prrr_planner soak`` or ``python -m prrr_planner.tools.soak``).
"""
