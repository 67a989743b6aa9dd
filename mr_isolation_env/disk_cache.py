"""The per-machine cache folder, and small arrays stored in it as ``.npz`` files.

Everything that is computed once per machine and reused by every fresh process lives
under one folder: ``$MR_ISOLATION_CACHE``, else ``$XDG_CACHE_HOME/mr-isolation-env``,
else ``~/.cache/mr-isolation-env``. ``MR_ISOLATION_CACHE=0`` (or ``off``, ``false``,
``no``, ``none``) turns every disk cache off (docs/speed.md). Its users, each in its own
sub-folder:

* ``normalisers/``: the uncontrolled peaks (:mod:`mr_isolation_env.sim.normaliser_cache`);
* ``lqg/``: the clipped-optimal LQG designs (:mod:`baselines.design_cache`);
* ``expm/``: matrix exponentials, the plant's and the observers' exact discretisations
  (:mod:`mr_isolation_env.matrix_exp`).

Files are written atomically; one that is missing, unreadable or fails its caller's check
reads as absent (the caller computes and rewrites it). A folder that cannot be written is
skipped: a cache is an optimisation, never a reason to fail.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .atomic import write_atomic_with

#: the environment variable that relocates (a folder) or disables (``0``/``off``) the caches
CACHE_ENV_VAR = "MR_ISOLATION_CACHE"
#: values of :data:`CACHE_ENV_VAR` that disable them
OFF_VALUES = frozenset({"0", "off", "false", "no", "none"})


def cache_root() -> Path | None:
    """The cache folder, or None when :data:`CACHE_ENV_VAR` disables caching."""
    value = os.environ.get(CACHE_ENV_VAR, "").strip()
    if value.lower() in OFF_VALUES:
        return None
    if value:
        return Path(value).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(xdg) if xdg else Path.home() / ".cache") / "mr-isolation-env"


def host_cpu() -> str:
    """The CPU the compiled kernels and BLAS run on (LLVM's name and features): code
    built with reassociation, or a BLAS with another kernel, may round differently on
    another one, so disk keys of computed floats include it."""
    import platform

    try:
        from llvmlite import binding

        return f"{binding.get_host_cpu_name()} {binding.get_host_cpu_features().flatten()}"
    except Exception:  # noqa: BLE001 - an unknown CPU only makes the key coarser
        return f"{platform.machine()} {platform.processor()}"


def read_arrays(path: Path | None, names: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """The arrays ``names`` of the ``.npz`` at ``path`` (no pickles), or None when the file
    is absent or unreadable or lacks one of them (``path`` None: the cache is off)."""
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: np.array(f[k]) for k in names}
    except (OSError, KeyError, ValueError, EOFError):
        return None


def write_arrays(path: Path | None, arrays: dict[str, np.ndarray]) -> None:
    """Store ``arrays`` at ``path`` atomically, creating its folder; nothing when ``path``
    is None (the cache is off) or the folder cannot be written."""
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)

        def dump(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)

        write_atomic_with(path, dump)
    except OSError:
        pass
