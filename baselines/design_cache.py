"""The LQG designs on disk: one small ``.npz`` per design model and settings, so a fresh
process (every ``mr-isolation evaluate``) does not solve the two Riccati equations again
(0.15–1.3 s). The in-process LRU is :func:`baselines.clipped_optimal.design_lqg`'s.

The folder is the normaliser cache's (``$MR_ISOLATION_CACHE``, else
``$XDG_CACHE_HOME/mr-isolation-env``, else ``~/.cache/mr-isolation-env``; ``0``/``off``/
``false``/``no``/``none`` turn it off, as for the normalisers, docs/speed.md) with the
sub-folder ``lqg``. The file name is a SHA-256 of the design key (the model and settings,
:func:`~baselines.clipped_optimal.design_key`), the source of the module that computes
the design, and the numpy and scipy versions, so an edited design or another library
never reads a stale entry. Files are written atomically (:mod:`mr_isolation_env.disk_cache`);
an unreadable or inconsistent one is ignored (and rewritten).
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

import numpy as np

from mr_isolation_env.disk_cache import cache_root, read_arrays, write_arrays

#: the arrays of a design
ARRAYS = ("K", "L", "Phi", "Gamma_F", "C")


def cache_dir() -> Path | None:
    """The folder of the design files, or None when the cache is off."""
    root = cache_root()
    return None if root is None else root / "lqg"


@lru_cache(maxsize=1)
def _code_digest() -> str:
    from importlib.metadata import version

    src = (Path(__file__).resolve().parent / "clipped_optimal.py").read_bytes()
    return hashlib.sha256(src + f"numpy {np.__version__} scipy {version('scipy')}".encode()).hexdigest()


def _path(key: str) -> Path | None:
    folder = cache_dir()
    if folder is None:
        return None
    return folder / (hashlib.sha256(f"{key}:{_code_digest()}".encode()).hexdigest()[:40] + ".npz")


def read(key: str) -> tuple[dict[str, np.ndarray], str] | None:
    """The arrays and measurement set stored for ``key``, or None (absent, off, unreadable,
    inconsistent: wrong shapes or non-finite values)."""
    stored = read_arrays(_path(key), ARRAYS + ("measurement",))
    if stored is None:
        return None
    try:
        arrays = {k: np.asarray(stored[k], dtype=np.float64) for k in ARRAYS}
    except (TypeError, ValueError):
        return None
    measurement = str(stored["measurement"])
    K, L, Phi, G, C = (arrays[k] for k in ARRAYS)
    n = Phi.shape[0] if Phi.ndim == 2 else -1
    ok = (Phi.shape == (n, n) and K.ndim == 2 and K.shape[1] == n and G.shape == (n, K.shape[0])
          and C.ndim == 2 and C.shape[1] == n and L.shape == (n, C.shape[0])
          and all(np.all(np.isfinite(a)) for a in arrays.values()))
    return (arrays, measurement) if ok else None


def write(key: str, arrays: dict[str, np.ndarray], measurement: str) -> None:
    """Store a design for ``key`` atomically (nothing when the cache is off; a folder that
    cannot be written is skipped: the cache is an optimisation)."""
    write_arrays(_path(key), {"measurement": np.array(measurement), **{k: arrays[k] for k in ARRAYS}})
