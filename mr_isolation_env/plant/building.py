"""The smart base-isolated benchmark building (SPEC §1).

Units: kN, m, s, tonne (t = kN·s²/m), rad.

Superstructure DOF order (as the benchmark's ``STRUC.mat``): floor 1..8, each
floor ``(x, y, θ)`` at its centre of mass, displacements relative to the base.
Base DOF: ``(x, y, θ)`` of the base centre of mass relative to the ground.

Superstructures, by name (:func:`resolve_superstructure`, SPEC §1.2):

* ``"benchmark"`` (default), :func:`benchmark_superstructure` — the benchmark's own
  matrices, shipped in the package (``mr_isolation_env/data``, NOTICE beside them).
* ``"published"``, :func:`published_superstructure` — a reconstruction from the
  published masses, inertias and fixed-base frequencies alone (SPEC §1.1–1.2), one
  inverse eigenvalue problem per direction (uncoupled x, y, θ shear chains). It matches
  base displacement and base shear of the benchmark within 5 % but not drift (1.7–2.4×)
  or floor acceleration (0.76–0.98×); see docs/physics.md.
* a path — :func:`load_superstructure` reads a MATLAB file in the ``STRUC.mat`` layout
  (fields ``M, K, C, m, R, dh, H``), for users' own variants of the building.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

# ---------------------------------------------------------------------------
# Published facts (SPEC §1.1)
# ---------------------------------------------------------------------------
#: floor masses m_f, floors 1..8 (t)
FLOOR_MASSES_T = np.array([2580.0, 2247.0, 2057.0, 2051.0, 2051.0, 2051.0, 2051.0, 2051.0])
#: floor rotational inertias J_f, floors 1..8 (t·m²)
FLOOR_INERTIAS_TM2 = np.array([1957503.0, 1705017.0] + [1560994.0] * 6)
#: storey height below each floor, floors 1..8 (m)
STOREY_HEIGHTS_M = np.array([4.42, 4.42, 4.42, 4.42, 3.66, 3.66, 3.66, 3.66])
#: base mass (t) and rotational inertia (t·m²)
BASE_MASS_T = 3565.73
BASE_INERTIA_TM2 = 2706868.0
#: fixed-base squared circular frequencies per dominant direction (rad²/s²)
FIXED_BASE_OMEGA2 = {
    "x": np.array([49.62, 557.82, 1793.83, 3511.06, 5958.46, 7928.58, 9702.50, 12912.83]),
    "y": np.array([65.66, 496.42, 1674.41, 3292.80, 5743.95, 7453.32, 10431.08, 11673.94]),
    "theta": np.array([91.05, 860.45, 2858.65, 5583.47, 9248.47, 12011.94, 15828.77, 17720.57]),
}
#: superstructure damping ratio in every fixed-base mode (-)
SUPERSTRUCTURE_DAMPING = 0.05
N_FLOORS = 8

# ---------------------------------------------------------------------------
# Base geometry (SPEC §1.3), metres from the base centre of mass, x W→E, y S→N
# ---------------------------------------------------------------------------
BEARING_XY_M = np.array([
    (1.82, -47.79), (-7.32, -47.79), (-17.25, -47.79), (-17.25, -39.93), (-17.25, -31.88),
    (-17.25, -24.05), (-17.25, -16.18), (-17.25, -8.35), (-17.25, -0.49), (-17.25, 7.35),
    (-17.25, 15.0), (-17.25, 22.83), (-17.25, 30.69), (-7.32, 30.69), (1.82, 30.69),
    (10.21, 30.69), (18.17, 30.69), (25.97, 30.69), (32.83, 30.69), (32.83, 23.04),
    (32.83, 15.21), (32.83, 7.35), (32.83, -0.49), (32.83, -11.16), (25.97, -11.16),
    (18.17, -11.16), (12.53, -16.18), (12.53, -24.05), (12.53, -31.88), (12.53, -39.75),
    (12.53, -47.79), (-7.32, 23.04), (-7.32, 15.21), (-7.32, 7.35), (-7.32, -0.49),
    (-7.32, -8.35), (-7.32, -16.18), (-7.32, -24.05), (-7.32, -31.88), (-7.32, -39.75),
    (1.82, 23.04), (1.82, 15.21), (1.82, 7.35), (1.82, -0.5), (1.82, -8.35),
    (1.82, -16.18), (1.82, -24.05), (1.82, -31.88), (1.82, -39.75), (10.21, 23.04),
    (10.21, 15.21), (10.21, 7.35), (10.21, -0.49), (18.17, 23.04), (18.17, 15.21),
    (18.17, 7.35), (18.17, -0.49), (25.97, 23.04), (25.97, 15.21), (25.97, 7.35),
    (25.97, -0.49), (-12.28, -47.79), (-2.8, -47.79), (7.1, -47.79), (-17.25, -43.86),
    (-17.25, -36.03), (-17.25, -28.16), (-17.25, -20.33), (-17.25, -12.47), (-17.25, -4.63),
    (-17.25, 3.23), (-17.25, 11.06), (-17.25, 18.93), (-17.25, 26.76), (-12.28, 30.69),
    (-2.41, 30.69), (6.0, 30.69), (14.17, 30.69), (22.07, 30.69), (29.41, 30.69),
    (32.83, 26.88), (32.83, 19.11), (32.83, 11.28), (32.83, 3.41), (32.83, -5.82),
    (29.35, -11.16), (22.07, -11.16), (12.53, -11.16), (12.53, -20.12), (12.53, -27.95),
    (12.53, -35.81), (12.53, -43.65),
])
#: the 8 device locations, also the monitored isolator points for J3/J7 (m)
DEVICE_LOCATIONS_XY_M = np.array([
    (-17.25, -47.79), (12.53, -47.79), (12.53, -11.16), (32.83, -11.16),
    (32.83, 30.69), (-17.25, 30.69), (-17.25, -8.35), (10.21, 30.69),
])
#: linear isolation per bearing (SPEC §1.3): stiffness (kN/m) and viscous damping (kN·s/m)
BEARING_STIFFNESS_KN_M = 919.422
BEARING_DAMPING_KNS_M = 27.717


def bearing_geometry_matrix(xy: np.ndarray = BEARING_XY_M) -> np.ndarray:
    """H = Σ [[1, 0, −y], [0, 1, x], [−y, x, x²+y²]] over bearing points (SPEC §1.3)."""
    xy = np.asarray(xy, dtype=float)
    x, y = xy[:, 0], xy[:, 1]
    n = float(len(xy))
    return np.array([
        [n, 0.0, -y.sum()],
        [0.0, n, x.sum()],
        [-y.sum(), x.sum(), (x * x + y * y).sum()],
    ])


def point_kinematics_matrix(xy: np.ndarray) -> np.ndarray:
    """Map base DOF (x, y, θ) to (x, y) motion of points: shape (2·P, 3).

    Rows 0..P−1 are the x-motions ``ub_x − y·ub_θ``, rows P..2P−1 the y-motions
    ``ub_y + x·ub_θ`` (SPEC §1.3). For the 8 device locations this is also the
    device deformation map, in the device order x-devices 1–8, y-devices 1–8.
    """
    xy = np.asarray(xy, dtype=float)
    p = len(xy)
    out = np.zeros((2 * p, 3))
    out[:p, 0] = 1.0
    out[:p, 2] = -xy[:, 1]
    out[p:, 1] = 1.0
    out[p:, 2] = xy[:, 0]
    return out


# ---------------------------------------------------------------------------
# Superstructure
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Superstructure:
    """Fixed-base superstructure matrices, DOF floor-major (x, y, θ per floor).

    ``M, K, C``: 24×24 (t, kN/m, kN·s/m; rotational rows in t·m², kN·m/rad, …);
    ``base_mass``: 3×3 (t, t·m²); ``R``: 24×3 rigid-body influence matrix;
    ``storey_heights``: 8 (m); ``source``: where the matrices came from.
    """

    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    base_mass: np.ndarray
    R: np.ndarray
    storey_heights: np.ndarray
    source: str

    def fixed_base_omega2(self) -> np.ndarray:
        """Sorted fixed-base eigenvalues ω² (rad²/s²)."""
        from scipy.linalg import eigh

        return np.sort(eigh(self.K, self.M, eigvals_only=True))

    def fixed_base_periods(self) -> np.ndarray:
        """Fixed-base periods (s), longest first."""
        return 2.0 * np.pi / np.sqrt(self.fixed_base_omega2())

    @property
    def total_mass(self) -> float:
        """Translational mass of floors plus base (t)."""
        return float(self.M[0::3, 0::3].trace() + self.base_mass[0, 0])


def shear_chain_stiffness(k: np.ndarray) -> np.ndarray:
    """Tridiagonal stiffness of a fixed-base shear chain with storey stiffnesses k_1..k_n."""
    n = len(k)
    K = np.zeros((n, n))
    for i in range(n):
        K[i, i] += k[i]
        if i + 1 < n:
            K[i, i] += k[i + 1]
            K[i, i + 1] = K[i + 1, i] = -k[i + 1]
    return K


def solve_shear_chain(masses: np.ndarray, omega2: np.ndarray) -> np.ndarray:
    """Storey stiffnesses whose shear chain has eigenvalues ``omega2`` (SPEC §1.2).

    Inverse eigenvalue problem: Levenberg–Marquardt (``scipy.optimize.least_squares``)
    on log k from a uniform start, residual log λ(k) − log ω², with the exact
    eigenvalue derivatives d log λ_j / d log k_i = k_i φ_jᵀ (∂K/∂k_i) φ_j / λ_j
    (mass-normalised φ). Converges to machine precision (|residual| < 1e-12).
    """
    from scipy.linalg import eigh
    from scipy.optimize import least_squares

    masses = np.asarray(masses, dtype=float)
    target = np.sort(np.asarray(omega2, dtype=float))
    n = len(masses)
    if len(target) != n:
        raise ValueError(f"need {n} eigenvalues for {n} masses, got {len(target)}")
    Mm = np.diag(masses)

    def residual(logk: np.ndarray) -> np.ndarray:
        lam = eigh(shear_chain_stiffness(np.exp(logk)), Mm, eigvals_only=True)
        return np.log(lam) - np.log(target)

    def jacobian(logk: np.ndarray) -> np.ndarray:
        k = np.exp(logk)
        lam, phi = eigh(shear_chain_stiffness(k), Mm)
        # ∂K/∂k_i touches DOF i−1 and i: φᵀ dK_i φ = (φ_i − φ_{i−1})²
        diff = phi.copy()
        diff[1:] -= phi[:-1]
        return (diff**2 * k[:, None]).T / lam[:, None]

    lam0 = eigh(shear_chain_stiffness(np.ones(n)), Mm, eigvals_only=True)
    start = np.full(n, np.log(target.mean() / lam0.mean()))
    sol = least_squares(residual, start, jac=jacobian, method="lm",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    if np.max(np.abs(sol.fun)) > 1e-12:
        raise RuntimeError(f"shear-chain inverse eigenvalue problem did not converge: {sol.message}")
    return np.exp(sol.x)


def modal_damping(M: np.ndarray, K: np.ndarray, zeta: float) -> np.ndarray:
    """C = M Φ diag(2ζω) Φᵀ M with M-normalised modes Φ (SPEC §1.2)."""
    from scipy.linalg import eigh

    lam, phi = eigh(K, M)
    omega = np.sqrt(lam)
    return M @ phi @ np.diag(2.0 * zeta * omega) @ phi.T @ M


def rigid_body_influence(n_floors: int = N_FLOORS) -> np.ndarray:
    """R (24×3): identity block per floor."""
    return np.tile(np.eye(3), (n_floors, 1))


@lru_cache(maxsize=1)
def _reconstructed() -> Superstructure:
    n = N_FLOORS
    M = np.zeros((3 * n, 3 * n))
    K = np.zeros((3 * n, 3 * n))
    C = np.zeros((3 * n, 3 * n))
    for j, (direction, masses) in enumerate(
        (("x", FLOOR_MASSES_T), ("y", FLOOR_MASSES_T), ("theta", FLOOR_INERTIAS_TM2))
    ):
        k = solve_shear_chain(masses, FIXED_BASE_OMEGA2[direction])
        Md = np.diag(masses)
        Kd = shear_chain_stiffness(k)
        Cd = modal_damping(Md, Kd, SUPERSTRUCTURE_DAMPING)
        idx = np.arange(n) * 3 + j
        M[np.ix_(idx, idx)] = Md
        K[np.ix_(idx, idx)] = Kd
        C[np.ix_(idx, idx)] = Cd
    for a in (M, K, C):
        a.setflags(write=False)
    return Superstructure(
        M=M, K=K, C=C,
        base_mass=np.diag([BASE_MASS_T, BASE_MASS_T, BASE_INERTIA_TM2]),
        R=rigid_body_influence(n),
        storey_heights=STOREY_HEIGHTS_M.copy(),
        source=PUBLISHED_LABEL,
    )


#: the structure names :func:`resolve_superstructure` accepts (besides a path)
STRUCTURE_NAMES = ("benchmark", "published")
BENCHMARK_LABEL = "the benchmark's matrices (Narasimhan et al. 2006, shipped)"
PUBLISHED_LABEL = "'published': reconstruction from published constants (SPEC §1.2)"
#: package data file of the benchmark's structure (the fields of its STRUC.mat)
SHIPPED_STRUCTURE = "benchmark_structure.npz"


def published_superstructure() -> Superstructure:
    """The ``"published"`` reconstruction (cached; ~1 ms the first time)."""
    return _reconstructed()


@lru_cache(maxsize=1)
def benchmark_superstructure() -> Superstructure:
    """The benchmark's own superstructure and base (package data, loads in ~1 ms).

    Fields of ``STRUC.mat``: M, K, C (24×24; t, kN/m, kN·s/m), m (3×3 base mass, t and
    t·m²), R (24×3), dh (8 storey heights, m); H (the bearing geometry) is shipped too.
    """
    from importlib import resources

    with resources.as_file(resources.files("mr_isolation_env") / "data" / SHIPPED_STRUCTURE) as path:
        with np.load(path) as data:
            f = {k: np.array(data[k], dtype=float) for k in data.files}
    for a in f.values():
        a.setflags(write=False)
    return Superstructure(M=f["M"], K=f["K"], C=f["C"], base_mass=f["m"], R=f["R"],
                          storey_heights=f["dh"], source=BENCHMARK_LABEL)


def load_superstructure(path: str | Path) -> Superstructure:
    """Load exact benchmark matrices from a MATLAB file in the ``STRUC.mat`` layout.

    The file holds one struct (any name; ``STRUC`` in the benchmark) with fields
    ``M, K, C`` (24×24), ``m`` (3×3 base mass), ``R`` (24×3), ``dh`` (8 storey
    heights, m) and optionally ``H``. Raises ``ValueError`` naming the file and
    field when something is missing, misshaped or non-finite.
    """
    import scipy.io

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"structure file not found: {path}")
    try:
        data = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except Exception as exc:  # scipy raises several types for corrupt files
        raise ValueError(f"{path}: not a readable MATLAB file ({exc})") from exc
    structs = [v for k, v in data.items() if not k.startswith("__") and hasattr(v, "_fieldnames")]
    if "STRUC" in data:
        s = data["STRUC"]
    elif len(structs) == 1:
        s = structs[0]
    else:
        raise ValueError(f"{path}: expected one struct with fields M, K, C, m, R, dh")
    shapes = {"M": (24, 24), "K": (24, 24), "C": (24, 24), "m": (3, 3), "R": (24, 3), "dh": (8,)}
    fields = {}
    for name, shape in shapes.items():
        if name not in getattr(s, "_fieldnames", []):
            raise ValueError(f"{path}: field {name!r} missing (need {', '.join(shapes)})")
        arr = np.asarray(getattr(s, name), dtype=float)
        if arr.shape != shape:
            raise ValueError(f"{path}: field {name!r} has shape {arr.shape}, expected {shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{path}: field {name!r} has non-finite entries")
        fields[name] = arr
    if np.any(fields["dh"] <= 0):
        raise ValueError(f"{path}: field 'dh' must hold positive storey heights")
    return Superstructure(
        M=fields["M"], K=fields["K"], C=fields["C"], base_mass=fields["m"],
        R=fields["R"], storey_heights=fields["dh"], source=str(path),
    )


def resolve_superstructure(structure: "str | Path | Superstructure" = "benchmark") -> Superstructure:
    """``"benchmark"`` (the shipped matrices, default), ``"published"`` (the
    reconstruction) or a path to a ``STRUC.mat``-layout file.

    Raises ``ValueError`` for an unknown name (listing the valid ones),
    ``FileNotFoundError``/``ValueError`` for a missing or malformed file.
    """
    if isinstance(structure, Superstructure):
        return structure
    name = str(structure)
    if name == "benchmark":
        return benchmark_superstructure()
    if name == "published":
        return published_superstructure()
    path = Path(name).expanduser()
    if name and (path.suffix.lower() == ".mat" or path.is_file()):
        return load_superstructure(path)
    raise ValueError(f"unknown structure {name!r}; valid: {', '.join(map(repr, STRUCTURE_NAMES))} "
                     "or the path of a .mat file in the STRUC.mat layout")
