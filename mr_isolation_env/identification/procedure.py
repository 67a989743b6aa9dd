"""Identification of a device under test at constant voltages (thesis §2.5–2.6.2, Tables 2.2–2.3).

A *device* is any callable ``device(displacement, velocity, dt, voltage) -> force``
(m, m/s, s, normalised voltage → kN, resisting force). The default device is the
§2 model itself (:class:`ModelDevice`, via :func:`damper.run_constant_voltage`),
which makes the procedure a closed-loop check: it must give back the model's own
voltage functions (and therefore thesis Table 2.3).

Per voltage (extended model, thesis §2.5):

1. large sinusoid → κ_x (:func:`kappa_x.estimate_kappa_x`);
2. T-wave → F_n = F − κ_x x (eq. 2.12) → appendix-A steps
   (:func:`appendix_a.appendix_a_steps`) → κ_ẋ, κ_w, ρ, n, σ.

The original two-term model (thesis §2.3, eq. 2.1–2.3 with the viscous term,
F = κ_ẋ ẋ + κ_w w) is identified from the same T-wave data with κ_x ≡ 0, i.e.
the appendix-A steps act on F itself (``model="two_term"``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..plant.damper import DamperParameters, run_constant_voltage
from ._checks import series_set
from .appendix_a import (
    MIN_REACH,
    NOISY_WINDOW,
    AppendixAResult,
    DesignPoints,
    appendix_a_steps,
)
from .excitation import Excitation, add_measurement_noise, lowpass, sinusoid, t_wave
from .kappa_x import PLASTIC_MARGIN, KappaXEstimate, estimate_kappa_x

Device = Callable[[np.ndarray, np.ndarray, float, float], np.ndarray]
#: the voltages of thesis Table 2.3
DEFAULT_VOLTAGES = np.round(np.arange(0.0, 1.0001, 0.05), 10)
#: columns of the identification table (thesis Table 2.3)
RECORD_COLUMNS = ("v", "kappa_x", "kappa_xdot", "kappa_w", "rho", "n", "sigma")
#: low-pass cut-off (Hz) applied to noisy displacement/velocity before the θ-steps
NOISY_PREFILTER_HZ = 20.0


@dataclass(frozen=True)
class ModelDevice:
    """The §2 extended Bouc–Wen model as device under test (w(0) = 0, no driver lag)."""

    params: DamperParameters | None = None

    def __call__(self, displacement: np.ndarray, velocity: np.ndarray, dt: float,
                 voltage: float) -> np.ndarray:
        return run_constant_voltage(displacement, dt, voltage, self.params, velocity=velocity)[0]


@dataclass(frozen=True)
class Measurement:
    """Measured channels of one constant-voltage test: displacement (m),
    velocity (m/s), force (kN), sampled at dt (s) under voltage ``voltage``."""

    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    dt: float
    voltage: float


@dataclass(frozen=True)
class IdentificationRecord:
    """One row of thesis Table 2.3: v (-), κ_x (kN/m), κ_ẋ (kN·s/m), κ_w (kN), ρ (1/m), n, σ."""

    v: float
    kappa_x: float
    kappa_xdot: float
    kappa_w: float
    rho: float
    n: float
    sigma: float

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class IdentificationResult:
    """Record plus the intermediate results (for plots and diagnostics)."""

    record: IdentificationRecord
    model: str
    steps: AppendixAResult
    wave: Measurement
    kappa_x: KappaXEstimate | None = None
    sine: Measurement | None = None
    notes: dict[str, float] = field(default_factory=dict)


def _voltage(v) -> float:
    v = float(v)
    if not (np.isfinite(v) and v >= 0):
        raise ValueError(f"voltage must be finite and ≥ 0, got {v}")
    return v


def measure(device: Device, excitation: Excitation, voltage: float, *, noise: float = 0.0,
            rng: np.random.Generator | None = None) -> Measurement:
    """Drive ``device`` with ``excitation`` at constant ``voltage``; optionally add Gaussian
    measurement noise of RMS ``noise``·RMS(channel) to displacement, velocity and force."""
    v = _voltage(voltage)
    force = np.asarray(device(excitation.displacement, excitation.velocity, excitation.dt, v),
                       dtype=float)
    arr = series_set(displacement=excitation.displacement, velocity=excitation.velocity,
                     force=force)
    x, xd, f = arr["displacement"], arr["velocity"], arr["force"]
    if noise:
        rng = rng if rng is not None else np.random.default_rng(0)
        x, xd, f = (add_measurement_noise(c, noise, rng) for c in (x, xd, f))
    return Measurement(x, xd, f, float(excitation.dt), v)


def identify_from_measurements(wave: Measurement, sine: Measurement | None = None, *,
                               model: str = "extended", design: DesignPoints = DesignPoints(),
                               prefilter_hz: float | None = None,
                               kappa_w_source: str = "regression",
                               min_reach: float = MIN_REACH) -> IdentificationResult:
    """Identify one voltage from measured data (``sine`` needed for the extended model).

    ``prefilter_hz`` low-passes the T-wave displacement and velocity (zero phase)
    before the appendix-A steps — useful with noisy sensors, since the steps
    differentiate θ with respect to x across a transition only ≈ 2 mm long.
    """
    if model not in ("extended", "two_term"):
        raise ValueError(f"model must be 'extended' or 'two_term', got {model!r}")
    x, xd = wave.displacement, wave.velocity
    if prefilter_hz is not None:
        x, xd = lowpass(x, wave.dt, prefilter_hz), lowpass(xd, wave.dt, prefilter_hz)
    kx_est = None
    kx = 0.0
    if model == "extended":
        if sine is None:
            raise ValueError("the extended model needs the large-sinusoid measurement for κ_x")
        kx_est = estimate_kappa_x(sine.displacement, sine.velocity, sine.force)
        kx = kx_est.kappa_x
    steps = appendix_a_steps(x, xd, wave.force - kx * x, design=design,
                             kappa_w_source=kappa_w_source, min_reach=min_reach)
    notes = {"kappa_w_a10_rel": steps.kappa_w_a10 / steps.kappa_w - 1.0}
    if sine is not None and model == "extended":
        reach = steps.rho * PLASTIC_MARGIN * float(np.ptp(sine.displacement))
        notes["sine_reach"] = reach
        if reach < min_reach:
            raise ValueError(f"sinusoid amplitude too small: ρ·margin·stroke = {reach:.3g} < "
                             f"{min_reach}; its plastic branch is not reached")
    rec = IdentificationRecord(wave.voltage, kx, steps.kappa_xdot, steps.kappa_w, steps.rho,
                               steps.n, steps.sigma)
    return IdentificationResult(rec, model, steps, wave, kx_est, sine, notes)


def run_identification(v: float, device: Device | None = None, *, model: str = "extended",
                       sine_excitation: Excitation | None = None,
                       wave_excitation: Excitation | None = None, noise: float = 0.0,
                       seed: int = 0, design: DesignPoints | None = None,
                       prefilter_hz: float | None | str = "auto",
                       kappa_w_source: str = "regression") -> IdentificationResult:
    """Test ``device`` (default: the §2 model) at constant voltage ``v`` and identify it.

    Excitations default to :func:`excitation.sinusoid` (0.5 m, 0.25 Hz) and
    :func:`excitation.t_wave` (0.05 m, T = 1 s). ``noise``: measurement noise
    level (0.02 = 2 % of each channel's RMS, seeded by ``seed``);
    ``prefilter_hz="auto"`` means 20 Hz when ``noise`` > 0, otherwise none;
    ``design=None`` means the default design points, with the derivative window
    widened to :data:`appendix_a.NOISY_WINDOW` when ``noise`` > 0.
    """
    if design is None:
        design = DesignPoints(window=NOISY_WINDOW) if noise else DesignPoints()
    device = device if device is not None else ModelDevice()
    rng = np.random.default_rng(seed)
    if isinstance(prefilter_hz, str):
        if prefilter_hz != "auto":
            raise ValueError(f"prefilter_hz must be a number, None or 'auto', got {prefilter_hz!r}")
        prefilter_hz = NOISY_PREFILTER_HZ if noise else None
    sine = None
    if model == "extended":
        sine = measure(device, sine_excitation or sinusoid(), v, noise=noise, rng=rng)
    wave = measure(device, wave_excitation or t_wave(), v, noise=noise, rng=rng)
    return identify_from_measurements(wave, sine, model=model, design=design,
                                      prefilter_hz=prefilter_hz, kappa_w_source=kappa_w_source)


def identify_at_voltage(v: float, device: Device | None = None, **kwargs) -> IdentificationRecord:
    """The Table-2.3 row (v, κ_x, κ_ẋ, κ_w, ρ, n, σ) of ``device`` at voltage ``v``.
    Keyword arguments as for :func:`run_identification`."""
    return run_identification(v, device, **kwargs).record


def check_voltages(voltages: Sequence[float] | np.ndarray) -> np.ndarray:
    """Validate a voltage list: 1-D, non-empty, finite, ≥ 0."""
    v = np.atleast_1d(np.asarray(voltages, dtype=float))
    if v.ndim != 1 or v.size == 0:
        raise ValueError("voltages must be a non-empty 1-D list")
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError(f"voltages must be finite and ≥ 0, got {v.tolist()}")
    return v


def records_frame(records: Sequence[IdentificationRecord]) -> pd.DataFrame:
    """DataFrame with exactly the columns :data:`RECORD_COLUMNS`."""
    return pd.DataFrame([r.as_dict() for r in records], columns=list(RECORD_COLUMNS))


def identify_sweep(voltages: Sequence[float] | np.ndarray = DEFAULT_VOLTAGES,
                   device: Device | None = None, **kwargs) -> pd.DataFrame:
    """Identify ``device`` at each voltage (thesis §2.6.2) → Table-2.3-shaped DataFrame
    with columns v, kappa_x, kappa_xdot, kappa_w, rho, n, sigma (kN, m, s)."""
    v = check_voltages(voltages)
    return records_frame([identify_at_voltage(float(x), device, **kwargs) for x in v])
