"""``python -m prrr_planner.tools.soak``: the same as ``ros2 run prrr_planner soak``."""

from prrr_planner.tools.soak.cli import main

raise SystemExit(main())
