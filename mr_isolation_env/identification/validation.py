"""Validation of identified models under a fluctuating-voltage history (thesis §2.6.3–2.6.4).

    ε = ‖F_ref − F_id‖₁ / ‖F_ref‖₁,   ‖f‖₁ = ∫₀^{T_r} |f(t)| dt        (eq. 2.22–2.23)

A *model* here is a :class:`damper.DamperParameters` (the extended §2 model),
a :class:`two_term.TwoTermParameters`, or any callable
``model(displacement, velocity, dt, voltage) -> force`` (kN) taking per-sample
voltage arrays. Histories come from the caller — e.g. the stroke, velocity and
effective voltage of one device recorded in a controlled earthquake simulation —
or from :func:`excitation.synthetic_history` for tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Union

import numpy as np

from ..plant.damper import DamperParameters, run_constant_voltage
from ._checks import as_series, positive, series_set
from .excitation import History
from .two_term import TwoTermParameters, simulate_two_term

Model = Union[DamperParameters, TwoTermParameters, Callable[..., np.ndarray]]


def validation_error(f_ref, f_id, dt: float | None = None) -> float:
    """1-norm error ε (eq. 2.22) of ``f_id`` against ``f_ref`` (same uniform sampling).

    With uniform sampling the dt of (2.23) cancels; ``dt`` is accepted for
    symmetry and checked only. Raises ``ValueError`` for mismatched lengths,
    non-finite data or an all-zero reference.
    """
    arr = series_set(min_len=1, f_ref=f_ref, f_id=f_id)
    if dt is not None:
        positive("dt", dt)
    norm = float(np.sum(np.abs(arr["f_ref"])))
    if norm == 0.0:
        raise ValueError("reference force is identically zero; ε is undefined")
    return float(np.sum(np.abs(arr["f_ref"] - arr["f_id"])) / norm)


def model_force(model: Model, displacement, velocity, voltage, dt: float) -> np.ndarray:
    """Force (kN) of ``model`` under the given displacement (m), velocity (m/s) and
    effective normalised voltage history (w(0) = 0)."""
    arr = series_set(displacement=displacement, velocity=velocity)
    v = np.asarray(voltage, dtype=float)
    if v.ndim == 0:
        v = np.full(arr["displacement"].shape, float(v))
    v = as_series("voltage", v)
    series_set(displacement=arr["displacement"], voltage=v)
    if np.any(v < 0):
        raise ValueError("voltage must be ≥ 0")
    dt = positive("dt", dt)
    if isinstance(model, DamperParameters):
        return run_constant_voltage(arr["displacement"], dt, v, model, velocity=arr["velocity"])[0]
    if isinstance(model, TwoTermParameters):
        return simulate_two_term(arr["displacement"], dt, v, model, velocity=arr["velocity"])[0]
    if callable(model):
        f = as_series("model force", model(arr["displacement"], arr["velocity"], dt, v))
        series_set(displacement=arr["displacement"], model_force=f)
        return f
    raise TypeError(f"unsupported model type {type(model).__name__}")


@dataclass(frozen=True)
class ModelComparison:
    """Reference and identified forces (kN) under one history, with ε (eq. 2.22)."""

    epsilon: float
    f_ref: np.ndarray
    f_id: np.ndarray
    history: History


def compare_models(reference: Model, identified: Model, history: History) -> ModelComparison:
    """Run both models through ``history`` and return ε and the two forces."""
    args = (history.displacement, history.velocity, history.voltage, history.dt)
    f_ref = model_force(reference, *args)
    f_id = model_force(identified, *args)
    return ModelComparison(validation_error(f_ref, f_id), f_ref, f_id, history)


def make_history(displacement, velocity, voltage, dt: float) -> History:
    """Wrap caller-supplied arrays (e.g. recorded from an earthquake simulation) as a
    :class:`excitation.History`, checking lengths and finiteness."""
    arr = series_set(displacement=displacement, velocity=velocity, voltage=voltage)
    dt = positive("dt", dt)
    t = np.arange(len(arr["displacement"])) * dt
    return History(t, arr["displacement"], arr["velocity"], arr["voltage"], dt)
