"""Agents shipped in the package resolve by name and reproduce their recorded tables."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.sb3.loading import shipped_dir, shipped_names  # noqa: E402
from mr_isolation_env.criteria.indices import J_NAMES  # noqa: E402
from mr_isolation_env.evaluation.harness import evaluate  # noqa: E402
from mr_isolation_env.policy_names import policy_factory  # noqa: E402


def test_shipped_agents_are_listed_and_unknown_names_list_them():
    names = shipped_names()
    assert "ppo" in names
    with pytest.raises(KeyError) as e:
        policy_factory("agent:nope")
    assert "ppo" in str(e.value)


@pytest.mark.slow
def test_agent_ppo_reproduces_its_benchmark_table():
    """`mr-isolation evaluate --policies agent:ppo` gives the table recorded at shipping."""
    entry = json.loads((shipped_dir() / "ppo.json").read_text())
    assert entry["kind"] == "sb3" and entry["provenance"]["seed"] in (0, 1, 2)
    # trained and selected without the benchmark's records
    spec = json.loads((shipped_dir() / entry["run"] / "agent.json").read_text())["spec"]
    assert "benchmark" not in spec["suites"] and spec["val_suite"] == "out-of-sample-val"
    df = evaluate({"agent:ppo": policy_factory("agent:ppo")})
    assert len(df) == 14
    m = df[list(J_NAMES)].mean()
    np.testing.assert_allclose([m[j] for j in J_NAMES], [entry["benchmark_mean"][j] for j in J_NAMES],
                               atol=2e-6)


def test_agent_td3_blend_reproduces_its_recorded_cases():
    """The learning study's shipped TD3 agent (a blend of hierarchical and agent:cmaes, an
    inner agent resolved by name) gives the J recorded at shipping, on Erzinkan."""
    entry = json.loads((shipped_dir() / "td3-blend.json").read_text())
    spec = json.loads((shipped_dir() / entry["run"] / "agent.json").read_text())["spec"]
    assert spec["action"] == "blend" and spec["target"] == "agent:cmaes"
    assert "benchmark" not in spec["suites"] and spec["val_suite"] == "out-of-sample-val"
    df = evaluate({"agent:td3-blend": policy_factory("agent:td3-blend")}, records=["Erzinkan"])
    want = {(c["record"], c["orientation"]): c for c in entry["benchmark_cases"]}
    assert len(df) == 2
    for row in df.itertuples():
        c = want[(row.record, row.orientation)]
        np.testing.assert_allclose([getattr(row, j) for j in J_NAMES], [c[j] for j in J_NAMES], atol=2e-6)


@pytest.mark.parametrize("name,algo,action,critic,penalty", [
    ("sac-scratch", "sac", "voltage", False, None),
    ("sac-over-cmaes-classical", "sac", "residual", False, None),
    ("td3-over-cmaes-classical", "td3", "residual", True, 0.4)])
def test_shipped_sb3_families_hold_three_seeds_selected_by_validation(name, algo, action, critic,
                                                                      penalty):
    """Issue #27 item 7: each SB3 family ships seeds 0-2 (``agent:NAME-sK``) and its best by
    validation (``agent:NAME``); each was trained and selected without the benchmark's records,
    holds its validation curve from step 0, and reproduces its recorded cases on Erzinkan
    (the TD3 family through its privileged critic's actor, trained with the neutral penalty)."""
    entry = json.loads((shipped_dir() / f"{name}.json").read_text())
    seeds = [json.loads((shipped_dir() / f"{name}-s{s}.json").read_text()) for s in (0, 1, 2)]
    assert [e["provenance"]["seed"] for e in seeds] == [0, 1, 2]
    assert all(e["run"] == f"{name}-s{s}" for s, e in zip((0, 1, 2), seeds))
    best = min(seeds, key=lambda e: e["validation"]["score"])
    assert entry["run"] == best["run"]
    for e in seeds:
        meta = json.loads((shipped_dir() / e["run"] / "agent.json").read_text())
        spec = meta["spec"]
        assert spec["algorithm"].lower() == algo and spec["action"] == action
        assert bool(spec.get("privileged_critic")) is critic
        assert meta["hyperparams"].get("neutral_penalty") == penalty
        assert "benchmark" not in spec["suites"] and spec["val_suite"] == "out-of-sample-val"
        curve = meta["learning_curve"]
        assert curve[0]["timesteps"] == 0
        assert e["validation"]["score"] == pytest.approx(min(c["score"] for c in curve), abs=1e-12)
        assert len(e["benchmark_cases"]) == 14
    df = evaluate({name: policy_factory(f"agent:{name}")}, records=["Erzinkan"])
    want = {(c["record"], c["orientation"]): c for c in entry["benchmark_cases"]}
    assert len(df) == 2
    for row in df.itertuples():
        c = want[(row.record, row.orientation)]
        np.testing.assert_allclose([getattr(row, j) for j in J_NAMES], [c[j] for j in J_NAMES], atol=2e-6)
