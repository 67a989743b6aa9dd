"""An agent over a base law starts at the law (agents/sb3/neutral_start.py): the validation
at step 0 of a residual agent gives its base's J exactly, for PPO, SAC and TD3, the
privileged critic included; forms without the neutral a = 0 are left as SB3 makes them."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.sb3.neutral_start import start_at_neutral  # noqa: E402
from agents.sb3.train import train  # noqa: E402
from agents.spec import AgentSpec  # noqa: E402
from mr_isolation_env.criteria.indices import J_NAMES  # noqa: E402
from mr_isolation_env.evaluation.harness import evaluate  # noqa: E402
from mr_isolation_env.policy_names import policy_factory  # noqa: E402

SHORT = "Gazli, USSR / Karakyr"  # 16.3 s, out of sample
HP = {"ppo": {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[16])"},
      "sac": {"learning_starts": 10_000, "batch_size": 32, "train_freq": 8, "buffer_size": 1000,
              "policy_kwargs": "dict(net_arch=[16])"},
      "td3": {"learning_starts": 10_000, "batch_size": 32, "train_freq": 8, "buffer_size": 1000,
              "policy_kwargs": "dict(net_arch=[16])"}}


@pytest.fixture(scope="module")
def base_J():
    df = evaluate({"h": policy_factory("hierarchical")}, suite="out-of-sample-val", records=[SHORT])
    return df[list(J_NAMES)].mean()


@pytest.mark.parametrize("algorithm,critic", [("ppo", False), ("sac", True), ("td3", False)])
def test_a_residual_agent_starts_at_its_base_law(algorithm, critic, base_J, tmp_path):
    spec = AgentSpec(algorithm=algorithm, action="residual", base="hierarchical",
                     suites=("out-of-sample-val",), records=(SHORT,), val_suite="out-of-sample-val",
                     val_records=(SHORT,), privileged_critic=critic)
    train(spec, 32, out=tmp_path / "run", n_envs=2, seed=3, hyperparams=HP[algorithm],
          tensorboard=False, validate_at_start=True, eval_freq=10_000)
    meta = json.loads((tmp_path / "run" / "agent.json").read_text())
    assert meta["neutral_start"] is True
    start = meta["learning_curve"][0]
    assert start["timesteps"] == 0
    np.testing.assert_allclose([start[j] for j in J_NAMES], base_J.to_numpy(), rtol=1e-12, atol=0)


def test_forms_without_a_zero_neutral_are_left_alone():
    class NoModel:  # never touched: the form decides before the model is read
        pass

    for form in ("voltage", "blend", "scaled"):
        assert start_at_neutral(NoModel(), form) is False
