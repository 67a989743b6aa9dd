"""Deployable history features (issue 27, agents/history.py): lags of the measurements,
running peak and RMS, the previous action — equal to a hand computation over a record, and
the same in training (SB3VecEnv) and in deployment (AgentPolicy's interface)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.interface import AgentInterface
from agents.spec import AgentSpec
from mr_isolation_env.envs.env import MRBaseIsolationEnv

SHORT = "Gazli, USSR / Karakyr"
LAGS = (1, 3, 24)


def _record(spec: AgentSpec, n_steps: int = 400, noise: float = 0.0):
    """(env observations (n+1, 22), the agent's actions (n, 16), the interface's outputs)."""
    env = MRBaseIsolationEnv({"suite": "out-of-sample-val", "records": [SHORT], "sensor_noise": noise})
    iface = AgentInterface(spec, env.model, env.observation_layout)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=3, options={"orientation": "FP-x/FN-y"})
    iface.reset(1)
    seen, feats, acts = [obs], [iface.observe(obs[None])[0]], []
    for _ in range(n_steps):
        a = rng.uniform(-1, 1, (1, 16))
        cmd = iface.commands(a)
        obs, *_ = env.step(cmd[0].astype(np.float32))
        seen.append(obs)
        acts.append(a[0])
        feats.append(iface.observe(obs[None])[0])
    return np.array(seen, dtype=np.float64), np.array(acts), np.array(feats), env


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_history_features_equal_a_hand_computation_over_a_record(noise):
    spec = AgentSpec(history_lags=LAGS, history_stats=("peak", "rms"), previous_action=True)
    m, acts, feats, env = _record(spec, noise=noise)
    n = m.shape[1]
    assert n == 22 and feats.shape[1] == n + len(LAGS) * n + 2 * n + 16
    np.testing.assert_array_equal(feats[:, :n], m.astype(np.float32))  # the frame itself
    T = m.shape[0]
    k = np.arange(1, T + 1)[:, None]
    for i, lag in enumerate(LAGS):  # m(t − ℓ), the first sample before the start
        want = m[np.maximum(np.arange(T) - lag, 0)]
        np.testing.assert_allclose(feats[:, n * (1 + i):n * (2 + i)], want, rtol=0, atol=1e-7)
    o = n * (1 + len(LAGS))
    peak = np.maximum.accumulate(np.abs(m), axis=0)
    rms = np.sqrt(np.cumsum(m * m, axis=0) / k)
    np.testing.assert_allclose(feats[:, o:o + n], peak, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(feats[:, o + n:o + 2 * n], rms, rtol=1e-6, atol=1e-7)
    prev = np.vstack([np.zeros((1, 16)), acts])  # 0 at the episode's first observation
    np.testing.assert_allclose(feats[:, o + 2 * n:], prev, rtol=0, atol=1e-7)
    if noise == 0.0:  # units: the peak of base_disp x is the physical peak (m) over its fixed 0.5 m
        true = np.abs(env.history()["base"][:, 0]).max()
        np.testing.assert_allclose(feats[-1, o] * 0.5, true, rtol=1e-6)
        assert true > 1e-4


def test_a_restarted_lane_starts_its_history_afresh_and_terminal_does_not_advance():
    spec = AgentSpec(history_lags=(2,), history_stats=("peak",), previous_action=True)
    env = MRBaseIsolationEnv({"suite": "out-of-sample-val", "records": [SHORT]})
    iface = AgentInterface(spec, env.model, env.observation_layout)
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (5, 2, 22)).astype(np.float32)
    iface.reset(2)
    for t in range(4):
        iface.commands(np.full((2, 16), 0.25))
        iface.observe(x[t])
    peeked = iface.terminal(x[4])
    again = iface.terminal(x[4])
    np.testing.assert_array_equal(peeked, again)  # no state advanced
    out = iface.observe(x[4], restarted=np.array([True, False]))
    np.testing.assert_array_equal(out[1], peeked[1])
    np.testing.assert_array_equal(out[0, 22:44], x[4, 0])       # lag 2 before the start: the first sample
    np.testing.assert_array_equal(out[0, 44:66], np.abs(x[4, 0]))  # peak from the new episode alone
    assert np.all(out[0, 66:] == 0.0) and np.all(out[1, 66:] == 0.25)  # previous action


def test_training_and_deployment_see_the_same_history():
    pytest.importorskip("stable_baselines3")
    from agents.sb3.vec_env import SB3VecEnv

    spec = AgentSpec(suites=("out-of-sample-val",), records=(SHORT,), history_lags=(1, 24),
                     history_stats=("peak", "rms"), previous_action=True, action_repeat=3)
    venv = SB3VecEnv(1, spec=spec, seed=5)
    obs = [venv.reset()]
    rng = np.random.default_rng(2)
    acts = [rng.uniform(-1, 1, (1, 16)) for _ in range(30)]
    for a in acts:
        o, *_ = venv.step(a)
        obs.append(o)
    # deployment: the same interface on the env's observations, the action held 3 steps
    env2 = MRBaseIsolationEnv(spec.env_config(training=True))
    iface = AgentInterface(spec, env2.model, env2.observation_layout)
    rec = venv.venv._case[0]  # the lane's (record, orientation, intensity)
    e_obs, _ = env2.reset(seed=0, options={"record": rec[0], "orientation": rec[1]})
    iface.reset(1)
    out = [iface.observe(e_obs[None])]
    for a in acts:
        for _ in range(3):
            cmd = iface.commands(a)
            e_obs, *_ = env2.step(cmd[0])
            o = iface.observe(e_obs[None])
        out.append(o)
    np.testing.assert_allclose(np.vstack(out), np.vstack(obs), rtol=1e-6, atol=1e-6)


def test_bad_history_settings_are_clear_errors():
    for kw, word in (({"history_lags": (0,)}, "history_lags"), ({"history_lags": (1, 1)}, "twice"),
                     ({"history_lags": (1001,)}, "history_lags"), ({"history_stats": ("max",)}, "history_stats"),
                     ({"previous_action": 1}, "previous_action")):
        with pytest.raises(ValueError, match=word):
            AgentSpec(**kw)
