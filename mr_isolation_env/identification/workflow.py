"""The whole chapter-2 workflow in one call: sweep → fitted voltage functions → validation.

Identify the device at each voltage with both models (extended §2.4–2.5 and the
original two-term §2.3), fit their voltage functions (eq. 2.16–2.21 and
2.24–2.28), and compare both fitted models with the device under one
fluctuating-voltage history by the 1-norm error ε (eq. 2.22).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

from ..plant.damper import DamperParameters
from .excitation import History, synthetic_history
from .procedure import DEFAULT_VOLTAGES, Device, ModelDevice, identify_sweep
from .two_term import TwoTermParameters, fit_two_term
from .validation import ModelComparison, compare_models
from .voltage_fit import fit_voltage_functions


@dataclass(frozen=True)
class ValidationReport:
    """Sweeps, fitted parameter sets and ε of both models against the device."""

    sweep: pd.DataFrame
    sweep_two_term: pd.DataFrame
    params: DamperParameters
    params_two_term: TwoTermParameters
    extended: ModelComparison
    two_term: ModelComparison

    @property
    def epsilon(self) -> dict[str, float]:
        return {"extended": self.extended.epsilon, "two_term": self.two_term.epsilon}


def _device_model(device: Device | None):
    """A model usable by :func:`validation.model_force` for the device under test."""
    if device is None:
        return DamperParameters.thesis()
    if isinstance(device, ModelDevice):
        return device.params if device.params is not None else DamperParameters.thesis()
    return device


def identify_and_validate(voltages: Sequence[float] | np.ndarray = DEFAULT_VOLTAGES,
                          device: Device | None = None, history: History | None = None,
                          **kwargs) -> ValidationReport:
    """Run both identifications over ``voltages``, fit, and validate under ``history``
    (default :func:`excitation.synthetic_history`). ``device`` must accept per-sample
    voltage arrays for the validation run (the default §2 model does).
    ``kwargs`` go to :func:`procedure.identify_sweep`."""
    sweep = identify_sweep(voltages, device, **kwargs)
    sweep2 = identify_sweep(voltages, device, model="two_term", **kwargs)
    params = fit_voltage_functions(sweep)
    params2 = fit_two_term(sweep2)
    history = history if history is not None else synthetic_history()
    ref = _device_model(device)
    return ValidationReport(sweep, sweep2, params, params2, compare_models(ref, params, history),
                            compare_models(ref, params2, history))
