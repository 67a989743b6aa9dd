"""Excitation signals and synthetic validation histories (thesis §2.5–2.6, appendix A).

All displacements in m, velocities in m/s, times in s, voltages normalised
(1 = the 10 V saturation of the current driver, SPEC §2).

* :func:`sinusoid` — the large-amplitude sinusoid used to read κ_x from the
  force–displacement slope (thesis §2.5, fig. 2.13–2.15).
* :func:`t_wave` — the T-periodic loading/unloading wave of appendix A
  (fig. A.1 / 2.1): x increases monotonically on the loading phase [0, T⁺] and
  decreases on the unloading phase [T⁺, T].
* :func:`synthetic_history` — a band-limited random stroke with a fluctuating
  (driver-lagged) voltage, a stand-in for the controlled-earthquake histories
  of thesis §2.6.3 used by the 1-norm validation error (eq. 2.22).
* :func:`add_measurement_noise` — Gaussian noise with an RMS that is a given
  fraction of the signal's RMS.
* :func:`reversals` / :func:`last_loading_phase` / :func:`last_cycle` —
  locate the steady cycle in measured (possibly noisy) data.

Defaults are chosen for the benchmark device (ρ ≈ 650 1/m, i.e. w crosses from
−1 to +1 within ≈ 2–3 mm of stroke): the 0.5 m / 0.25 Hz sinusoid of thesis
fig. 2.13 for κ_x (ρ·stroke ≈ 650) and a 0.05 m / 1 s T-wave (ρ·stroke ≈ 65), both
far beyond the "yield" stroke, so the plastic branch w̄ ≈ ±1 covers most of every
half-cycle. The identification refuses T-waves and sinusoids below
≈ 0.02–0.03 m amplitude for this device (see ``appendix_a.MIN_REACH``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import signal

from ..plant.damper import DEFAULT_ETA, driver_lag
from ._checks import as_series, positive

#: large sinusoid for κ_x (thesis §2.5): amplitude (m), frequency (Hz), cycles, dt (s)
SINE_AMPLITUDE = 0.5
SINE_FREQUENCY = 0.25
SINE_CYCLES = 7
SINE_DT = 5e-4
#: T-wave of appendix A: amplitude (m), period T (s), T⁺/T, cycles, dt (s)
TWAVE_AMPLITUDE = 0.05
TWAVE_PERIOD = 1.0
TWAVE_LOADING_FRACTION = 0.5
TWAVE_CYCLES = 11
TWAVE_DT = 2e-4


@dataclass(frozen=True)
class Excitation:
    """A sampled displacement input: ``t`` (s), ``displacement`` (m), ``velocity`` (m/s)."""

    t: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    dt: float

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class History:
    """A device input history with voltage: ``t`` (s), ``displacement`` (m),
    ``velocity`` (m/s), effective normalised ``voltage`` (-) and step ``dt`` (s)."""

    t: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    voltage: np.ndarray
    dt: float


def sinusoid(amplitude: float = SINE_AMPLITUDE, frequency: float = SINE_FREQUENCY,
             n_cycles: int = SINE_CYCLES, dt: float = SINE_DT) -> Excitation:
    """x(t) = A·sin(2πft) over ``n_cycles`` periods; analytic velocity.

    Defaults: A = 0.5 m, f = 0.25 Hz (thesis fig. 2.13, SPEC §2 sanity test),
    7 cycles, dt = 0.5 ms. Samples before the second reversal are the start-up
    transient from w(0) = 0 and are not used.
    """
    amplitude = positive("amplitude", amplitude)
    frequency = positive("frequency", frequency)
    dt = positive("dt", dt)
    if int(n_cycles) < 2:
        raise ValueError("n_cycles must be ≥ 2 (the first cycle is a transient)")
    t = np.arange(int(round(n_cycles / (frequency * dt))) + 1) * dt
    om = 2.0 * np.pi * frequency
    return Excitation(t, amplitude * np.sin(om * t), amplitude * om * np.cos(om * t), dt)


def t_wave(amplitude: float = TWAVE_AMPLITUDE, period: float = TWAVE_PERIOD,
           loading_fraction: float = TWAVE_LOADING_FRACTION, n_cycles: int = TWAVE_CYCLES,
           dt: float = TWAVE_DT, offset: float = 0.0) -> Excitation:
    """T-periodic loading/unloading wave of appendix A (fig. A.1).

    Each period starts at X_min = offset − A; on the loading phase
    τ ∈ [0, T⁺] (T⁺ = ``loading_fraction``·T) the displacement rises along a
    half-cosine to X_max = offset + A, on [T⁺, T] it returns along a
    half-cosine. The velocity is continuous, zero at the reversals and varies
    over the plastic branch, which the regression for κ_ẋ needs. With
    ``loading_fraction`` = ½ this is a sinusoid. Defaults: A = 0.05 m (stroke
    0.1 m, ρ·stroke ≈ 65 for the benchmark device; peak velocity 0.31 m/s),
    T = 1 s, T⁺ = T/2, 11 periods (the first is the start-up transient), dt =
    0.2 ms (≈ 180 samples across the ≈ 1.3 mm from X_min to x_*).
    """
    amplitude = positive("amplitude", amplitude)
    period = positive("period", period)
    dt = positive("dt", dt)
    if not 0.05 <= loading_fraction <= 0.95:
        raise ValueError(f"loading_fraction must lie in [0.05, 0.95], got {loading_fraction}")
    if int(n_cycles) < 2:
        raise ValueError("n_cycles must be ≥ 2 (the first cycle is a transient)")
    t = np.arange(int(round(n_cycles * period / dt)) + 1) * dt
    tau = np.mod(t, period)
    tp, tm = loading_fraction * period, (1.0 - loading_fraction) * period
    load = tau <= tp
    stroke = 2.0 * amplitude
    ph_l = np.pi * tau / tp
    ph_u = np.pi * (tau - tp) / tm
    x = np.where(load, -amplitude + 0.5 * stroke * (1.0 - np.cos(ph_l)),
                 amplitude - 0.5 * stroke * (1.0 - np.cos(ph_u)))
    xd = np.where(load, 0.5 * stroke * np.pi / tp * np.sin(ph_l),
                  -0.5 * stroke * np.pi / tm * np.sin(ph_u))
    return Excitation(t, x + offset, xd, dt)


def add_measurement_noise(values: np.ndarray, level: float, rng: np.random.Generator) -> np.ndarray:
    """Return ``values`` + N(0, (level·RMS(values))²) — e.g. level = 0.02 for 2 % noise."""
    values = np.asarray(values, dtype=float)
    if level < 0 or not np.isfinite(level):
        raise ValueError(f"noise level must be finite and ≥ 0, got {level}")
    if level == 0:
        return values.copy()
    rms = float(np.sqrt(np.mean(values**2)))
    return values + rng.normal(0.0, level * rms, values.shape)


def lowpass(values: np.ndarray, dt: float, cutoff: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass (``cutoff`` in Hz) with padding over ≈ 3 filter time
    constants, so the ends carry no start-up transient. For pre-filtering measured
    displacement/velocity before the derivative steps of appendix A."""
    values = as_series("signal", values, min_len=3)
    dt, cutoff = positive("dt", dt), positive("cutoff", cutoff)
    if cutoff >= 0.5 / dt:
        raise ValueError(f"cutoff {cutoff} Hz must be below the Nyquist frequency {0.5 / dt} Hz")
    sos = signal.butter(order, cutoff, fs=1.0 / dt, output="sos")
    pad = min(len(values) - 1, int(np.ceil(3.0 / (cutoff * dt))))
    return signal.sosfiltfilt(sos, values, padlen=pad)


def synthetic_history(duration: float = 30.0, dt: float = 0.005, stroke: float = 0.3,
                      band: tuple[float, float] = (0.1, 1.5), seed: int = 0,
                      eta: float = DEFAULT_ETA, hold: tuple[float, float] = (0.05, 0.6)) -> History:
    """Earthquake-like device history for validation (thesis §2.6.3, eq. 2.22).

    The stroke is white noise band-pass filtered to ``band`` (Hz, 4th-order
    Butterworth, zero phase) under a build-up/decay envelope and scaled to a
    peak of ``stroke`` (m); the velocity is its central difference. The
    command voltage switches between random levels (⅓ off, ⅓ saturated, ⅓
    uniform in [0, 1]) held for random times in ``hold`` (s), and the
    effective voltage follows through the driver lag u̇ = −η(u − v_c) (SPEC §2),
    so it fluctuates as under a switching (e.g. hierarchical) controller.
    """
    duration, dt, stroke = positive("duration", duration), positive("dt", dt), positive("stroke", stroke)
    lo, hi = band
    if not 0 < lo < hi < 0.5 / dt:
        raise ValueError(f"band {band} Hz must satisfy 0 < low < high < Nyquist {0.5 / dt} Hz")
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt)) + 1
    t = np.arange(n) * dt
    sos = signal.butter(4, [lo, hi], btype="bandpass", fs=1.0 / dt, output="sos")
    x = signal.sosfiltfilt(sos, rng.standard_normal(n))
    env = (1.0 - np.exp(-t / (0.1 * duration))) * np.exp(-np.maximum(t - 0.4 * duration, 0.0)
                                                          / (0.3 * duration))
    x = x * env
    x = x - np.linspace(x[0], x[-1], n)  # start and end at rest position
    x *= stroke / np.max(np.abs(x))
    xd = np.gradient(x, dt)
    vc = np.empty(n)
    k = 0
    while k < n:
        m = max(1, int(round(rng.uniform(*hold) / dt)))
        u = rng.random()
        vc[k:k + m] = 0.0 if u < 1 / 3 else (1.0 if u < 2 / 3 else rng.random())
        k += m
    v = np.empty(n)
    v[0] = vc[0]
    for i in range(1, n):
        v[i] = driver_lag(v[i - 1], vc[i - 1], dt, eta)
    return History(t, x, xd, np.clip(v, 0.0, 1.0), dt)


def reversals(displacement: np.ndarray, threshold: float | None = None, *,
              include_last: bool = False) -> np.ndarray:
    """Indices of the displacement reversals (alternating minima and maxima).

    A zig-zag detector: an extremum is accepted once the signal has moved back
    by ``threshold`` (default half the total range), so measurement noise does
    not create spurious reversals. ``include_last`` appends the extremum still
    being tracked at the end of the data (not yet confirmed).
    """
    x = as_series("displacement", displacement, min_len=3)
    span = float(np.ptp(x))
    if span == 0:
        raise ValueError("displacement is constant; no reversals")
    thr = 0.5 * span if threshold is None else float(threshold)
    return _zigzag(np.ascontiguousarray(x), float(thr), bool(include_last))


@njit(cache=True)
def _zigzag(x, thr, include_last):
    out = np.empty(len(x), dtype=np.int64)
    m = 0
    i_min = i_max = i_ext = 0
    direction = 0  # +1: rising, tracking a maximum; −1: falling, tracking a minimum
    for i in range(1, len(x)):
        if direction == 0:
            if x[i] < x[i_min]:
                i_min = i
            if x[i] > x[i_max]:
                i_max = i
            if x[i] - x[i_min] >= thr:
                out[m] = i_min
                m += 1
                direction, i_ext = 1, i
            elif x[i_max] - x[i] >= thr:
                out[m] = i_max
                m += 1
                direction, i_ext = -1, i
        elif direction > 0:
            if x[i] > x[i_ext]:
                i_ext = i
            elif x[i_ext] - x[i] >= thr:
                out[m] = i_ext
                m += 1
                direction, i_ext = -1, i
        else:
            if x[i] < x[i_ext]:
                i_ext = i
            elif x[i] - x[i_ext] >= thr:
                out[m] = i_ext
                m += 1
                direction, i_ext = 1, i
    if include_last and direction != 0 and (m == 0 or out[m - 1] != i_ext):
        out[m] = i_ext
        m += 1
    return out[:m].copy()


def last_loading_phase(displacement: np.ndarray) -> slice:
    """Slice of the last complete loading phase (a minimum to the following maximum)."""
    rev = reversals(displacement)
    x = np.asarray(displacement, dtype=float)
    for j in range(len(rev) - 1, 0, -1):
        if x[rev[j]] > x[rev[j - 1]]:
            return slice(int(rev[j - 1]), int(rev[j]) + 1)
    raise ValueError("no complete loading phase (minimum followed by maximum) in the displacement; "
                     "excite at least one full cycle")


def plastic_samples(displacement: np.ndarray, fraction: float,
                    velocity: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mask of the plastic-branch samples and their stroke direction s = ±1.

    A sample is plastic when it lies at least ``fraction``·(total range) beyond
    the last reversal before it and, if ``velocity`` is given, moves in the
    direction s (this rejects samples that noise assigns to the wrong side of
    a reversal). Samples before the second reversal are treated as the
    start-up transient and excluded.
    """
    x = as_series("displacement", displacement, min_len=3)
    rev = reversals(x, include_last=True)
    if len(rev) < 3:
        raise ValueError(f"need at least one complete cycle, found {len(rev)} reversal(s); excite "
                         "more cycles")
    idx = np.arange(len(x))
    last = rev[np.clip(np.searchsorted(rev, idx, side="right") - 1, 0, None)]
    rel = x - x[last]
    s = np.sign(rel)
    mask = (idx > rev[1]) & (np.abs(rel) >= fraction * float(np.ptp(x)))
    if velocity is not None:
        mask &= np.sign(np.asarray(velocity, dtype=float)) == s
    return mask, s


def last_cycle(displacement: np.ndarray) -> slice:
    """Slice of the last complete cycle (three consecutive reversals)."""
    rev = reversals(displacement)
    if len(rev) < 3:
        raise ValueError(f"need at least one complete cycle after the first reversal, found "
                         f"{len(rev)} reversal(s)")
    return slice(int(rev[-3]), int(rev[-1]) + 1)
