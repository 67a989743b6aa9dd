"""The native vector env and the SB3 adapter (issue 4)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import mr_isolation_env  # noqa: F401
from mr_isolation_env.envs.env import MRBaseIsolationEnv
from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv

OPTS = {"record": "Erzinkan", "orientation": "FP-y/FN-x"}


def test_make_vec_with_vector_entry_point():
    env = gym.make_vec("MRBaseIsolation-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(env.unwrapped if hasattr(env, "unwrapped") else env, MRBaseIsolationVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, 22) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert r.shape == (4,) and term.dtype == bool and "q1_base_shear" in info["terms"]


@pytest.mark.parametrize("config", [{}, {"sensor_noise": 0.03, "measurement_delay": 3,
                                         "observation": ("base_disp", "base_vel", "force", "ground_acc")}])
def test_lane_matches_single_env(config):
    """One lane of the vector env reproduces the single env step for step (env_match style)."""
    single = MRBaseIsolationEnv(config)
    vec = MRBaseIsolationVectorEnv(1, config)
    o1, _ = single.reset(seed=5, options=OPTS)
    o2, _ = vec.reset(seed=5, options=OPTS)
    np.testing.assert_array_equal(o1, o2[0])
    rng = np.random.default_rng(1)
    n = len(single._ground) - 1
    for k in range(n):
        a = rng.uniform(-0.2, 1.2, 16).astype(np.float32)
        o1, r1, t1, tr1, i1 = single.step(a)
        o2, r2, t2, tr2, i2 = vec.step(a[None])
        np.testing.assert_array_equal(o1, o2[0])
        assert r1 == r2[0] and t1 == t2[0] and tr1 == tr2[0]
    assert tr1
    for j, v in i1["J"].items():
        assert i2["J"][j][0] == pytest.approx(v, rel=1e-12)
        assert i2["J"]["_" + j][0]


def test_random_draws_match_single_env():
    single = MRBaseIsolationEnv()
    vec = MRBaseIsolationVectorEnv(1)
    _, i1 = single.reset(seed=42)
    _, i2 = vec.reset(seed=42)
    assert i1["record"] == i2["record"][0] and i1["orientation"] == i2["orientation"][0]


def test_next_step_autoreset_and_lengths():
    vec = MRBaseIsolationVectorEnv(2)
    vec.reset(seed=0, options={"record": ["Erzinkan", "El Centro"], "orientation": "FP-x/FN-y"})
    n0 = int(vec._len[0]) - 1
    a = np.zeros((2, 16), np.float32)
    for _ in range(n0 - 1):
        _, _, term, trunc, _ = vec.step(a)
        assert not trunc.any()
    obs, r, term, trunc, info = vec.step(a)
    assert trunc[0] and not trunc[1] and info["J"]["_J1"][0] and not info["J"]["_J1"][1]
    assert 0 < info["J"]["J3"][0] < 2
    obs, r, term, trunc, info = vec.step(a)  # lane 0 restarts: zero reward, rest observation
    assert r[0] == 0.0 and np.all(obs[0] == 0.0) and vec._k[0] == 0 and vec._k[1] == n0 + 1


def test_same_step_autoreset_final_obs():
    vec = MRBaseIsolationVectorEnv(1, autoreset_mode="SameStep")
    vec.reset(seed=0, options=OPTS)
    n = int(vec._len[0]) - 1
    for _ in range(n):
        obs, r, term, trunc, info = vec.step(np.ones((1, 16)))
    assert trunc[0] and info["_final_obs"][0]
    assert np.abs(info["final_obs"][0]).max() > 0 and np.all(obs[0] == 0)


def test_bad_actions_raise():
    vec = MRBaseIsolationVectorEnv(3)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 16)))
    a = np.zeros((3, 16))
    a[1, 4] = np.nan
    with pytest.raises(ValueError, match=r"\[1, 4\]"):
        vec.step(a)


def test_sb3_adapter_checks_and_short_ppo(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

    from agents.sb3.vec_env import SB3VecEnv

    venv = SB3VecEnv(4, {"records": ["Erzinkan"]}, seed=0)
    assert venv.action_space.low.min() == -1.0
    obs = venv.reset()
    assert obs.shape == (4, 22)
    np.testing.assert_allclose(venv.to_commands(np.full((4, 16), -1.0)), 0.0)
    env = VecCheckNan(VecMonitor(venv), raise_exception=True)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256
    # an episode end carries SB3's keys
    venv.reset()
    n = int(venv.venv._len[0]) - 1
    for _ in range(n):
        venv.step_async(np.zeros((4, 16)))
        obs, rew, dones, infos = venv.step_wait()
    assert dones.all() and "terminal_observation" in infos[0] and infos[0]["TimeLimit.truncated"]
    assert set(infos[0]["J"]) == {f"J{i}" for i in range(1, 10)}


def test_warmed_normalisers_equal_the_lazy_ones():
    """warm_normalisers() batches the uncontrolled runs; the values are those of a lazy draw."""
    from mr_isolation_env.sim import simulation

    cfg = {"records": ["Kobe", "Erzinkan", "Rinaldi"]}
    lazy = MRBaseIsolationVectorEnv(3, cfg)
    lazy.reset(seed=4, options={"record": ["Kobe", "Erzinkan", "Rinaldi"], "orientation": "FP-y/FN-x"})
    simulation._PEAKS_CACHE.clear()
    warm = MRBaseIsolationVectorEnv(3, cfg)
    assert warm.warm_normalisers(chunk=2) == 6
    warm.reset(seed=4, options={"record": ["Kobe", "Erzinkan", "Rinaldi"], "orientation": "FP-y/FN-x"})
    np.testing.assert_array_equal(warm._norm, lazy._norm)
    assert warm.warm_normalisers() == 0  # nothing left to do


def test_array_records_of_one_name_keep_their_own_samples():
    """Lane banks are keyed by the record's samples too: two array records named alike
    (from_array's default name and source) must not share a ground motion or normaliser."""
    from mr_isolation_env.ground_motions.readers import from_array

    t = np.arange(0.0, 4.0, 0.005)
    quiet = from_array(0.5 * np.sin(2 * np.pi * t), 0.2 * np.cos(np.pi * t), 0.005)
    strong = from_array(3.0 * np.sin(2 * np.pi * t), 1.2 * np.cos(np.pi * t), 0.005)
    assert quiet.label == strong.label and quiet.source == strong.source
    assert quiet.digest != strong.digest
    vec = MRBaseIsolationVectorEnv(1)
    peaks = []
    for rec in (quiet, strong):
        vec.reset(seed=0, options={"record": [rec], "orientation": "FP-x/FN-y"})
        single = MRBaseIsolationEnv()
        single.reset(seed=0, options={"record": rec, "orientation": "FP-x/FN-y"})
        for _ in range(300):
            _, _, _, _, vinfo = vec.step(np.full((1, 16), 0.5))
            single.step(np.full(16, 0.5))
        np.testing.assert_array_equal(vec._norm[0], single._norm[0])
        peaks.append(single.episode_peaks()["base_disp_m"])
    assert peaks[1] > 3 * peaks[0]  # six times the ground motion: the strong record ran
