"""Building: published constants, reconstruction, exact loader, geometry (SPEC §1)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import eigh

from mr_isolation_env.plant.building import (
    BEARING_XY_M,
    FIXED_BASE_OMEGA2,
    FLOOR_MASSES_T,
    bearing_geometry_matrix,
    load_superstructure,
    published_superstructure,
    resolve_superstructure,
    shear_chain_stiffness,
    solve_shear_chain,
)
from mr_isolation_env.plant.model import BuildingModel


def test_reconstruction_periods_match_published_to_1e_6():
    s = published_superstructure()
    got = s.fixed_base_omega2()
    want = np.sort(np.concatenate(list(FIXED_BASE_OMEGA2.values())))
    np.testing.assert_allclose(got, want, rtol=1e-6)
    # first periods per direction (SPEC §1.1): x 0.892 s, y 0.775 s, θ 0.658 s
    periods = sorted(s.fixed_base_periods()[:3], reverse=True)
    np.testing.assert_allclose(periods, [0.892, 0.775, 0.658], atol=1e-3)


def test_reconstruction_is_uncoupled_with_5_percent_damping():
    s = published_superstructure()
    lam, phi = eigh(s.K, s.M)
    zeta = np.diag(phi.T @ s.C @ phi) / (2 * np.sqrt(lam))
    np.testing.assert_allclose(zeta, 0.05, rtol=1e-9)
    # x DOF do not couple to y or θ DOF
    assert np.all(s.K[0::3, 1::3] == 0) and np.all(s.K[0::3, 2::3] == 0)
    np.testing.assert_allclose(s.total_mass, 20704.73, rtol=1e-9)


def test_shear_chain_solver_recovers_known_stiffnesses():
    k_true = np.array([3.0, 2.5, 2.2, 2.0, 1.7, 1.5, 1.2, 1.0]) * 1e6
    lam = eigh(shear_chain_stiffness(k_true), np.diag(FLOOR_MASSES_T), eigvals_only=True)
    k = solve_shear_chain(FLOOR_MASSES_T, lam)
    lam2 = eigh(shear_chain_stiffness(k), np.diag(FLOOR_MASSES_T), eigvals_only=True)
    np.testing.assert_allclose(lam2, lam, rtol=1e-10)


def test_reconstruction_is_cheap_once_cached():
    import time

    published_superstructure()
    t = time.perf_counter()
    for _ in range(100):
        published_superstructure()
    assert time.perf_counter() - t < 0.01


def test_bearing_geometry_and_isolated_period():
    H = bearing_geometry_matrix()
    assert H[0, 0] == 92 and H[1, 1] == 92
    m = BuildingModel(superstructure=published_superstructure())
    summary = m.summary()
    # SPEC §1.3: isolated period ≈ 3.1 s, damping ≈ 3 %
    assert 3.0 < summary["isolated_period_s"] < 3.2
    assert all(0.02 < z < 0.04 for z in summary["isolated_damping"][:2])
    assert len(BEARING_XY_M) == 92


def test_exact_loader_reads_benchmark_file(exact_structure):
    s = exact_structure
    assert s.M.shape == (24, 24) and s.R.shape == (24, 3)
    np.testing.assert_allclose(np.diag(s.base_mass), [3565.73, 3565.73, 2706868.0])
    np.testing.assert_allclose(s.storey_heights, [4.42] * 4 + [3.66] * 4)
    np.testing.assert_allclose(np.diag(s.M)[0::3], FLOOR_MASSES_T)
    # the benchmark's own H equals the one from the published bearing coordinates
    from importlib import resources

    with np.load(resources.files("mr_isolation_env") / "data" / "benchmark_structure.npz") as raw:
        np.testing.assert_allclose(bearing_geometry_matrix(), raw["H"], rtol=1e-6, atol=1e-6)
    # the exact model is coupled: its first periods differ from the published per-direction
    # values by ~1 % (0.897 s vs 0.892 s): record the fact so a loader mix-up shows
    np.testing.assert_allclose(s.fixed_base_omega2()[0], 49.03, rtol=2e-3)


def test_resolve_names_and_paths(exact_structure, tmp_path):
    assert resolve_superstructure() is resolve_superstructure("benchmark") is exact_structure
    assert "published" in resolve_superstructure("published").source
    # a path in the STRUC.mat layout still works: the shipped matrices written out and read back
    import scipy.io

    s = exact_structure
    path = tmp_path / "STRUC.mat"
    scipy.io.savemat(path, {"STRUC": {"M": s.M, "K": s.K, "C": s.C, "m": s.base_mass, "R": s.R,
                                      "dh": s.storey_heights}})
    back = resolve_superstructure(str(path))
    np.testing.assert_array_equal(back.K, s.K)
    np.testing.assert_array_equal(back.base_mass, s.base_mass)


@pytest.mark.parametrize("bad", ["exact", "embedded", "benchmarks", ""])
def test_unknown_structure_lists_valid_names(bad):
    with pytest.raises(ValueError) as e:
        resolve_superstructure(bad)
    assert repr(bad) in str(e.value) and "'benchmark'" in str(e.value) and "'published'" in str(e.value)


def test_loader_errors_name_file_and_field(tmp_path):
    import scipy.io

    bad = tmp_path / "bad.mat"
    scipy.io.savemat(bad, {"STRUC": {"M": np.eye(24), "K": np.eye(24), "C": np.eye(24),
                                     "m": np.eye(3), "R": np.zeros((24, 3))}})
    with pytest.raises(ValueError, match=r"bad\.mat.*'dh' missing"):
        load_superstructure(bad)
    scipy.io.savemat(bad, {"STRUC": {"M": np.eye(23), "K": np.eye(24), "C": np.eye(24),
                                     "m": np.eye(3), "R": np.zeros((24, 3)), "dh": np.ones(8)}})
    with pytest.raises(ValueError, match=r"'M' has shape \(23, 23\)"):
        load_superstructure(bad)
    (tmp_path / "junk.mat").write_text("not a mat file")
    with pytest.raises(ValueError, match="junk.mat"):
        load_superstructure(tmp_path / "junk.mat")
    with pytest.raises(FileNotFoundError):
        load_superstructure(tmp_path / "missing.mat")
