"""Time integration: exact linear part, sub-step convergence, a tight reference (SPEC §9)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from mr_isolation_env.criteria.indices import criteria
from mr_isolation_env.sim.reference import device_forces, reference_constant_voltage
from mr_isolation_env.sim.simulation import DT, simulate, uncontrolled_response

from .conftest import BENCH_NAMES


def test_linear_part_agrees_with_lsim(exact_model, bench_ground):
    g = bench_ground("El Centro", "FP-x/FN-y")
    unc = exact_model.uncontrolled()
    h = simulate(unc, g)
    A, Bg, _ = unc.continuous
    C = unc.output_matrices["base"][:3]
    t = np.arange(len(g)) * DT
    _, y, _ = signal.lsim((A, Bg, C, np.zeros((3, 2))), g, t)
    err = np.abs(y - h["base"][:, :3]).max()
    assert err < 2e-5, err


@pytest.mark.parametrize("v", [0.0, 1.0])
@pytest.mark.parametrize("coarse", [4, 2], ids=["n_sub 4 vs 8 (default)", "n_sub 2 vs 4 (--n-sub 2)"])
def test_halving_substep_changes_passive_J_below_half_percent(exact_model, bench_ground, v, coarse):
    for name in BENCH_NAMES:
        g = bench_ground(name, "FP-x/FN-y")
        J = []
        for n_sub in (coarse, 2 * coarse):
            unc = uncontrolled_response(exact_model, g, n_sub=n_sub)
            h = simulate(exact_model, g, lambda obs: np.full(16, v), n_sub=n_sub)
            J.append(np.array(list(criteria(h, unc).values())))
        rel = np.abs(J[1] / J[0] - 1)
        assert rel.max() < 0.005, (name, v, rel.round(5))


@pytest.fixture(scope="module")
def el_centro_reference(exact_model, bench_ground):
    """El Centro FP-y/FN-x, first 12 s (the strong motion), and its solve_ivp solution."""
    g = bench_ground("El Centro", "FP-y/FN-x")
    n = int(12.0 / DT) + 1
    g = np.ascontiguousarray(g[:n])
    sol = reference_constant_voltage(exact_model, g, (n - 1) * DT)
    assert sol.success
    return g, sol


#: error of the sub-stepped scheme against the reference, measured (force history, % of
#: its peak): n_sub 8: 0.011, 4: 0.059, 2: 0.27, 1: 0.80 — second order
@pytest.mark.parametrize("n_sub", [4, 2])
def test_reference_solution_passive_on(exact_model, el_centro_reference, n_sub):
    """Sub-stepped scheme vs solve_ivp: the default and the coarser documented option."""
    g, sol = el_centro_reference
    h = simulate(exact_model, g, lambda obs: np.ones(16), n_sub=n_sub)
    base_ref = sol.y[24:27].T
    base = h["base"][:, :3]
    # peak base displacement and its history within 1 %
    assert np.abs(base[:, :2]).max() == pytest.approx(np.abs(base_ref[:, :2]).max(), rel=0.01)
    err = np.abs(base - base_ref)[:, :2].max() / np.abs(base_ref[:, :2]).max()
    assert err < 0.01, err
    # device resisting forces from the reference states
    r_ref = device_forces(exact_model, sol.y)
    f = -h["force"].T
    assert np.abs(f).max() == pytest.approx(np.abs(r_ref).max(), rel=0.01)
    assert np.abs(f - r_ref).max() / np.abs(r_ref).max() < 0.01
