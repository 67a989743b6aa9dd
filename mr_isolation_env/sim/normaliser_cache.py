"""The uncontrolled normalisers (SPEC §6, the denominators of J1–J9), computed once.

The uncontrolled building's peaks for an excitation are the same numbers on every run,
so they are looked up, in order, in

1. memory (this process; LRU of :data:`MEMORY_ENTRIES` entries);
2. the shipped table ``mr_isolation_env/data/normalisers.npz``: the benchmark suite on
   the benchmark structure, both orientations, intensity 1, dt = 0.005 s, n_sub = 4
   (rebuilt with ``python benchmarks/build_normalisers.py``; ``tests/test_normaliser_cache.py``
   checks it against a fresh computation);
3. the on-disk cache: one small JSON file per entry under :func:`cache_dir`
   (``$MR_ISOLATION_CACHE``, else ``$XDG_CACHE_HOME/mr-isolation-env``, else
   ``~/.cache/mr-isolation-env``), written atomically; an unreadable or inconsistent
   file is ignored and rewritten;

and only then simulated (the caller's ``compute``). ``MR_ISOLATION_CACHE=0`` (or ``off``,
``false``, ``no``, ``none``) turns 2 and 3 off: everything is computed (memory still
holds this process's results).

Every entry is keyed by a SHA-256 of everything the numbers depend on: all fields of the
building (superstructure M, K, C, base mass, R, storey heights; bearing stiffness and
damping, bearing and device coordinates; damper parameters — any new field of
:class:`~mr_isolation_env.plant.model.BuildingModel` enters by itself), the excitation's
samples (m/s², after orientation and intensity), dt (s), n_sub, the reduction
(``method``: ``"history"`` reduces a stored history with
:func:`~mr_isolation_env.criteria.indices.response_peaks`, ``"running"`` accumulates in the
compiled running criteria; the two agree to ~1e-15, not bit for bit) and
:data:`SCHEME`. Disk entries add the source of the modules that compute them
(:data:`CODE_MODULES`), the CPU and the numpy/numba versions, so an edited kernel or
another machine never reads a stale entry. A perturbed plant (``randomise``) has its own
key; such callers pass ``disk=False`` (no point writing one file per draw).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import write_text_atomic
from ..disk_cache import CACHE_ENV_VAR, OFF_VALUES, cache_root, host_cpu  # noqa: F401 - re-exported
from ..criteria.indices import ResponsePeaks

#: bump when the integration scheme or the peak reduction changes the numbers
SCHEME = "1"
METHODS = ("history", "running")
FIELDS = tuple(f.name for f in dataclasses.fields(ResponsePeaks))
MEMORY_ENTRIES = 4096
#: modules (relative to the package) whose source enters the disk key
CODE_MODULES = ("sim/fast_kernel.py", "sim/kernel.py", "sim/simulation.py", "sim/batch_runner.py",
                "sim/open_loop.py", "borrow.py", "plant/damper.py",
                "sim/arena.py", "criteria/running.py", "criteria/indices.py", "plant/model.py",
                "plant/responses.py", "plant/building.py", "compiled.py")
PACKAGE = Path(__file__).resolve().parents[1]
SHIPPED = PACKAGE / "data" / "normalisers.npz"

#: compute(uncontrolled model, grounds, progress) -> peaks, one per ground
Compute = Callable[[Any, list[np.ndarray], Callable[[int], None] | None], list[ResponsePeaks]]

_MEMORY: OrderedDict[str, ResponsePeaks] = OrderedDict()


def cache_dir() -> Path | None:
    """The on-disk cache folder, or None when :data:`CACHE_ENV_VAR` disables caching (and
    with it the shipped table): :func:`mr_isolation_env.disk_cache.cache_root`."""
    return cache_root()


def enabled() -> bool:
    """Whether the shipped table and the disk cache are used (:data:`CACHE_ENV_VAR`)."""
    return cache_dir() is not None


def _feed(h: Any, value: Any) -> None:
    """Hash a value unambiguously: arrays by dtype, shape and bytes; dataclasses by field."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h.update(f"nd{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.update(f"dc:{type(value).__qualname__}(".encode())
        for f in dataclasses.fields(value):
            h.update(f.name.encode() + b"=")
            _feed(h, getattr(value, f.name))
        h.update(b")")
    elif isinstance(value, (list, tuple)):
        h.update(f"seq{len(value)}(".encode())
        for v in value:
            _feed(h, v)
        h.update(b")")
    elif isinstance(value, dict):
        h.update(f"map{len(value)}(".encode())
        for k in sorted(value, key=repr):
            _feed(h, k)
            _feed(h, value[k])
        h.update(b")")
    elif value is None or isinstance(value, (bool, int, float, str, np.generic)):
        h.update(f"{type(value).__name__}:{value!r};".encode())
    else:
        raise TypeError(f"normaliser key: cannot hash a {type(value).__name__}")


def model_digest(model: Any, *, uncontrolled: bool = True) -> str:
    """SHA-256 of every field of ``model`` (a BuildingModel): of its uncontrolled version
    (``with_devices`` hashed as False, the normalisers' key), or of the model as it is."""
    h = hashlib.sha256(b"building:")
    for f in dataclasses.fields(model):
        h.update(f.name.encode() + b"=")
        _feed(h, False if uncontrolled and f.name == "with_devices" else getattr(model, f.name))
    return h.hexdigest()


def ground_digest(ground: np.ndarray) -> str:
    """SHA-256 of an excitation's samples (N, 2) as float64."""
    h = hashlib.sha256(b"ground:")
    _feed(h, np.ascontiguousarray(ground, dtype=np.float64))
    return h.hexdigest()


@lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 of the sources in :data:`CODE_MODULES`, the CPU and numpy/numba versions."""
    import numba

    h = hashlib.sha256(f"{np.__version__} {numba.__version__} {host_cpu()}".encode())
    for rel in CODE_MODULES:
        path = PACKAGE / rel
        h.update(rel.encode() + (path.read_bytes() if path.is_file() else b"<missing>"))
    return h.hexdigest()


def entry_key(model: str, ground: str, dt: float, n_sub: int, method: str) -> str:
    """Key of one entry from the digests (shipped table: this; disk: plus :func:`code_digest`)."""
    if method not in METHODS:
        raise ValueError(f"normaliser method must be one of {METHODS}, got {method!r}")
    text = f"scheme={SCHEME};method={method};dt={float(dt)!r};n_sub={int(n_sub)};{model};{ground}"
    return hashlib.sha256(text.encode()).hexdigest()


def open_loop_key(model: str, ground: str, command: np.ndarray, dt: float, n_sub: int,
                  w_step: float) -> str:
    """Key of a controlled run under a constant ``command`` (16,) (the ``model`` digest taken
    with its devices, :func:`model_digest` with ``uncontrolled=False``)."""
    h = hashlib.sha256(b"open-loop:")
    _feed(h, np.ascontiguousarray(command, dtype=np.float64))
    text = (f"scheme={SCHEME};method=open-loop;dt={float(dt)!r};n_sub={int(n_sub)};"
            f"w_step={float(w_step)!r};{model};{ground};command={h.hexdigest()}")
    return hashlib.sha256(text.encode()).hexdigest()


def _check_peaks(values: Any) -> ResponsePeaks | None:
    """ResponsePeaks from a stored mapping, or None if it is not exactly that."""
    if not isinstance(values, dict) or set(values) != set(FIELDS):
        return None
    out = {}
    for k in FIELDS:
        v = values[k]
        if type(v) not in (float, int) or not math.isfinite(v):
            return None
        out[k] = float(v)
    return ResponsePeaks(**out)


@lru_cache(maxsize=1)
def shipped_table() -> dict[str, ResponsePeaks]:
    """The shipped entries (key -> peaks); empty if the file is missing or unreadable."""
    try:
        with np.load(SHIPPED, allow_pickle=False) as z:
            if str(z["scheme"]) != SCHEME or tuple(z["fields"].tolist()) != FIELDS:
                return {}
            keys, peaks = z["keys"].tolist(), z["peaks"]
    except (OSError, KeyError, ValueError):
        return {}
    return {k: ResponsePeaks(*map(float, row)) for k, row in zip(keys, peaks)}


def _disk_path(key: str) -> Path | None:
    root = cache_dir()
    return None if root is None else root / "normalisers" / f"{key}.json"


def _read_disk(key: str) -> ResponsePeaks | None:
    path = _disk_path(key)
    if path is None:
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):  # missing, unreadable or corrupt: compute again
        return None
    if not isinstance(data, dict) or data.get("key") != key:
        return None
    return _check_peaks(data.get("peaks"))


def _write_disk(key: str, peaks: ResponsePeaks, label: str) -> None:
    path = _disk_path(key)
    if path is None:
        return
    text = json.dumps({"key": key, "what": label, "peaks": dataclasses.asdict(peaks)}, indent=1)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, text)
    except OSError:  # a read-only or full disk makes the cache useless, not the run
        pass


def _remember(key: str, peaks: ResponsePeaks) -> None:
    _MEMORY[key] = peaks
    _MEMORY.move_to_end(key)
    while len(_MEMORY) > MEMORY_ENTRIES:
        _MEMORY.popitem(last=False)


def clear_memory() -> None:
    """Forget this process's entries (the shipped table and the disk cache stay)."""
    _MEMORY.clear()


def cached_peaks(model: Any, grounds: Sequence[np.ndarray], compute: Compute, *, dt: float,
                 n_sub: int, method: str, disk: bool = True,
                 progress: Callable[[int], None] | None = None) -> list[ResponsePeaks]:
    """Uncontrolled peaks of ``model`` (a BuildingModel; its devices are dropped) for each
    ground (N, 2) m/s², from memory, the shipped table, the disk cache or ``compute``.

    ``compute(model.uncontrolled(), missing_grounds, progress)`` simulates what is missing
    (one lane each, duplicates once); ``disk=False`` neither reads nor writes the disk
    cache. ``progress(n)`` receives max(N) − 1 steps in all, as if everything had been
    simulated (the evaluation's progress bar).
    """
    grounds = [np.ascontiguousarray(g, dtype=np.float64) for g in grounds]
    m = model_digest(model)
    keys = [entry_key(m, ground_digest(g), dt, n_sub, method) for g in grounds]

    def missing(idx: list[int], prog):
        unc = model.uncontrolled() if model.with_devices else model
        return compute(unc, [grounds[i] for i in idx], prog)

    return _looked_up(keys, grounds, missing, disk, progress, f"{method} n_sub={n_sub} dt={dt}")


def cached_open_loop_peaks(model: Any, grounds: Sequence[np.ndarray], commands: np.ndarray,
                           compute: Callable, *, dt: float, n_sub: int, w_step: float,
                           disk: bool = True,
                           progress: Callable[[int], None] | None = None) -> list[ResponsePeaks]:
    """Peaks of ``model`` with its devices under a constant command per lane (``commands``
    (L, 16) or (16,) for all, normalised voltages; one ground per lane; a wrong shape
    raises ``ValueError`` and a non-finite command ``compute``'s error, with nothing stored), from the same stores as
    :func:`cached_peaks` (no shipped entries: memory and disk) or
    ``compute(missing_grounds, their_commands, progress)``
    (:func:`.open_loop.run_open_loop_peaks`). The passive policies' rows of the evaluation
    are such runs: the same numbers on every run for a given building, record, orientation,
    intensity, command, dt, n_sub and w_step — all of which enter the key."""
    grounds = [np.ascontiguousarray(g, dtype=np.float64) for g in grounds]
    c = np.asarray(commands, dtype=np.float64)
    if c.shape not in ((16,), (len(grounds), 16)):
        raise ValueError(f"commands must have shape (16,) or ({len(grounds)}, 16) (one row per "
                         f"ground), got {c.shape}")
    commands = np.ascontiguousarray(np.broadcast_to(c, (len(grounds), 16)))
    m = model_digest(model, uncontrolled=False)
    keys = [open_loop_key(m, ground_digest(g), c, dt, n_sub, w_step)
            for g, c in zip(grounds, commands)]

    def missing(idx: list[int], prog):
        return compute([grounds[i] for i in idx], commands[idx], prog)

    return _looked_up(keys, grounds, missing, disk, progress, f"open-loop n_sub={n_sub} dt={dt}")


def _looked_up(keys: list[str], grounds: list[np.ndarray], missing: Callable, disk: bool,
               progress: Callable[[int], None] | None, label: str) -> list[ResponsePeaks]:
    """The peaks of ``keys`` from memory, the shipped table, the disk cache, else
    ``missing(indices of the first lane of each missing key, progress)``; writes what it
    computed to memory and disk, and tells ``progress`` the steps of the lanes it did not
    simulate (max(N) − 1 in all)."""
    use_stores = enabled()
    code = code_digest() if use_stores and disk else ""
    found: dict[str, ResponsePeaks] = {}
    for k in dict.fromkeys(keys):
        hit = _MEMORY.get(k)
        if hit is None and use_stores:
            hit = shipped_table().get(k)
            if hit is None and disk:
                hit = _read_disk(_disk_key(k, code))
        if hit is not None:
            found[k] = hit
            _remember(k, hit)
    todo = [k for k in dict.fromkeys(keys) if k not in found]
    done_steps = 0
    if todo:
        first = {k: keys.index(k) for k in todo}
        peaks = missing([first[k] for k in todo], progress)
        for k, p in zip(todo, peaks):
            found[k] = p
            _remember(k, p)
            if use_stores and disk:
                _write_disk(_disk_key(k, code), p, label)
        done_steps = max(len(grounds[first[k]]) for k in todo) - 1
    if progress is not None and grounds:
        rest = max(len(g) for g in grounds) - 1 - done_steps
        if rest > 0:
            progress(rest)
    return [found[k] for k in keys]


def _disk_key(key: str, code: str) -> str:
    return hashlib.sha256(f"{key};code={code}".encode()).hexdigest()


def write_shipped(entries: dict[str, tuple[str, ResponsePeaks]], path: Path = SHIPPED) -> Path:
    """Write the shipped table: key -> (label, peaks) (``benchmarks/build_normalisers.py``)."""
    from ..atomic import write_atomic_with

    keys = sorted(entries)
    arrays = {"scheme": np.array(SCHEME), "fields": np.array(FIELDS), "keys": np.array(keys),
              "cpu": np.array(host_cpu()),
              "labels": np.array([entries[k][0] for k in keys]),
              "peaks": np.array([dataclasses.astuple(entries[k][1]) for k in keys], dtype=np.float64)}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)

    out = write_atomic_with(path, write)
    shipped_table.cache_clear()
    return out
