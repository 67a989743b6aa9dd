"""Time integration: exact linear part, sub-step convergence, a tight reference (SPEC §9)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

from mr_isolation_env.criteria.indices import criteria
from mr_isolation_env.plant.damper import _kw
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
def test_halving_substep_changes_passive_J_below_half_percent(exact_model, bench_ground, v):
    for name in BENCH_NAMES:
        g = bench_ground(name, "FP-x/FN-y")
        J = []
        for n_sub in (4, 8):
            unc = uncontrolled_response(exact_model, g, n_sub=n_sub)
            h = simulate(exact_model, g, lambda obs: np.full(16, v), n_sub=n_sub)
            J.append(np.array(list(criteria(h, unc).values())))
        rel = np.abs(J[1] / J[0] - 1)
        assert rel.max() < 0.005, (name, v, rel.round(5))


def _reference_passive_on(model, g, t_end):
    """solve_ivp (DOP853, rtol 1e-9) of the 54 states + 16 w + 16 voltages, SPEC §9."""
    A, Bg, Bf = model.continuous
    P = model.P
    p = model.damper.values
    eta = model.damper.eta
    t_g = np.arange(len(g)) * DT

    def params(u):
        kxd = p[1] + p[2] * u
        n = p[3] + p[4] * np.exp(-p[5] * u)
        rho = p[6] + p[7] * np.exp(-p[8] * u)
        sig = p[9] + p[10] * np.exp(-p[11] * u)
        kw = np.array([_kw(float(x), p) for x in u])
        return kxd, n, rho, sig, kw

    def rhs(t, x):
        z, w, u = x[:54], x[54:70], x[70:86]
        d, dv = P @ z[24:27], P @ z[51:54]
        kxd, n, rho, sig, kw = params(u)
        r = p[0] * d + kxd * dv + kw * w
        ag = np.array([np.interp(t, t_g, g[:, 0]), np.interp(t, t_g, g[:, 1])])
        dz = A @ z + Bg @ ag + Bf @ (-P.T @ r)
        aw = np.abs(w)
        dw = rho * (dv - sig * np.abs(dv) * aw ** (n - 1) * w + (sig - 1) * dv * aw**n)
        du = -eta * (u - 1.0)
        return np.concatenate([dz, dw, du])

    t_eval = np.arange(0, t_end + DT / 2, DT)
    sol = solve_ivp(rhs, (0, t_eval[-1]), np.zeros(86), method="DOP853", t_eval=t_eval,
                    rtol=1e-9, atol=1e-11, max_step=DT)
    return sol


def test_reference_solution_passive_on(exact_model, bench_ground):
    """Sub-stepped scheme vs solve_ivp on El Centro (first 12 s: the strong motion)."""
    g = bench_ground("El Centro", "FP-y/FN-x")
    n = int(12.0 / DT) + 1
    g = np.ascontiguousarray(g[:n])
    h = simulate(exact_model, g, lambda obs: np.ones(16))
    sol = _reference_passive_on(exact_model, g, (n - 1) * DT)
    assert sol.success
    base_ref = sol.y[24:27].T
    base = h["base"][:, :3]
    # peak base displacement and its history within 1 %
    assert np.abs(base[:, :2]).max() == pytest.approx(np.abs(base_ref[:, :2]).max(), rel=0.01)
    err = np.abs(base - base_ref)[:, :2].max() / np.abs(base_ref[:, :2]).max()
    assert err < 0.01, err
    # device resisting forces from the reference states
    P, p = exact_model.P, exact_model.damper.values
    d, dv = P @ sol.y[24:27], P @ sol.y[51:54]
    w, u = sol.y[54:70], sol.y[70:86]
    kw = np.vectorize(lambda x: _kw(float(x), p))(u)
    r_ref = p[0] * d + (p[1] + p[2] * u) * dv + kw * w
    f = -h["force"].T
    assert np.abs(f).max() == pytest.approx(np.abs(r_ref).max(), rel=0.01)
    assert np.abs(f - r_ref).max() / np.abs(r_ref).max() < 0.01
