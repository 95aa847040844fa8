"""The decorator of the core's compiled kernels (numba, nopython, GIL released).

The control law runs every millisecond; as plain Python it is bound by the fixed
overhead of each numpy call (a tick makes about a hundred). The equations are
therefore written as numba kernels: Python syntax, compiled once to machine code
and cached on disk.

numba's own cache is invalidated only when the file that defines a kernel changes,
not when a kernel it calls (in another file) does. The cache used here lives in a
directory named after a hash of every source file of ``control`` and ``model``, so any edit there
starts from a fresh cache. It is ``$EAC_KERNEL_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME/energy_aware_controller`` (``~/.cache/...``); if that is not
writable numba falls back to its own locations. Each import marks the cache used;
``warm_up`` deletes the caches of other core versions that no import has used for
14 days (one is left behind by every edit of the core).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

# the packages that define kernels: the cache follows every source file of both
_KERNEL_PACKAGE_DIRS = tuple(Path(__file__).resolve().parent.parent / name for name in ("control", "model"))


def _source_hash() -> str:
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(p for directory in _KERNEL_PACKAGE_DIRS for p in directory.glob("*.py")):
        digest.update(f"{path.parent.name}/{path.name}".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def kernel_cache_dir() -> Path:
    """Where the compiled kernels of this version of the core are cached."""
    root = os.environ.get("EAC_KERNEL_CACHE_DIR")
    if not root:
        root = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"),
                            "energy_aware_controller")
    return Path(root) / f"kernels-{_source_hash()}"


_CACHE_DIR = str(kernel_cache_dir())
LAST_USED_FILE = ".last_used"
UNUSED_CACHE_AGE_S = 14 * 24 * 3600


def mark_cache_used() -> None:
    """Touch this cache's ``.last_used`` (what :func:`prune_unused_caches` goes by)."""
    try:
        os.makedirs(_CACHE_DIR, exist_ok=True)
        Path(_CACHE_DIR, LAST_USED_FILE).touch()
    except OSError:
        pass  # not writable: numba uses its own locations, nothing to mark


def prune_unused_caches(max_age_s: float = UNUSED_CACHE_AGE_S) -> list[Path]:
    """Delete the sibling ``kernels-*`` caches (other versions of the core) not used for
    ``max_age_s`` (default 14 days); returns what was deleted. A cache another checkout
    still uses is marked at each of its imports, so it stays."""
    import shutil
    import time

    current = Path(_CACHE_DIR)
    removed = []
    for candidate in current.parent.glob("kernels-*"):
        if candidate == current or not candidate.is_dir():
            continue
        marker = candidate / LAST_USED_FILE
        try:
            used = (marker if marker.exists() else candidate).stat().st_mtime
        except OSError:
            continue
        if time.time() - used > max_age_s:
            shutil.rmtree(candidate, ignore_errors=True)
            removed.append(candidate)
    return removed


mark_cache_used()


def kernel(function):
    """Compile ``function`` as a cached nopython kernel that releases the GIL.

    numba.config.CACHE_DIR is set only while the cache locator is chosen, so other
    numba users in the process are not affected.
    """
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = _CACHE_DIR
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy")(function)
    finally:
        numba.config.CACHE_DIR = previous


def inlined_kernel(function):
    """:func:`kernel`, inlined into the kernels that call it (numba's ``inline="always"``,
    at numba's IR level): for the terms the tick composes, which take named tuples of
    arrays. Across a call boundary numba passes such a tuple field by field and counts
    references to each of its arrays; inlined, the caller's optimiser removes both.
    Called from Python it is an ordinary kernel."""
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = _CACHE_DIR
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(function)
    finally:
        numba.config.CACHE_DIR = previous
