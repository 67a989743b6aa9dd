"""Extended normalised Bouc–Wen model of the MR damper (SPEC §2, thesis §2.4, Table 2.4).

    r = κ_x(v)·d + κ_ẋ(v)·ḋ + κ_w(v)·w                                   (thesis eq. 2.16)
    ẇ = ρ(v)·(ḋ − σ(v)·|ḋ|·|w|^{n(v)−1}·w + (σ(v) − 1)·ḋ·|w|^{n(v)})      (thesis eq. 2.17)

r is the *resisting* force (kN), d the device stroke (m), ḋ its velocity (m/s),
w the dimensionless hysteretic variable (|w| ≤ 1), v the effective normalised
voltage (1 = 10 V) that follows the command v_c through the driver lag
u̇ = −η (u − v_c) (η = 50 s⁻¹ by default, SPEC §2).

The w-equation is rate independent, so it is integrated in the displacement
domain over each step's stroke Δd (SPEC §2):

    dw/dd = ρ (1 − σ·s·|w|^{n−1}·w + (σ − 1)·|w|^n),   s = sgn(Δd),

with classical RK4 in sub-steps of at most ``W_STEP`` in ρ·|Δd|, and the result
clipped to [−1, 1] (the exact flow never leaves it for σ ≥ ½).

Voltage functions are described by a flat parameter vector (:class:`DamperParameters`)
so compiled kernels can take user-identified parameter sets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

#: default driver/rheology lag constant η (1/s), SPEC §2
DEFAULT_ETA = 50.0
#: largest ρ·|Δd| of one RK4 sub-step of the w-integration (SPEC §2)
W_STEP = 0.05

# Layout of the parameter vector p (all kN, m, s):
#  0 kx                       κ_x(v) = p0
#  1,2 kxd_a, kxd_b           κ_ẋ(v) = p1 + p2·v
#  3,4,5 n_a, n_b, n_c        n(v)   = p3 + p4·exp(−p5·v)
#  6,7,8 rho_a, rho_b, rho_c  ρ(v)   = p6 + p7·exp(−p8·v)
#  9,10,11 sig_a, sig_b, sig_c σ(v)  = p9 + p10·exp(−p11·v)
#  12,13 v1, v2               κ_w segment limits
#  14,15,16 seg1 a, b, p      κ_w = a + b·v^p                         v ≤ v1
#  17,18,19,20 seg2 a,b,c,L   κ_w = a + b·sin(π(v−v1)/L) + c·sin(3π(v−v1)/L)   v1 < v ≤ v2
#  21,22,23,24 seg3 a,b,c,e   κ_w = a + b·v + c·v³ + e·v⁵            v > v2
N_PARAMS = 25
PARAMETER_NAMES = (
    "kx", "kxd_a", "kxd_b", "n_a", "n_b", "n_c", "rho_a", "rho_b", "rho_c",
    "sigma_a", "sigma_b", "sigma_c", "kw_v1", "kw_v2", "kw1_a", "kw1_b", "kw1_p",
    "kw2_a", "kw2_b", "kw2_c", "kw2_L", "kw3_a", "kw3_b", "kw3_c", "kw3_e",
)
#: thesis Table 2.4 (SPEC §2)
THESIS_PARAMETERS = np.array([
    207.0, 89.64, 292.0, 1.44, 0.02, 13.0, 648.95, -3.86, 14.0, 0.76, 0.009, 14.0,
    0.3, 0.7, 55.38, 2270.0, 1.15, 619.85, 387.34, 18.42, 0.8,
    -87.52, 2665.0, -3054.7, 1545.5,
])


@dataclass(frozen=True)
class DamperParameters:
    """Voltage functions of the extended normalised Bouc–Wen model (SPEC §2).

    ``values``: the flat vector described in this module's layout comment;
    ``eta``: driver lag constant (1/s). Use :meth:`thesis` for Table 2.4.
    """

    values: np.ndarray = field(default_factory=lambda: THESIS_PARAMETERS.copy())
    eta: float = DEFAULT_ETA

    def __post_init__(self) -> None:
        vals = np.asarray(self.values, dtype=float)
        if vals.shape != (N_PARAMS,):
            raise ValueError(f"damper parameters: expected {N_PARAMS} values, got shape {vals.shape}")
        if not np.all(np.isfinite(vals)):
            bad = [PARAMETER_NAMES[i] for i in np.flatnonzero(~np.isfinite(vals))]
            raise ValueError(f"damper parameters: non-finite {bad}")
        if not (np.isfinite(self.eta) and self.eta > 0):
            raise ValueError(f"damper parameter eta must be positive (1/s), got {self.eta}")
        vals = vals.copy()
        vals.setflags(write=False)
        object.__setattr__(self, "values", vals)
        sig = sigma(np.linspace(0.0, 1.0, 11), vals)
        if np.any(sig < 0.5):
            raise ValueError("damper parameters: σ(v) < 1/2 somewhere on [0, 1]; |w| ≤ 1 needs σ ≥ 1/2")

    @classmethod
    def thesis(cls, eta: float = DEFAULT_ETA) -> "DamperParameters":
        """Thesis Table 2.4 with driver lag η (1/s)."""
        return cls(THESIS_PARAMETERS.copy(), eta)

    def as_dict(self) -> dict[str, float]:
        return dict(zip(PARAMETER_NAMES, map(float, self.values)))


# ---------------------------------------------------------------------------
# Voltage functions (scalar, compiled), thesis Table 2.4
# ---------------------------------------------------------------------------
# The parameters are a table p (rows, 25), one row per device, indexed by row k rather
# than sliced: in a compiled loop a row view costs an atomic reference-count pair, which
# was a third of the plant step's time (issue #22). A single parameter vector is the
# table p.reshape(1, -1) with k = 0.
@njit(cache=True, inline="always")
def _kxd(v, p, k):
    return p[k, 1] + p[k, 2] * v


@njit(cache=True, inline="always")
def _n(v, p, k):
    return p[k, 3] + p[k, 4] * np.exp(-p[k, 5] * v)


@njit(cache=True, inline="always")
def _rho(v, p, k):
    return p[k, 6] + p[k, 7] * np.exp(-p[k, 8] * v)


@njit(cache=True, inline="always")
def _sigma(v, p, k):
    return p[k, 9] + p[k, 10] * np.exp(-p[k, 11] * v)


@njit(cache=True)
def _kw(v, p, k):
    if v <= p[k, 12]:
        return p[k, 14] + p[k, 15] * max(v, 0.0) ** p[k, 16]
    if v <= p[k, 13]:
        sx = np.sin(np.pi * (v - p[k, 12]) / p[k, 20])
        return p[k, 17] + sx * (p[k, 18] + p[k, 19] * (3.0 - 4.0 * sx * sx))  # sin 3x = sin x (3 − 4 sin² x)
    return p[k, 21] + p[k, 22] * v + p[k, 23] * v**3 + p[k, 24] * v**5


@njit(cache=True)
def _dw_dd(w, s, rho, sig, n):
    """dw/dd for stroke direction s = ±1 (rate-independent form of eq. 2.17)."""
    aw = abs(w)
    awn = aw**n if aw > 0.0 else 0.0
    # σ·s·|w|^{n−1}·w = σ·s·sgn(w)·|w|^n
    sw = 1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0)
    return rho * (1.0 - sig * s * sw * awn + (sig - 1.0) * awn)


#: |w| within this of 1 and moving the same way counts as saturated (dw/dd → 0)
SAT_TOL = 1e-12


#: strokes with ρ|Δd| up to this may take one 3rd-order Taylor step instead of RK4 ...
X_TAYLOR = 0.01
#: ... when its local-error estimate TAYLOR_ERR·x⁴·|w|^{n−3} is below TAYLOR_TOL. Near
#: w = 0 the fourth derivative of w(x) is c·n(n−1)(n−2)|w|^{n−3} (|c| ≤ 1), so the
#: remainder is about x⁴/24 · 0.36 |w|^{n−3}; the tolerance is that estimate at
#: x = 0.01, |w| = 0.1, and the step must also stay clear of w = 0 (x ≤ |w|/2).
TAYLOR_ERR = 0.36 / 24.0
TAYLOR_TOL = TAYLOR_ERR * X_TAYLOR**4 * 0.1 ** (1.44 - 3.0)
#: below this |w| RK4 is always used (keeps the Taylor coefficients' divisions finite)
TAYLOR_MIN_W = 1e-6
#: within this of saturation, moving towards it, w follows the closed form below
E_ASYMPTOTIC = 1e-3


@njit(cache=True)
def advance_w_params(w, dd, rho, sig, n, w_step):
    """Integrate w over a stroke ``dd`` (m) with parameters ρ (1/m), σ, n held.

    Classical RK4 in m = ceil(ρ|Δd| / w_step) equal sub-steps, clipped to [−1, 1].
    Shortcuts, all far below the RK4 error: a stroke in the direction w is already
    saturated in (|w| ≥ 1 − SAT_TOL) leaves w unchanged; within E_ASYMPTOTIC of
    saturation and moving towards it, the closed-form solution of the second-order
    expansion (error < 1e-10); a short stroke (ρ|Δd| ≤ X_TAYLOR) far enough from w = 0 (where |w|^n is not
    smooth) takes one third-order Taylor step, estimated local error ≤ TAYLOR_TOL (~5e-9).
    """
    aw = abs(w)
    return advance_w_from(w, aw**n if aw > 0.0 else 0.0, dd, rho, sig, n, w_step)


@njit(cache=True)
def advance_w_from(w, awn, dd, rho, sig, n, w_step):
    """:func:`advance_w_params` with |w|^n already known (``awn``)."""
    if dd == 0.0 or (w >= 1.0 - SAT_TOL and dd > 0.0) or (w <= -1.0 + SAT_TOL and dd < 0.0):
        return w
    s = 1.0 if dd > 0.0 else -1.0
    x = rho * abs(dd)
    aw = abs(w)
    sw = 1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0)
    e0 = 1.0 - aw
    if s * sw > 0.0 and e0 <= E_ASYMPTOTIC:
        # near saturation, moving towards it: e = 1 − |w| obeys de/dx = −(1 − (1 − e)^n)
        # = −n e + a e² + O(e³), a = n(n − 1)/2 (x = ρ|Δd|); the Bernoulli equation
        # de/dx = −n e + a e² is solved exactly (neglected term < 0.05 e³: error < 1e-10)
        k = np.exp(-n * x)
        e = e0 * k / (1.0 - 0.5 * (n - 1.0) * e0 * (1.0 - k))
        return sw * (1.0 - e)
    if (x <= X_TAYLOR and aw >= TAYLOR_MIN_W and 2.0 * x <= aw
            and TAYLOR_ERR * x**4 * awn <= TAYLOR_TOL * aw * aw * aw):
        c = -1.0 if s * sw > 0.0 else 2.0 * sig - 1.0  # dw/dd = ρ (1 + c |w|^n) on this branch
        g = 1.0 + c * awn
        g1 = c * n * awn / aw * sw
        g2 = c * n * (n - 1.0) * awn / (aw * aw)
        hr = dd * rho
        w = w + hr * g + 0.5 * hr * hr * g * g1 + hr * hr * hr / 6.0 * (g * g1 * g1 + g * g * g2)
        return min(1.0, max(-1.0, w))
    m = int(np.ceil(x / w_step))
    if m < 1:
        m = 1
    hs = dd / m  # signed stroke per sub-step (m)
    k1 = rho * (1.0 - sig * s * sw * awn + (sig - 1.0) * awn)  # dw/dd at w from the known |w|^n
    for i in range(m):
        if i > 0:
            k1 = _dw_dd(w, s, rho, sig, n)
        k2 = _dw_dd(w + 0.5 * hs * k1, s, rho, sig, n)
        k3 = _dw_dd(w + 0.5 * hs * k2, s, rho, sig, n)
        k4 = _dw_dd(w + hs * k3, s, rho, sig, n)
        w = w + hs * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        if w > 1.0:
            w = 1.0
        elif w < -1.0:
            w = -1.0
    return w


@njit(cache=True)
def predict_w_from(w, awn, dd, rho, sig):
    """One explicit Euler step of w over ``dd`` (the predictor's estimate), clipped, with
    |w|^n already known (``awn``); saturated strokes keep w."""
    if dd == 0.0 or (w >= 1.0 - SAT_TOL and dd > 0.0) or (w <= -1.0 + SAT_TOL and dd < 0.0):
        return w
    s = 1.0 if dd > 0.0 else -1.0
    sw = 1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0)
    w = w + dd * rho * (1.0 - sig * s * sw * awn + (sig - 1.0) * awn)
    return min(1.0, max(-1.0, w))


@njit(cache=True)
def advance_w(w, dd, v, p, w_step):
    """Integrate w over a stroke ``dd`` (m) at voltage ``v`` (parameter vector ``p`` (25,));
    RK4 with ρ|Δd|/steps ≤ w_step."""
    t = p.reshape((1, p.shape[0]))
    return advance_w_params(w, dd, _rho(v, t, 0), _sigma(v, t, 0), _n(v, t, 0), w_step)


@njit(cache=True, inline="always")
def resisting_force_scalar(d, dv, w, v, p, k):
    """r = κ_x d + κ_ẋ(v) ḋ + κ_w(v) w (kN), thesis eq. 2.16, for parameter row k of p."""
    return p[k, 0] * d + _kxd(v, p, k) * dv + _kw(v, p, k) * w


@njit(cache=True)
def _constant_voltage_run(d, dv, v, w0, p, w_step):
    n = d.shape[0]
    r = np.empty(n)
    w = np.empty(n)
    w[0] = w0
    t = p.reshape((1, p.shape[0]))
    r[0] = resisting_force_scalar(d[0], dv[0], w0, v[0], t, 0)
    for k in range(1, n):
        vm = 0.5 * (v[k - 1] + v[k])
        w[k] = advance_w_params(w[k - 1], d[k] - d[k - 1], _rho(vm, t, 0), _sigma(vm, t, 0),
                                _n(vm, t, 0), w_step)  # advance_w, the table reshaped once
        r[k] = resisting_force_scalar(d[k], dv[k], w[k], v[k], t, 0)
    return r, w


# ---------------------------------------------------------------------------
# NumPy-facing helpers
# ---------------------------------------------------------------------------
def _p(params: DamperParameters | np.ndarray | None) -> np.ndarray:
    if params is None:
        return THESIS_PARAMETERS
    if isinstance(params, DamperParameters):
        return np.asarray(params.values)
    return np.asarray(params, dtype=float)


def kappa_x(v, params=None) -> np.ndarray:
    """κ_x(v) (kN/m)."""
    return np.full_like(np.asarray(v, dtype=float), _p(params)[0])


def kappa_xdot(v, params=None) -> np.ndarray:
    """κ_ẋ(v) (kN·s/m)."""
    p = _p(params)
    return p[1] + p[2] * np.asarray(v, dtype=float)


def exponent_n(v, params=None) -> np.ndarray:
    """n(v) (-)."""
    p = _p(params)
    return p[3] + p[4] * np.exp(-p[5] * np.asarray(v, dtype=float))


def rho(v, params=None) -> np.ndarray:
    """ρ(v) (1/m)."""
    p = _p(params)
    return p[6] + p[7] * np.exp(-p[8] * np.asarray(v, dtype=float))


def sigma(v, params=None) -> np.ndarray:
    """σ(v) (-)."""
    p = _p(params)
    return p[9] + p[10] * np.exp(-p[11] * np.asarray(v, dtype=float))


def kappa_w(v, params=None) -> np.ndarray:
    """κ_w(v) (kN), piecewise (thesis Table 2.4)."""
    p = np.ascontiguousarray(_p(params)).reshape(1, -1)
    v = np.asarray(v, dtype=float)
    return np.vectorize(lambda x: _kw(float(x), p, 0), otypes=[float])(v)


def voltage_functions(v, params=None) -> dict[str, np.ndarray]:
    """All six voltage functions at v, keyed ``kappa_x, kappa_xdot, kappa_w, rho, n, sigma``."""
    return {
        "kappa_x": kappa_x(v, params), "kappa_xdot": kappa_xdot(v, params),
        "kappa_w": kappa_w(v, params), "rho": rho(v, params),
        "n": exponent_n(v, params), "sigma": sigma(v, params),
    }


def driver_lag(v_effective: np.ndarray, v_command: np.ndarray, dt: float,
               eta: float = DEFAULT_ETA) -> np.ndarray:
    """Exact update of u̇ = −η (u − v_c) over dt with v_c held (SPEC §2)."""
    a = np.exp(-eta * dt)
    return np.asarray(v_command) + (np.asarray(v_effective) - np.asarray(v_command)) * a


def run_constant_voltage(displacement: np.ndarray, dt: float, voltage: float | np.ndarray,
                         params: DamperParameters | None = None, *, w0: float = 0.0,
                         velocity: np.ndarray | None = None,
                         w_step: float = W_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Run one device through a displacement history (m) sampled at dt (s).

    ``voltage`` is the effective normalised voltage, a scalar or one value per
    sample (no driver lag applied here). ``velocity`` defaults to the central
    difference of ``displacement``. Returns ``(r, w)``: resisting force (kN) and
    the hysteretic variable per sample.
    """
    d = np.ascontiguousarray(displacement, dtype=float)
    if d.ndim != 1 or len(d) < 2:
        raise ValueError("displacement must be a 1-D history with at least 2 samples")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, got {dt}")
    if not np.all(np.isfinite(d)):
        raise ValueError("displacement has non-finite samples")
    dv = np.gradient(d, dt) if velocity is None else np.ascontiguousarray(velocity, dtype=float)
    if dv.shape != d.shape:
        raise ValueError(f"velocity shape {dv.shape} differs from displacement shape {d.shape}")
    v = np.broadcast_to(np.asarray(voltage, dtype=float), d.shape).copy()
    if np.any(~np.isfinite(v)) or np.any(v < 0):
        raise ValueError("voltage must be finite and ≥ 0")
    p = np.ascontiguousarray(_p(params))
    return _constant_voltage_run(d, dv, v, float(w0), p, float(w_step))
