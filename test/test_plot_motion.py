"""plot_motion (no ROS): the figure of one planned motion, and the PNG the tool writes."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_YAML, ROOT

pytest.importorskip("matplotlib", reason="plot_motion needs matplotlib (requirements-dev.txt)")

from prrr_planner.core.motion import MotionSettings, RobotState  # noqa: E402
from prrr_planner.core.planner import RedundancyPlanner  # noqa: E402
from prrr_planner.tools import plot_motion  # noqa: E402
from prrr_planner.tools.paths import circle  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def planned():
    planner = RedundancyPlanner.from_files(ROBOT_YAML, ROOT / "config" / "maps" / "radius_map_r3.npz",
                                           seed=0, time_budget=None, min_dexterity=0.05)
    path = circle((0.6, 0.45), 0.05, 20)
    motion = planner.plan_motion(path, RobotState.at_rest(planner.robot), MotionSettings(cartesian_speed=0.25))
    assert motion.success, motion.message
    return planner, motion, path


def test_figure_has_the_joint_dexterity_and_path_axes(planned):
    planner, motion, path = planned
    fig = plot_motion.draw_motion(planner, motion, path)
    titles = [ax.get_title() for ax in fig.axes]
    for key, title in plot_motion.TITLES.items():
        assert sum(t.startswith(title) for t in titles) == 1, (key, titles)
    by_title = {t.split(" (")[0].split(",")[0]: ax for t, ax in zip(titles, fig.axes) if t}
    assert "[m]" in by_title["joint positions"].get_ylabel()
    twin = [ax for ax in fig.axes if "[rad]" in ax.get_ylabel()]
    assert len(twin) == 1                                # the revolute joints on their own scale
    assert "v_max" in by_title["joint velocities"].get_ylabel()
    assert "a_max" in by_title["joint accelerations"].get_ylabel()
    # The limits are drawn where the shares reach ±1, and the drawn shares stay within them.
    for name in ("joint velocities", "joint accelerations"):
        ax = by_title[name]
        levels = {float(line.get_ydata()[0]) for line in ax.get_lines() if line.get_linestyle() == "--"}
        assert levels == {-1.0, 1.0}
        drawn = np.concatenate([line.get_ydata() for line in ax.get_lines() if line.get_linestyle() != "--"])
        assert 0 < np.abs(drawn).max() <= 1.0 + 1e-6
    dex = by_title["dexterity over time"]
    min_line = [line for line in dex.get_lines() if line.get_linestyle() == "--"]
    assert [float(line.get_ydata()[0]) for line in min_line] == [planner.settings.min_dexterity]
    path_ax = by_title["path in the plane"]
    assert len(path_ax.collections[0].get_offsets()) == len(motion.plan.optimization_points)
    assert path_ax.get_xlabel() == "x [m]" and path_ax.get_ylabel() == "y [m]"


def test_sampled_dexterity_is_that_of_the_sampled_poses(planned):
    planner, motion, _ = planned
    s = plot_motion.sample_motion(planner.robot, motion.trajectory, rate=200.0)
    assert s.t[0] == 0 and s.t[-1] == motion.trajectory.duration and np.all(np.diff(s.t) > 0)
    assert np.isfinite(s.dexterity).all()
    # The end of the motion is the path's last pose, and the lowest dexterity is the check's (both sample
    # the same quintics, at other times).
    np.testing.assert_allclose(s.poses[-1], motion.plan.trajectory_points[-1], atol=1e-6)
    assert s.dexterity.min() == pytest.approx(motion.check.min_dexterity, abs=1e-3)
    np.testing.assert_allclose(planner.robot.dexterity(s.poses, s.positions[:, :3]), s.dexterity)


def test_main_writes_a_png(tmp_path, planned, monkeypatch):
    planner, motion, path = planned
    # main plans a demo path; the short circle keeps the test quick.
    monkeypatch.setattr(plot_motion, "demo_paths", lambda: {"circle": ("short circle", path)})
    out = tmp_path / "sub" / "motion.png"
    assert plot_motion.main(["--path", "circle", "--out", str(out)]) == 0
    data = out.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert 20_000 < len(data) < 300_000
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (960, 720)                 # 12 x 9 in at the default 80 dpi


def test_help_names_the_paths(capsys):
    with pytest.raises(SystemExit) as exc:
        plot_motion.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert all(name in text for name in ("circle", "figure8", "turning", "--redundancy", "--seed"))
