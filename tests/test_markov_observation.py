"""State fields of the observation and end-of-record semantics (issue 18, docs/env.md).

The state fields (``objective_peaks``, ``objective_rms``, ``elapsed_time``,
``elapsed_fraction``) must be the running accumulators behind ``info["J"]`` and
``info["objective"]`` at every step, in the single and the vector env; the default
observation must not change; ``end_of_record`` must give the same flags in the env, the
native vector env and SB3VecEnv.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.envs.env import MRBaseIsolationEnv
from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv
from mr_isolation_env.errors import ConfigError
from mr_isolation_env.ground_motions import from_array
from mr_isolation_env.plant.observation import (DEFAULT_FIELDS, PRIVILEGED_FIELDS, STATE_FIELDS,
                                                ObservationLayout, check_deployable, source_index)

STATE = ("objective_peaks", "objective_rms", "elapsed_time", "elapsed_fraction")
# state fields between and after the measured ones: the positions must be honoured
FIELDS = ("base_disp", "objective_peaks", "base_vel", "force", "objective_rms", "elapsed_time",
          "elapsed_fraction")
F32 = 2e-7  # relative rounding of a float32 observation


def _short_record(n: int = 240, seed: int = 3):
    """A short two-component record (m/s²) that drives the building well away from rest."""
    t = np.arange(n) * 0.005
    rng = np.random.default_rng(seed)
    env = np.sin(np.pi * t / t[-1])
    fn = 4.0 * env * np.sin(2 * np.pi * 0.8 * t) + rng.normal(0, 0.3, n)
    fp = 3.0 * env * np.sin(2 * np.pi * 1.3 * t + 0.4) + rng.normal(0, 0.3, n)
    return from_array(fn, fp, 0.005, name=f"short{seed}")


def _actions(rng: np.random.Generator, shape) -> np.ndarray:
    return rng.uniform(0.0, 1.0, shape).astype(np.float32)


def _check_step(layout: ObservationLayout, obs: np.ndarray, J_now: dict[str, float], n: int,
                N: int, k: int, weights: np.ndarray, objective: float) -> None:
    """The obs's state fields against J so far (n samples of N), the step index k, W(t)."""
    sl = layout.slices
    peaks = obs[sl["objective_peaks"]].astype(float)
    rms = obs[sl["objective_rms"]].astype(float)
    want_peaks = np.array([J_now[j] for j in ("J1", "J2", "J3", "J4", "J5", "J6")])
    # J so far takes its RMS over the n samples seen; W(t) over the record's N
    want_rms = np.array([J_now["J7"], J_now["J8"]]) * np.sqrt(n / N)
    np.testing.assert_allclose(peaks, want_peaks, rtol=F32, atol=1e-30)
    np.testing.assert_allclose(rms, want_rms, rtol=F32, atol=1e-30)
    assert obs[sl["elapsed_time"]][0] == pytest.approx(k * 0.005 / 30.0, rel=F32)
    assert obs[sl["elapsed_fraction"]][0] == pytest.approx(k / (N - 1), rel=F32)
    W = float(np.dot(weights[:8], np.r_[peaks, rms]) + weights[8] * J_now["J9"])
    assert W == pytest.approx(objective, rel=1e-6, abs=1e-12)


def test_state_fields_are_the_running_accumulators_single_env():
    rec = _short_record()
    env = MRBaseIsolationEnv({"observation": FIELDS, "reward_weights": {j: 1.0 for j in J_NAMES}})
    lay = env.observation_layout
    obs, info = env.reset(seed=1, options={"record": rec, "orientation": "FP-x/FN-y"})
    N = 240
    rng = np.random.default_rng(0)
    assert env.observation_space.shape == (lay.size,) == (32,)
    np.testing.assert_array_equal(obs[lay.positions()[1]], 0.0)  # at rest: every J_j(0) = 0
    growth = 0
    for k in range(1, N):
        obs, r, term, trunc, info = env.step(_actions(rng, 16))
        assert env.observation_space.contains(obs)
        J_now = env.episode_criteria()
        _check_step(lay, obs, J_now, k + 1, N, k, env.objective_weights, info["objective"])
        # the float64 source of the fields: W(t) to 1e-12, J1–J6 to 1e-12
        s = env.objective_state()
        assert float(np.dot(env.objective_weights[:8], s) + env.objective_weights[8] * J_now["J9"]) \
            == pytest.approx(info["objective"], rel=1e-12, abs=1e-300)
        np.testing.assert_allclose(s[:6], [J_now[j] for j in J_NAMES[:6]], rtol=1e-12, atol=0)
        growth += s[2] > 0
        if term or trunc:
            break
    assert k == N - 1 and trunc and not term
    np.testing.assert_allclose(s, [info["J"][j] for j in J_NAMES[:8]], rtol=1e-12, atol=0)
    assert growth > N // 2 and s[2] > 0.05  # the record moves the isolators: no trivial zeros


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_state_fields_in_the_vector_env_equal_the_single_env(mode):
    recs = [_short_record(200, 3), _short_record(260, 4), _short_record(230, 5)]
    cfg = {"observation": FIELDS}
    venv = MRBaseIsolationVectorEnv(3, cfg, autoreset_mode=mode)
    opts = {"record": recs, "orientation": ["FP-x/FN-y", "FP-y/FN-x", "FP-x/FN-y"]}
    vobs, _ = venv.reset(seed=0, options=opts)
    singles = [MRBaseIsolationEnv(cfg) for _ in recs]
    sobs = [e.reset(seed=0, options={"record": r, "orientation": o})[0]
            for e, r, o in zip(singles, recs, opts["orientation"])]
    rng = np.random.default_rng(1)
    lay = venv.observation_layout
    ended = np.zeros(3, bool)
    for _ in range(235):
        a = _actions(rng, (3, 16))
        vobs, _, vterm, vtrunc, vinfo = venv.step(a.astype(np.float64))
        for i, e in enumerate(singles):
            if ended[i]:
                continue
            o, _, te, tr, info = e.step(a[i])
            final = vinfo["final_obs"][i] if (mode == AutoresetMode.SAME_STEP and (vterm[i] or vtrunc[i])) \
                else vobs[i]
            np.testing.assert_array_equal(final, o)  # bit for bit, state fields included
            assert vinfo["objective"][i] == info["objective"]
            assert (vterm[i], vtrunc[i]) == (te, tr)
            if te or tr:
                ended[i] = True
                if mode == AutoresetMode.SAME_STEP:  # the reset lane observes its fresh episode
                    np.testing.assert_array_equal(vobs[i][lay.positions()[1]], 0.0)
                s = e.objective_state()
                np.testing.assert_allclose(s, [vinfo["J"][j][i] for j in J_NAMES[:8]], rtol=1e-12, atol=0)
    assert ended[0] and ended[2] and not ended[1]


def test_default_observation_unchanged():
    """The measured part of a layout with state fields is bitwise the default observation,
    and reward, W(t) and J are bitwise those of the default env."""
    rec = _short_record()
    base = MRBaseIsolationEnv()
    rich = MRBaseIsolationEnv({"observation": DEFAULT_FIELDS + STATE})
    assert base.observation_layout.fields == DEFAULT_FIELDS and base.observation_space.shape == (22,)
    assert base.observation_layout.state_fields == () and base.observation_layout.privileged == ()
    opts = {"record": rec, "orientation": "FP-y/FN-x"}
    o1, _ = base.reset(seed=2, options=opts)
    o2, _ = rich.reset(seed=2, options=opts)
    np.testing.assert_array_equal(o1, o2[:22])
    rng = np.random.default_rng(2)
    for _ in range(239):
        a = _actions(rng, 16)
        o1, r1, _, t1, i1 = base.step(a)
        o2, r2, _, t2, i2 = rich.step(a)
        assert o1.dtype == o2.dtype == np.float32
        np.testing.assert_array_equal(o1, o2[:22])
        assert r1 == r2 and i1["objective"] == i2["objective"]
    assert t1 and t2 and i1["J"] == i2["J"]


def test_privileged_fields_are_labelled():
    lay = ObservationLayout(FIELDS)
    assert set(PRIVILEGED_FIELDS) == {"objective_peaks", "objective_rms", "elapsed_fraction",
                                      "plant_state", "plant_draw"}  # the last two: issue 27
    assert set(PRIVILEGED_FIELDS) < set(STATE_FIELDS)
    assert lay.privileged == ("objective_peaks", "objective_rms", "elapsed_fraction")
    assert lay.state_fields == STATE[:2] + STATE[2:]
    assert lay.sensor_layout.fields == DEFAULT_FIELDS
    check_deployable(DEFAULT_FIELDS + ("elapsed_time",))  # measurable: passes
    with pytest.raises(ValueError, match="privileged field.*objective_rms.*elapsed_fraction"):
        check_deployable(lay)
    with pytest.raises(ValueError, match="state field"):
        source_index(lay)
    with pytest.raises(ValueError, match="state field"):
        lay.raw(np.zeros(200), np.zeros(2), np.zeros(16))
    with pytest.raises(ConfigError, match="at least one measured field"):
        MRBaseIsolationEnv({"observation": ("elapsed_time",)})


# -- end of the record ----------------------------------------------------------------

def _flags_single(mode: str, rec, limit=None):
    env = MRBaseIsolationEnv({"end_of_record": mode, "max_episode_steps": limit})
    env.reset(seed=0, options={"record": rec, "orientation": "FP-x/FN-y"})
    steps = 0
    while True:
        _, r, te, tr, info = env.step(np.full(16, 0.3))
        steps += 1
        if te or tr:
            return steps, te, tr, info


@pytest.mark.parametrize("mode", ["truncate", "terminate"])
def test_end_of_record_single_and_vector_env_agree(mode):
    rec = _short_record(210)
    steps, te, tr, info = _flags_single(mode, rec)
    assert steps == 209 and (te, tr) == ((True, False) if mode == "terminate" else (False, True))
    assert "J" in info and "terminated" not in info  # no stroke-limit charge at the record's end
    # a max_episode_steps cut is a time limit whatever end_of_record says
    steps, te, tr, _ = _flags_single(mode, rec, limit=40)
    assert (steps, te, tr) == (40, False, True)
    for am in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        venv = MRBaseIsolationVectorEnv(2, {"end_of_record": mode}, autoreset_mode=am)
        venv.reset(seed=0, options={"record": [rec, _short_record(300, 4)], "orientation": "FP-x/FN-y"})
        for k in range(209):
            _, _, vte, vtr, vinfo = venv.step(np.full((2, 16), 0.3))
        assert (bool(vte[0]), bool(vtr[0])) == ((True, False) if mode == "terminate" else (False, True))
        assert not vte[1] and not vtr[1]
        np.testing.assert_allclose(vinfo["J"]["J3"][0], _flags_single(mode, rec)[3]["J"]["J3"], rtol=0)
        assert "terminated" not in vinfo


@pytest.mark.parametrize("mode", ["truncate", "terminate"])
def test_end_of_record_in_sb3_vec_env(mode):
    pytest.importorskip("stable_baselines3")
    from agents.sb3.vec_env import SB3VecEnv

    cfg = {"records": ["Erzinkan"], "orientations": ("FP-x/FN-y",), "end_of_record": mode}
    venv = SB3VecEnv(2, cfg, seed=0)
    single = MRBaseIsolationEnv(cfg)
    single.reset(seed=0)
    venv.reset()
    n = 4259  # Erzinkan: 4260 samples at 0.005 s
    act = np.zeros((2, 16))  # [−1, 1] → command 0.5
    for k in range(n):
        obs, rew, dones, infos = venv.step(act)
        _, _, te, tr, sinfo = single.step(np.full(16, 0.5))
        if k < n - 1:
            assert not dones.any()
    assert dones.all() and (te or tr)
    for i in range(2):
        assert infos[i]["TimeLimit.truncated"] is (mode == "truncate") is tr
        assert (not infos[i]["TimeLimit.truncated"]) is te
        assert infos[i]["terminal_observation"].shape == obs[i].shape
        assert "terminated" not in infos[i]
        assert infos[i]["J"]["J3"] == pytest.approx(sinfo["J"]["J3"], rel=1e-12)


def test_end_of_record_config_is_checked():
    for bad in ("Terminate", "", None, 1, ("terminate",)):
        with pytest.raises(ConfigError, match="end_of_record must be one of") as exc:
            MRBaseIsolationEnv({"end_of_record": bad})
        assert exc.value.key == "end_of_record"


def test_state_fields_in_the_evaluation_harness_equal_the_env():
    """A policy evaluated by the harness sees the state fields the env gives it (issue 18:
    an agent trained on them is evaluated on them)."""
    from mr_isolation_env.evaluation.harness import evaluate

    rec, orient = "Gazli, USSR / Karakyr", "FP-x/FN-y"
    seen: list[np.ndarray] = []

    class Recorder:
        def reset(self, n_lanes: int = 1) -> None:
            pass

        def act(self, obs):
            seen.append(np.array(obs[0]))  # lane 0: the first case (FP-x/FN-y)
            return np.full((obs.shape[0], 16), 0.5)

    layouts = []

    def factory(env):
        layouts.append(env.unwrapped.observation_layout)  # the harness orders the fields its way
        return Recorder()

    factory.env_config = {"observation": FIELDS}
    evaluate({"rec": factory}, suite="out-of-sample-val", records=[rec], orientations=(orient,))
    env = MRBaseIsolationEnv({"suite": "out-of-sample-val", "records": [rec], "observation": FIELDS})
    obs, _ = env.reset(seed=0, options={"record": rec, "orientation": orient})
    mine, theirs = env.observation_layout.slices, layouts[0].slices
    assert set(theirs) == set(FIELDS)
    n = min(len(seen), 1500)
    assert n > 1000
    for k in range(n):
        for f in FIELDS:
            np.testing.assert_allclose(seen[k][theirs[f]], obs[mine[f]], rtol=1e-6, atol=1e-9,
                                       err_msg=f"step {k}, {f}")
        obs, *_ = env.step(np.full(16, 0.5, dtype=np.float32))
    late = seen[n - 1][theirs["objective_peaks"]]
    assert np.all(late[:5] > 0.01)  # the peaks have grown: the check compared live values
