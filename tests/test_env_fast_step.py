"""The single env's step calls the compiled overload directly for plain float32/float64
arrays and goes through numba's dispatch for anything else: the results are the same."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np

from mr_isolation_env.envs.env import MRBaseIsolationEnv
from mr_isolation_env.sim.single_lane import env_step_reward


def _forms(a: np.ndarray):
    """The same 16 commands as float32, float64, read-only, strided, a list and an int row."""
    ro = a.astype(np.float64)
    ro.setflags(write=False)
    wide = np.repeat(a.astype(np.float64), 2)[::2]
    return [a.astype(np.float32), a.astype(np.float64), ro, wide, a.tolist(),
            np.round(a).astype(np.int64)]


def test_every_action_form_steps_like_the_dispatcher():
    rng = np.random.default_rng(4)
    fast, ref = MRBaseIsolationEnv(), MRBaseIsolationEnv()
    for e in (fast, ref):
        e.reset(seed=1, options={"record": "Kobe"})
    for k in range(60):
        a = rng.uniform(-0.2, 1.2, 16).astype(np.float32)
        form = _forms(a)[k % 6]
        o1, r1, _, _, i1 = fast.step(form)
        ref._call32 = ref._call64 = env_step_reward  # numba's own dispatch, every step
        o2, r2, _, _, i2 = ref.step(np.asarray(form, dtype=np.asarray(form).dtype))
        assert o1.tobytes() == o2.tobytes() and r1 == r2 and i1 == i2, k
    assert fast._call32 is not env_step_reward and fast._call64 is not env_step_reward
    assert fast._call32 is not None and fast._call64 is not None
    assert type(fast._call32) is not type(env_step_reward)  # the compiled entry point itself


def test_pickled_env_drops_the_entry_points_and_continues():
    env = MRBaseIsolationEnv()
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(20):
        env.step(rng.uniform(0, 1, 16).astype(np.float32))
    twin = pickle.loads(pickle.dumps(env))
    assert twin._call32 is None and twin._call64 is None
    for _ in range(20):
        a = rng.uniform(0, 1, 16).astype(np.float32)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = twin.step(a)
        assert o1.tobytes() == o2.tobytes() and r1 == r2


def test_info_terms_are_named_in_term_names_order():
    from mr_isolation_env.criteria.indices import TERM_NAMES, terms_by_name

    values = [float(j) + 0.5 for j in range(len(TERM_NAMES))]
    assert list(terms_by_name(values).items()) == list(zip(TERM_NAMES, values))
    env = gym.make("MRBaseIsolation-v0")
    env.reset(seed=3)
    _, _, _, _, info = env.step(np.full(16, 0.4, dtype=np.float32))
    u = env.unwrapped
    assert list(info["terms"]) == list(TERM_NAMES)
    assert list(info["terms"].values()) == u._terms[0].tolist()
    assert info["objective"] == float(u._wval[0])
