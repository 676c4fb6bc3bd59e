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

from ..kinematics.robot import Robot
from .orientation_map import CRITERION, CRITERION_VERSION, OrientationMap
from .orientation_map import KIND as ORIENTATION_KIND
from .radius_map import RadiusMap

RADIUS_KIND = "radius_map"          # 2-D maps written before kinds existed have no 'kind': this one
FORMAT_VERSION = 1
ORIENTATION_FORMAT_VERSION = 2        # 2: adds the ball cover (Alg. 2 over (x, y, φ))
_ORIENTATION_ARRAYS = ("x", "y", "phi", "radius", "domain", "cover", "meta")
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
    if meta.get("kind") == ORIENTATION_KIND:
        parts.append(f"--orientation {meta.get('phi_range', 1.2)!r} {meta.get('phi_step', 0.03490658503988659)!r}")
        if "max_radius" in meta:
            parts.append(f"--max-radius {meta['max_radius']}")
    parts.append(f"--out {path}")
    return " ".join(parts)


def save_map(path, radius_map: RadiusMap) -> Path:
    """Write ``radius_map`` to ``path`` (compressed npz), stamping version and build time."""
    return _write(path, radius_map.meta, {"format_version": FORMAT_VERSION},
                  x=np.asarray(radius_map.x, np.float64), y=np.asarray(radius_map.y, np.float64),
                  radius=np.asarray(radius_map.radius, np.float64), domain=np.asarray(radius_map.domain, bool),
                  cover=np.asarray(radius_map.cover, np.int64).reshape(-1, 2))


def _write(path, meta: dict, stamp: dict, **arrays) -> Path:
    """Write ``arrays`` and ``meta`` (JSON, with ``stamp``, the package version and build time) as npz."""
    path = Path(path)
    meta = dict(meta)
    meta.setdefault("build_time", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    meta.update(stamp, package_version=PACKAGE_VERSION)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays, meta=np.array(json.dumps(meta, sort_keys=True)))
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
                kind = _peek_kind(data)
                if kind not in (None, RADIUS_KIND):
                    fail(f"it is a map of kind {kind!r}, not a 2-D radius map; load it with load_any_map "
                         "or load_orientation_map", _peek_meta(data))
                fail(f"missing arrays {missing}")
            arrays = {k: data[k] for k in _ARRAYS}
    except FileNotFoundError:
        fail("does not exist")
    except (OSError, zipfile.BadZipFile, EOFError, ValueError, KeyError) as exc:
        if isinstance(exc, MapFileError):
            raise
        fail(f"cannot be read ({type(exc).__name__}: {exc}); it is truncated or not a map file")

    meta = _read_meta(arrays["meta"], fail)
    if meta.get("kind", RADIUS_KIND) != RADIUS_KIND:
        fail(f"it is a map of kind {meta.get('kind')!r}, not a 2-D radius map; load it with "
             "load_any_map or load_orientation_map", meta)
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


def _read_meta(raw_meta: np.ndarray, fail) -> dict:
    if raw_meta.dtype.kind != "U" or raw_meta.shape != ():
        fail("'meta' must be a JSON string")
    try:
        meta = json.loads(str(raw_meta))
    except json.JSONDecodeError as exc:
        fail(f"'meta' is not valid JSON ({exc})")
    if not isinstance(meta, dict):
        fail("'meta' must be a JSON object")
    return meta


def _peek_meta(data) -> dict:
    """The meta recorded in an open npz, or {} if it has none or cannot be read."""
    try:
        meta = json.loads(str(data["meta"])) if "meta" in data.files else None
    except (ValueError, KeyError):
        return {}
    return meta if isinstance(meta, dict) else {}


def _peek_kind(data) -> str | None:
    """The 'kind' recorded in an open npz's meta, or None if it has none or cannot be read."""
    return _peek_meta(data).get("kind")


def map_kind(path) -> str:
    """'radius_map' or 'orientation_map': the kind a map file records (2-D files record none).

    Raises
    ------
    MapFileError
        The file cannot be read as a map file.
    """
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            return _peek_kind(data) or RADIUS_KIND
    except FileNotFoundError:
        return RADIUS_KIND                  # the loader then reports the missing file with its command
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as exc:
        raise MapFileError(f"map file {path}: cannot be read ({type(exc).__name__}: {exc}); rebuild it with: "
                           f"{rebuild_command(None, path)}") from None


def save_orientation_map(path, orientation_map: OrientationMap) -> Path:
    """Write an :class:`OrientationMap` to ``path`` (compressed npz), stamping kind, versions and build time.

    Layout (orientation format version 2): ``x`` (nx,), ``y`` (ny,) float64 m, ``phi`` (nφ,) float64 rad,
    ``radius`` (nφ, nx, ny) float64 m, ``domain`` (nφ, nx, ny) bool, ``cover`` (K, 3) int64 grid indices
    (iφ, ix, iy) of the ball cover (version 1 files lack it), ``meta`` 0-d unicode JSON (kind
    'orientation_map', criterion name and version, and the provenance of :func:`orientation_meta`).
    """
    m = orientation_map
    return _write(path, m.meta, {"kind": ORIENTATION_KIND, "format_version": ORIENTATION_FORMAT_VERSION},
                  x=np.asarray(m.x, np.float64), y=np.asarray(m.y, np.float64), phi=np.asarray(m.phi, np.float64),
                  radius=np.asarray(m.radius, np.float64), domain=np.asarray(m.domain, bool),
                  cover=np.asarray(m.cover, np.int64).reshape(-1, 3))


def load_orientation_map(path, robot: Robot | None = None, *, robot_yaml: str = "config/robot.yaml",
                         expect: dict | None = None) -> OrientationMap:
    """Load and check an orientation map file (see :func:`save_orientation_map`).

    Parameters
    ----------
    path : the ``.npz`` file.
    robot : if given, the map's geometry hash, redundancy and characteristic length must match it.
    robot_yaml : named in the rebuild command of error messages.
    expect : optional meta values that must match exactly.

    Raises
    ------
    MapFileError
        Missing, truncated or corrupt file, another kind or format version, a map built by another
        criterion version (stale), or for another geometry or r; the message names the rebuild command.
    """
    path = Path(path)

    def fail(problem: str, meta: dict | None = None):
        raise MapFileError(f"orientation map file {path}: {problem}; rebuild it with: "
                           f"{rebuild_command({'kind': ORIENTATION_KIND, **(meta or {})}, path, robot_yaml)}")

    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in _ORIENTATION_ARRAYS if k not in data.files]
            if missing:
                peek = _peek_meta(data)
                if peek.get("kind") == ORIENTATION_KIND and peek.get("format_version") != ORIENTATION_FORMAT_VERSION:
                    fail(f"format version {peek.get('format_version')!r}, this package reads orientation format "
                         f"version {ORIENTATION_FORMAT_VERSION}", peek)
                fail(f"missing arrays {missing} (kind {_peek_kind(data) or RADIUS_KIND!r})")
            arrays = {k: data[k] for k in _ORIENTATION_ARRAYS}
    except FileNotFoundError:
        fail("does not exist")
    except (OSError, zipfile.BadZipFile, EOFError, ValueError, KeyError) as exc:
        if isinstance(exc, MapFileError):
            raise
        fail(f"cannot be read ({type(exc).__name__}: {exc}); it is truncated or not a map file")
    meta = _read_meta(arrays["meta"], fail)
    if meta.get("kind") != ORIENTATION_KIND:
        fail(f"it is of kind {meta.get('kind', RADIUS_KIND)!r}, not {ORIENTATION_KIND!r}", meta)
    if meta.get("format_version") != ORIENTATION_FORMAT_VERSION:
        fail(f"format version {meta.get('format_version')!r}, this package reads orientation format version "
             f"{ORIENTATION_FORMAT_VERSION}", meta)
    required = ("geometry_hash", "redundancy", "epsilon", "delta", "samples", "seed", "phi_step", "phi_range",
                "phi0", "characteristic_length", "criterion", "criterion_version")
    absent = [k for k in required if k not in meta]
    if absent:
        fail(f"'meta' lacks {absent}", meta)
    if (meta["criterion"], meta["criterion_version"]) != (CRITERION, CRITERION_VERSION):
        fail(f"it is stale: built by criterion {meta['criterion']!r} version {meta['criterion_version']!r}, this "
             f"package computes {CRITERION!r} version {CRITERION_VERSION}", meta)
    x, y, phi, radius, domain, cover = (arrays[k] for k in _ORIENTATION_ARRAYS[:6])
    shape = (phi.size, x.size, y.size)
    checks = [
        (x.dtype == np.float64 and x.ndim == 1 and x.size >= 2, "'x' must be float64 (nx,) with nx >= 2"),
        (y.dtype == np.float64 and y.ndim == 1 and y.size >= 2, "'y' must be float64 (ny,) with ny >= 2"),
        (phi.dtype == np.float64 and phi.ndim == 1 and phi.size >= 1, "'phi' must be float64 (nphi,)"),
        (radius.dtype == np.float64 and radius.shape == shape, "'radius' must be float64 (nphi, nx, ny)"),
        (domain.dtype == bool and domain.shape == shape, "'domain' must be bool (nphi, nx, ny)"),
        (cover.dtype.kind == "i" and cover.ndim == 2 and cover.shape[1] == 3, "'cover' must be int (K, 3)"),
    ]
    for ok, problem in checks:
        if not ok:
            fail(problem, meta)
    if not (np.all(np.isfinite(radius)) and np.all(radius >= 0) and np.all(radius[~domain] == 0)):
        fail("'radius' must be finite, >= 0 and 0 outside the domain", meta)
    if not all(np.all(np.isfinite(a)) and np.all(np.diff(a) > 0) for a in (x, y, phi)):
        fail("grid axes 'x', 'y' and 'phi' must be finite and increasing", meta)
    if phi.size > 1 and not np.allclose(np.diff(phi), meta["phi_step"], rtol=0, atol=1e-9):
        fail("'phi' is not spaced by the recorded phi_step", meta)
    if cover.size and (cover.min() < 0 or np.any(cover.max(axis=0) >= shape)):
        fail("'cover' holds grid indices outside the grid", meta)
    if cover.size and not np.all(domain[tuple(cover.T)]):
        fail("'cover' holds grid points outside the domain", meta)
    if robot is not None:
        if meta["geometry_hash"] != robot.geometry_hash():
            fail("it was built for another robot geometry (geometry hash differs from the robot config)", meta)
        if int(meta["redundancy"]) != robot.redundancy:
            fail(f"it was built for redundancy r = {meta['redundancy']}, the robot uses r = {robot.redundancy}",
                 {**meta, "redundancy": robot.redundancy})
        if meta["characteristic_length"] != robot.config.characteristic_length:
            fail("it was built with another characteristic length L", meta)
    for key, value in (expect or {}).items():
        if meta.get(key) != value:
            fail(f"it was built with {key} = {meta.get(key)!r}, expected {value!r}", {**meta, key: value})
    cover = cover.astype(np.int64)
    for arr in (x, y, phi, radius, domain, cover):
        arr.setflags(write=False)
    return OrientationMap(x, y, phi, radius, domain, cover, meta)


def load_any_map(path, robot: Robot | None = None, *, robot_yaml: str = "config/robot.yaml",
                 expect: dict | None = None) -> RadiusMap | OrientationMap:
    """:func:`load_map` or :func:`load_orientation_map`, by the kind the file records."""
    loader = load_orientation_map if map_kind(path) == ORIENTATION_KIND else load_map
    return loader(path, robot, robot_yaml=robot_yaml, expect=expect)
