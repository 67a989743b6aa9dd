"""Tests of the MR-damper identification (SPEC §8; thesis ch. 2, appendix A)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mr_isolation_env.plant import damper as D
from mr_isolation_env import identification as I

PARAMS = ("kappa_x", "kappa_xdot", "kappa_w", "rho", "n", "sigma")


@pytest.fixture(scope="module")
def sweep() -> pd.DataFrame:
    return I.identify_sweep()


@pytest.fixture(scope="module")
def sweep_two_term() -> pd.DataFrame:
    return I.identify_sweep(model="two_term")


@pytest.fixture(scope="module")
def history() -> I.History:
    return I.synthetic_history(seed=7)


def rel_err(df: pd.DataFrame) -> dict[str, np.ndarray]:
    ref = D.voltage_functions(df["v"].to_numpy())
    return {k: df[k].to_numpy() / np.asarray(ref[k]) - 1.0 for k in PARAMS}


# --------------------------------------------------------------------------- recovery
def test_sweep_shape(sweep):
    assert list(sweep.columns) == ["v", "kappa_x", "kappa_xdot", "kappa_w", "rho", "n", "sigma"]
    assert np.allclose(sweep["v"], np.arange(0, 1.0001, 0.05))


def test_recovers_model_parameters_within_1_percent(sweep):
    errs = rel_err(sweep)
    for k, e in errs.items():
        assert np.max(np.abs(e)) < 0.01, (k, e)
    # the regressions are exact; the derivative steps are good to a few 1e-4
    for k in ("kappa_x", "kappa_xdot", "kappa_w"):
        assert np.max(np.abs(errs[k])) < 1e-8, k
    for k in ("rho", "n", "sigma"):
        assert np.max(np.abs(errs[k])) < 1e-3, k


def test_matches_thesis_table_2_3(sweep):
    dev = I.compare_with_table(sweep)
    assert len(dev) == 21
    assert dev.loc[np.isclose(dev["v"], 0.55), "kappa_xdot"].isna().all()  # misprint skipped
    assert np.nanmax(np.abs(dev["kappa_x"])) < 1e-6
    for k in ("kappa_xdot", "kappa_w", "rho", "n", "sigma"):
        assert np.nanmax(np.abs(dev[k])) < 0.03, (k, dev[k].abs().max())


def test_thesis_table_misprint_is_off_the_line():
    t = I.thesis_table_2_3()
    line = np.polyval(np.polyfit(t["v"].drop(11), t["kappa_xdot"].drop(11), 1), 0.55)
    assert abs(line - 250.24) < 0.05 and abs(t["kappa_xdot"][11] - 205.25) < 1e-9


def test_with_two_percent_noise(sweep):
    noisy = I.identify_sweep(noise=0.02, seed=11)
    errs = rel_err(noisy)
    for k in ("kappa_x", "kappa_xdot", "kappa_w"):
        assert np.max(np.abs(errs[k])) < 0.03, (k, np.max(np.abs(errs[k])))
    assert np.all(np.isfinite(noisy.to_numpy()))


def test_identification_of_other_device():
    p = D.THESIS_PARAMETERS.copy()
    p[0], p[6], p[9] = 120.0, 400.0, 0.9  # softer spring, slower yield, other σ
    dev = I.ModelDevice(D.DamperParameters(p))
    rec = I.identify_at_voltage(0.4, dev)
    ref = D.voltage_functions(0.4, p)
    for k in PARAMS:
        assert getattr(rec, k) == pytest.approx(float(ref[k]), rel=0.01), k


def test_explicit_thesis_style_design_points():
    r = I.run_identification(0.0)
    st = r.steps
    design = I.DesignPoints(x1=st.x_star + 0.2e-3, x2=0.04, x3=st.x_min + 0.1e-3)
    rec = I.run_identification(0.0, design=design).record
    ref = D.voltage_functions(0.0)
    for k in ("rho", "n", "sigma"):
        assert getattr(rec, k) == pytest.approx(float(ref[k]), rel=0.01), k


def test_a10_consistency_and_wbar_bounds():
    r = I.run_identification(0.7)
    assert r.steps.kappa_w_a10 == pytest.approx(r.steps.kappa_w, rel=1e-6)
    assert np.all(np.abs(r.steps.w_bar) <= 1 + 1e-6)
    assert r.steps.w_bar[0] < -0.999 and r.steps.w_bar[-1] > 0.999


# --------------------------------------------------------------------------- κ_x check
@pytest.mark.parametrize("factor, diagnosis", [(0.9, "under"), (1.0, "good"), (1.1, "over")])
def test_kappa_x_diagnosis(factor, diagnosis):
    s = I.sinusoid()
    f = I.ModelDevice()(s.displacement, s.velocity, s.dt, 0.3)
    chk = I.plastic_branch_separation(s.displacement, s.velocity, f, 207.0 * factor)
    assert chk.diagnosis == diagnosis
    assert np.sign(chk.separation) == {"under": 1, "good": np.sign(chk.separation), "over": -1}[diagnosis]
    assert chk.implied_kappa_x == pytest.approx(207.0, rel=1e-6)


def test_kappa_x_estimate_from_main_diameter():
    s = I.sinusoid()
    f = I.ModelDevice()(s.displacement, s.velocity, s.dt, 0.0)
    est = I.estimate_kappa_x(s.displacement, s.velocity, f)
    assert est.initial_slope == pytest.approx(207.0, rel=1e-6)
    assert est.kappa_x == pytest.approx(207.0, rel=1e-9)
    assert est.check.diagnosis == "good"


# --------------------------------------------------------------------------- fits, ε
def test_refit_voltage_functions_and_epsilon(sweep, sweep_two_term, history):
    params = I.fit_voltage_functions(sweep)
    assert isinstance(params, D.DamperParameters)
    assert np.max(np.abs(I.fit_residuals(sweep, params)[list(PARAMS)].to_numpy())) < 0.01
    ref = D.DamperParameters.thesis()
    ext = I.compare_models(ref, params, history)
    two = I.compare_models(ref, I.fit_two_term(sweep_two_term), history)
    print(f"\nε extended = {ext.epsilon:.4%}, ε two-term = {two.epsilon:.4%}")
    assert ext.epsilon < 0.02
    assert two.epsilon > 2 * ext.epsilon


def test_fixed_decays_like_thesis(sweep):
    params = I.fit_voltage_functions(sweep, decays={"n": 13, "rho": 14, "sigma": 14},
                                     kw_exponent=1.15)
    v = params.values
    assert v[5] == 13 and v[8] == 14 and v[11] == 14 and v[16] == 1.15
    assert v[0] == pytest.approx(207.0) and v[1] == pytest.approx(89.64) and v[2] == pytest.approx(292.0)


def test_generic_kernel_matches_damper_model(history):
    f_ref, w_ref = D.run_constant_voltage(history.displacement, history.dt, history.voltage,
                                          velocity=history.velocity)
    f, w = I.simulate_bouc_wen(history.displacement, history.dt, history.voltage,
                               lambda v: D.voltage_functions(v), velocity=history.velocity)
    assert np.allclose(f, f_ref, rtol=1e-12, atol=1e-9)
    assert np.all(np.abs(w) <= 1.0)


def test_two_term_model_simulation(history):
    f, w = I.simulate_two_term(history.displacement, history.dt, history.voltage,
                               velocity=history.velocity)
    assert np.all(np.abs(w) <= 1.0) and np.all(np.isfinite(f))
    dev = I.TwoTermDevice()
    assert np.allclose(dev(history.displacement, history.velocity, history.dt, history.voltage), f)
    # the thesis's own two-term functions (eq. 2.24–2.28) are finite and valid
    fv = I.THESIS_TWO_TERM.voltage_functions(np.linspace(0, 1, 11))
    assert np.all(fv["kappa_x"] == 0) and np.all(fv["sigma"] >= 0.5)


def test_validation_error_definition():
    a = np.array([1.0, -2.0, 3.0])
    assert I.validation_error(a, a) == 0.0
    assert I.validation_error(a, np.zeros(3)) == pytest.approx(1.0)
    assert I.validation_error(a, a * 1.1) == pytest.approx(0.1)


def test_synthetic_history_properties(history):
    assert np.max(np.abs(history.displacement)) == pytest.approx(0.3)
    assert history.voltage.min() >= 0 and history.voltage.max() <= 1
    assert np.std(history.voltage) > 0.2  # fluctuating
    assert len(history.t) == len(history.voltage) == len(history.velocity)


def test_model_force_accepts_callable_and_caller_history(history):
    h = I.make_history(history.displacement, history.velocity, history.voltage, history.dt)
    dev = I.ModelDevice()
    f1 = I.model_force(dev, h.displacement, h.velocity, h.voltage, h.dt)
    f2 = I.model_force(D.DamperParameters.thesis(), h.displacement, h.velocity, h.voltage, h.dt)
    assert np.array_equal(f1, f2)


# --------------------------------------------------------------------------- excitations
def test_t_wave_shape():
    w = I.t_wave(loading_fraction=0.3)
    x, xd = w.displacement, w.velocity
    assert x.min() == pytest.approx(-I.excitation.TWAVE_AMPLITUDE)
    assert x.max() == pytest.approx(I.excitation.TWAVE_AMPLITUDE)
    sl = I.last_loading_phase(x)
    assert np.all(np.diff(x[sl]) > 0)
    assert np.allclose(np.gradient(x, w.dt)[1:-1], xd[1:-1], atol=1e-3 * np.max(np.abs(xd)))
    assert (sl.stop - 1 - sl.start) * w.dt == pytest.approx(0.3 * I.excitation.TWAVE_PERIOD, abs=2 * w.dt)


def test_asymmetric_t_wave_identification():
    rec = I.identify_at_voltage(0.2, wave_excitation=I.t_wave(loading_fraction=0.35))
    ref = D.voltage_functions(0.2)
    for k in PARAMS:
        assert getattr(rec, k) == pytest.approx(float(ref[k]), rel=0.01), k


# --------------------------------------------------------------------------- degenerate inputs
def test_too_small_twave_amplitude():
    with pytest.raises(ValueError, match="amplitude"):
        I.identify_at_voltage(0.5, wave_excitation=I.t_wave(amplitude=0.005))
    with pytest.raises(ValueError, match="plastic branch"):
        I.identify_at_voltage(0.5, wave_excitation=I.t_wave(amplitude=0.001))


def test_too_small_sine_amplitude():
    with pytest.raises(ValueError, match="amplitude"):
        I.identify_at_voltage(0.5, sine_excitation=I.sinusoid(amplitude=0.01))


def test_constant_signals():
    n = 2000
    with pytest.raises(ValueError, match="constant"):
        I.appendix_a_steps(np.zeros(n), np.zeros(n), np.ones(n))
    w = I.t_wave()
    with pytest.raises(ValueError, match="constant"):
        I.appendix_a_steps(w.displacement, w.velocity, np.full(len(w), 3.0))
    with pytest.raises(ValueError, match="constant"):
        I.estimate_kappa_x(np.ones(n), np.zeros(n), np.arange(n, dtype=float))


def test_mismatched_lengths():
    w = I.t_wave()
    f = I.ModelDevice()(w.displacement, w.velocity, w.dt, 0.0)
    with pytest.raises(ValueError, match="mismatched"):
        I.appendix_a_steps(w.displacement, w.velocity[:-1], f)
    with pytest.raises(ValueError, match="mismatched"):
        I.estimate_kappa_x(w.displacement[:-5], w.velocity, f)
    with pytest.raises(ValueError, match="mismatched"):
        I.validation_error(np.ones(5), np.ones(4))
    with pytest.raises(ValueError, match="mismatched"):
        I.make_history(np.ones(5), np.ones(5), np.ones(4), 0.01)


def test_non_finite_data():
    w = I.t_wave()
    f = I.ModelDevice()(w.displacement, w.velocity, w.dt, 0.0)
    f[100] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        I.appendix_a_steps(w.displacement, w.velocity, f)
    x = w.displacement.copy()
    x[5] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        I.estimate_kappa_x(x, w.velocity, f)
    with pytest.raises(ValueError, match="non-finite"):
        I.validation_error(np.array([1.0, np.nan]), np.ones(2))


def test_other_bad_arguments(sweep):
    with pytest.raises(ValueError, match="voltage"):
        I.identify_at_voltage(-0.1)
    with pytest.raises(ValueError, match="voltages"):
        I.identify_sweep([])
    with pytest.raises(ValueError, match="zero"):
        I.validation_error(np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="segment"):
        I.fit_voltage_functions(sweep[sweep["v"] <= 0.6])
    with pytest.raises(ValueError, match="columns"):
        I.fit_voltage_functions(sweep.drop(columns="rho"))
    with pytest.raises(ValueError, match="model"):
        I.identify_at_voltage(0.0, model="three_term")
    with pytest.raises(ValueError, match="amplitude"):
        I.t_wave(amplitude=0.0)


# --------------------------------------------------------------------------- CLI implementation
def test_identify_command_formats(tmp_path):
    v = [0.0, 0.5, 1.0]
    csv = I.identify_command_impl(v, "csv", tmp_path / "a" / "out.csv", None)
    assert (tmp_path / "a" / "out.csv").read_text() == csv
    df = pd.read_csv(tmp_path / "a" / "out.csv")
    assert list(df.columns) == list(I.RECORD_COLUMNS) and len(df) == 3
    assert df["kappa_w"].iloc[-1] == pytest.approx(1068.28, rel=1e-6)
    js = json.loads(I.identify_command_impl(v, "json", None, None))
    assert [r["v"] for r in js["rows"]] == v and js["units"]["kappa_w"] == "kN"
    table = I.identify_command_impl(v, "table", tmp_path / "t.txt", None)
    assert "kappa_w" in table and "1068.280" in table
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "t.txt"]  # no temp files left
    with pytest.raises(ValueError, match="format"):
        I.identify_command_impl(v, "xml", None, None)


def test_identify_command_plots(tmp_path):
    I.identify_command_impl(I.DEFAULT_VOLTAGES, "csv", None, tmp_path / "plots")
    names = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert names == ["identification_steps_v0.00.png", "identified_parameters.png",
                     "validation_force.png", "validation_hysteresis.png"]
    assert all((tmp_path / "plots" / n).stat().st_size > 10_000 for n in names)


def test_write_atomic_replaces(tmp_path):
    p = tmp_path / "x.txt"
    I.write_atomic(p, "one")
    I.write_atomic(p, "two")
    assert p.read_text() == "two" and [q.name for q in tmp_path.iterdir()] == ["x.txt"]
