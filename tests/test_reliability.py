"""Issue 20, defects 4–8: every bad input gets a clear error, a failed call changes
nothing, termination never pays, record files are checked (docs/trust.md)."""

from __future__ import annotations

import copy
import warnings

import gymnasium as gym
import numpy as np
import pytest

import mr_isolation_env  # noqa: F401  (registers the env)
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.envs.env import MRBaseIsolationEnv
from mr_isolation_env.envs.termination import PHYSICAL_STROKE
from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv
from mr_isolation_env.errors import (ActionError, BenchmarkFileWarning, ConfigError,
                                     ImplausibleRecordWarning, RecordFormatError, StrokeWarning)
from mr_isolation_env.ground_motions import BENCHMARK_RECORDS, load_suite

from .conftest import write_benchmark_folder

OPTS = {"record": "Kobe", "orientation": "FP-x/FN-y"}


def _state(env) -> tuple:
    """Everything an episode is made of, as bytes (bitwise comparison)."""
    sim = env.simulator
    arena = env._arena.buffer.tobytes() if hasattr(env, "_arena") else b""
    arrays = [sim.state.buffer, getattr(env, "_acc"), getattr(env, "_norm")]
    extra = ()
    if isinstance(env, MRBaseIsolationVectorEnv):
        arrays += [env._off, env._len, env._k, env._scale, env._end]
        extra = (tuple(env._labels), tuple(env._orientations), tuple(map(id, env._case)))
    else:
        extra = (env._k, env.record.label, env.orientation, env.intensity, id(env._ground))
    rng = env.np_random.bit_generator.state if hasattr(env, "np_random") else \
        env._np_random.bit_generator.state
    return tuple(np.asarray(a).tobytes() for a in arrays) + (arena,) + extra + (str(rng),)


# -- defect 4: a failed reset leaves the env exactly as before ------------------------
def test_failed_single_reset_changes_nothing_and_the_episode_goes_on():
    env = MRBaseIsolationEnv()
    env.reset(seed=0, options=OPTS)
    for _ in range(100):
        env.step(np.full(16, 0.3))
    twin = copy.deepcopy(env)
    before = _state(env)
    for bad in ({"record": "El Centro", "orientation": "bogus"},
                {"record": "El Centro", "intensity": (2.0, 0.5)},
                {"record": "Nope"}, {"orientation": None}):
        with pytest.raises(ValueError):
            env.reset(seed=7, options=bad)
        assert _state(env) == before, bad
    for _ in range(50):
        o1, r1, _, _, i1 = env.step(np.full(16, 0.6))
        o2, r2, _, _, i2 = twin.step(np.full(16, 0.6))
        assert np.array_equal(o1, o2) and r1 == r2 and i1 == i2
    assert i1["record"] == "Kobe"


def test_failed_vector_reset_changes_nothing_and_the_lanes_go_on():
    vec = MRBaseIsolationVectorEnv(8)
    vec.reset(seed=0)
    for _ in range(40):
        vec.step(np.full((8, 16), 0.3))
    twin = copy.deepcopy(vec)
    before = _state(vec)
    orient = ["FP-x/FN-y"] * 8
    orient[5] = "bogus"
    for bad in ({"record": ["El Centro"] * 8, "orientation": orient},
                {"record": ["El Centro"] * 7},
                {"intensity": [1.0] * 7 + [-1.0]}):
        with pytest.raises(ConfigError):
            vec.reset(seed=3, options=bad)
        assert _state(vec) == before, bad
    with pytest.raises(ConfigError, match="seed"):
        vec.reset(seed=[1, 2, 3])
    assert _state(vec) == before
    for _ in range(30):
        o1, r1, *_ = vec.step(np.full((8, 16), 0.6))
        o2, r2, *_ = twin.step(np.full((8, 16), 0.6))
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2)


# -- defect 5: termination is charged, never paid ----------------------------------------
def _run(env, options, action=0.0):
    env.reset(seed=0, options=options)
    total = 0.0
    while True:
        _, r, term, trunc, info = env.step(np.full(16, action))
        total += r
        if term or trunc:
            return total, term, info


def test_terminated_episode_costs_at_least_running_on():
    """Sylmar ×10, passive-off, stroke_limit 3 m: the issue's case (return −0.31 before)."""
    opts = {"record": "Sylmar", "orientation": "FP-x/FN-y", "intensity": 10.0}
    limited = MRBaseIsolationEnv({"stroke_limit": 3.0})
    total, term, info = _run(limited, opts)
    full, term_full, info_full = _run(MRBaseIsolationEnv({"stroke_limit": None}), opts)
    assert term and not term_full
    assert total <= full - 0.05  # −1.031 against −0.962: stopping early does not pay
    w = limited.objective_weights
    assert total == pytest.approx(-sum(wj * info["J"][j] for wj, j in zip(w, J_NAMES)), abs=1e-9)
    assert "stroke_limit" in info["terminated"] and info["J"]["J3"] >= 1.0
    assert info["J_at_termination"]["J3"] < 0.5  # the uncharged J of the 3.8 s seen
    with pytest.raises(RuntimeError, match="ended"):
        limited.step(np.zeros(16))


def test_vector_lane_is_charged_as_the_single_env():
    opts = {"record": "Sylmar", "orientation": "FP-x/FN-y", "intensity": 3.0}
    single = MRBaseIsolationEnv({"stroke_limit": 0.3})
    total, term, info = _run(single, opts)
    vec = MRBaseIsolationVectorEnv(2, {"stroke_limit": 0.3})
    vec.reset(seed=0, options=opts)
    ret = np.zeros(2)
    for _ in range(6000):
        _, r, t, tr, vinfo = vec.step(np.zeros((2, 16)))
        ret += r
        if t.any() or tr.any():
            break
    assert term and t.all()
    assert ret[0] == pytest.approx(total, abs=1e-9)
    assert vinfo["terminated"][0] == info["terminated"]
    for j in J_NAMES:
        assert vinfo["J"][j][0] == pytest.approx(info["J"][j], rel=1e-12)


def test_physical_stroke_is_the_benchmark_envelope():
    """PHYSICAL_STROKE (1.7 m) is the largest uncontrolled isolator displacement of the 14
    benchmark cases (1.678 m), rounded up: no default table passes it."""
    env = MRBaseIsolationEnv()
    peaks = [env.reset(options={"record": r.name, "orientation": o})[1] and env._unc.iso
             for r in load_suite("benchmark") for o in ("FP-x/FN-y", "FP-y/FN-x")]
    assert max(peaks) == pytest.approx(1.678, abs=1e-3) and max(peaks) < PHYSICAL_STROKE


def test_evaluate_warns_beyond_the_stroke_and_default_tables_stay():
    from mr_isolation_env.evaluation.harness import evaluate, render
    from mr_isolation_env.policy_names import policy_factory

    pol = {"passive-off": policy_factory("passive-off")}
    with warnings.catch_warnings():
        warnings.simplefilter("error", StrokeWarning)
        plain = evaluate(pol, records=["El Centro"])
    assert "beyond_stroke" not in plain.attrs
    assert "beyond_stroke" not in render(plain, "json") and "stroke" not in render(plain, "markdown")
    with pytest.warns(StrokeWarning, match="Ji-Ji"):
        df = evaluate(pol, records=["Ji-Ji"], intensity=1.3)
    assert df.attrs["beyond_stroke"][0]["peak_base_disp_m"] > PHYSICAL_STROKE
    assert "Beyond the isolators' stroke" in render(df, "markdown")
    assert render(df, "csv").splitlines()[0] == render(plain, "csv").splitlines()[0]


# -- defect 6: files checked up front ------------------------------------------------------
def _folder(tmp_path, edit=None):
    folder = write_benchmark_folder(tmp_path / "records")
    if edit:
        path = folder / "newhall.txt"
        lines = path.read_text().splitlines()
        path.write_text("\n".join(edit(lines)) + "\n")
    return folder


def test_truncated_benchmark_file_is_rejected(tmp_path):
    folder = _folder(tmp_path, lambda lines: lines[: int(0.4 * len(lines))])
    with pytest.raises(RecordFormatError, match=r"newhall\.txt.*6000"):
        load_suite("benchmark", folder)


def test_spikes_warn_or_fail_naming_the_file(tmp_path):
    def spike(value):
        def edit(lines):
            i = next(k for k, ln in enumerate(lines) if not ln.startswith("%")) + 100
            lines[i] = f"{value}\t0.0"
            return lines
        return edit

    with pytest.warns(ImplausibleRecordWarning, match="newhall"), \
            pytest.warns(BenchmarkFileWarning, match="newhall"):
        load_suite("benchmark", _folder(tmp_path / "a", spike(6 * 981.0)))   # 6 g
    for value in (1e4 * 981.0, 1e300):                                        # 10 000 g, 1e300
        with pytest.raises(RecordFormatError, match=r"newhall\.txt: line \d+: acceleration"):
            load_suite("benchmark", _folder(tmp_path / str(value), spike(value)))


def test_the_conftest_folder_is_the_benchmark(records_dir):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(load_suite("benchmark", records_dir)) == len(BENCHMARK_RECORDS)


@pytest.mark.parametrize("where, text", [("dir", "is a folder"), ("/proc/mr.csv", "cannot write"),
                                         ("missing/x.csv", "does not exist")])
def test_out_is_checked_before_the_run(tmp_path, where, text):
    import time

    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    out = tmp_path if where == "dir" else (tmp_path / where if where.startswith("m") else where)
    t = time.perf_counter()
    res = CliRunner().invoke(app, ["evaluate", "--policies", "passive-off", "--out", str(out)])
    assert res.exit_code == 2 and text in " ".join(res.output.split()), res.output
    assert time.perf_counter() - t < 5.0  # refused before simulating anything


# -- defect 7: each bad value names its key (and is not a numpy/gymnasium error) ------------
@pytest.mark.parametrize("cfg, key", [
    ({"orientations": ()}, "orientations"), ({"records": []}, "records"),
    ({"observation": ()}, "observation"), ({"orientations": ["FP-x"]}, "orientations"),
    ({"stroke_limit": "3"}, "stroke_limit"), ({"intensity": "2"}, "intensity"),
    ({"intensity": (1, 2, 3)}, "intensity"), ({"intensity": True}, "intensity"),
    ({"n_sub": None}, "n_sub"), ({"n_sub": float("nan")}, "n_sub"), ({"n_sub": 10**6}, "n_sub"),
    ({"n_sub": 2.0}, "n_sub"), ({"n_sub": True}, "n_sub"),
    ({"bearing_stiffness": 1e308}, "bearing_stiffness"), ({"eta": -1}, "eta"),
    ({"reward_weights": {"J1": "a"}}, "reward_weights"), ({"reward_weights": {"J1": 1e308}}, "reward_weights"),
    ({"reward_shaping": True}, "reward_shaping"), ({"reward_shaping": 1j}, "reward_shaping"),
    ({"measurement_delay": 1.5}, "measurement_delay"), ({"sensor_noise": float("inf")}, "sensor_noise"),
    ({"max_episode_steps": 0}, "max_episode_steps"), ({"records_dir": 3}, "records_dir"),
])
def test_bad_config_names_the_key(cfg, key):
    with pytest.raises(ConfigError, match=key) as exc:
        MRBaseIsolationEnv(cfg)
    assert exc.value.key.startswith(key) and isinstance(exc.value, ValueError)


def test_strings_are_one_item_and_numpy_scalars_are_numbers():
    env = MRBaseIsolationEnv({"orientations": "FP-y/FN-x", "observation": "force",
                              "reward_shaping": np.float32(0.5), "intensity": np.float64(1.5),
                              "n_sub": np.int64(2)})
    assert env.config["orientations"] == ("FP-y/FN-x",) and env.observation_space.shape == (16,)
    _, info = env.reset(seed=0)
    assert info["orientation"] == "FP-y/FN-x" and info["intensity"] == 1.5


@pytest.mark.parametrize("options, key", [
    ({"intensity": (2, 0.5)}, "intensity"), ({"intensity": (1, 2, 3)}, "intensity"),
    ({"intensity": None}, "intensity"), ({"intensity": 1e9}, "intensity"),
    ({"orientation": ""}, "orientation"), ({"orientation": None}, "orientation"),
    ({"record": None}, "record"), ({"record": 5}, "record"), ({"suite": ""}, "suite"),
    ({"bogus": 1}, "bogus"), ("record", "options"),
])
def test_bad_reset_option_names_the_key(options, key):
    env = MRBaseIsolationEnv()
    with pytest.raises(ConfigError, match=key):
        env.reset(options=options)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_seed_is_a_config_error(seed):
    with pytest.raises(ConfigError, match="seed"):
        MRBaseIsolationEnv().reset(seed=seed)


@pytest.mark.parametrize("action", [np.full(16, 0.5 + 0.5j), np.full(16, "0.5"), [0.5] * 15,
                                    np.full((2, 16), 0.5), [[0.5], [0.5, 0.5]]])
def test_bad_actions_raise_action_error(action):
    env = MRBaseIsolationEnv()
    env.reset(seed=0, options=OPTS)
    with pytest.raises(ActionError):
        env.step(action)
    vec = MRBaseIsolationVectorEnv(1)
    vec.reset(seed=0, options=OPTS)
    with pytest.raises(ActionError):
        vec.step(np.asarray([action], dtype=object) if isinstance(action, list) else action[None])


# -- defect 8: the vector-env contract --------------------------------------------------------
def test_per_lane_seeds_draw_as_the_single_env():
    vec = MRBaseIsolationVectorEnv(4)
    _, info = vec.reset(seed=[5, 6, 7, 8])
    _, other = vec.reset(seed=[5, 9, 10, 11])
    for lane, s in enumerate([5, 6, 7, 8]):
        _, single = MRBaseIsolationEnv().reset(seed=s)
        assert (info["record"][lane], info["orientation"][lane]) == (single["record"], single["orientation"])
    assert other["record"][0] == info["record"][0]
    keys = [(r, o) for r, o in zip(other["record"][1:], other["orientation"][1:])]
    expect = [(i["record"], i["orientation"]) for i in
              (MRBaseIsolationEnv().reset(seed=s)[1] for s in (9, 10, 11))]
    assert keys == expect


def test_step_before_reset_and_short_lists():
    vec = MRBaseIsolationVectorEnv(3)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((3, 16)))
    with pytest.raises(ConfigError, match="record.*num_envs = 3"):
        vec.reset(options={"record": ["Kobe", "Sylmar"]})
    with pytest.raises(ConfigError, match="intensity.*tuple"):
        vec.reset(options={"intensity": [0.5, 2.0]})


def test_intensity_lists_are_per_lane_and_tuples_are_ranges():
    vec = MRBaseIsolationVectorEnv(3)
    _, info = vec.reset(seed=0, options={"intensity": [0.5, 1.0, 2.0]})
    assert info["intensity"].tolist() == [0.5, 1.0, 2.0]
    _, info = vec.reset(seed=0, options={"intensity": (0.5, 2.0)})
    assert len(set(info["intensity"].tolist())) == 3 and all(0.5 <= x <= 2 for x in info["intensity"])


def _tree(d, p=""):
    out = {}
    for k, v in d.items():
        out.update(_tree(v, p + k + "/") if isinstance(v, dict) else {p + k: str(np.asarray(v).dtype)})
    return out


def test_native_info_layout_equals_sync_mode_and_max_episode_steps_truncates():
    opts = {"record": "Erzinkan", "orientation": "FP-x/FN-y"}
    runs = {}
    for mode, kw in (("sync", {"config": {"max_episode_steps": 60}}),
                     ("vector_entry_point", {"max_episode_steps": 60})):
        env = gym.make_vec("MRBaseIsolation-v0", num_envs=2, vectorization_mode=mode, **kw)
        _, i0 = env.reset(seed=0, options=opts)
        for k in range(1, 100):
            _, _, term, trunc, info = env.step(np.full((2, 16), 0.3, np.float32))
            if k == 1:
                i1 = info
            if trunc.any():
                break
        assert k == 60 and trunc.all() and not term.any()
        runs[mode] = (i0, i1, info)
        env.close()
    for a, b in zip(runs["sync"], runs["vector_entry_point"]):
        assert _tree(a) == _tree(b)
    for j in J_NAMES:
        np.testing.assert_allclose(runs["sync"][2]["J"][j], runs["vector_entry_point"][2]["J"][j],
                                   rtol=1e-12)


def test_single_env_max_episode_steps_gives_j_and_return():
    env = MRBaseIsolationEnv({"max_episode_steps": 200})
    total, term, info = _run(env, OPTS, 0.4)
    assert not term and env._k == 200
    assert info["J"] == env.episode_criteria()
    w = env.objective_weights
    assert total == pytest.approx(-sum(wj * info["J"][j] for wj, j in zip(w, J_NAMES)), abs=1e-9)


def test_cli_prints_one_stroke_line(capsys):
    import pandas as pd

    from mr_isolation_env.cli import _warn_stroke

    df = pd.DataFrame()
    _warn_stroke(df)
    assert capsys.readouterr().err == ""
    df.attrs["beyond_stroke"] = [{"label": "Ji-Ji", "orientation": "FP-x/FN-y", "policy": "passive-off",
                                  "peak_base_disp_m": 2.05}]
    _warn_stroke(df)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "2.05 m: passive-off on Ji-Ji" in err


def test_sb3_vec_env_passes_the_termination_on():
    pytest.importorskip("stable_baselines3")
    from agents.sb3.vec_env import SB3VecEnv

    venv = SB3VecEnv(2, {"records": ["Sylmar"], "stroke_limit": 0.05, "intensity": 3.0}, seed=0)
    venv.reset()
    for _ in range(6000):
        venv.step_async(np.ones((2, 16)))
        _, _, dones, infos = venv.step_wait()
        if dones.any():
            break
    i = int(np.flatnonzero(dones)[0])
    assert "stroke_limit" in infos[i]["terminated"] and not infos[i]["TimeLimit.truncated"]
    assert min(infos[i]["J"][j] for j in ("J1", "J3", "J7")) >= 1.0


def test_gym_make_time_limit_truncation_gives_the_j_so_far():
    """gym.make(..., max_episode_steps=N): Gymnasium's TimeLimit truncates outside the env;
    EpisodeCriteriaOnTruncation around it adds the J so far, as the env's own limit does
    (defect 8)."""
    from mr_isolation_env.envs.wrappers import EpisodeCriteriaOnTruncation

    runs = []
    for make in (lambda: EpisodeCriteriaOnTruncation(gym.make("MRBaseIsolation-v0", max_episode_steps=60)),
                 lambda: gym.make("MRBaseIsolation-v0", config={"max_episode_steps": 60})):
        env = make()
        env.reset(seed=0, options=OPTS)
        for k in range(1, 100):
            _, _, term, trunc, info = env.step(np.full(16, 0.3, np.float32))
            if term or trunc:
                break
        assert k == 60 and trunc and not term
        assert set(info["J"]) == set(J_NAMES) and all(np.isfinite(v) for v in info["J"].values())
        assert info["J"] == env.unwrapped.episode_criteria()
        assert set(info["peaks"]) == {"base_disp_m", "drift_ratio", "floor_acc_g"}
        runs.append(info)
        env.close()
    # the time limit's J uses the same running accumulators as the env's own limit
    for j in ("J1", "J2", "J3", "J4", "J5"):
        assert runs[0]["J"][j] == runs[1]["J"][j]
