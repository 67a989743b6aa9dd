"""Why the 'published' shear-chain reconstruction over-predicts drift (docs/physics.md).

1. Solves the per-direction inverse eigenvalue problem of SPEC §1.2 from many random
   starts and lists the distinct real solutions: every one has a soft storey.
2. With the benchmark's matrices (shipped in the package),
   prints the exact model's equivalent storey stiffness V_i/Δ_i under a mass-proportional
   load and the eigenvalues of its stiffness restricted to nearest-storey (shear-chain)
   terms: the exact structure is not a shear chain.

    python benchmarks/reconstruction_study.py [starts]
"""
import sys
from pathlib import Path

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import least_squares

from mr_isolation_env.plant import building as b

DIRECTIONS = (("x", b.FLOOR_MASSES_T, 1e6), ("y", b.FLOOR_MASSES_T, 1e6),
              ("theta", b.FLOOR_INERTIAS_TM2, 1e9))


def branches(masses, omega2, starts, rng):
    target = np.sort(omega2)
    Mm = np.diag(masses)

    def residual(logk):
        lam = eigh(b.shear_chain_stiffness(np.exp(np.clip(logk, 0, 45))), Mm, eigvals_only=True)
        return np.log(np.maximum(lam, 1e-300)) - np.log(target)

    base = np.log(b.solve_shear_chain(masses, omega2).mean())
    found = []
    for _ in range(starts):
        sol = least_squares(residual, base + rng.uniform(-3, 3, len(masses)), method="lm",
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        k = np.exp(sol.x)
        if np.max(np.abs(sol.fun)) < 1e-9 and not any(np.allclose(k, q, rtol=1e-6) for q in found):
            found.append(k)
    return found


def main(starts: int = 300) -> None:
    rng = np.random.default_rng(0)
    np.set_printoptions(precision=2, suppress=True, linewidth=120)
    for name, masses, unit in DIRECTIONS:
        sols = branches(masses, b.FIXED_BASE_OMEGA2[name], starts, rng)
        ratio = [k.min() / np.median(k) for k in sols]
        print(f"{name}: {len(sols)} distinct shear chains from {starts} starts; softest storey / "
              f"median storey: {min(ratio):.2f} – {max(ratio):.2f}")
        print(f"  spec's solution (uniform start), ×{unit:.0e}: {b.solve_shear_chain(masses, b.FIXED_BASE_OMEGA2[name]) / unit}")
    S = b.benchmark_superstructure()
    for j, (name, _, unit) in enumerate(DIRECTIONS):
        K, M = S.K[j::3, j::3], S.M[j::3, j::3]
        f = np.zeros(24)
        f[j::3] = np.diag(M)
        u = np.linalg.solve(S.K, f)[j::3]
        k_eq = np.cumsum(f[j::3][::-1])[::-1] / np.diff(np.r_[0.0, u])
        tri = np.triu(np.tril(K, 1), -1)
        print(f"benchmark {name}: equivalent storey stiffness ×{unit:.0e}: {k_eq / unit}")
        print(f"  lowest eigenvalue of its nearest-storey part: {eigh(tri, M, eigvals_only=True)[0]:.0f} "
              f"(full block: {eigh(K, M, eigvals_only=True)[0]:.1f})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 300)
