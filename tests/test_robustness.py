"""Robustness evaluation: paired draws, nominal = the harness, formats, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mr_isolation_env.criteria.indices import J_NAMES, PEAK_NAMES
from mr_isolation_env.evaluation.harness import evaluate
from mr_isolation_env.evaluation.robustness import (METRICS, evaluate_robustness,
                                                    paired_degradation, parse_scenario,
                                                    render_summary, summarise)
from mr_isolation_env.plant.uncertainty import PRESETS
from mr_isolation_env.policy_names import policy_factory

ONE = {"records": ["Kobe"], "orientations": ["FP-x/FN-y"]}


def _pols(*names):
    return {n: policy_factory(n) for n in names}


def test_without_draws_it_is_the_harness_bitwise():
    pols = _pols("passive-on", "clipped-optimal")
    a = evaluate(pols, records=["Kobe", "Rinaldi"])
    b = evaluate_robustness(pols, records=["Kobe", "Rinaldi"])
    assert (b["draw"] == 0).all()
    for col in J_NAMES:
        np.testing.assert_array_equal(a[col].to_numpy(), b[col].to_numpy())


def test_draws_are_paired_across_policies_and_reproducible():
    pols = {"a": policy_factory("passive-on"), "b": policy_factory("passive-on"),
            "hier": policy_factory("hierarchical")}
    df = evaluate_robustness(pols, randomise="moderate", draws=3, seed=4, **ONE)
    assert len(df) == 3 * 3 and sorted(df["draw"].unique()) == [0, 1, 2]
    a, b = df[df.policy == "a"], df[df.policy == "b"]
    np.testing.assert_array_equal(a[list(METRICS)].to_numpy(), b[list(METRICS)].to_numpy())
    # different draws are different buildings
    assert a["J3"].nunique() == 3
    again = evaluate_robustness(pols, randomise="moderate", draws=3, seed=4, **ONE)
    np.testing.assert_array_equal(df[list(METRICS)].to_numpy(), again[list(METRICS)].to_numpy())
    other = evaluate_robustness(pols, randomise="moderate", draws=3, seed=5, **ONE)
    assert not np.array_equal(df["J3"].to_numpy(), other["J3"].to_numpy())
    assert df.attrs["plant_draws"] != other.attrs["plant_draws"]


@pytest.mark.parametrize("intensity", [1.0, 2.0])
def test_J_and_peaks_finite_under_every_preset(intensity):
    pols = _pols("passive-on", "clipped-optimal")
    for preset in [p for p in PRESETS if p != "nominal"]:  # "nominal" is "none"'s alias
        df = evaluate_robustness(pols, randomise=preset, draws=2, seed=1, intensity=intensity,
                                 **ONE)
        x = df[list(METRICS)].to_numpy(dtype=float)
        assert np.all(np.isfinite(x)) and np.all(x >= 0), preset
        assert np.all(df["base_disp_m"] > 0.05 * intensity), preset  # Kobe moves the base


def test_fault_scenario_degrades_passive_on_displacement():
    pols = _pols("passive-on")
    nom = evaluate_robustness(pols, **ONE)
    hit = evaluate_robustness(pols, scenario="4-of-16-disconnected", **ONE)
    # four of sixteen devices lost: the base moves more
    assert hit["base_disp_m"].iloc[0] > 1.05 * nom["base_disp_m"].iloc[0]
    both = evaluate_robustness(pols, scenario="4-of-16-disconnected+k_bearing=0.8", **ONE)
    assert both["J3"].iloc[0] != hit["J3"].iloc[0]
    faults, fixed = parse_scenario("2-of-16-stuck-on@3+damper=0.9")
    assert faults.faults[0].onset_s == 3.0 and fixed.damper == 0.9
    with pytest.raises(ValueError, match="fault scenario"):
        parse_scenario("3-of-16")


def test_summary_statistics_and_formats():
    pols = _pols("passive-off", "hierarchical")
    df = evaluate_robustness(pols, randomise="mild", draws=3, seed=0, **ONE)
    s = summarise(df)
    assert list(s["stat"][:3]) == ["mean", "p90", "worst"]
    for pol in pols:
        part = df[df.policy == pol]["J5"].to_numpy()
        m, p90, w = s[s.policy == pol]["J5"].to_numpy()
        assert m == pytest.approx(part.mean()) and p90 == pytest.approx(np.percentile(part, 90))
        assert w == part.max() and m <= p90 <= w
    csv = render_summary(s, "csv")
    assert csv.startswith("# Robustness: randomise=mild, 3 plant draws (seed 0)")
    assert "policy,stat,J1" in csv and "floor_acc_g" in csv
    js = json.loads(render_summary(s, "json"))
    assert js["randomise"] == "mild" and len(js["rows"]) == 6 and len(js["plant_draws"]) == 3
    md = render_summary(s, "markdown")
    assert "| hierarchical | p90 |" in md and "floor acc (g)" in md
    deg = paired_degradation(df, evaluate_robustness(pols, **ONE), n_boot=200)
    row = deg[(deg.policy == "hierarchical") & (deg.metric == "J5")].iloc[0]
    assert row.lo <= row.delta <= row.hi
    assert set(PEAK_NAMES) <= set(s.columns)


def test_cli_evaluate_randomise(tmp_path):
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    out = tmp_path / "rob.json"
    res = CliRunner().invoke(app, ["evaluate", "--randomise", "mild", "--draws", "1",
                                   "--policies", "passive-off", "--orientation", "FP-x/FN-y",
                                   "--format", "json", "--out", str(out)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["draws"] == 1 and data["rows"][0]["policy"] == "passive-off"
    assert "Robustness: randomise=mild" in data["label"]
    bad = CliRunner().invoke(app, ["evaluate", "--randomise", "wild"])
    assert bad.exit_code != 0 and "unknown preset" in bad.output


def test_search_cases_run_on_a_plant_draw():
    from agents.search.cmaes import CaseSet
    from agents.search.structured import FEATURES
    from mr_isolation_env.plant.uncertainty import fixed_draw

    cs = CaseSet("benchmark", ["Kobe"], ("FP-x/FN-y",), max_duration_s=8.0)
    theta = np.zeros((1, len(FEATURES)))
    theta[0, FEATURES.index("hier")] = 1.0
    J0 = cs.run(theta)
    J1 = cs.run(theta, plant=fixed_draw("k_bearing=0.8,damper=0.8,latency=2"))
    assert J0.shape == J1.shape == (1, 1, 9) and np.all(np.isfinite(J1))
    assert abs(J1[0, 0, 2] - J0[0, 0, 2]) > 1e-3  # J3 moves with the plant
    np.testing.assert_array_equal(cs.run(theta), J0)  # the nominal path is untouched


@pytest.mark.parametrize("command", ["train", "search"])
def test_train_and_search_check_the_preset(command):
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    res = CliRunner().invoke(app, [command, "--randomise", "wild", "--out", "/nonexistent/x"])
    assert res.exit_code != 0 and "unknown preset" in res.output and "--randomise" in res.output


def test_a_policy_observing_state_fields_runs_under_draws():
    """A policy whose observation holds env-filled fields (``elapsed_time``; a learned agent's
    usual input) is evaluated under plant draws: the sensors measure the measured fields only,
    the time field is filled by the runner (t = k·0.005 s over its 30 s scale), and on the
    nominal plant it gives the harness's J bit for bit."""
    from mr_isolation_env.plant.observation import DEFAULT_FIELDS

    seen = []

    class Clock:
        def act(self, obs):
            seen.append(np.array(obs[:, -1]))
            return np.full((obs.shape[0], 16), 0.5)

    def factory(env):
        return Clock()

    factory.env_config = {"observation": (*DEFAULT_FIELDS, "elapsed_time")}
    df = evaluate_robustness({"clock": factory}, randomise="moderate", draws=2, seed=0, **ONE)
    assert len(df) == 2 and np.all(np.isfinite(df[list(J_NAMES)].to_numpy()))
    t = np.concatenate(seen)
    np.testing.assert_allclose(t[:3], [0.0, 0.005 / 30, 0.010 / 30], atol=1e-12)
    seen.clear()
    nominal = evaluate_robustness({"clock": factory}, **ONE)
    harness = evaluate({"clock": factory}, **ONE)
    np.testing.assert_array_equal(nominal[list(J_NAMES)].to_numpy(), harness[list(J_NAMES)].to_numpy())
