"""Matrix exponentials, computed once per machine: ``scipy.linalg.expm`` behind caches.

The exact discretisations of the project are exponentials of small fixed matrices: the
plant's zero-order hold (a 59 × 59 block matrix, :meth:`BuildingModel.discretize`,
SPEC §1.4) and the hierarchical controller's absolute-velocity observer (57 × 57, first-
order hold). Every fresh process paid ~0.2 s for them, mostly importing ``scipy.linalg``:
about a tenth of the default ``mr-isolation evaluate``.

:func:`expm` looks the exponential up in memory (this process, :data:`MEMORY_ENTRIES`
entries), then in the disk cache (``expm/`` under
:func:`mr_isolation_env.disk_cache.cache_root`; off with ``MR_ISOLATION_CACHE=0``), and
only then calls ``scipy.linalg.expm`` and stores the result. The disk key is a SHA-256 of
the matrix (shape and float64 bytes), the numpy and scipy versions and the CPU, so a hit
is bit for bit what ``scipy.linalg.expm`` returns on this machine; an entry of the wrong
shape or with a non-finite value is ignored and rewritten.

A drawn plant (``randomise``: one per episode or per draw) has its own matrices, which no
later process asks for again; the code that builds one runs inside ``on_disk(False)``, so
its exponentials stay in memory. As a backstop the folder takes no new entry once it holds
:data:`MAX_DISK_ENTRIES` files (~28 kB each).
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from functools import lru_cache
from pathlib import Path

import numpy as np

from .disk_cache import cache_root, host_cpu, read_arrays, write_arrays

#: in-process entries kept (least recently used dropped first)
MEMORY_ENTRIES = 32
#: files the disk folder may hold before new entries are no longer written
MAX_DISK_ENTRIES = 256

_DISK: ContextVar[bool] = ContextVar("mr_isolation_expm_disk", default=True)

_MEMORY: OrderedDict[str, np.ndarray] = OrderedDict()


@lru_cache(maxsize=1)
def _libraries() -> str:
    from importlib.metadata import version

    return f"numpy {np.__version__} scipy {version('scipy')} {host_cpu()}"


def _digest(a: np.ndarray) -> str:
    h = hashlib.sha256(f"expm {a.shape} {_libraries()}".encode())
    h.update(a.tobytes())
    return h.hexdigest()[:40]


@contextmanager
def on_disk(enabled: bool) -> Iterator[None]:
    """Within the block, :func:`expm` reads and writes the disk cache only if ``enabled``
    (and the cache is on): ``with on_disk(False):`` around a drawn plant's simulator."""
    token = _DISK.set(bool(enabled) and _DISK.get())
    try:
        yield
    finally:
        _DISK.reset(token)


def _path(key: str) -> Path | None:
    root = cache_root() if _DISK.get() else None
    return None if root is None else root / "expm" / (key + ".npz")


def _room(path: Path) -> bool:
    try:
        with os.scandir(path.parent) as it:
            return sum(1 for e in it if e.name.endswith(".npz")) < MAX_DISK_ENTRIES
    except OSError:  # no folder yet
        return True


def disk_path(a: np.ndarray) -> Path | None:
    """The cache file of exp(``a``), or None when the cache is off (or :func:`on_disk` is
    False here)."""
    return _path(_digest(np.ascontiguousarray(a, dtype=np.float64)))


def expm(a: np.ndarray) -> np.ndarray:
    """exp(``a``) of a square float matrix, as ``scipy.linalg.expm`` computes it; a new
    array the caller may change."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"expm needs a square matrix, got shape {a.shape}")
    key = _digest(a)
    hit = _MEMORY.get(key)
    if hit is None:
        path = _path(key)
        stored = read_arrays(path, ("expm",))
        hit = None if stored is None else stored["expm"]
        if (hit is None or hit.dtype != np.float64 or hit.shape != a.shape
                or not np.all(np.isfinite(hit))):
            from scipy.linalg import expm as scipy_expm

            hit = np.ascontiguousarray(scipy_expm(a))
            if path is not None and (path.is_file() or _room(path)):
                write_arrays(path, {"expm": hit})
        hit.flags.writeable = False
        _MEMORY[key] = hit
        if len(_MEMORY) > MEMORY_ENTRIES:
            _MEMORY.popitem(last=False)
    else:
        _MEMORY.move_to_end(key)
    return hit.copy()


def clear_memory() -> None:
    """Forget this process's entries (tests; the disk cache stays)."""
    _MEMORY.clear()
