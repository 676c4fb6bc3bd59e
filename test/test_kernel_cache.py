"""The kernels' cache directory: old versions' subdirectories removed once unused, nothing else touched (no ROS)."""

from __future__ import annotations

import os
import time

from prrr_planner.core import jit


def _subdir(root, name: str, age_days: float, size: int = 1000):
    d = root / name
    (d / "inner").mkdir(parents=True)
    (d / "inner" / "k.nbc").write_bytes(b"x" * size)
    stamp = time.time() - age_days * 86400.0
    os.utime(d, (stamp, stamp))
    return d


def test_stale_versions_go_and_the_current_one_is_marked_used(tmp_path):
    current = _subdir(tmp_path, "core-" + "a" * 16, 100.0)             # old, but this process's own
    stale = _subdir(tmp_path, "core-" + "b" * 16, 15.0, size=3000)
    recent = _subdir(tmp_path, "core-" + "c" * 16, 13.0)               # another checkout, used lately
    foreign = _subdir(tmp_path, "core-" + "d" * 15, 100.0)             # not a name the core writes
    other = _subdir(tmp_path, "someone_elses_cache", 100.0)
    (tmp_path / ("core-" + "e" * 16)).write_text("a file, not a cache")
    os.utime(tmp_path / ("core-" + "e" * 16), (0, 0))
    pruned = jit.prune_caches(keep=str(current), root=str(tmp_path), stale_after_days=14.0)
    assert (pruned.removed, pruned.bytes) == (1, 3000)
    assert not stale.exists()
    assert all(p.exists() for p in (current, recent, foreign, other, tmp_path / ("core-" + "e" * 16)))
    assert time.time() - current.stat().st_mtime < 60.0               # marked used: kept by other processes
    assert jit.prune_caches(keep=str(current), root=str(tmp_path)).removed == 0


def test_without_a_cache_nothing_is_done(tmp_path):
    assert jit.prune_caches(keep=None, root=str(tmp_path)).removed == 0
    assert jit.prune_caches(keep=str(tmp_path / "x"), root=str(tmp_path / "missing")).removed == 0


def test_a_linked_cache_is_left_and_only_regular_files_are_counted(tmp_path):
    root, outside = tmp_path / "cache", tmp_path / "outside"
    current = _subdir(root, "core-" + "a" * 16, 0.0)
    target = _subdir(outside, "kept", 100.0, size=5000)
    (root / ("core-" + "f" * 16)).symlink_to(target, target_is_directory=True)
    os.utime(root / ("core-" + "f" * 16), (0, 0), follow_symlinks=False)
    stale = _subdir(root, "core-" + "b" * 16, 100.0, size=700)
    (stale / "link.nbc").symlink_to(target / "inner" / "k.nbc")       # 5000 bytes elsewhere, not freed here
    os.utime(stale, (0, 0))
    pruned = jit.prune_caches(keep=str(current), root=str(root))
    assert (pruned.removed, pruned.bytes) == (1, 700)
    assert (root / ("core-" + "f" * 16)).is_symlink() and (target / "inner" / "k.nbc").stat().st_size == 5000
