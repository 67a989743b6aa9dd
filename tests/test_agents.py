"""SB3 training on the batched env and learned policies in the evaluation harness."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")


def test_train_save_load_evaluate(tmp_path):
    from agents.train import train
    from mr_isolation_env.policy_names import policy_factory
    from mr_isolation_env.evaluation.harness import evaluate

    path = train("ppo", 256, out=tmp_path / "ppo", n_envs=2, seed=0,
                 config={"records": ["Erzinkan"]},
                 hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1})
    assert path.is_file() and path.suffix == ".zip"
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["algorithm"] == "PPO" and meta["total_timesteps"] >= 256
    assert meta["observation"] == ["base_disp", "base_vel", "force"]
    factory = policy_factory(f"sb3:{path}")
    policy = factory(None)
    c1 = policy.act(np.zeros(22, np.float32))
    c2 = policy.act(np.zeros((3, 22), np.float32))
    assert c1.shape == (16,) and c2.shape == (3, 16)
    assert np.all((c2 >= 0) & (c2 <= 1))
    df = evaluate({"ppo": factory, "passive-off": policy_factory("passive-off")},
                  records=["Erzinkan"], orientations=("FP-x/FN-y",))
    assert list(df["policy"]) == ["ppo", "passive-off"]
    assert np.all(np.isfinite(df[[f"J{i}" for i in range(1, 10)]].to_numpy()))


def test_unknown_algorithm_and_missing_model(tmp_path):
    from agents.loading import load_model
    from agents.train import train

    with pytest.raises(ValueError, match="unknown algorithm"):
        train("dqn", 10, out=tmp_path / "x")
    with pytest.raises(FileNotFoundError, match="no SB3 model"):
        load_model(tmp_path / "missing.zip")
