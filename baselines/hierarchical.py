"""The thesis's hierarchical semi-active controller (SPEC §4, thesis ch. 4, fig. 4.3).

Per direction (x and y separately, the 8 devices of that direction), every control instant:

1. desired total force on the base f_d = −ζ·sgn(ẋ_0) (thesis eq. 4.3), ẋ_0 the base
   centre-of-mass velocity in that direction (f_d = 0 when ẋ_0 = 0); ζ = 4750 kN by default;
2. F_i the measured force of device i on the base, f_MR = Σ F_i; go on only if
   (f_d − f_MR)·f_MR > 0, otherwise all 8 commands are 0;
3. L = {i : F_i·f_d > 0}, N = |L|;
4. for i ∈ L the required resisting force r* = −f_d/N and the command from the inverse
   model (SPEC §3, thesis eq. 4.4) with the device's own stroke and velocity; v_i = 0 for i ∉ L.

Which velocity ẋ_0 drives step 1 (``velocity``) — the thesis does not say how it was
measured; its eq. 4.2 writes the base relative to the ground:

* ``"relative"`` — the base velocity relative to the ground (the observation's
  ``base_vel``): eq. 4.2 read literally.
* ``"absolute"`` — relative + ground velocity, the ground velocity the trapezoid integral
  of the observed ground acceleration (needs the optional observation field
  ``ground_acc``; ``ground_gain`` scales it, 1 = the absolute velocity).
* ``"estimated"`` (default) — the absolute base velocity reconstructed from the default
  measurements (base displacement and velocity, device forces) and the env's model by
  :class:`AbsoluteVelocityObserver`: a virtual base accelerometer integrated with a
  drift-free (leaky, τ = ``leak_time`` = 30 s) filter. Noise-free, it equals
  ``"absolute"`` to 1e-3 m/s.

Table 5.1 is matched best by the absolute velocity (mean |ΔJ| 0.073 → 0.048 with ζ =
4750 kN; docs/fidelity.md) — what an accelerometer-based velocity estimate, as in the
benchmark's sensor set, gives.
"""

from __future__ import annotations

import numpy as np

from mr_isolation_env.plant.inverse import THESIS_INVERSE, InverseModel
from mr_isolation_env.plant.model import ControlModel
from mr_isolation_env.plant.observation import ObservationLayout

from .base import Measurements, MeasuredPolicy, shaped_like
from .kernels import hierarchical_lanes
from .lanes import HierarchicalLanes

#: default desired-force amplitude ζ (kN): the value that, with the default velocity source,
#: brings the J's closest to Table 5.1 (scan 3000–8000 kN, docs/fidelity.md); SPEC §4 had
#: 4000 kN for the velocity relative to the ground
DEFAULT_ZETA_KN = 4750.0


def hierarchical_commands(base_vel: np.ndarray, force: np.ndarray, stroke: np.ndarray,
                          stroke_vel: np.ndarray, zeta: float = DEFAULT_ZETA_KN,
                          inverse: InverseModel = THESIS_INVERSE) -> tuple[np.ndarray, np.ndarray]:
    """The four steps above for a batch: returns (commands (L,16), desired forces (L,2) kN).

    Compiled (:func:`baselines.kernels.hierarchical_lanes`); the inverse model's table
    comes from ``inverse``.

    ``base_vel`` (L,3) m/s; ``force`` (L,16) kN on the base; ``stroke``, ``stroke_vel``
    (L,16) m, m/s; device order x1–8, y1–8.
    """
    force = np.ascontiguousarray(force, dtype=float)
    L = force.shape[0]
    v = np.zeros((L, 16))
    f_d = np.zeros((L, 2))
    seg = inverse.table
    hierarchical_lanes(np.ascontiguousarray(base_vel, dtype=float), force,
                       np.ascontiguousarray(stroke, dtype=float),
                       np.ascontiguousarray(stroke_vel, dtype=float), float(zeta),
                       inverse.kx, inverse.kxd_a, inverse.kxd_b, seg, v, f_d)
    return v, f_d


VELOCITIES = ("relative", "absolute", "estimated")
#: default velocity source of f_d and time constant of its drift filter (s)
DEFAULT_VELOCITY = "estimated"
DEFAULT_LEAK_TIME_S = 30.0


class AbsoluteVelocityObserver:
    """The base's absolute velocity from the measured base shear (a virtual base accelerometer).

    The superstructure and the base, as one free body in absolute coordinates, are driven
    only by the forces of the bearings and the devices on the base (SPEC §1.4 with
    ü_b + a_g written as the base's absolute acceleration a_b):

        M_s ü + M_s R a_b + C_s u̇ + K_s u = 0
        Rᵀ M_s ü + (Rᵀ M_s R + m_b) a_b = F_b,    F_b = −(K_b u_b + C_b u̇_b) + Pᵀ F

    with u_b, u̇_b (m, rad, m/s, rad/s) the measured base displacement and velocity relative
    to the ground and F (kN) the measured device forces on the base. The observer runs
    this 51-state model (u, u̇, v_b = ∫ a_b) exactly discretised at the control period with
    F_b linear between samples (first-order hold); its only integrator, the rigid-body
    velocity, leaks with time constant ``leak_time`` (s; a first-order high-pass at
    1/(2π·leak_time) Hz, 0 = no leak) so measurement noise or a bias cannot make it drift.
    The estimate equals the true absolute base velocity when the model is the plant
    (linear bearings) and the measurements are exact, up to the leak's phase lead
    (≈ atan(T_iso / (2π·leak_time)) ≈ 3° at the 3.1 s isolated period for 10 s).
    """

    def __init__(self, model: ControlModel, leak_time: float = DEFAULT_LEAK_TIME_S) -> None:
        from mr_isolation_env.matrix_exp import expm  # scipy.linalg.expm, cached per machine

        if not (np.isfinite(leak_time) and leak_time >= 0):
            raise ValueError(f"leak_time must be ≥ 0 s (0: no leak), got {leak_time}")
        b = model.building
        s = b.superstructure
        Mi = np.linalg.inv(np.asarray(b.mass_matrix))
        n = 24
        A = np.zeros((2 * n + 3, 2 * n + 3))
        A[:n, n:2 * n] = np.eye(n)
        A[n:, :n] = -Mi[:, :n] @ s.K
        A[n:, n:2 * n] = -Mi[:, :n] @ s.C
        if leak_time > 0:
            A[2 * n:, 2 * n:] -= np.eye(3) / leak_time
        B = np.zeros((2 * n + 3, 3))
        B[n:] = Mi[:, n:]
        h = float(model.dt)
        m = A.shape[0]
        aug = np.zeros((m + 6, m + 6))
        aug[:m, :m] = A * h
        aug[:m, m:m + 3] = B * h
        aug[m:m + 3, m + 3:] = np.eye(3)
        E = expm(aug)
        Phi, Gam, Lam = E[:m, :m], E[:m, m:m + 3], E[:m, m + 3:]
        self.leak_time = float(leak_time)
        self._PhiT = Phi.T.copy()
        self._G0T = (Gam - Lam).T.copy()     # weight of F_b(t_{k-1})
        self._G1T = Lam.T.copy()             # weight of F_b(t_k)
        self._KbT = np.asarray(b.K_b).T.copy()
        self._CbT = np.asarray(b.C_b).T.copy()
        self._P = np.asarray(model.P)
        self.reset(1)

    def reset(self, n_lanes: int = 1) -> None:
        self._x = np.zeros((n_lanes, self._PhiT.shape[0]))
        self._prev = np.zeros((n_lanes, 3))
        self._fresh = np.ones(n_lanes, dtype=bool)   # no previous sample yet
        self._any_fresh = True

    def reset_lanes(self, lanes: np.ndarray) -> None:
        """Restart the masked lanes (the building at rest; the next sample is their first)."""
        lanes = np.asarray(lanes, dtype=bool)
        if lanes.shape[0] == self._x.shape[0]:
            self._x[lanes] = 0.0
            self._fresh[lanes] = True
            self._any_fresh = bool(self._fresh.any())

    def base_force(self, base_disp: np.ndarray, base_vel: np.ndarray, force: np.ndarray) -> np.ndarray:
        """F_b (L, 3): generalised force of bearings and devices on the base (kN, kN·m)."""
        return -(base_disp @ self._KbT + base_vel @ self._CbT) + force @ self._P

    def update(self, base_disp: np.ndarray, base_vel: np.ndarray, force: np.ndarray) -> np.ndarray:
        """Advance to the current sample; returns the absolute base velocity (L, 3), m/s, rad/s."""
        Fb = self.base_force(base_disp, base_vel, force)
        if self._x.shape[0] != Fb.shape[0]:
            self.reset(Fb.shape[0])
        x = self._x @ self._PhiT + self._prev @ self._G0T + Fb @ self._G1T
        if self._any_fresh:
            x[self._fresh] = 0.0
            self._fresh[:] = False
            self._any_fresh = False
        self._x = x
        self._prev = Fb
        return self._x[:, -3:].copy()


class Hierarchical(MeasuredPolicy):
    """Hierarchical controller of thesis ch. 4 with ζ (kN), the inverse-model table and the
    velocity ẋ₀ that drives f_d (``velocity``, see the module docstring)."""

    name = "hierarchical"

    def __init__(self, model: ControlModel, layout: ObservationLayout,
                 zeta: float = DEFAULT_ZETA_KN, inverse: InverseModel = THESIS_INVERSE,
                 velocity: str = DEFAULT_VELOCITY, leak_time: float = DEFAULT_LEAK_TIME_S,
                 ground_gain: float = 1.0) -> None:
        super().__init__(model, layout)
        if not (np.isfinite(zeta) and zeta > 0):
            raise ValueError(f"zeta must be a positive force (kN), got {zeta}")
        if velocity not in VELOCITIES:
            raise ValueError(f"velocity must be one of {VELOCITIES}, got {velocity!r}")
        if velocity == "absolute" and "ground_acc" not in layout.fields:
            raise ValueError("velocity='absolute' needs the observation field 'ground_acc' "
                             "(env config observation=(..., 'ground_acc')); "
                             "velocity='estimated' needs only the default fields")
        if not np.isfinite(ground_gain):
            raise ValueError(f"ground_gain must be finite, got {ground_gain}")
        if not (np.isfinite(leak_time) and leak_time >= 0):
            raise ValueError(f"leak_time must be ≥ 0 s (0: no leak), got {leak_time}")
        self.zeta = float(zeta)
        self.inverse = inverse
        self.velocity = velocity
        self.ground_gain = float(ground_gain)
        self.leak_time = float(leak_time)
        self._observer = AbsoluteVelocityObserver(model, leak_time) if velocity == "estimated" else None
        self.reset(1)

    def reset(self, n_lanes: int = 1) -> None:
        self._vg = np.zeros((n_lanes, 2))      # ∫ a_g dt, m/s (velocity='absolute')
        self._prev_ag = np.zeros((n_lanes, 2))
        self._fresh = np.ones(n_lanes, dtype=bool)
        if self._observer is not None:
            self._observer.reset(n_lanes)
        self.last_desired_force = np.zeros((n_lanes, 2))

    def reset_lanes(self, lanes: np.ndarray) -> None:
        """Restart the velocity estimate of the masked lanes (new episodes there)."""
        lanes = np.asarray(lanes, dtype=bool)
        if lanes.shape[0] == self._vg.shape[0]:
            self._vg[lanes] = 0.0
            self._fresh[lanes] = True
        if self._observer is not None:
            self._observer.reset_lanes(lanes)

    def _ground_velocity(self, ag: np.ndarray) -> np.ndarray:
        """Trapezoid integral of the observed ground acceleration (L, 2) since the reset (m/s)."""
        if self._vg.shape[0] != ag.shape[0]:
            self.reset(ag.shape[0])
        vg = self._vg + 0.5 * self.model.dt * (ag + self._prev_ag)
        vg[self._fresh] = 0.0
        self._vg = vg
        self._prev_ag = ag.copy()
        self._fresh[:] = False
        return self._vg

    def drive_velocity(self, obs: np.ndarray, m: Measurements | None = None) -> np.ndarray:
        """ẋ₀ (L, 3) whose x, y signs give f_d (m/s); advances the velocity estimate one step.
        ``m``: ``self.measurements(obs)`` if the caller has it already."""
        m = self.measurements(obs) if m is None else m
        vb = m.base_vel.copy()
        if self.velocity == "absolute":
            ag = self.layout.physical(np.atleast_2d(obs), ("ground_acc",))["ground_acc"]
            vb[:, :2] += self.ground_gain * self._ground_velocity(ag)
        elif self.velocity == "estimated":
            vb = self._observer.update(m.base_disp, m.base_vel, m.force)
        return vb

    def lane_kernel(self) -> HierarchicalLanes:
        """The compiled twin (:class:`baselines.lanes.HierarchicalLanes`): the same rule and
        velocity estimate, L lanes per numba call (the policy protocol's hook)."""
        return HierarchicalLanes(self)

    def act(self, obs: np.ndarray) -> np.ndarray:
        m = self.measurements(obs)
        vd = self.drive_velocity(obs, m)
        v, self.last_desired_force = hierarchical_commands(
            vd, m.force, m.stroke, m.stroke_vel, self.zeta, self.inverse)
        return shaped_like(obs, v)
