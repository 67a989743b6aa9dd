"""TD3's penalty towards the neutral action (agents/sb3/neutral_penalty.py): the actor's
loss is the hand computation of the module docstring, the critic's loss is untouched, the
penalty draws a trained actor towards a = 0, and a run with it trains, saves and loads as
plain TD3; bad values and other algorithms are clear errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
import torch as th  # noqa: E402
from stable_baselines3 import TD3  # noqa: E402

from agents.sb3.neutral_penalty import apply_neutral_penalty, check_neutral_penalty  # noqa: E402


def _td3(seed: int = 0) -> TD3:
    env = gym.make("Pendulum-v1")  # 3 observations, 1 action in [−2, 2]
    return TD3("MlpPolicy", env, policy_kwargs=dict(net_arch=[16]), seed=seed, learning_starts=0,
               batch_size=32, learning_rate=1e-3)


def _batch(n_actions: int = 1, b: int = 6):
    g = th.Generator().manual_seed(1)
    return th.randn(b, 3, generator=g), th.rand(b, n_actions, generator=g) * 2 - 1


def test_the_penalised_q1_is_the_hand_computation_and_the_critic_loss_is_untouched():
    m = _td3()
    obs, a = _batch()
    with th.no_grad():
        q1 = m.critic.q1_forward(obs, a).clone()
        both = [q.clone() for q in m.critic(obs, a)]
    apply_neutral_penalty(m, 0.4)
    with th.no_grad():
        pen = m.critic.q1_forward(obs, a)
        after = m.critic(obs, a)
    want = q1 - 0.4 * q1.abs().mean() * (a ** 2).mean(dim=1, keepdim=True)
    np.testing.assert_allclose(pen.numpy(), want.numpy(), rtol=1e-6, atol=1e-7)
    assert not np.allclose(pen.numpy(), q1.numpy())  # the penalty is there (a ≠ 0)
    for x, y in zip(after, both):  # what the critic's loss reads: bit for bit
        assert th.equal(x, y)


def test_the_gradient_in_the_action_is_plain_at_the_neutral_action_and_pulls_to_it_elsewhere():
    m = _td3()
    obs, a = _batch()
    beta = 0.7

    def grad(model, acts):
        acts = acts.clone().requires_grad_(True)
        model.critic.q1_forward(obs, acts).mean().backward()
        return acts.grad.clone()

    zero = th.zeros_like(a)
    g0_plain, ga_plain = grad(m, zero), grad(m, a)
    with th.no_grad():
        c = m.critic.q1_forward(obs, a).abs().mean()
    apply_neutral_penalty(m, beta)
    np.testing.assert_allclose(grad(m, zero).numpy(), g0_plain.numpy(), rtol=1e-6, atol=1e-8)
    # d/da_i of mean_B[Q − β·c·mean_j a_j²] = (∂Q/∂a_i − 2β·c·a_i / n) / B, c held constant
    want = ga_plain - 2 * beta * c * a / a.shape[1] / a.shape[0]
    np.testing.assert_allclose(grad(m, a).numpy(), want.numpy(), rtol=1e-5, atol=1e-7)


def test_a_strong_penalty_draws_the_trained_actor_towards_the_neutral_action():
    sizes = {}
    for beta in (0.0, 50.0):
        m = _td3(seed=2)
        apply_neutral_penalty(m, beta)
        m.learn(300)  # 300 steps of Pendulum, one gradient step each (learning_starts 0)
        obs = th.as_tensor(np.random.default_rng(0).normal(size=(256, 3)), dtype=th.float32)
        with th.no_grad():
            sizes[beta] = float(m.actor(obs).abs().mean())  # scaled actions, [−1, 1]
    assert sizes[50.0] < 0.1, sizes
    assert sizes[50.0] < 0.25 * sizes[0.0], sizes


@pytest.mark.parametrize("beta", [-0.1, math.nan, math.inf, True, "0.4", None])
def test_bad_penalties_are_clear_errors(beta):
    with pytest.raises(ValueError, match="neutral_penalty"):
        check_neutral_penalty(beta, "td3")


def test_the_penalty_is_td3_s_and_ddpg_s_only():
    assert check_neutral_penalty(0.4, "td3") == 0.4
    assert check_neutral_penalty(1, "DDPG") == 1.0
    assert check_neutral_penalty(0, "sac") == 0.0  # none asked: any algorithm
    with pytest.raises(ValueError, match="neutral_penalty is for TD3, DDPG only.*'sac'"):
        check_neutral_penalty(0.4, "sac")


def test_a_penalised_td3_run_trains_saves_and_loads_as_plain_td3(tmp_path):
    from agents.sb3.loading import load_run
    from agents.sb3.train import train
    from agents.spec import AgentSpec

    short = "Gazli, USSR / Karakyr"  # 16.3 s, out of sample
    spec = AgentSpec(algorithm="td3", action="residual", base="hierarchical",
                     suites=("out-of-sample-val",), records=(short,))
    hp = {"learning_starts": 16, "batch_size": 16, "train_freq": 8, "buffer_size": 1000,
          "policy_kwargs": "dict(net_arch=[16])", "neutral_penalty": 0.4}
    train(spec, 64, out=tmp_path / "run", n_envs=2, seed=0, hyperparams=hp, tensorboard=False,
          eval_freq=10_000)
    meta = json.loads((tmp_path / "run" / "agent.json").read_text())
    assert meta["hyperparams"]["neutral_penalty"] == 0.4 and meta["status"] == "done"
    model, loaded_spec, _, _ = load_run(tmp_path / "run")
    assert type(model).__name__ == "TD3" and loaded_spec == spec
    assert "q1_forward" not in vars(model.critic)  # nothing of the penalty was saved
    with pytest.raises(ValueError, match="neutral_penalty is for"):
        train(AgentSpec(algorithm="sac", action="residual", base="hierarchical",
                        suites=("out-of-sample-val",), records=(short,)), 16,
              out=tmp_path / "sac", n_envs=1, hyperparams={"neutral_penalty": 0.4},
              tensorboard=False)
    assert not (tmp_path / "sac").exists()
