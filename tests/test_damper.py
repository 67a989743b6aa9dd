"""Damper: Table 2.4 sanity values, bounded w, loop shape of thesis fig. 2.13 (SPEC §2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mr_isolation_env.plant.damper import (
    DamperParameters,
    advance_w,
    driver_lag,
    kappa_w,
    run_constant_voltage,
    voltage_functions,
)

P = DamperParameters.thesis().values


def test_kappa_w_sanity_values():
    np.testing.assert_allclose(kappa_w(0.0), 55.38, rtol=1e-12)
    np.testing.assert_allclose(kappa_w(0.3), 623.9, rtol=2e-4)
    np.testing.assert_allclose(kappa_w(0.7), 989.9, rtol=2e-3)  # 988.77 (segment 2) vs 989.97 (3)
    np.testing.assert_allclose(kappa_w(0.7 + 1e-9), 989.97, rtol=1e-4)
    np.testing.assert_allclose(kappa_w(1.0), 1068.28, rtol=1e-9)


def test_other_voltage_functions():
    f = voltage_functions(np.array([0.0, 1.0]))
    np.testing.assert_allclose(f["kappa_x"], 207.0)
    np.testing.assert_allclose(f["kappa_xdot"], [89.64, 381.64])
    np.testing.assert_allclose(f["n"], [1.46, 1.44 + 0.02 * np.exp(-13)])
    np.testing.assert_allclose(f["rho"], [648.95 - 3.86, 648.95 - 3.86 * np.exp(-14)])
    np.testing.assert_allclose(f["sigma"], [0.769, 0.76 + 0.009 * np.exp(-14)])


def _sine(v: float, amp: float = 0.5, freq: float = 0.25, cycles: int = 3, dt: float = 5e-4):
    t = np.arange(0.0, cycles / freq + dt / 2, dt)
    d = amp * np.sin(2 * np.pi * freq * t)
    vel = amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t)
    r, w = run_constant_voltage(d, dt, v, velocity=vel)
    return t, d, vel, r, w


@pytest.mark.parametrize("v, peak", [(0.0, 181.0), (1.0, 1385.0)])
def test_peak_force_under_half_metre_sinusoid(v, peak):
    t, d, vel, r, w = _sine(v)
    steady = t > 1 / 0.25  # after the first cycle
    np.testing.assert_allclose(np.abs(r[steady]).max(), peak, rtol=0.01)


@pytest.mark.parametrize("v", [0.0, 1.0])
def test_loop_shape_fig_2_13(v, tmp_path):
    """Force–displacement slope κ_x and the plastic branch F − κ_x d = κ_ẋ ḋ ± κ_w."""
    t, d, vel, r, w = _sine(v)
    steady = t > 4.0
    f = voltage_functions(v)
    # plastic (saturated) branch: w = ±1 once past ~4/ρ of stroke since reversal
    plastic = steady & (np.abs(w) > 1 - 1e-6)
    assert plastic[steady].mean() > 0.9
    fn = r - 207.0 * d
    resid = fn[plastic] - f["kappa_xdot"] * vel[plastic] - f["kappa_w"] * np.sign(vel[plastic])
    assert np.abs(resid).max() < 2e-6 * f["kappa_w"]
    # secant slope of the loop between the turning points ≈ κ_x + (κ_w jump) / stroke
    top, bottom = np.argmax(np.where(steady, d, -np.inf)), np.argmin(np.where(steady, d, np.inf))
    slope = (r[top] - r[bottom]) / (d[top] - d[bottom])
    assert slope == pytest.approx(207.0 + f["kappa_w"] / 0.5, rel=1e-3)
    # the loop is dissipative: ∮ r dd > 0 equals the area of the hysteresis loop
    cycle = (t >= 4.0) & (t <= 8.0)
    energy = np.trapezoid(r[cycle] * vel[cycle], t[cycle])
    assert energy > 4 * f["kappa_w"] * 0.5 * 0.95


def test_loop_figure_saved(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from mr_isolation_env.envs.rendering import damper_loops_figure, save_figure

    out = save_figure(damper_loops_figure(), tmp_path / "loops.png")
    assert out.stat().st_size > 10_000


@settings(max_examples=200, deadline=None)
@given(w0=st.floats(-1, 1), dd=st.floats(-0.2, 0.2), v=st.floats(0, 1.5))
def test_w_stays_bounded(w0, dd, v):
    w = advance_w(w0, dd, v, P, 0.05)
    assert abs(w) <= 1 + 1e-6
    # monotone in the stroke direction (dw/dd ≥ 0 for σ ≥ 1/2)
    assert (w - w0) * dd >= -1e-12


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_w_bounded_random_histories(seed):
    rng = np.random.default_rng(seed)
    d = np.cumsum(rng.normal(0, 0.01, 2000))
    v = rng.uniform(0, 1, 2000)
    r, w = run_constant_voltage(d, 0.005, v)
    assert np.all(np.abs(w) <= 1 + 1e-6) and np.all(np.isfinite(r))


def test_rk4_step_converged():
    """Halving the RK4 bound ρ|Δd| changes w by < 5e-5 (order reduced by |w|^n at w = 0)."""
    rng = np.random.default_rng(1)
    d = np.cumsum(rng.normal(0, 0.002, 3000))
    _, w1 = run_constant_voltage(d, 0.005, 0.4, w_step=0.05)
    _, w2 = run_constant_voltage(d, 0.005, 0.4, w_step=0.025)
    assert np.abs(w1 - w2).max() < 5e-5


def test_driver_lag_exact():
    u = driver_lag(0.0, 1.0, 0.02, eta=50.0)
    np.testing.assert_allclose(u, 1 - np.exp(-1.0))


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="25 values"):
        DamperParameters(np.ones(3))
    bad = P.copy()
    bad[9] = 0.3  # σ < 1/2
    with pytest.raises(ValueError, match="σ"):
        DamperParameters(bad)
    with pytest.raises(ValueError, match="eta"):
        DamperParameters(P, eta=-1.0)
    with pytest.raises(ValueError, match="at least 2 samples"):
        run_constant_voltage(np.zeros(1), 0.01, 0.0)


def _fine_reference(w0, dd, rho, sig, n, x_step):
    from numba import njit

    from mr_isolation_env.plant.damper import _dw_dd

    @njit
    def run(w0, dd):
        out = np.empty_like(w0)
        for i in range(w0.shape[0]):
            d = dd[i]
            s = 1.0 if d > 0 else -1.0
            steps = int(np.ceil(abs(d) * rho / x_step))
            hs, w = d / steps, w0[i]
            for _ in range(steps):
                k1 = _dw_dd(w, s, rho, sig, n)
                k2 = _dw_dd(w + 0.5 * hs * k1, s, rho, sig, n)
                k3 = _dw_dd(w + 0.5 * hs * k2, s, rho, sig, n)
                k4 = _dw_dd(w + hs * k3, s, rho, sig, n)
                w = min(1.0, max(-1.0, w + hs * (k1 + 2 * k2 + 2 * k3 + k4) / 6))
            out[i] = w
        return out

    return run(w0, dd)


def test_w_update_against_fine_reference():
    """One stroke update (all shortcuts: saturation, closed form, Taylor, RK4) against RK4
    with a 2500× smaller step, over random starts and strokes ρ|Δd| ∈ [1e-4, 1], half of
    them starting within 0.05 of w = 0 where |w|^n is least smooth."""
    from mr_isolation_env.plant.damper import advance_w_params

    rho, sig, n = 648.95, 0.76, 1.45
    rng = np.random.default_rng(1)
    m = 2000
    w0 = np.r_[rng.uniform(-1, 1, m), rng.uniform(-0.05, 0.05, m)]
    x = 10 ** rng.uniform(-4, 0, 2 * m)
    dd = rng.choice([-1.0, 1.0], 2 * m) * x / rho
    ref = _fine_reference(w0, dd, rho, sig, n, 2e-5)
    err = np.abs(np.array([advance_w_params(a, d, rho, sig, n, 0.05) for a, d in zip(w0, dd)]) - ref)
    # measured: max 7.7e-6 (strokes through w = 0), mean 3.6e-7
    assert err.max() < 2e-5 and err.mean() < 1e-6, (err.max(), err.mean())
