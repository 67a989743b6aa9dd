"""Input checks shared by the identification modules (clear ``ValueError`` messages)."""

from __future__ import annotations

import numpy as np


def as_series(name: str, values, *, min_len: int = 2) -> np.ndarray:
    """Return ``values`` as a finite 1-D float array or raise ``ValueError`` naming ``name``."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if arr.size < min_len:
        raise ValueError(f"{name} needs at least {min_len} samples, got {arr.size}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ValueError(f"{name} has {int(bad.sum())} non-finite sample(s) (first at index "
                         f"{int(np.flatnonzero(bad)[0])})")
    return arr


def same_length(**arrays: np.ndarray) -> int:
    """Raise ``ValueError`` unless all arrays have the same length; return it."""
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k}={n}" for k, n in lengths.items())
        raise ValueError(f"mismatched lengths: {desc}")
    return next(iter(lengths.values()))


def series_set(min_len: int = 2, **arrays) -> dict[str, np.ndarray]:
    """Check several named series (finite, 1-D, equal length) at once."""
    out = {k: as_series(k, v, min_len=min_len) for k, v in arrays.items()}
    same_length(**out)
    return out


def positive(name: str, value: float) -> float:
    """Return ``value`` as float if finite and > 0, else raise ``ValueError``."""
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value}")
    return value


def not_constant(name: str, arr: np.ndarray, rel_tol: float = 1e-12) -> float:
    """Raise if ``arr`` is (numerically) constant; return its range (max − min)."""
    span = float(np.max(arr) - np.min(arr))
    scale = max(float(np.max(np.abs(arr))), 1e-300)
    if span <= rel_tol * scale or span == 0.0:
        raise ValueError(f"{name} is constant (range {span:g}); a varying excitation is needed")
    return span
