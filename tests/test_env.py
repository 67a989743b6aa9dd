"""The Gymnasium env (SPEC §7)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mr_isolation_env  # noqa: F401  (registers the env)
from mr_isolation_env.envs.env import MRBaseIsolationEnv

SHORT = {"records": ["El Centro"]}


@pytest.fixture(scope="module")
def env():
    e = gym.make("MRBaseIsolation-v0")
    yield e
    e.close()


def test_registered_both_ways():
    e1 = gym.make("MRBaseIsolation-v0")
    e2 = gym.make("mr_isolation_env:MRBaseIsolation-v0")
    assert isinstance(e1.unwrapped, MRBaseIsolationEnv) and isinstance(e2.unwrapped, MRBaseIsolationEnv)
    assert e1.action_space.shape == (16,) and e1.observation_space.shape == (22,)
    assert np.all(np.isfinite(e1.observation_space.low))


def test_gymnasium_check_env(env):
    check_env(env.unwrapped, skip_render_check=False)


def test_sb3_check_env_on_rescaled():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    e = gym.wrappers.RescaleAction(gym.make("MRBaseIsolation-v0"), -1.0, 1.0)
    sb3.check_env(e, warn=True)


def _rollout(seed: int, n: int = 300, options=None):
    e = gym.make("MRBaseIsolation-v0")
    obs, info = e.reset(seed=seed, options=options)
    rng = np.random.default_rng(seed)
    out = [obs]
    infos = [info]
    rewards = []
    for _ in range(n):
        obs, r, term, trunc, info = e.step(rng.uniform(0, 1, 16).astype(np.float32))
        out.append(obs)
        rewards.append(r)
        infos.append(info)
    return np.array(out), np.array(rewards), infos


def test_same_seed_same_trajectory():
    a, ra, ia = _rollout(3)
    b, rb, ib = _rollout(3)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ra, rb)
    assert ia == ib
    c, _, ic = _rollout(4)
    assert ic[0]["record"] != ia[0]["record"] or ic[0]["orientation"] != ia[0]["orientation"] \
        or not np.array_equal(a, c)


def test_same_seed_same_trajectory_with_noise():
    cfg = {"sensor_noise": 0.02, "measurement_delay": 2}
    runs = []
    for _ in range(2):
        e = gym.make("MRBaseIsolation-v0", config=cfg)
        obs, _ = e.reset(seed=11)
        seq = [obs]
        for _ in range(50):
            seq.append(e.step(np.full(16, 0.5, np.float32))[0])
        runs.append(np.array(seq))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_episode_truncates_with_J_in_info():
    e = gym.make("MRBaseIsolation-v0")
    obs, info = e.reset(seed=0, options={"record": "El Centro", "orientation": "FP-y/FN-x"})
    n = 0
    while True:
        obs, r, term, trunc, info = e.step(np.ones(16, np.float32))
        n += 1
        assert set(info["terms"]) and np.isfinite(r)
        if term or trunc:
            break
    assert trunc and not term
    assert n == len(e.unwrapped._ground) - 1
    J = info["J"]
    assert set(J) == {f"J{i}" for i in range(1, 10)}
    assert 0 < J["J3"] < 1 and 0 < J["J9"] < 1
    with pytest.raises(RuntimeError, match="ended"):
        e.unwrapped.step(np.ones(16))


def test_episode_J_equals_library_criteria():
    from mr_isolation_env.criteria.indices import criteria
    from mr_isolation_env.sim.simulation import simulate, uncontrolled_response

    e = MRBaseIsolationEnv()
    e.reset(seed=0, options={"record": "Kobe", "orientation": "FP-x/FN-y"})
    done = False
    while not done:
        _, _, term, trunc, info = e.step(np.full(16, 0.5, np.float32))
        done = term or trunc
    g = e.record.components("FP-x/FN-y")
    h = simulate(e.building, g, lambda obs: np.full(16, 0.5))
    J = criteria(h, uncontrolled_response(e.building, g))
    for k, v in J.items():
        assert info["J"][k] == pytest.approx(v, rel=1e-12)


def test_action_validation(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"non-finite values at indices \[2, 5\]"):
        a = np.zeros(16)
        a[2], a[5] = np.nan, np.inf
        env.unwrapped.step(a)
    with pytest.raises(ValueError, match=r"shape \(16,\)"):
        env.unwrapped.step(np.zeros(15))
    # out-of-range finite values are clipped, not rejected
    env.unwrapped.step(np.full(16, 3.0))
    assert np.all(env.unwrapped._cmd[0] == 1.0)


def test_unknown_names_list_valid_ones():
    e = MRBaseIsolationEnv()
    with pytest.raises((KeyError, ValueError), match="Newhall"):
        e.reset(options={"record": "Loma Prieta"})
    with pytest.raises((KeyError, ValueError), match="benchmark"):
        e.reset(options={"suite": "nope"})
    with pytest.raises(ValueError, match="unknown config key"):
        MRBaseIsolationEnv({"bogus": 1})
    with pytest.raises(ValueError, match="orientation"):
        e.reset(options={"record": "Kobe", "orientation": "sideways"})


def test_render_rgb_array():
    e = gym.make("MRBaseIsolation-v0", render_mode="rgb_array")
    e.reset(seed=0)
    for _ in range(20):
        e.step(np.ones(16, np.float32))
    frame = e.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 0
    e.close()


def test_model_exposed_for_model_based_policies(env):
    m = env.unwrapped.model
    assert m.A.shape == (54, 54) and m.B_devices.shape == (54, 16)
    assert m.P.shape == (16, 3) and m.dt == 0.005
    assert np.all(np.linalg.eigvals(m.A).real < 0)


def test_intensity_scales_uncontrolled_response():
    e = MRBaseIsolationEnv()
    e.reset(options={"record": "Kobe", "orientation": "FP-x/FN-y", "intensity": 1.0})
    a = e._unc.iso
    e.reset(options={"record": "Kobe", "orientation": "FP-x/FN-y", "intensity": 0.5})
    assert e._unc.iso == pytest.approx(0.5 * a, rel=1e-12)


def test_stroke_limit_terminates():
    e = MRBaseIsolationEnv({"stroke_limit": 0.05})
    e.reset(options={"record": "Rinaldi", "orientation": "FP-x/FN-y"})
    for _ in range(6000):
        _, _, term, trunc, info = e.step(np.zeros(16, np.float32))
        if term or trunc:
            break
    assert term and "stroke_limit" in info["termination"] and "J" in info


def test_measurement_delay_shifts_observations():
    opts = {"record": "El Centro", "orientation": "FP-x/FN-y"}
    plain, delayed = MRBaseIsolationEnv(), MRBaseIsolationEnv({"measurement_delay": 3})
    seq_p = [plain.reset(seed=0, options=opts)[0]]
    seq_d = [delayed.reset(seed=0, options=opts)[0]]
    for _ in range(40):
        a = np.full(16, 0.7, np.float32)
        seq_p.append(plain.step(a)[0])
        seq_d.append(delayed.step(a)[0])
    seq_p, seq_d = np.array(seq_p), np.array(seq_d)
    np.testing.assert_array_equal(seq_d[3:], seq_p[:-3])
    np.testing.assert_array_equal(seq_d[:3], np.repeat(seq_p[:1], 3, axis=0))


def test_noise_level_matches_config():
    e = MRBaseIsolationEnv({"sensor_noise": 0.05})
    clean = MRBaseIsolationEnv()
    o, _ = e.reset(seed=0, options={"record": "Kobe", "orientation": "FP-x/FN-y"})
    c, _ = clean.reset(seed=0, options={"record": "Kobe", "orientation": "FP-x/FN-y"})
    diffs = [o - c]
    for _ in range(400):
        o = e.step(np.zeros(16, np.float32))[0]
        c = clean.step(np.zeros(16, np.float32))[0]
        diffs.append(o - c)
    # noise RMS = 0.05 × scale, i.e. 0.05 in scaled units
    assert np.std(np.array(diffs)) == pytest.approx(0.05, rel=0.05)


@pytest.mark.parametrize("cfg, match", [({"stroke_limit": -1.0}, "stroke_limit"),
                                        ({"intensity": (2.0, 1.0)}, "intensity"),
                                        ({"intensity": 0.0}, "intensity"),
                                        ({"reward_weights": {"J1": float("nan")}}, "finite"),
                                        ({"reward_weights": {"J10": 1.0}}, "J10"),
                                        ({"n_sub": 0}, "n_sub"),
                                        ({"observation": ("base_disp", "nope")}, "nope")])
def test_bad_config_is_rejected(cfg, match):
    with pytest.raises(ValueError, match=match):
        MRBaseIsolationEnv(cfg)


def test_intensity_range_is_drawn():
    e = MRBaseIsolationEnv({"intensity": (0.5, 1.5)})
    seen = {e.reset(seed=s)[1]["intensity"] for s in range(5)}
    assert len(seen) == 5 and all(0.5 <= x <= 1.5 for x in seen)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copied_env_continues_identically(how):
    """The fused step works on buffers the Python side views: copies must keep that link."""
    import copy
    import pickle

    env = MRBaseIsolationEnv()
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(300):
        env.step(rng.uniform(0, 1, 16))
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    for _ in range(200):
        a = rng.uniform(0, 1, 16)
        o1, r1, _, _, i1 = env.step(a)
        o2, r2, _, _, i2 = twin.step(a)
        assert np.array_equal(o1, o2) and r1 == r2 and i1["terms"] == i2["terms"]
    assert env.episode_criteria() == twin.episode_criteria()
    from mr_isolation_env.criteria.running import A_N

    twin.reset(seed=5)  # reset zeroes the state the fused step then reads
    assert twin.simulator.w.sum() == 0.0 and twin._acc[0, A_N] == 1.0
    twin.step(np.ones(16))
    assert twin._acc[0, A_N] == 2.0 and np.abs(twin.simulator.u).max() > 0
