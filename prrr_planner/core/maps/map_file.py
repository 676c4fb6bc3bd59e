"""Versioned ``.npz`` map files: the public on-disk contract of both map kinds.

A file holds the arrays its kind's :class:`MapSchema` names and ``meta``, a 0-d unicode array of JSON
(kind, format version, criterion identity, geometry hash, r and free actuators, ε, δ, N_q, seed, φ₀,
working mode, characteristic length, build time, package version, and the kind's own keys). Loaded
with ``allow_pickle=False`` only. :func:`load_map` reads either kind, checks it against its schema and
the robot, and raises one :class:`MapFileError` naming the problem and the command that rebuilds it.

- ``radius_map`` (format version 2; 1 recorded no kind and no criterion): ``x`` (nx,), ``y`` (ny,)
  float64 m, ``radius`` (nx, ny) float64 m, ``domain`` (nx, ny) bool, ``cover`` (K, 2) int64 grid
  indices (ix, iy) of the workspace cover.
- ``orientation_map`` (format version 2; 1 lacked the cover): ``x``, ``y``, ``phi`` (nφ,) float64 rad,
  ``radius`` (nφ, nx, ny), ``domain`` (nφ, nx, ny), ``cover`` (K, 3) int64 grid indices (iφ, ix, iy)
  of the ball cover.
"""

from __future__ import annotations

import json
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..kinematics.robot import Robot
from . import orientation_map, radius_map
from .orientation_map import OrientationMap
from .radius_map import CRITERION, CRITERION_VERSION, RadiusMap

PACKAGE_VERSION = "0.1.0"
_COMMON_META = ("geometry_hash", "redundancy", "epsilon", "delta", "samples", "seed", "phi0",
                "characteristic_length", "criterion", "criterion_version")


class MapFileError(ValueError):
    """A map file that cannot be used; the message names the command that rebuilds it."""


@dataclass(frozen=True)
class MapSchema:
    """What a map file of one kind holds.

    Attributes
    ----------
    kind : the ``kind`` its meta records.
    format_version : the version this package reads and writes.
    map_class : the map it loads into (fields: the arrays and ``meta``).
    axes : the grid axes in the order of the dimensions of ``radius`` and ``domain``, each with its
        least size and the meta key of its spacing.
    arrays : the arrays in the file besides ``meta``, in the order of ``map_class``'s fields.
    meta_keys : what ``meta`` must record besides kind and format version.
    """

    kind: str
    format_version: int
    map_class: type
    axes: tuple[tuple[str, int, str], ...]
    arrays: tuple[str, ...]
    meta_keys: tuple[str, ...]


SCHEMAS = {
    radius_map.KIND: MapSchema(radius_map.KIND, 2, RadiusMap, (("x", 2, "delta"), ("y", 2, "delta")),
                               ("x", "y", "radius", "domain", "cover"), _COMMON_META),
    orientation_map.KIND: MapSchema(orientation_map.KIND, 2, OrientationMap,
                                    (("phi", 1, "phi_step"), ("x", 2, "delta"), ("y", 2, "delta")),
                                    ("x", "y", "phi", "radius", "domain", "cover"),
                                    _COMMON_META + ("phi_step", "phi_range")),
}


def schema_of(radius_map: RadiusMap | OrientationMap) -> MapSchema:
    """The schema of a map object."""
    return next(s for s in SCHEMAS.values() if isinstance(radius_map, s.map_class))


def rebuild_command(meta: dict | None, path, robot_yaml: str = "config/robot.yaml") -> str:
    """The ``ros2 run prrr_planner build_map`` command line that (re)builds the map at ``path``."""
    meta = meta or {}
    r = meta.get("redundancy", "<r>")
    parts = [f"ros2 run prrr_planner build_map --robot {robot_yaml} --redundancy {r}"]
    for key, flag in (("epsilon", "--epsilon"), ("delta", "--delta"), ("samples", "--samples"),
                      ("seed", "--seed")):
        if key in meta:
            parts.append(f"{flag} {meta[key]}")
    if meta.get("kind") == orientation_map.KIND:
        parts.append(f"--orientation {meta.get('phi_range', 1.2)!r} {meta.get('phi_step', 0.03490658503988659)!r}")
        if "max_radius" in meta:
            parts.append(f"--max-radius {meta['max_radius']}")
    parts.append(f"--out {path}")
    return " ".join(parts)


def save_map(path, radius_map: RadiusMap | OrientationMap) -> Path:
    """Write a map of either kind to ``path`` (compressed npz), stamping kind, format version and build time."""
    schema = schema_of(radius_map)
    arrays = {name: np.asarray(getattr(radius_map, name)) for name in schema.arrays}
    arrays["cover"] = arrays["cover"].astype(np.int64).reshape(-1, len(schema.axes))
    meta = dict(radius_map.meta)
    meta.setdefault("build_time", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    meta.update(kind=schema.kind, format_version=schema.format_version, package_version=PACKAGE_VERSION)
    return write_npz(path, meta, arrays)


def write_npz(path, meta: dict, arrays: dict) -> Path:
    """Write ``arrays`` and ``meta`` (as sorted JSON) to ``path`` as a compressed npz."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays, meta=np.array(json.dumps(meta, sort_keys=True)))
    return path


def load_map(path, robot: Robot | None = None, *, kind: str | None = None, robot_yaml: str = "config/robot.yaml",
             expect: dict | None = None) -> RadiusMap | OrientationMap:
    """Load a map file of either kind, check it against its schema and (if given) the robot.

    Parameters
    ----------
    path : the ``.npz`` file.
    robot : if given, the map's geometry hash, redundancy and characteristic length must match it.
    kind : if given, the kind the file must hold ('radius_map' or 'orientation_map').
    robot_yaml : named in the rebuild command of error messages.
    expect : optional meta values that must match exactly (e.g. ``{"epsilon": 0.05}``).

    Raises
    ------
    MapFileError
        Missing, truncated or corrupt file, another kind or format version, a map built by another
        criterion (or recording none), wrong dtypes or shapes, or a map built for another geometry, r or
        setting; the message names the command that rebuilds it.
    """
    path = Path(path)

    def fail(problem: str, meta: dict | None = None):
        raise MapFileError(f"map file {path}: {problem}; rebuild it with: {rebuild_command(meta, path, robot_yaml)}")

    arrays = _read(path, fail)
    meta = _read_meta(arrays.pop("meta", None), fail)
    schema = _schema(meta, kind, arrays, fail)
    _check_arrays(schema, arrays, meta, fail)
    for arr in arrays.values():
        arr.setflags(write=False)
    m = schema.map_class(**{name: arrays[name] for name in schema.arrays}, meta=meta)
    check_map(m, path, robot, robot_yaml=robot_yaml, expect=expect)
    return m


def check_map(radius_map: RadiusMap | OrientationMap, path, robot: Robot | None = None, *,
              robot_yaml: str = "config/robot.yaml", expect: dict | None = None) -> None:
    """Check a loaded map against a robot (geometry hash, r, L) and expected meta values.

    Raises
    ------
    MapFileError
        It was built for another geometry, r or setting; the message names the rebuild command.
    """
    meta = radius_map.meta

    def fail(problem: str, fixed: dict):
        raise MapFileError(f"map file {path}: {problem}; rebuild it with: "
                           f"{rebuild_command({**meta, **fixed}, path, robot_yaml)}")

    if robot is not None:
        if meta["geometry_hash"] != robot.geometry_hash():
            fail("it was built for another robot geometry (geometry hash differs from the robot config)", {})
        if int(meta["redundancy"]) != robot.redundancy:
            fail(f"it was built for redundancy r = {meta['redundancy']}, the robot uses r = {robot.redundancy}",
                 {"redundancy": robot.redundancy})
        if meta["characteristic_length"] != robot.config.characteristic_length:
            fail("it was built with another characteristic length L", {})
    for key, value in (expect or {}).items():
        if meta.get(key) != value:
            fail(f"it was built with {key} = {meta.get(key)!r}, expected {value!r}", {key: value})


def _read(path: Path, fail) -> dict:
    """Every array of the npz at ``path`` (pickles refused)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        fail("does not exist")
    except (OSError, zipfile.BadZipFile, EOFError, ValueError, KeyError) as exc:
        fail(f"cannot be read ({type(exc).__name__}: {exc}); it is truncated or not a map file")


def _read_meta(raw_meta: np.ndarray | None, fail) -> dict:
    if raw_meta is None:
        fail("missing arrays ['meta']")
    if raw_meta.dtype.kind != "U" or raw_meta.shape != ():
        fail("'meta' must be a JSON string")
    try:
        meta = json.loads(str(raw_meta))
    except json.JSONDecodeError as exc:
        fail(f"'meta' is not valid JSON ({exc})")
    if not isinstance(meta, dict):
        fail("'meta' must be a JSON object")
    return meta


def _schema(meta: dict, kind: str | None, arrays: dict, fail) -> MapSchema:
    """The schema of the kind ``meta`` records (2-D files of format version 1 record none), checked."""
    recorded = meta.get("kind", radius_map.KIND)
    schema = SCHEMAS.get(recorded)
    if schema is None:
        fail(f"it is of unknown kind {recorded!r}; this package reads {sorted(SCHEMAS)}", meta)
    if kind is not None and recorded != kind:
        fail(f"it is a map of kind {recorded!r}, not {kind!r}", {**meta, "kind": kind})
    if meta.get("format_version") != schema.format_version:
        fail(f"format version {meta.get('format_version')!r}, this package reads {schema.kind} format version "
             f"{schema.format_version}", meta)
    missing = [k for k in schema.arrays if k not in arrays]
    if missing:
        fail(f"missing arrays {missing}", meta)
    absent = [k for k in schema.meta_keys if k not in meta]
    if absent:
        fail(f"'meta' lacks {absent}", meta)
    if (meta["criterion"], meta["criterion_version"]) != (CRITERION, CRITERION_VERSION):
        fail(f"it is stale: built by criterion {meta['criterion']!r} version {meta['criterion_version']!r}, this "
             f"package computes {CRITERION!r} version {CRITERION_VERSION}", meta)
    return schema


def _check_arrays(schema: MapSchema, arrays: dict, meta: dict, fail) -> None:
    """Dtypes, shapes and values of the arrays against the schema; converts ``cover`` to int64."""
    names = tuple(f"n{name}" for name, _, _ in schema.axes)
    for name, least, _ in schema.axes:
        a = arrays[name]
        if not (a.dtype == np.float64 and a.ndim == 1 and a.size >= least):
            fail(f"'{name}' must be float64 (n{name},) with n{name} >= {least}", meta)
    shape = tuple(arrays[name].size for name, _, _ in schema.axes)
    radius, domain, cover = arrays["radius"], arrays["domain"], arrays["cover"]
    checks = [
        (radius.dtype == np.float64 and radius.shape == shape, f"'radius' must be float64 ({', '.join(names)})"),
        (domain.dtype == bool and domain.shape == shape, f"'domain' must be bool ({', '.join(names)})"),
        (cover.dtype.kind == "i" and cover.ndim == 2 and cover.shape[1] == len(shape),
         f"'cover' must be int (K, {len(shape)})"),
    ]
    for ok, problem in checks:
        if not ok:
            fail(problem, meta)
    if not (np.all(np.isfinite(radius)) and np.all(radius >= 0) and np.all(radius[~domain] == 0)):
        fail("'radius' must be finite, >= 0 and 0 outside the domain", meta)
    for name, _, step in schema.axes:
        a = arrays[name]
        if not (np.all(np.isfinite(a)) and np.all(np.diff(a) > 0)):
            fail(f"grid axis '{name}' must be finite and increasing", meta)
        if not np.allclose(np.diff(a), meta[step], rtol=0, atol=1e-9):
            fail(f"grid axis '{name}' is not spaced by the recorded {step}", meta)
    if cover.size and (cover.min() < 0 or np.any(cover.max(axis=0) >= shape)):
        fail("'cover' holds grid indices outside the grid", meta)
    if cover.size and not np.all(domain[tuple(cover.T)]):
        fail("'cover' holds grid points outside the domain", meta)
    arrays["cover"] = cover.astype(np.int64)
