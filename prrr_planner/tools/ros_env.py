"""The ROS environment every tool that starts nodes sets up first (no rclpy import here)."""

from __future__ import annotations

import os

import numpy as np


def loopback_domain(explicit: int | None = None, low: int = 5, high: int = 95) -> int:
    """Keep DDS on this machine and pick the domain id: ``explicit``, else $ROS_DOMAIN_ID, else random.

    Sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (the default multicasts off the machine) and
    ``ROS_DOMAIN_ID``, which the node processes inherit; returns the id.
    """
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    domain = explicit if explicit is not None else int(os.environ.get("ROS_DOMAIN_ID")
                                                       or np.random.default_rng().integers(low, high))
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    return domain
