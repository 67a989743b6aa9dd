"""The 54-state linear plant with device geometry (SPEC §1.3–1.4).

State z (54) = [u (24), u_b (3), u̇ (24), u̇_b (3)]: superstructure displacements
relative to the base (floor-major x, y, θ), base displacements relative to the
ground; m, rad, m/s, rad/s. Equations of motion (SPEC §1.4), written with the
symmetric mass matrix obtained by adding Rᵀ×(floor equations) to the base row:

    [M_s      M_s R        ] [ü  ]   [C_s  0 ] [u̇  ]   [K_s  0 ] [u  ]     [M_s R        ]        [0    ]
    [RᵀM_s  RᵀM_sR + m_b   ] [ü_b] + [0   C_b] [u̇_b] + [0   K_b] [u_b] = − [RᵀM_sR + m_b ] a_g  +  [F_dev]

so ż = A z + B_g a_g + B_f F_dev with a_g = (a_gx, a_gy) (m/s²) and F_dev the
generalised device force on the base (kN, kN·m). Discretised exactly by
zero-order hold (matrix exponential of the augmented matrix, ``scipy.linalg.expm``).

Devices: 16, x-devices 1–8 then y-devices 1–8 at :data:`DEVICE_LOCATIONS_XY_M`.
Stroke d = P u_b (P 16×3, :func:`point_kinematics_matrix`); a resisting force r
acts on the base as F_dev = −Pᵀ r.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .building import (
    BEARING_DAMPING_KNS_M,
    BEARING_STIFFNESS_KN_M,
    BEARING_XY_M,
    DEVICE_LOCATIONS_XY_M,
    Superstructure,
    bearing_geometry_matrix,
    point_kinematics_matrix,
    benchmark_superstructure,
)
from .damper import DamperParameters

N_SUPER = 24
N_DOF = 27
N_STATE = 54
N_DEVICES = 16
#: indices of the base DOF in the state: displacements and velocities
BASE_DISP = np.arange(24, 27)
BASE_VEL = np.arange(51, 54)


@dataclass(frozen=True)
class BuildingModel:
    """Superstructure + linear isolation + (optionally) 16 MR dampers.

    ``bearing_stiffness`` (kN/m) and ``bearing_damping`` (kN·s/m) are per bearing;
    ``with_devices=False`` is the uncontrolled building (the J normaliser, SPEC §4).
    ``device_parameters``: optional (16, 25) Bouc–Wen parameter rows, one per device
    (x1–8, y1–8; layout of :mod:`.damper`), for a plant whose devices differ
    (:mod:`.uncertainty`, :mod:`.faults`); None: every device uses ``damper.values``.
    """

    superstructure: Superstructure = field(default_factory=benchmark_superstructure)
    bearing_stiffness: float = BEARING_STIFFNESS_KN_M
    bearing_damping: float = BEARING_DAMPING_KNS_M
    with_devices: bool = True
    damper: DamperParameters = field(default_factory=DamperParameters.thesis)
    device_xy: np.ndarray = field(default_factory=lambda: DEVICE_LOCATIONS_XY_M.copy())
    bearing_xy: np.ndarray = field(default_factory=lambda: BEARING_XY_M.copy())
    device_parameters: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("bearing_stiffness", "bearing_damping"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be finite and ≥ 0, got {val}")
        if np.shape(self.device_xy) != (8, 2):
            raise ValueError(f"device_xy must have shape (8, 2), got {np.shape(self.device_xy)}")
        if self.device_parameters is not None:
            dp = np.asarray(self.device_parameters, dtype=float)
            if dp.shape != (N_DEVICES, len(self.damper.values)) or not np.all(np.isfinite(dp)):
                raise ValueError(f"device_parameters must be finite with shape "
                                 f"({N_DEVICES}, {len(self.damper.values)}), got {dp.shape}")

    @property
    def device_p(self) -> np.ndarray:
        """Bouc–Wen parameter rows of the 16 devices (16, 25), what the kernels read."""
        if self.device_parameters is None:
            return np.tile(np.asarray(self.damper.values, dtype=float), (N_DEVICES, 1))
        return np.ascontiguousarray(self.device_parameters, dtype=float)

    # -- variants -------------------------------------------------------------
    def uncontrolled(self) -> "BuildingModel":
        """The same building without devices (and so without their parameters: a plant
        that differs only in its dampers has the same uncontrolled building)."""
        return _replace(self, with_devices=False, device_parameters=None,
                        damper=DamperParameters.thesis())

    @property
    def key(self) -> tuple:
        """Hashable identity of everything that changes the linear response."""
        import hashlib

        s = self.superstructure
        h = hashlib.sha1()
        for a in (s.M, s.K, s.C, s.base_mass):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        return (s.source, h.hexdigest(), self.bearing_stiffness,
                self.bearing_damping, tuple(np.asarray(self.bearing_xy).ravel().round(6)))

    # -- matrices ------------------------------------------------------------
    @cached_property
    def H(self) -> np.ndarray:
        """Bearing geometry matrix (3×3): K_b = k_b H, C_b = c_b H."""
        return bearing_geometry_matrix(self.bearing_xy)

    @cached_property
    def K_b(self) -> np.ndarray:
        return self.bearing_stiffness * self.H

    @cached_property
    def C_b(self) -> np.ndarray:
        return self.bearing_damping * self.H

    @cached_property
    def P(self) -> np.ndarray:
        """Device stroke map (16×3) from base DOF, device order x1–8, y1–8."""
        return point_kinematics_matrix(self.device_xy)

    @cached_property
    def mass_matrix(self) -> np.ndarray:
        s = self.superstructure
        MR = s.M @ s.R
        return np.block([[s.M, MR], [MR.T, s.R.T @ MR + s.base_mass]])

    @cached_property
    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A 54×54, B_g 54×2, B_f 54×3) of ż = A z + B_g a_g + B_f F_dev."""
        s = self.superstructure
        Mi = np.linalg.inv(self.mass_matrix)
        K = np.zeros((N_DOF, N_DOF))
        C = np.zeros((N_DOF, N_DOF))
        K[:24, :24], K[24:, 24:] = s.K, self.K_b
        C[:24, :24], C[24:, 24:] = s.C, self.C_b
        A = np.zeros((N_STATE, N_STATE))
        A[:N_DOF, N_DOF:] = np.eye(N_DOF)
        A[N_DOF:, :N_DOF] = -Mi @ K
        A[N_DOF:, N_DOF:] = -Mi @ C
        MR = s.M @ s.R
        E = np.vstack([MR, s.R.T @ MR + s.base_mass])[:, :2]  # a_g has no θ part
        Bg = np.zeros((N_STATE, 2))
        Bg[N_DOF:] = -Mi @ E
        Bf = np.zeros((N_STATE, 3))
        Bf[N_DOF:] = Mi[:, 24:]
        return A, Bg, Bf

    def discretize(self, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact ZOH discretisation at step h (s): (Φ, Γ_g, Γ_f)."""
        return _discretize(self.continuous, h)

    # -- outputs -------------------------------------------------------------
    @cached_property
    def output_matrices(self) -> dict[str, np.ndarray]:
        """Linear maps from z for the criteria (SPEC §6); shapes (k, 54).

        ``V1``: first-storey shear Rᵀ(C_s u̇ + K_s u), x,y (kN);
        ``V0_bearings``: bearing force K_b u_b + C_b u̇_b, x,y (kN) — add Pᵀr for V_0;
        ``iso``: isolator displacement at the 8 monitored points, x then y (m);
        ``drift``: storey drift ratios of floors 1–8, x then y (-);
        ``acc``: absolute floor accelerations −M_s⁻¹(C_s u̇ + K_s u), x then y (m/s²);
        ``stroke``/``stroke_vel``: device strokes (m) and velocities (m/s);
        ``base``: base centre-of-mass displacement and velocity (x, y, θ; m, rad, m/s, rad/s).
        """
        s = self.superstructure
        n = N_SUPER
        restoring = np.hstack([s.K, np.zeros((n, 3)), s.C, np.zeros((n, 3))])  # C_s u̇ + K_s u
        V1 = (s.R.T @ restoring)[:2]
        Vb = np.zeros((3, N_STATE))
        Vb[:, BASE_DISP] = self.K_b
        Vb[:, BASE_VEL] = self.C_b
        iso = np.zeros((16, N_STATE))
        iso[:, BASE_DISP] = self.P
        drift = np.zeros((16, N_STATE))
        for f in range(8):
            for j in range(2):
                row = j * 8 + f
                drift[row, 3 * f + j] = 1.0 / s.storey_heights[f]
                if f > 0:
                    drift[row, 3 * (f - 1) + j] = -1.0 / s.storey_heights[f]
        acc_all = -np.linalg.solve(s.M, restoring)
        acc = np.vstack([acc_all[0::3], acc_all[1::3]])
        stroke_vel = np.zeros((16, N_STATE))
        stroke_vel[:, BASE_VEL] = self.P
        base = np.zeros((6, N_STATE))
        base[:3, BASE_DISP] = np.eye(3)
        base[3:, BASE_VEL] = np.eye(3)
        return {"V1": V1, "V0_bearings": Vb[:2], "iso": iso, "drift": drift, "acc": acc,
                "stroke": iso.copy(), "stroke_vel": stroke_vel, "base": base}

    def summary(self) -> dict[str, object]:
        """Periods, masses and devices for ``mr-isolation info``."""
        s = self.superstructure
        total = s.total_mass
        k_total = self.bearing_stiffness * len(self.bearing_xy)
        ev = np.linalg.eigvals(self.continuous[0])
        wn = np.abs(ev)
        order = np.argsort(wn)
        zeta = -ev.real[order] / wn[order]
        return {
            "superstructure": s.source,
            "fixed_base_periods_s": s.fixed_base_periods()[:3].round(4).tolist(),
            "total_mass_t": round(total, 2),
            "total_weight_kN": round(total * 9.80665, 0),
            "isolated_period_s": round(2 * np.pi * np.sqrt(total / k_total), 4),
            "isolated_modes_s": (2 * np.pi / wn[order][0:6:2]).round(4).tolist(),
            "isolated_damping": zeta[0:6:2].round(4).tolist(),
            "bearings": len(self.bearing_xy),
            "devices": N_DEVICES if self.with_devices else 0,
        }


def _replace(model: BuildingModel, **changes) -> BuildingModel:
    import dataclasses

    return dataclasses.replace(model, **changes)


def _discretize(cont, h: float):
    from ..matrix_exp import expm  # scipy.linalg.expm, cached per machine

    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"time step must be positive, got {h}")
    A, Bg, Bf = cont
    n, mg, mf = A.shape[0], Bg.shape[1], Bf.shape[1]
    aug = np.zeros((n + mg + mf, n + mg + mf))
    aug[:n, :n] = A
    aug[:n, n:n + mg] = Bg
    aug[:n, n + mg:] = Bf
    E = expm(aug * h)
    return E[:n, :n].copy(), E[:n, n:n + mg].copy(), E[:n, n + mg:].copy()


@dataclass(frozen=True)
class ControlModel:
    """What the env hands to model-based policies (``env.unwrapped.model``).

    ``A, B_ground, B_force``: continuous state space ż = A z + B_ground a_g + B_force F_dev
    (54 states, SPEC §1.4; F_dev = −Pᵀ r); ``C_base``: base centre-of-mass displacement and
    velocity from z (6×54); ``outputs``: the criteria's linear maps (see
    :attr:`BuildingModel.output_matrices`); ``P``: device stroke map (16×3);
    ``device_xy``: device locations (m); ``storey_heights`` (m); ``dt``: control period (s);
    ``damper``: Bouc–Wen parameters; ``building``: the full :class:`BuildingModel`.
    """

    A: np.ndarray
    B_ground: np.ndarray
    B_force: np.ndarray
    C_base: np.ndarray
    outputs: dict
    P: np.ndarray
    device_xy: np.ndarray
    storey_heights: np.ndarray
    dt: float
    damper: DamperParameters
    building: BuildingModel

    @property
    def B_devices(self) -> np.ndarray:
        """Input matrix of the 16 device *forces on the base* along their axes (54×16)."""
        return self.B_force @ self.P.T

    @classmethod
    def from_building(cls, building: BuildingModel, dt: float) -> "ControlModel":
        A, Bg, Bf = building.continuous
        out = building.output_matrices
        return cls(A=A, B_ground=Bg, B_force=Bf, C_base=out["base"], outputs=out,
                   P=building.P, device_xy=np.asarray(building.device_xy),
                   storey_heights=building.superstructure.storey_heights, dt=dt,
                   damper=building.damper, building=building)
