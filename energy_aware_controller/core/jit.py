"""The decorator of the core's compiled kernels (numba, nopython, GIL released).

The control law runs every millisecond; as plain Python it is bound by the ~1 µs
overhead of each numpy call (a tick makes about a hundred). The equations are
therefore written as numba kernels: Python syntax, compiled once to machine code
and cached on disk.

numba's own cache is invalidated only when the file that defines a kernel changes,
not when a kernel it calls (in another file) does. The cache used here lives in a
directory named after a hash of every core source file, so any edit to the core
starts from a fresh cache. It is ``$EAC_KERNEL_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME/energy_aware_controller`` (``~/.cache/...``); if that is not
writable numba falls back to its own locations.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_CORE_DIR = Path(__file__).resolve().parent


def _source_hash() -> str:
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(_CORE_DIR.glob("*.py")):
        digest.update(path.name.encode())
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
