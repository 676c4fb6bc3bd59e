"""Versioned ``.npz`` map files: the public on-disk contract of the radius map.

Layout (format version 1): ``x`` (nx,) float64 m, ``y`` (ny,) float64 m, ``radius`` (nx, ny) float64 m,
``domain`` (nx, ny) bool, ``cover`` (K, 2) int64 grid indices, ``meta`` a 0-d unicode array holding
JSON (format version, geometry hash, r and free actuators, ε, δ, N_q, seed, φ₀, working mode,
characteristic length, build time, package version). Loaded with ``allow_pickle=False`` only.
"""

from __future__ import annotations

import json
import time
import zipfile
from pathlib import Path

import numpy as np

from .radius_map import RadiusMap
from .robot import Robot

FORMAT_VERSION = 1
PACKAGE_VERSION = "0.1.0"
_ARRAYS = ("x", "y", "radius", "domain", "cover", "meta")


class MapFileError(ValueError):
    """A map file that cannot be used; the message names the command that rebuilds it."""


def rebuild_command(meta: dict | None, path, robot_yaml: str = "config/robot.yaml") -> str:
    """The ``ros2 run prrr_planner build_map`` command line that (re)builds the map at ``path``."""
    meta = meta or {}
    r = meta.get("redundancy", "<r>")
    parts = [f"ros2 run prrr_planner build_map --robot {robot_yaml} --redundancy {r}"]
    for key, flag in (("epsilon", "--epsilon"), ("delta", "--delta"), ("samples", "--samples"),
                      ("seed", "--seed")):
        if key in meta:
            parts.append(f"{flag} {meta[key]}")
    parts.append(f"--out {path}")
    return " ".join(parts)


def save_map(path, radius_map: RadiusMap) -> Path:
    """Write ``radius_map`` to ``path`` (compressed npz), stamping version and build time."""
    path = Path(path)
    meta = dict(radius_map.meta)
    meta.setdefault("build_time", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    meta.update(format_version=FORMAT_VERSION, package_version=PACKAGE_VERSION)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        np.savez_compressed(
            fh, x=np.asarray(radius_map.x, np.float64), y=np.asarray(radius_map.y, np.float64),
            radius=np.asarray(radius_map.radius, np.float64), domain=np.asarray(radius_map.domain, bool),
            cover=np.asarray(radius_map.cover, np.int64).reshape(-1, 2),
            meta=np.array(json.dumps(meta, sort_keys=True)))
    return path


def load_map(path, robot: Robot | None = None, *, robot_yaml: str = "config/robot.yaml",
             expect: dict | None = None) -> RadiusMap:
    """Load and check a map file.

    Parameters
    ----------
    path : the ``.npz`` file.
    robot : if given, the map's geometry hash and redundancy must match it.
    robot_yaml : named in the rebuild command of error messages.
    expect : optional meta values that must match exactly (e.g. ``{"epsilon": 0.05}``).

    Raises
    ------
    MapFileError
        Missing, truncated or corrupt file, wrong dtypes or shapes, another format version, or a
        map built for another geometry, r or setting; the message says how to rebuild it.
    """
    path = Path(path)

    def fail(problem: str, meta: dict | None = None):
        raise MapFileError(f"map file {path}: {problem}; rebuild it with: "
                           f"{rebuild_command(meta, path, robot_yaml)}")

    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in _ARRAYS if k not in data.files]
            if missing:
                fail(f"missing arrays {missing}")
            arrays = {k: data[k] for k in _ARRAYS}
    except FileNotFoundError:
        fail("does not exist")
    except (OSError, zipfile.BadZipFile, EOFError, ValueError, KeyError) as exc:
        if isinstance(exc, MapFileError):
            raise
        fail(f"cannot be read ({type(exc).__name__}: {exc}); it is truncated or not a map file")

    raw_meta = arrays["meta"]
    if raw_meta.dtype.kind != "U" or raw_meta.shape != ():
        fail("'meta' must be a JSON string")
    try:
        meta = json.loads(str(raw_meta))
    except json.JSONDecodeError as exc:
        fail(f"'meta' is not valid JSON ({exc})")
    if not isinstance(meta, dict):
        fail("'meta' must be a JSON object")
    if meta.get("format_version") != FORMAT_VERSION:
        fail(f"format version {meta.get('format_version')!r}, this package reads version {FORMAT_VERSION}",
             meta)
    x, y, radius, domain, cover = (arrays[k] for k in _ARRAYS[:5])
    checks = [
        (x.dtype == np.float64 and x.ndim == 1 and x.size >= 2, "'x' must be float64 (nx,) with nx >= 2"),
        (y.dtype == np.float64 and y.ndim == 1 and y.size >= 2, "'y' must be float64 (ny,) with ny >= 2"),
        (radius.dtype == np.float64 and radius.shape == (x.size, y.size), "'radius' must be float64 (nx, ny)"),
        (domain.dtype == bool and domain.shape == (x.size, y.size), "'domain' must be bool (nx, ny)"),
        (cover.dtype.kind == "i" and cover.ndim == 2 and cover.shape[1] == 2, "'cover' must be int (K, 2)"),
    ]
    for ok, problem in checks:
        if not ok:
            fail(problem, meta)
    if not (np.all(np.isfinite(radius)) and np.all(radius >= 0) and np.all(radius[~domain] == 0)):
        fail("'radius' must be finite, >= 0 and 0 outside the domain", meta)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.diff(x) > 0)
            and np.all(np.diff(y) > 0)):
        fail("grid axes 'x' and 'y' must be finite and increasing", meta)
    if cover.size and (cover.min() < 0 or np.any(cover.max(axis=0) >= (x.size, y.size))):
        fail("'cover' holds grid indices outside the grid", meta)
    required = ("geometry_hash", "redundancy", "epsilon", "delta", "samples", "seed", "phi0")
    absent = [k for k in required if k not in meta]
    if absent:
        fail(f"'meta' lacks {absent}", meta)
    if robot is not None:
        if meta["geometry_hash"] != robot.geometry_hash():
            fail("it was built for another robot geometry (geometry hash differs from the robot config)", meta)
        if int(meta["redundancy"]) != robot.redundancy:
            fail(f"it was built for redundancy r = {meta['redundancy']}, the robot uses r = {robot.redundancy}",
                 {**meta, "redundancy": robot.redundancy})
    for key, value in (expect or {}).items():
        if meta.get(key) != value:
            fail(f"it was built with {key} = {meta.get(key)!r}, expected {value!r}", {**meta, key: value})
    cover = cover.astype(np.int64)
    for arr in (x, y, radius, domain, cover):
        arr.setflags(write=False)
    return RadiusMap(x, y, radius, domain, cover, meta)
