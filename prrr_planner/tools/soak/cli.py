"""The soak's command line: ``ros2 run prrr_planner soak`` / ``python -m prrr_planner.tools.soak``."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import prrr_planner.tools.soak as package
from prrr_planner.tools.ros_env import loopback_domain
from prrr_planner.tools.soak.faults import HARDWARE


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="soak", description=package.__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    amount = ap.add_mutually_exclusive_group()
    amount.add_argument("--paths", type=int, default=1000, help="paths to send (1000)")
    amount.add_argument("--duration", type=float, default=None, help="send for this many seconds instead of --paths")
    ap.add_argument("--rate", type=float, default=20.0, help="paths per second (20)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the paths' random generator (0)")
    ap.add_argument("--kill-controller-every", type=float, default=0.0, metavar="S",
                    help="SIGKILL the controller mid-motion every S s and restart it (0 = never)")
    ap.add_argument("--stall-every", type=float, default=0.0, metavar="S",
                    help="SIGSTOP the controller for 1.5-2.5 s about every S s, then SIGCONT (0 = never)")
    ap.add_argument("--hardware", choices=sorted(HARDWARE), default=None,
                    help="the controller's hardware model: ideal, lag (10 ms), mock (velocity 0), position "
                         "(no velocity state interface); default: the controller's defaults")
    ap.add_argument("--controller-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="controller parameter (after --hardware's)")
    ap.add_argument("--burst", type=int, default=0, metavar="N", help="also publish N paths back to back ...")
    ap.add_argument("--burst-every", type=float, default=30.0, metavar="S",
                    help="... every S s, the first at min(S, half the stream) (30)")
    ap.add_argument("--outcome-timeout", type=float, default=30.0,
                    help="after the end, wait this long for the last outcomes (30 s)")
    ap.add_argument("--warmup-timeout", type=float, default=180.0,
                    help="wait this long for the first plan (numba compiles on a cold cache; 180 s)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE", help="planner parameter")
    ap.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 60..69)")
    ap.add_argument("--logdir", default=None, help="node logs here (default: a new temporary directory)")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    ap.add_argument("--progress", choices=["auto", "on", "off"], default="auto", help="tqdm progress bar (auto)")
    return ap


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if args.rate <= 0 or (args.duration is not None and args.duration <= 0) or args.paths < 1:
        ap.error("--rate, --duration and --paths must be positive")
    domain = loopback_domain(args.domain_id, 60, 70)
    try:
        import prrr_planner.nodes.client  # noqa: F401
    except ImportError as exc:
        print(f"soak needs ROS 2 Jazzy (rclpy): {exc}. Run scripts/setup.sh first.", file=sys.stderr)
        return 2
    from prrr_planner.tools.soak.report import report
    from prrr_planner.tools.soak.run import run
    from prrr_planner.tools.soak.summary import summarize

    logdir = Path(args.logdir) if args.logdir else Path(tempfile.mkdtemp(prefix="prrr_soak_"))
    logdir.mkdir(parents=True, exist_ok=True)
    print(f"soak: ROS_DOMAIN_ID={domain}, node logs in {logdir}", flush=True)
    summary = summarize(run(args, domain, logdir))
    report(summary)
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1, default=str))
    return 0 if summary["missing"] == 0 and not summary["crashes"] else 1
