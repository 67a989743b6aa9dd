"""Validation of the re-fitted damper models on real controlled runs (SPEC §8, thesis §2.6.3–2.6.4).

The hierarchical controller drives the exact benchmark building through the seven
benchmark records (FP-x/FN-y). The recorded device strokes, stroke velocities and
effective (lagged) voltages of all 16 devices form the validation histories; the
reference is the resisting force the simulator applied, r = −force (the history's
"force" is the device force on the base). Under the same histories we run

* the package's own §2 model again ("rerun": the resampling floor — the simulator
  integrates with sub-steps and an in-step voltage lag, the rerun sees 0.005 s samples),
* the extended model re-identified from constant-voltage tests and re-fitted
  (identify_sweep + fit_voltage_functions), and
* the two-term model identified from the same tests (identify_sweep(model="two_term")
  + fit_two_term),

and compare with the 1-norm error ε (thesis eq. 2.22), pooled per direction
(devices 0–7 = x, 8–15 = y). Needs ../shared/benchmark (skips otherwise).
"""

from __future__ import annotations

import numpy as np
import pytest

from mr_isolation_env import identification as I

from .conftest import BENCH_NAMES

ORIENTATION = "FP-x/FN-y"
DIRECTIONS = {"x": slice(0, 8), "y": slice(8, 16)}
MODELS = ("rerun", "extended", "two_term")
#: acceptance: ε of the re-fitted extended model per record and direction (issue text)
EPS_LIMIT = 0.02


@pytest.fixture(scope="module")
def runs(records_dir):
    """[(record name, ResponseHistory)] of the hierarchical controller on the 7 records."""
    from baselines import Hierarchical
    from mr_isolation_env.envs.env import MRBaseIsolationEnv
    from mr_isolation_env.ground_motions import load_suite
    from mr_isolation_env.sim.simulation import simulate_batch

    env = MRBaseIsolationEnv({"structure": "benchmark", "records_dir": str(records_dir)})
    pol = Hierarchical.from_env(env)
    records = load_suite("benchmark", records_dir)
    # one lane per record; identical to simulate() record by record (the policy is batched)
    hs = simulate_batch(env.building, [r.components(ORIENTATION) for r in records], pol.act,
                        labels=[r.name for r in records])
    return [(r.name, h) for r, h in zip(records, hs)]


@pytest.fixture(scope="module")
def fitted():
    """Re-identified and re-fitted models of the package's damper (default device)."""
    from mr_isolation_env.plant.damper import DamperParameters

    sweep = I.identify_sweep()
    sweep2 = I.identify_sweep(model="two_term")
    return {"rerun": DamperParameters.thesis(), "extended": I.fit_voltage_functions(sweep),
            "two_term": I.fit_two_term(sweep2)}


def device_forces(model, h) -> np.ndarray:
    """(N, 16) resisting force of ``model`` under each device's recorded history."""
    out = np.empty(h["stroke"].shape)
    for j in range(out.shape[1]):
        hist = I.make_history(h["stroke"][:, j], h["stroke_vel"][:, j], h.voltage[:, j], h.dt)
        out[:, j] = I.model_force(model, hist.displacement, hist.velocity, hist.voltage, hist.dt)
    return out


@pytest.fixture(scope="module")
def epsilon(runs, fitted):
    """{record: {direction: {model: ε}}} (pooled over the direction's 8 devices), plus the
    pooled-over-records values under the key "all"."""
    table, num, den = {}, {}, {}
    for name, h in runs:
        ref = -np.asarray(h["force"])
        table[name] = {d: {} for d in DIRECTIONS}
        for m in MODELS:
            f = device_forces(fitted[m], h)
            for d, sl in DIRECTIONS.items():
                table[name][d][m] = I.validation_error(ref[:, sl].ravel(), f[:, sl].ravel(), h.dt)
                num[d, m] = num.get((d, m), 0.0) + float(np.abs(ref[:, sl] - f[:, sl]).sum())
                den[d, m] = den.get((d, m), 0.0) + float(np.abs(ref[:, sl]).sum())
    table["all"] = {d: {m: num[d, m] / den[d, m] for m in MODELS} for d in DIRECTIONS}
    lines = [f"\n{'record':<10} dir  {'rerun %':>8} {'extended %':>11} {'two-term %':>11} {'ratio':>7}"]
    for name, row in table.items():
        for d, e in row.items():
            lines.append(f"{name:<10} {d:<4} {100 * e['rerun']:8.3f} {100 * e['extended']:11.3f} "
                         f"{100 * e['two_term']:11.3f} {e['two_term'] / e['extended']:7.1f}")
    print("\n".join(lines))
    return table


def test_histories_are_controlled_earthquake_runs(runs):
    assert [n for n, _ in runs] == list(BENCH_NAMES)
    for name, h in runs:
        v = np.asarray(h.voltage)
        assert h.dt == pytest.approx(0.005)
        assert np.all(np.isfinite(v)) and v.min() >= 0.0 and v.max() <= 1.0 + 1e-12, name
        assert v.std() > 0.05, f"{name}: the voltage does not fluctuate"
        for d, sl in DIRECTIONS.items():
            assert np.abs(h["stroke"][:, sl]).max() > 0.05, (name, d)
            assert np.abs(h["force"][:, sl]).max() > 100.0, (name, d)


def test_reference_is_the_package_models_resisting_force(epsilon):
    """r = −force: the package's model rerun on the recorded history reproduces it (the
    residual is the resampling of sub-steps and in-step voltage lag)."""
    for name in BENCH_NAMES:
        for d in DIRECTIONS:
            assert epsilon[name][d]["rerun"] < 0.01, (name, d, epsilon[name][d])


def test_refitted_extended_model_epsilon_below_2_percent(epsilon):
    for name in BENCH_NAMES:
        for d in DIRECTIONS:
            assert epsilon[name][d]["extended"] < EPS_LIMIT, (name, d, epsilon[name][d])
    for d in DIRECTIONS:
        assert epsilon["all"][d]["extended"] < EPS_LIMIT, d


def test_refitted_extended_model_adds_little_to_the_resampling_floor(epsilon):
    """The identification itself (κ_w fit at v₂, ρ/n/σ derivative steps) costs < 0.05 %."""
    for name in BENCH_NAMES:
        for d in DIRECTIONS:
            e = epsilon[name][d]
            assert e["extended"] - e["rerun"] < 5e-4, (name, d, e)


def test_two_term_model_is_worse(epsilon):
    """Thesis §2.6.4: the two-term model is 2–4 times worse; here the device under test
    is the extended model itself, so the gap is far larger — require at least 2×."""
    for name in BENCH_NAMES:
        for d in DIRECTIONS:
            e = epsilon[name][d]
            assert e["two_term"] > 2.0 * e["extended"], (name, d, e)
    for d in DIRECTIONS:
        assert epsilon["all"][d]["two_term"] > 2.0 * epsilon["all"][d]["extended"], d


def test_make_history_and_compare_models_on_a_recorded_device(runs, fitted):
    """The library's own compare_models on one recorded device agrees with the above."""
    name, h = runs[2]
    j = 3
    hist = I.make_history(h["stroke"][:, j], h["stroke_vel"][:, j], h.voltage[:, j], h.dt)
    cmp = I.compare_models(fitted["rerun"], fitted["extended"], hist)
    assert cmp.epsilon < 1e-3
    assert I.validation_error(-h["force"][:, j], cmp.f_ref) < 0.01
    assert np.allclose(hist.t[1] - hist.t[0], h.dt)
