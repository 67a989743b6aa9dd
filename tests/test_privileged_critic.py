"""The privileged (asymmetric) critic (issue 27, agents/sb3/privileged.py): the actor reads the
deployable observation alone, the critics read the privileged part too, and a trained
agent trains, saves and evaluates through ``sb3:`` without unpickling anything."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from agents.sb3.loading import policy_factory  # noqa: E402
from agents.sb3.privileged import (CRITIC_FIELDS, POLICIES, actor_size, critic_size,  # noqa: E402
                               observation_space)
from agents.spec import AgentSpec  # noqa: E402
from agents.sb3.train import train  # noqa: E402
from tests.test_loading_safety import _evil_zip  # noqa: E402
from agents.sb3.vec_env import SB3VecEnv  # noqa: E402
from mr_isolation_env.criteria.indices import J_NAMES  # noqa: E402
from mr_isolation_env.evaluation.harness import evaluate  # noqa: E402

SHORT = "Gazli, USSR / Karakyr"  # 16.3 s, FEMA near-field, no benchmark station or event
TINY = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[16])"},
    "sac": {"learning_starts": 100, "batch_size": 32, "train_freq": 8, "gradient_steps": 1,
            "buffer_size": 2000, "policy_kwargs": "dict(net_arch=[16])"},
}


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _spec(algorithm: str, **kw) -> AgentSpec:
    return AgentSpec(algorithm=algorithm, suites=("out-of-sample-val",), records=(SHORT,),
                     val_suite="out-of-sample-val", val_records=(SHORT,), privileged_critic=True,
                     action_repeat=10, **kw)


def _policy(algorithm: str, spec: AgentSpec):
    from gymnasium import spaces

    space = observation_space(spec)
    act = spaces.Box(-1.0, 1.0, (spec.action_size,), np.float32)
    torch.manual_seed(0)
    return POLICIES[algorithm](space, act, lambda _: 3e-4, net_arch=[16]), space


def _obs(space, rng, n=6):
    return {k: rng.normal(0, 1, (n, *s.shape)).astype(np.float32) for k, s in space.spaces.items()}


@pytest.mark.parametrize("algorithm", ["ppo", "sac", "td3", "a2c"])
def test_actor_is_bit_identical_when_only_privileged_inputs_change(algorithm):
    spec = AgentSpec(algorithm=algorithm, privileged_critic=True, history_lags=(1, 24),
                     history_stats=("peak", "rms"), previous_action=True)
    policy, space = _policy(algorithm, spec)
    rng = np.random.default_rng(0)
    obs = _obs(space, rng)
    other = {"actor": obs["actor"].copy(), "critic": rng.normal(0, 5, obs["critic"].shape).astype(np.float32)}
    a1, _ = policy.predict(obs, deterministic=True)
    a2, _ = policy.predict(other, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    moved = {"actor": obs["actor"] + 0.5, "critic": obs["critic"]}
    assert not np.array_equal(policy.predict(moved, deterministic=True)[0], a1)  # the actor reads "actor"
    # ... and the critic reads the privileged part
    t = lambda o: {k: torch.as_tensor(v) for k, v in o.items()}
    with torch.no_grad():
        if algorithm in ("ppo", "a2c"):
            v1, v2 = policy.predict_values(t(obs)), policy.predict_values(t(other))
        else:
            act = torch.as_tensor(a1)
            v1, v2 = policy.critic(t(obs), act)[0], policy.critic(t(other), act)[0]
    assert not torch.equal(v1, v2)
    assert not policy.share_features_extractor


def test_observation_sizes_follow_the_interface():
    spec = _spec("sac", history_lags=(1, 5), history_stats=("peak",), previous_action=True,
                 reward_max_discount=0.999)
    venv = SB3VecEnv(2, spec=spec, seed=0)
    sl = venv.venv.observation_layout.slices
    n_priv = sum(sl[f].stop - sl[f].start for f in CRITIC_FIELDS)
    assert n_priv == 6 + 2 + 1 + 70 + 26
    assert venv.interface.actor_size == actor_size(spec) == 22 * (1 + 2 + 1) + 16
    assert venv.interface.critic_size == critic_size(spec) == n_priv + 5
    obs = venv.reset()
    assert obs.shape == (2, actor_size(spec) + critic_size(spec))
    # the critic's part holds the env's privileged fields as they are (plant draw 0: nominal)
    assert np.all(obs[:, actor_size(spec):][:, -5 - 26:-5] == 0.0)


def test_privileged_critic_needs_a_deployable_actor_and_a_known_algorithm():
    with pytest.raises(ValueError, match="privileged"):
        AgentSpec(observation=("base_disp", "objective_peaks"), privileged_critic=True)
    with pytest.raises(ValueError, match="privileged_critic"):
        AgentSpec(algorithm="recurrent-ppo", privileged_critic=True)
    cfg = AgentSpec(privileged_critic=True).env_config(training=True)
    assert all(f in cfg["observation"] for f in CRITIC_FIELDS)
    assert not any(f in AgentSpec(privileged_critic=True).env_config(training=False)["observation"]
                   for f in CRITIC_FIELDS)


def _poison(zip_path: Path, marker: Path) -> None:
    """Every ``:serialized:`` entry of the model zip's data (and a new one) replaced, in place,
    by a payload that would create ``marker`` if it were ever unpickled."""
    _evil_zip(zip_path, zip_path, marker)


@pytest.mark.parametrize("algorithm", ["sac", "ppo"])
def test_tiny_agent_trains_saves_and_evaluates_through_sb3_without_unpickling(algorithm, tmp_path,
                                                                               monkeypatch):
    spec = _spec(algorithm, history_lags=(1, 24), history_stats=("peak", "rms"), previous_action=True)
    hp = TINY[algorithm]
    if algorithm == "ppo":  # the YAML route: the hyper-parameters' own key turns the critic on
        spec = AgentSpec.from_dict({**spec.to_dict(), "privileged_critic": False})
        hp = {**hp, "privileged_critic": True}
    out = tmp_path / algorithm
    res = train(spec, 256, out=out, n_envs=2, seed=0, hyperparams=hp, tensorboard=False,
                eval_freq=10 ** 9)
    assert res.timesteps >= 256 and res.best_score is not None and np.isfinite(res.best_score)
    meta = json.loads((out / "agent.json").read_text())
    assert meta["spec"]["privileged_critic"] is True
    with np.load(out / "vecnormalize.npz", allow_pickle=False) as norm:  # [actor | critic] statistics
        assert norm["obs_mean"].shape == (actor_size(spec) + critic_size(spec),)
    good = policy_factory(f"sb3:{out}/model.zip")
    env_obs = good.env_config["observation"]
    assert not any(f in env_obs for f in CRITIC_FIELDS)  # deployed: measurements only
    df_good = evaluate({"agent": good}, suite="out-of-sample-val", records=[SHORT])
    marker = tmp_path / "pwned"
    for name in ("model.zip", "best_model.zip"):
        _poison(out / name, marker)
    import cloudpickle

    def refuse(*_a, **_k):
        raise AssertionError("unpickling during sb3: loading or evaluation")

    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(cloudpickle, "loads", refuse)
    for target in (f"sb3:{out}", f"sb3:{out}/model.zip"):
        factory = policy_factory(target)
        df = evaluate({"agent": factory}, suite="out-of-sample-val", records=[SHORT])
        assert np.all(np.isfinite(df[list(J_NAMES)].to_numpy()))
        if target.endswith("model.zip"):  # the same weights give the same J
            np.testing.assert_array_equal(df[list(J_NAMES)].to_numpy(), df_good[list(J_NAMES)].to_numpy())
    assert not marker.exists()
