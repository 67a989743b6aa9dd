"""Clipped-optimal control (Dyke et al. 1996, the thesis's [27]; the benchmark's semi-active
sample controller; SPEC §4).

A discrete LQG regulator is designed on the env's own linear model (``env.unwrapped.model``)
with the 16 devices as ideal force inputs (forces on the base, kN), at the control period
dt (exact ZOH of SPEC §1.4: z_{k+1} = Φ z_k + Γ_g a_g,k + Γ_F F_k):

* **LQR** — J = Σ_k z_kᵀ Q z_k + F_kᵀ R F_k with
  Q = C_isoᵀ C_iso / d_ref² + C_driftᵀ C_drift / δ_ref² + C_accᵀ C_acc / a_ref²
  (base displacement at the 8 monitored points, x and y, m; the 16 storey drift ratios;
  the 16 absolute floor accelerations, m/s² — the acceleration term is off when
  ``acc_ref`` is None) and R = I₁₆ / F_ref² (kN). Each term is the Bryson rule: a
  response of the reference size costs as much as one device at F_ref.
* **Kalman filter** (steady state, current-estimate form) on the measurements
  ``measurement="base"`` — base displacement and velocity (6, the env's default fields) —
  or ``"acceleration"`` — the 16 absolute floor accelerations and the base displacement
  (19; [27]'s acceleration feedback, needs the observation field ``floor_acc``); the
  ground acceleration (x, y) is white process noise of RMS ``ground_rms`` (m/s²) through
  Γ_g; measurement noise RMS ``noise_rms``; the measured device forces drive the
  predictor as known inputs.
* **Clipping** (thesis eq. 4.4's predecessor, [27]): v_i = V_max·H((f_c,i − F_i)·F_i),
  i.e. 1 if (f_c,i − F_i)·F_i > 0 else 0, f_c = −K x̂ the desired forces, F_i the measured
  forces.

Both Riccati equations are solved by ``scipy.linalg.solve_discrete_are``; when it fails
(its QZ reordering is ill-conditioned for some weights, e.g. d_ref = 0.2 m) or returns a
non-stabilising solution, by the structured doubling algorithm (:func:`solve_dare`), so
every positive weight gives a design. The same model and weights give the same gains.
Defaults and the Table 5.1 calibration: ``docs/baselines.md`` and ``docs/fidelity.md``.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from mr_isolation_env.plant.model import ControlModel
from mr_isolation_env.plant.observation import ObservationLayout

from . import design_cache
from .base import MeasuredPolicy, shaped_like
from .lanes import ClippedOptimalLanes

#: measurement sets of the Kalman filter and the observation fields each needs
MEASUREMENTS: dict[str, tuple[str, ...]] = {
    "base": ("base_disp", "base_vel"),
    "acceleration": ("floor_acc", "base_disp"),
}
#: default LQR reference sizes (Bryson): base displacement (m), storey drift ratio (-),
#: floor absolute acceleration (m/s², None = not weighted), device force (kN). d_ref and
#: δ_ref are the pair closest to Table 5.1 on a 3 × 4 grid (d_ref 0.1–0.2 m, δ_ref
#: 0.002–0.02; docs/fidelity.md); before: d_ref = 1 m, δ_ref = 0.002
DEFAULT_D_REF_M = 0.15
DEFAULT_DRIFT_REF = 0.01
DEFAULT_ACC_REF = None
DEFAULT_FORCE_REF_KN = 1000.0
DEFAULT_MEASUREMENT = "base"
#: RMS of the ground acceleration as process noise (m/s²)
DEFAULT_GROUND_RMS = 3.0
#: measurement noise RMS: displacement (m), rotation (rad), velocity (m/s),
#: rotational velocity (rad/s), floor acceleration (m/s²)
DEFAULT_NOISE_RMS = (1e-3, 1e-4, 1e-2, 1e-3, 0.05)


@dataclass(frozen=True)
class LQGDesign:
    """Discrete LQG gains: K (16×54) regulator, L (54×m) Kalman filter gain, and the
    discrete model Φ (54×54), Γ_F (54×16), C (m×54) the estimator runs on, for the
    measurement set ``measurement`` (:data:`MEASUREMENTS`)."""

    K: np.ndarray
    L: np.ndarray
    Phi: np.ndarray
    Gamma_F: np.ndarray
    C: np.ndarray
    measurement: str = "base"

    @property
    def closed_loop_spectral_radius(self) -> float:
        return float(np.abs(np.linalg.eigvals(self.Phi - self.Gamma_F @ self.K)).max())

    @property
    def estimator_spectral_radius(self) -> float:
        A = self.Phi - self.Phi @ self.L @ self.C
        return float(np.abs(np.linalg.eigvals(A)).max())


def _dare_residual(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, X: np.ndarray) -> float:
    """Relative residual of X = AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q."""
    BX = B.T @ X
    res = A.T @ X @ A - A.T @ BX.T @ np.linalg.solve(R + BX @ B, BX @ A) + Q - X
    return float(np.abs(res).max() / max(np.abs(X).max(), np.abs(Q).max(), 1e-300))


def _stabilising(A: np.ndarray, B: np.ndarray, R: np.ndarray, X: np.ndarray) -> bool:
    K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)
    return bool(np.abs(np.linalg.eigvals(A - B @ K)).max() < 1.0)


def _doubling(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
              tol: float = 1e-13, max_iter: int = 200) -> np.ndarray:
    """Structured doubling algorithm (Chu, Fan, Lin 2005) for the stabilising DARE solution.

    A₀ = A, G₀ = B R⁻¹ Bᵀ, H₀ = Q; W = I + G_k H_k;
    A_{k+1} = A_k W⁻¹ A_k, G_{k+1} = G_k + A_k W⁻¹ G_k A_kᵀ, H_{k+1} = H_k + A_kᵀ H_k W⁻¹ A_k;
    H_k → X quadratically when (A, B) is stabilisable and (A, Q) detectable.
    """
    n = A.shape[0]
    Ak, Gk, Hk = A.copy(), B @ np.linalg.solve(R, B.T), Q.copy()
    Gk = 0.5 * (Gk + Gk.T)
    eye = np.eye(n)
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        WA = np.linalg.solve(W, Ak)
        WG = np.linalg.solve(W, Gk)
        H_new = Hk + Ak.T @ Hk @ WA
        Gk = Gk + Ak @ WG @ Ak.T
        Ak = Ak @ WA
        H_new = 0.5 * (H_new + H_new.T)
        Gk = 0.5 * (Gk + Gk.T)
        done = np.abs(H_new - Hk).max() <= tol * max(np.abs(H_new).max(), 1e-300)
        Hk = H_new
        if done:
            break
    return Hk


def solve_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Stabilising solution X of the discrete algebraic Riccati equation (see :func:`_dare_residual`).

    ``scipy.linalg.solve_discrete_are`` first; if it raises, returns non-finite values, a
    residual above 1e-6 or a non-stabilising X, the structured doubling algorithm; if
    that fails too, the doubling on Q + ε·I (ε = 1e-9·max|Q|, a regularisation that
    changes the gains by O(ε)). Raises ``ValueError`` only if none gives a stabilising X.
    """
    from scipy.linalg import solve_discrete_are  # here: scipy.linalg costs ~0.4 s to import,
    # and a design cached on disk (design_cache) needs none of it

    candidates = []
    try:
        candidates.append(solve_discrete_are(A, B, Q, R))
    except (ValueError, np.linalg.LinAlgError):
        pass
    for reg in (0.0, 1e-9):
        if candidates:
            X = candidates[-1]
            if (np.all(np.isfinite(X)) and _dare_residual(A, B, Q, R, X) < 1e-6
                    and _stabilising(A, B, R, X)):
                return X
        Qr = Q + reg * np.abs(Q).max() * np.eye(len(Q)) if reg else Q
        with np.errstate(all="ignore"):
            try:
                candidates.append(_doubling(A, B, Qr, R))
            except np.linalg.LinAlgError:
                continue
    X = candidates[-1] if candidates else None
    if X is not None and np.all(np.isfinite(X)) and _stabilising(A, B, R, X):
        return X
    raise ValueError("no stabilising solution of the Riccati equation: check that the "
                     "weights are positive and the model stabilisable")


def _positive(name: str, val: float) -> float:
    if not (isinstance(val, (int, float, np.floating, np.integer)) and np.isfinite(val) and val > 0):
        raise ValueError(f"{name} must be a positive finite number, got {val!r}")
    return float(val)


#: designs kept in this process (LRU): each costs two Riccati solutions (0.15–0.5 s)
DESIGN_CACHE_ENTRIES = 64
_DESIGNS: OrderedDict[str, LQGDesign] = OrderedDict()


def design_key(model: ControlModel, settings: tuple) -> str:
    """SHA-256 of the design model — the continuous state space (A, B_g, B_F), C_base, P,
    the weighted outputs (iso, drift, acc) and dt — and the design ``settings``: what
    :func:`design_lqg`'s gains depend on (the normalisers' cache keys the same way)."""
    h = hashlib.sha256(b"lqg-design:1:")
    arrays = [model.A, model.B_ground, model.B_force, model.C_base, model.P,
              *(model.outputs[k] for k in ("iso", "drift", "acc"))]
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=np.float64)
        h.update(f"{a.shape}".encode())
        h.update(a.tobytes())
    h.update(f"dt={float(model.dt)!r};{settings!r}".encode())
    return h.hexdigest()


def clear_design_cache() -> None:
    """Forget the designs kept in memory (tests)."""
    _DESIGNS.clear()


def design_lqg(model: ControlModel, d_ref: float = DEFAULT_D_REF_M, drift_ref: float = DEFAULT_DRIFT_REF,
               force_ref: float = DEFAULT_FORCE_REF_KN, ground_rms: float = DEFAULT_GROUND_RMS,
               noise_rms: tuple[float, ...] = DEFAULT_NOISE_RMS, acc_ref: float | None = DEFAULT_ACC_REF,
               measurement: str = DEFAULT_MEASUREMENT) -> LQGDesign:
    """LQG design from the env's model; units m, rad, s, kN (see :func:`compute_lqg`).

    Designed once for a design model and settings (:func:`design_key`): kept in this
    process (an LRU of :data:`DESIGN_CACHE_ENTRIES`) and on disk
    (:mod:`baselines.design_cache`, the normalisers' cache folder; the same gains bit for
    bit), so ``agent:cmaes*``, the forms and every build of clipped-optimal share it.
    The design's arrays are read-only.
    """
    try:
        noise = tuple(float(x) for x in noise_rms)
        if len(noise) == 4:  # as compute_lqg completes it: the same design, the same key
            noise = noise + (DEFAULT_NOISE_RMS[4],)
    except (TypeError, ValueError):
        noise = noise_rms  # compute_lqg says what is wrong
    settings = (d_ref, drift_ref, force_ref, ground_rms, noise, acc_ref, measurement)
    key = design_key(model, settings)
    got = _DESIGNS.get(key)
    if got is not None:
        _DESIGNS.move_to_end(key)
        return got
    stored = design_cache.read(key)
    if stored is not None:
        arrays, meas = stored
    else:
        d = compute_lqg(model, d_ref, drift_ref, force_ref, ground_rms, noise_rms, acc_ref, measurement)
        arrays, meas = {f: getattr(d, f) for f in design_cache.ARRAYS}, d.measurement
        design_cache.write(key, arrays, meas)
    frozen = {}
    for f in design_cache.ARRAYS:  # own read-only copies (C may be the model's)
        a = np.array(arrays[f], dtype=np.float64, copy=True)
        a.setflags(write=False)
        frozen[f] = a
    got = LQGDesign(measurement=meas, **frozen)
    _DESIGNS[key] = got
    while len(_DESIGNS) > DESIGN_CACHE_ENTRIES:
        _DESIGNS.popitem(last=False)
    return got


def compute_lqg(model: ControlModel, d_ref: float = DEFAULT_D_REF_M, drift_ref: float = DEFAULT_DRIFT_REF,
                force_ref: float = DEFAULT_FORCE_REF_KN, ground_rms: float = DEFAULT_GROUND_RMS,
                noise_rms: tuple[float, ...] = DEFAULT_NOISE_RMS, acc_ref: float | None = DEFAULT_ACC_REF,
                measurement: str = DEFAULT_MEASUREMENT) -> LQGDesign:
    """LQG design from the env's model, computed (uncached); units m, rad, s, kN (see the
    module docstring).

    ``d_ref`` (m), ``drift_ref`` (-), ``acc_ref`` (m/s² or None), ``force_ref`` (kN): LQR
    reference sizes; ``ground_rms`` (m/s²): process noise; ``noise_rms``: RMS of the
    displacement (m), rotation (rad), velocity (m/s), rotational velocity (rad/s) and
    (optional fifth) floor acceleration (m/s²) measurements; ``measurement``: a key of
    :data:`MEASUREMENTS`.
    """
    d_ref = _positive("d_ref", d_ref)
    drift_ref = _positive("drift_ref", drift_ref)
    force_ref = _positive("force_ref", force_ref)
    ground_rms = _positive("ground_rms", ground_rms)
    if acc_ref is not None:
        acc_ref = _positive("acc_ref", acc_ref)
    if measurement not in MEASUREMENTS:
        raise ValueError(f"measurement must be one of {list(MEASUREMENTS)}, got {measurement!r}")
    noise = tuple(noise_rms)
    if len(noise) == 4:
        noise = noise + (DEFAULT_NOISE_RMS[4],)
    if len(noise) != 5:
        raise ValueError(f"noise_rms must have 4 or 5 entries, got {len(noise)}")
    dn, rn, vn, wn, an = (_positive(f"noise_rms[{i}]", x) for i, x in enumerate(noise))

    Phi, Gg, Gf = model.building.discretize(model.dt)
    GF = Gf @ model.P.T
    out = model.outputs
    Q = out["iso"].T @ out["iso"] / d_ref**2 + out["drift"].T @ out["drift"] / drift_ref**2
    if acc_ref is not None:
        Q = Q + out["acc"].T @ out["acc"] / acc_ref**2
    Q = 0.5 * (Q + Q.T)
    # forces in units of force_ref: B' = Γ_F·F_ref, R' = I (same gains, better conditioned)
    Bs = GF * force_ref
    X = solve_dare(Phi, Bs, Q, np.eye(16))
    K = np.linalg.solve(np.eye(16) + Bs.T @ X @ Bs, Bs.T @ X @ Phi) * force_ref

    if measurement == "base":
        C = np.asarray(model.C_base)
        Rv = np.diag([dn**2, dn**2, rn**2, vn**2, vn**2, wn**2])
    else:
        C = np.vstack([out["acc"], np.asarray(model.C_base)[:3]])
        Rv = np.diag([an**2] * 16 + [dn**2, dn**2, rn**2])
    Qw = Gg @ Gg.T * ground_rms**2
    Qw = 0.5 * (Qw + Qw.T) + 1e-12 * np.eye(len(Phi)) * np.trace(Qw) / len(Phi)
    S = solve_dare(Phi.T, C.T, Qw, Rv)
    Lk = S @ C.T @ np.linalg.inv(C @ S @ C.T + Rv)
    return LQGDesign(K=K, L=Lk, Phi=Phi, Gamma_F=GF, C=C, measurement=measurement)


class ClippedOptimal(MeasuredPolicy):
    """Clipped-optimal bang-bang commands from an LQG desired force (see module docstring).

    ``design`` (an :class:`LQGDesign`) or the keyword arguments of :func:`design_lqg`.
    """

    name = "clipped-optimal"

    def __init__(self, model: ControlModel, layout: ObservationLayout,
                 design: LQGDesign | None = None, **weights) -> None:
        super().__init__(model, layout)
        self.design = design or design_lqg(model, **weights)
        need = [f for f in MEASUREMENTS[self.design.measurement] if f not in layout.fields]
        if need:
            raise ValueError(f"measurement={self.design.measurement!r} needs the observation "
                             f"field(s) {need} (env config observation=(..., {need[0]!r}))")
        self._x = np.zeros((1, 54))
        self.last_desired_force = np.zeros((1, 16))

    def reset(self, n_lanes: int = 1) -> None:
        self._x = np.zeros((n_lanes, 54))

    def reset_lanes(self, lanes: np.ndarray) -> None:
        """Restart the Kalman estimate (x̂ = 0, the building at rest) in the masked lanes."""
        if self._x.shape[0] == len(lanes):
            self._x[lanes] = 0.0

    def _y(self, obs: np.ndarray, m) -> np.ndarray:
        if self.design.measurement == "base":
            return np.concatenate([m.base_disp, m.base_vel], axis=1)
        acc = self.layout.physical(np.atleast_2d(obs), ("floor_acc",))["floor_acc"]
        return np.concatenate([acc, m.base_disp], axis=1)

    @property
    def measurement_fields(self) -> tuple[str, ...]:
        """The observation fields the Kalman filter reads, in its measurement order."""
        return MEASUREMENTS[self.design.measurement]

    def lane_kernel(self) -> ClippedOptimalLanes:
        """The compiled twin (:class:`baselines.lanes.ClippedOptimalLanes`): the same
        filter, gains and clipping, L lanes per numba call (the policy protocol's hook)."""
        return ClippedOptimalLanes(self)

    def act(self, obs: np.ndarray) -> np.ndarray:
        m = self.measurements(obs)
        d = self.design
        if self._x.shape[0] != m.force.shape[0]:
            self.reset(m.force.shape[0])
        y = self._y(obs, m)
        x = self._x + (y - self._x @ d.C.T) @ d.L.T          # measurement update
        f_c = -x @ d.K.T                                     # desired forces on the base
        self._x = x @ d.Phi.T + m.force @ d.Gamma_F.T         # predict with the measured forces
        self.last_desired_force = f_c
        v = ((f_c - m.force) * m.force > 0).astype(float)
        return shaped_like(obs, v)
