"""Optional numba for the compiled kernels: the one module that imports it.

Decides, before any kernel is decorated, where numba caches machine code, so that an installed,
read-only package still compiles only once per user:

1. ``NUMBA_CACHE_DIR`` as the user set it, if set;
2. else the first writable of ``$ROS_HOME/numba_cache`` and ``$XDG_CACHE_HOME/prrr_planner/numba``
   (``~/.cache/prrr_planner/numba`` without XDG_CACHE_HOME), exported as ``NUMBA_CACHE_DIR``;
3. else numba's own locations (next to the sources, then its user-wide directory).

The kernels go to a subdirectory of it named by a digest of the core's sources (:func:`sources_key`):
numba checks a cached kernel against the time stamp of its own file only, so after an edit or an
upgrade of one file the kernels of other files that call into it would load stale machine code.
Importing the core marks its subdirectory used; :func:`prune_caches` (called by the planner node at start)
removes the subdirectories of other versions unused for two weeks.

numba raises at decoration time when none of them is writable; :func:`jit` then compiles without a
cache (every process compiles again, about 9 s on the project machine) and warns once. If numba
cannot be imported at all, ``jit.numba`` is None and :func:`jit` returns the plain Python function,
so importing the core never fails; the planner then uses the numpy reference (see
``use_compiled``).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import stat
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path


class KernelWarning(UserWarning):
    """The compiled kernels are unavailable (numpy fallback) or run without a cache."""


def _writable(directory: Path) -> bool:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
        return True
    except OSError:
        return False


def cache_candidates() -> list[Path]:
    """Per-user cache directories in order of preference (see the module docstring)."""
    out = []
    if os.environ.get("ROS_HOME"):
        out.append(Path(os.environ["ROS_HOME"]) / "numba_cache")
    if os.environ.get("XDG_CACHE_HOME"):
        out.append(Path(os.environ["XDG_CACHE_HOME"]) / "prrr_planner" / "numba")
    try:
        out.append(Path.home() / ".cache" / "prrr_planner" / "numba")
    except RuntimeError:                      # no HOME and no passwd entry
        pass
    return out


def _choose_cache_dir() -> str | None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    for directory in cache_candidates():
        if _writable(directory):
            os.environ["NUMBA_CACHE_DIR"] = str(directory)
            return str(directory)
    return None


def sources_key(root: Path | None = None) -> str:
    """Digest (16 hex digits) of every ``.py`` file below ``root`` (the core): names and contents, not times."""
    root = Path(__file__).parent if root is None else Path(root)
    digest = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


CACHE_SUBDIR = re.compile(r"core-[0-9a-f]{16}")
STALE_AFTER_DAYS = 14.0                       # a sources digest unused this long is removed from the cache


@dataclass(frozen=True)
class PrunedCaches:
    """What :func:`prune_caches` removed: kernel caches of other sources digests, unused for a while."""

    removed: int
    bytes: int
    stale_after_days: float


def prune_caches(keep: str | None = None, root: str | None = None,
                 stale_after_days: float = STALE_AFTER_DAYS) -> PrunedCaches:
    """Mark ``keep`` (the kernels' cache of these sources) used; remove its siblings unused for a while.

    Every edit or upgrade of the core gives a new subdirectory (``core-<digest>``, 10-50 MB), so without
    this the cache grows by one per version for good. A subdirectory counts as used when a process
    imports the core with it (its modification time is set then, see :func:`mark_used`), so the caches
    of other checkouts or versions started lately keep theirs. Only directories named so are touched
    (never symbolic links, nor anything else in ``root``); errors (another process removing the same
    directory, no permission) leave the rest as it is. A process running longer than the age with
    another version's cache can lose it: it has its kernels in memory, but compiles again when restarted.

    Parameters
    ----------
    keep, root : the kernels' cache directory and its parent (default: this process's, see the module
        docstring); nothing is done without them.
    stale_after_days : days without use after which a sibling is removed.
    """
    keep = KERNEL_CACHE_DIR if keep is None else keep
    root = CACHE_DIR if root is None else root
    removed, size = 0, 0
    if keep is None or root is None:
        return PrunedCaches(removed, size, stale_after_days)
    mark_used(keep)
    cutoff = time.time() - stale_after_days * 86400.0
    try:
        entries = [e for e in os.scandir(root) if CACHE_SUBDIR.fullmatch(e.name)]
    except OSError:
        return PrunedCaches(removed, size, stale_after_days)
    for entry in entries:
        try:
            if (not entry.is_dir(follow_symlinks=False) or os.path.abspath(entry.path) == os.path.abspath(keep)
                    or entry.stat(follow_symlinks=False).st_mtime >= cutoff):
                continue
            bytes_here = _regular_bytes(entry.path)
            shutil.rmtree(entry.path)
        except OSError:
            continue
        removed, size = removed + 1, size + bytes_here
    return PrunedCaches(removed, size, stale_after_days)


def mark_used(directory: str | None) -> None:
    """Set ``directory``'s modification time to now (if it exists): its cache is in use."""
    if directory is not None:
        with contextlib.suppress(OSError):
            os.utime(directory)


def _regular_bytes(directory: str) -> int:
    """Sizes of the regular files below ``directory`` (links not followed), bytes."""
    total = 0
    for top, _, files in os.walk(directory):
        for name in files:
            st = os.lstat(os.path.join(top, name))
            if stat.S_ISREG(st.st_mode):
                total += st.st_size
    return total


CACHE_DIR = _choose_cache_dir()               # before numba reads its configuration
# Where numba writes: set on numba's configuration only, so that child processes inherit CACHE_DIR
# (NUMBA_CACHE_DIR) itself and add the same subdirectory once.
KERNEL_CACHE_DIR = None if CACHE_DIR is None else str(Path(CACHE_DIR) / f"core-{sources_key()}")
mark_used(KERNEL_CACHE_DIR)                   # in use from now: a planner of another version keeps it

try:
    import numba
except Exception as exc:                      # not installed, or broken against this numpy
    numba = None
    objmode = None
    IMPORT_ERROR = f"{type(exc).__name__}: {exc}"
else:
    IMPORT_ERROR = ""
    objmode = numba.objmode                   # the kernels read the clock through it (time budget)
    if KERNEL_CACHE_DIR is not None:
        numba.config.CACHE_DIR = KERNEL_CACHE_DIR

_cache_ok = True


def caching() -> bool:
    """Whether the kernels compiled so far are cached on disk."""
    return numba is not None and _cache_ok


def jit(fn=None, *, inline: bool = False, nogil: bool = False):
    """``numba.njit(cache=True, error_model='numpy')``, without the cache if no location is writable.

    ``error_model='numpy'``: a division by zero gives inf/nan as in the numpy reference, not an
    exception. No fastmath: the kernels must round exactly as numpy does. ``inline=True`` inlines
    the function into its callers in numba's IR (small helpers called per FE: a real call would
    also pay the reference counts of every array argument). ``nogil=True`` releases the GIL while
    the compiled code runs, so other Python threads (a node's timers) keep running meanwhile.
    """
    global _cache_ok
    if fn is None:
        return lambda f: jit(f, inline=inline, nogil=nogil)
    if numba is None:
        return fn
    options = {"error_model": "numpy", "inline": "always" if inline else "never", "nogil": bool(nogil)}
    if _cache_ok:
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError as exc:           # "cannot cache function ...: no locator available"
            _cache_ok = False
            warnings.warn(f"prrr_planner: no writable numba cache directory ({exc}); the kernels are "
                          "compiled in every process. Set NUMBA_CACHE_DIR or ROS_HOME to a writable "
                          "directory.", KernelWarning, stacklevel=2)
    return numba.njit(cache=False, **options)(fn)


def available() -> bool:
    """Whether numba imported, i.e. the compiled kernels can run."""
    return numba is not None


_warned = False


def use_compiled(requested: bool | None = True) -> bool:
    """The one decision whether to run the compiled kernels, for every kernel user.

    ``requested`` True: when numba is available (warns once if it is not); False: never (the numpy
    reference); None: whenever numba is available, silently (the default of a caller that did not say).
    """
    global _warned
    if requested is None:
        return available()
    if not requested:
        return False
    if available():
        return True
    if not _warned:
        _warned = True
        warnings.warn(f"prrr_planner: numba is not available ({IMPORT_ERROR}); planning with the "
                      "numpy reference, several times slower (pip install 'numba>=0.60')",
                      KernelWarning, stacklevel=2)
    return False


def array_or_record(build):
    """A function ``as_record(x)`` for kernels: ``build(x)`` if ``x`` is an array, else ``x`` itself.

    Python hands constants to a kernel as one float64 array, because numba types an array argument
    in well under a microsecond and a nested named tuple in about ten on every call; the kernels read
    them as a named record, built by ``build`` (a compiled function of the array). A kernel that
    reads them begins with ``rec = as_record(arg)``, so it takes either form: the array from Python,
    the record from another kernel (then the call compiles to nothing). A kernel that calls another
    kernel which Python calls too hands it the array it got, so that each is compiled once; kernels
    that only other kernels call (the criterion per FE, the bisection) take the record as it is.
    """
    def as_record(x):
        return x if isinstance(x, tuple) else build(x)

    if numba is not None:
        from numba import types
        from numba.extending import overload

        @overload(as_record)
        def _as_record(x):
            if isinstance(x, types.Array):
                return lambda x: build(x)
            return lambda x: x
    return as_record
