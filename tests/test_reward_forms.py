"""Reward forms for the peak criteria (issue 27, mr_isolation_env/criteria/reward_forms.py):
the dissipated-energy bonus and the max-reward form equal hand computations over a record,
with their documented relations to −Σ w J; the default reward is untouched."""

from __future__ import annotations

import numpy as np
import pytest

from mr_isolation_env.criteria.indices import J_NAMES, TERM_NAMES
from mr_isolation_env.criteria.reward_forms import RewardForms
from mr_isolation_env.criteria.running import A_E_DEV
from mr_isolation_env.envs.env import MRBaseIsolationEnv
from mr_isolation_env.sim.simulation import DT

SHORT = "Gazli, USSR / Karakyr"
WEIGHTS = {"J3": 1.0, "J4": 1.0, "J5": 1.0, "J7": 0.5}


def _episode(n_steps: int | None = None):
    """A whole record under a varying command: env rewards, terms (T, 9), J_j(t) (T, 8) and the env."""
    env = MRBaseIsolationEnv({"suite": "out-of-sample-val", "records": [SHORT], "reward_weights": WEIGHTS,
                              "max_episode_steps": n_steps})
    env.reset(seed=0, options={"orientation": "FP-y/FN-x"})
    rng = np.random.default_rng(4)
    rewards, terms, peaks = [], [], []
    done = False
    while not done:
        _, r, term, trunc, info = env.step(rng.uniform(0, 1, 16).astype(np.float32))
        rewards.append(r)
        terms.append([info["terms"][n] for n in TERM_NAMES])
        peaks.append(env.objective_state())
        done = term or trunc
    return np.array(rewards), np.array(terms), np.array(peaks), env, info


def _forms(env, rewards, terms, **kw):
    f = RewardForms(1, env.objective_weights, **kw)
    out = np.array([f.step(np.array([r]), q[None])[0] for r, q in zip(rewards, terms)])
    return out, f


def test_dissipated_energy_bonus_equals_the_hand_computation():
    rewards, terms, _, env, info = _episode()
    lam = 0.7
    shaped, _ = _forms(env, rewards, terms, energy=lam)
    h = env.history()
    power = np.sum(-h["force"] * h["stroke_vel"], axis=1)  # Σ_k r_k ḋ_k (kN·m/s), r = −F
    e_in_unc = env._norm[0, 7]  # the uncontrolled input energy Ê_in (kN·m)
    hand = lam * power[1:] * DT / e_in_unc  # one bonus per step t = 1..T
    np.testing.assert_allclose(shaped - rewards, hand, rtol=1e-9, atol=1e-15)
    assert np.sum(hand) > 0  # the dampers dissipate
    # the episode's relation to −Σ w J and to the J9 energy (trapezoid vs the step sum)
    w = env.objective_weights
    J = np.array([info["J"][j] for j in J_NAMES])
    e_dev = env._acc[0, A_E_DEV]
    np.testing.assert_allclose(np.sum(shaped), -w @ J + lam * (e_dev + power[-1] * DT / 2) / e_in_unc,
                               rtol=1e-9)


def test_max_reward_form_at_gamma_one_is_the_objective_reward():
    rewards, terms, _, env, info = _episode()
    out, f = _forms(env, rewards, terms, max_discount=1.0)
    np.testing.assert_allclose(out, rewards, rtol=0, atol=1e-12)
    J = np.array([info["J"][j] for j in J_NAMES])
    np.testing.assert_allclose(np.sum(out), -env.objective_weights @ J, rtol=1e-9)
    np.testing.assert_allclose(f.y[0], J[:5], rtol=1e-12)  # y: the running peaks J1(T)..J5(T)


@pytest.mark.parametrize("gamma", [0.999, 0.99])
def test_max_reward_form_returns_the_discounted_max(gamma):
    rewards, terms, peaks, env, _ = _episode(n_steps=1500)
    out, f = _forms(env, rewards, terms, max_discount=gamma)
    T = len(rewards)
    disc = gamma ** np.arange(T)  # γ^(t−1), t = 1..T
    w = env.objective_weights[:5]
    q = terms[:, :5]
    dmax = np.max(disc[:, None] * q, axis=0)  # max_t γ^(t−1) q_j(t), by hand
    J_t = np.vstack([np.zeros((1, 8)), peaks])[:, :5]  # J_j(t), J_j(0) = 0 (at rest)
    env_peak_part = np.sum(disc[:, None] * np.diff(J_t, axis=0), axis=0)
    np.testing.assert_allclose(np.sum(disc * (out - rewards)), w @ env_peak_part - w @ dmax,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(f.y[0] * gamma ** T, dmax, rtol=1e-9)  # y(T+1) = max / γ^T
    # the non-peak part (J7 here) is the objective increment, unchanged
    assert np.sum(disc * (out - rewards)) != 0.0


def test_sb3_vec_env_applies_the_forms_per_control_step():
    pytest.importorskip("stable_baselines3")
    from agents.spec import AgentSpec
    from agents.sb3.vec_env import SB3VecEnv

    spec = AgentSpec(suites=("out-of-sample-val",), records=(SHORT,), reward_weights=WEIGHTS,
                     reward_energy=0.5, normalize=False)
    venv = SB3VecEnv(1, spec=spec, seed=2)
    venv.reset()
    rec = venv.venv._case[0]
    env = MRBaseIsolationEnv(spec.env_config(training=True))
    env.reset(seed=0, options={"record": rec[0], "orientation": rec[1]})
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, (1, 16))
        _, r_vec, _, _ = venv.step(a)
        _, r, _, _, info = env.step(((a[0] + 1) / 2))
        np.testing.assert_allclose(r_vec[0], np.float32(r + 0.5 * info["terms"]["q9_device_power"]),
                                   rtol=1e-6)


def test_reward_form_settings_are_checked():
    pytest.importorskip("stable_baselines3")
    from agents.spec import AgentSpec

    for kw, word in (({"reward_energy": -1.0}, "reward_energy"), ({"reward_max_discount": 0.0}, "reward_max_discount"),
                     ({"reward_max_discount": 1.5}, "reward_max_discount"),
                     ({"reward": "instantaneous", "reward_energy": 1.0}, "objective")):
        with pytest.raises(ValueError, match=word):
            AgentSpec(**kw)
    with pytest.raises(ValueError, match="γ"):
        RewardForms(1, np.ones(9), max_discount=0.0)
