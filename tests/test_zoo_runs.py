"""RL Baselines3 Zoo run folders through ``sb3:`` (agents/sb3/zoo_runs.py, issue 18).

Two tiny zoo runs are trained here by ``python -m rl_zoo3.train --gym-packages
mr_isolation_env`` on ``out-of-sample-train`` (episodes cut at 200 steps = 1 s):
PPO under the shipped YAMLs' ``RescaleAction(-1, 1)`` with ``ground_acc`` in the
observation, ``env_kwargs`` on the command line and an eval callback (``best_model.zip``);
SAC with no wrapper (the env's own ``Box(0, 1)``: SB3 squashes and rescales) and
``env_kwargs`` in its YAML only. The loaded policy must send the env exactly the commands
the zoo's own stack (``rl_zoo3.utils.create_test_env`` + ``ALGO.load``) sends it.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("rl_zoo3")
yaml = pytest.importorskip("yaml")

from agents.sb3 import zoo_runs  # noqa: E402
from agents.sb3.loading import convert_pickled_run, factory, sb3_factory  # noqa: E402
from mr_isolation_env import ENV_ID  # noqa: E402

SHORT = "Gazli, USSR / Karakyr"  # 16.3 s, out-of-sample-val
OBS = ("base_disp", "base_vel", "force", "ground_acc")
ENV_KWARGS = ("config:{'suite': 'out-of-sample-train', 'max_episode_steps': 200, "
              f"'observation': {OBS!r}}}")
PPO_YML = f"""{ENV_ID}:
  n_envs: 1
  n_timesteps: 512
  policy: 'MlpPolicy'
  normalize: true
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
  env_kwargs:
    config:
      suite: out-of-sample-train
  n_steps: 256
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[32, 32], log_std_init=-1.0)"
"""
SAC_YML = f"""{ENV_ID}:
  n_timesteps: 300
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_kwargs:
    config:
      suite: out-of-sample-train
      max_episode_steps: 200
  learning_starts: 200
  buffer_size: 1000
  batch_size: 32
  policy_kwargs: "dict(net_arch=[32, 32])"
"""


#: one interpreter trains every run (rl_zoo3's imports cost ≈ 4 s of CPU each time)
_DRIVER = ("import json, sys, rl_zoo3.train as t\n"
           "for argv in json.loads(sys.argv[1]):\n    sys.argv = argv\n    t.train()")


def _zoo_args(algo: str, *extra: str) -> list[str]:
    return ["rl_zoo3.train", "--algo", algo, "--env", ENV_ID, "--gym-packages", "mr_isolation_env",
            "-conf", f"{algo}.yml", "-f", "logs", "--seed", "0", "--num-threads", "1", *extra]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, Path]:
    """{algo: run folder} as ``rl_zoo3.train`` left them (pickled normalisers; ≈ 20 s of CPU
    for both, in one subprocess)."""
    import json

    root = tmp_path_factory.mktemp("zoo")
    (root / "ppo.yml").write_text(PPO_YML)
    (root / "sac.yml").write_text(SAC_YML)
    runs = [_zoo_args("ppo", "--env-kwargs", ENV_KWARGS, "--eval-freq", "256", "--eval-episodes", "1",
                      "--n-eval-envs", "1"),
            _zoo_args("sac", "--eval-freq", "-1")]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", _DRIVER, json.dumps(runs)], cwd=root, env=env,
                         capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:]
    print(f"zoo training: {time.perf_counter() - t:.1f} s")
    return {algo: root / "logs" / algo / f"{ENV_ID}_1" for algo in ("ppo", "sac")}


def _copy(run: Path, dest: Path) -> Path:
    """A copy of a run under dest/ALGO/NAME (an algo folder of its own)."""
    out = dest / run.parent.name / run.name
    shutil.copytree(run, out)
    return out


@pytest.fixture()
def converted(trained, tmp_path) -> dict[str, Path]:
    runs = {k: _copy(v, tmp_path) for k, v in trained.items()}
    for run in runs.values():
        with pytest.warns(UserWarning, match="unpickling"):
            assert convert_pickled_run(run) == [run / ENV_ID / "vecnormalize.npz"]
    return runs


# -- the layout rl_zoo3 writes and how it is read -------------------------------------------
def test_zoo_layout_and_safe_yaml(trained):
    ppo = trained["ppo"]
    for name in (f"{ENV_ID}.zip", "best_model.zip", f"{ENV_ID}/config.yml", f"{ENV_ID}/args.yml",
                 f"{ENV_ID}/vecnormalize.pkl"):
        assert (ppo / name).is_file(), name
    for name in ("config.yml", "args.yml"):
        path = ppo / ENV_ID / name
        assert path.read_text().startswith("!!python/object/apply:collections.OrderedDict")
        assert zoo_runs.read_yaml(path) == yaml.load(path.read_text(), Loader=yaml.UnsafeLoader)
    run = zoo_runs.find_run(ppo)
    assert (run.algorithm, run.observation, run.normalize) == ("ppo", OBS, True)
    assert run.model == ppo / f"{ENV_ID}.zip"  # the last model, as rl_zoo3.enjoy
    assert run.wrappers == (("gymnasium.wrappers.RescaleAction", {"min_action": -1.0, "max_action": 1.0}),)
    # every accepted form of the path names the same run
    assert zoo_runs.find_run(ppo.parent).model == run.model  # the algo folder, one run in it
    assert zoo_runs.find_run(ppo / ENV_ID).model == run.model
    assert zoo_runs.find_run(ppo / "best_model.zip").model == ppo / "best_model.zip"
    sac = zoo_runs.find_run(trained["sac"])  # env_kwargs only in config.yml; normalize a dict string
    assert (sac.algorithm, sac.observation, sac.wrappers, sac.normalize) == (
        "sac", ("base_disp", "base_vel", "force"), (), True)


def test_unsafe_yaml_refused(tmp_path):
    marker = tmp_path / "PWNED"
    params = tmp_path / f"{ENV_ID}_1" / ENV_ID
    params.mkdir(parents=True)
    for text, tag in ((f"!!python/object/apply:os.system ['touch {marker}']",
                       "python/object/apply:os.system"),
                      ("policy: !!python/name:builtins.eval ''", "python/name:builtins.eval")):
        (params / "config.yml").write_text(text)
        with pytest.raises(ValueError, match=f"config.yml: tag tag:yaml.org,2002:{tag}"):
            zoo_runs.find_run(params.parent)
        with pytest.raises(KeyError, match="only collections.OrderedDict and python/tuple"):
            factory("sb3", str(params.parent))
    assert not marker.exists()


def test_our_runs_are_not_zoo_runs(tmp_path):
    (tmp_path / "run" / ENV_ID).mkdir(parents=True)
    (tmp_path / "run" / ENV_ID / "config.yml").write_text("a: 1\n")
    assert zoo_runs.is_zoo_path(tmp_path / "run")
    (tmp_path / "run" / "agent.json").write_text("{}")
    assert not zoo_runs.is_zoo_path(tmp_path / "run")
    assert not zoo_runs.is_zoo_path(tmp_path / "nothing.zip")
    assert not zoo_runs.is_zoo_path("a\x00b")


# -- the pickle -----------------------------------------------------------------------------------
def test_pickle_refused_then_opt_in_or_convert(trained, tmp_path, monkeypatch):
    from mr_isolation_env.cli import app

    from .test_cli import flat, runner

    from agents.sb3 import loading

    assert zoo_runs.ALLOW_PICKLE_ENV == loading.ALLOW_PICKLE_ENV == "MR_ISOLATION_ALLOW_PICKLE"
    run = _copy(trained["ppo"], tmp_path)
    monkeypatch.delenv("MR_ISOLATION_ALLOW_PICKLE", raising=False)
    with pytest.raises(ValueError, match="vecnormalize.pkl: RL Zoo saves the observation statistics") as exc:
        sb3_factory(run)
    assert "MR_ISOLATION_ALLOW_PICKLE=1" in str(exc.value) and "convert_pickled_run" in str(exc.value)
    res = runner().invoke(app, ["evaluate", "--policies", f"sb3:{run}"])
    assert res.exit_code == 2
    assert "MR_ISOLATION_ALLOW_PICKLE=1" in flat(res.stderr) and "isrefused" in flat(res.stderr)
    monkeypatch.setenv("MR_ISOLATION_ALLOW_PICKLE", "1")
    with pytest.warns(UserWarning, match="unpickling"):
        pickled = sb3_factory(run).run
    monkeypatch.delenv("MR_ISOLATION_ALLOW_PICKLE")
    with pytest.warns(UserWarning, match="unpickling"):
        written = convert_pickled_run(run)
    assert written == [run / ENV_ID / "vecnormalize.npz"]
    _, loaded, norm, _ = zoo_runs.load_zoo_run(run)  # no pickle now
    assert loaded.normalizer == written[0] and pickled.normalizer.suffix == ".pkl"
    import pickle

    with open(run / ENV_ID / "vecnormalize.pkl", "rb") as f:
        original = pickle.load(f)  # noqa: S301 - the test's own file
    np.testing.assert_array_equal(norm.obs_rms.mean, original.obs_rms.mean)
    np.testing.assert_array_equal(norm.obs_rms.var, original.obs_rms.var)
    assert norm.clip_obs == original.clip_obs and norm.epsilon == original.epsilon


# -- the agent acts as the zoo's own stack ---------------------------------------------------------
@pytest.mark.filterwarnings("ignore:.*precision lowered:UserWarning")  # rl_zoo3's RescaleAction
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_actions_equal_zoo_stack(converted, algo):
    """Commands reaching the env: rl_zoo3's stack (its VecNormalize on the same raw
    observation, model.predict, the wrappers) against ZooPolicy, step by step; the action
    layer's bias is spread so PPO's clip and SAC's squash/rescale are both exercised."""
    import torch
    from rl_zoo3.utils import ALGOS, create_test_env, get_saved_hyperparams

    run_dir = converted[algo]
    model, run, norm, chain = zoo_runs.load_zoo_run(run_dir)
    hp, stats = get_saved_hyperparams(str(run_dir / ENV_ID), test_mode=True)
    venv = create_test_env(ENV_ID, n_envs=1, stats_path=stats, seed=3, should_render=False,
                           hyperparams=hp, env_kwargs=hp.pop("env_kwargs", {}))
    kw = {"buffer_size": 1} if algo == "sac" else {}
    zoo_model = ALGOS[algo].load(str(run.model), device="cpu", **kw)  # noqa: S301 - the test's own run
    bias = torch.linspace(-3.0, 3.0, 16)
    for m in (model, zoo_model):
        layer = m.policy.action_net if algo == "ppo" else m.policy.actor.mu
        with torch.no_grad():
            layer.bias.copy_(bias)
    env = venv.envs[0].unwrapped
    sent, step = [], env.step
    env.step = lambda a: (sent.append(np.array(a, dtype=float)), step(a))[1]
    policy = zoo_runs.ZooPolicy(model, run, env, norm, chain)
    obs, ours = venv.reset(), []
    for _ in range(250):  # crosses an episode end (200 steps)
        raw = venv.get_original_obs()
        np.testing.assert_array_equal(policy.observe(raw), venv.normalize_obs(raw))
        ours.append(policy.act(raw[0]))
        obs, *_ = venv.step(zoo_model.predict(obs, deterministic=True)[0])
    sent = np.clip(np.array(sent), 0.0, 1.0)  # the env clips its commands to [0, 1]
    np.testing.assert_allclose(np.array(ours), sent, rtol=0, atol=1e-7)
    assert sent.min() < 0.05 and sent.max() > 0.95 and np.ptp(sent, axis=0).max() > 0


# -- evaluation ------------------------------------------------------------------------------------
def test_evaluate_cli_and_library(converted, monkeypatch):
    """``mr-isolation evaluate --policies sb3:RUN`` (its cases cut to one short record: the CLI
    has no record filter) and the library on the SAC run's algo folder: finite J tables."""
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app
    from mr_isolation_env.evaluation import harness
    from mr_isolation_env.policy_names import policy_factory

    cases = harness._cases
    monkeypatch.setattr(harness, "_cases", lambda suite, rd, records, o: cases(suite, rd, [SHORT], o))
    run = converted["ppo"]
    res = CliRunner().invoke(app, ["evaluate", "--policies", f"sb3:{run},hierarchical", "--suite",
                                   "out-of-sample-val", "--orientation", "FP-x/FN-y", "--format", "csv"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    df = pd.read_csv(io.StringIO(res.stdout))
    assert list(df["policy"]) == [f"sb3:{run}", "hierarchical"] and set(df["record"]) == {SHORT}
    J = [f"J{i}" for i in range(1, 10)]
    assert np.isfinite(df[J].to_numpy()).all() and (df[J].to_numpy() >= 0).all()
    lib = harness.evaluate({"sac": policy_factory(f"sb3:{converted['sac'].parent}")},
                           suite="out-of-sample-val", records=[SHORT], orientations=("FP-x/FN-y",))
    assert len(lib) == 1 and np.isfinite(lib[J].to_numpy()).all()


# -- what is missing or unsupported is named ------------------------------------------------------
def _edit(path: Path, **changes) -> None:
    data = zoo_runs.read_yaml(path)
    data.update(changes)
    path.write_text(yaml.safe_dump(data))


@pytest.mark.parametrize("defect, message", [
    ("no-zip", f"no {ENV_ID}.zip or best_model.zip"),
    ("no-config", "no config.yml"),
    ("other-env", "env 'CartPole-v1'; only MRBaseIsolation-v0"),
    ("unknown-algo", "algo 'qrdqn' is not one of"),
    ("no-normaliser", "normalize on, but .*vecnormalize.pkl"),
    ("wrapper", "env_wrapper 'rl_zoo3.wrappers.TimeFeatureWrapper' is not supported"),
    ("frame-stack", "frame_stack 4 is not supported"),
    ("observation", r"the model takes observations of shape \(24,\)"),
    ("two-runs", "holds 2 RL Zoo runs"),
])
def test_defects_are_named(converted, tmp_path, defect, message):
    run = _copy(converted["ppo"], tmp_path / "copy")
    params, target = run / ENV_ID, run
    if defect == "no-zip":
        (run / f"{ENV_ID}.zip").unlink()
        (run / "best_model.zip").unlink()
    elif defect == "no-config":
        (params / "config.yml").unlink()
    elif defect == "other-env":
        _edit(params / "args.yml", env="CartPole-v1")
    elif defect == "unknown-algo":
        _edit(params / "args.yml", algo="qrdqn")
    elif defect == "no-normaliser":
        (params / "vecnormalize.npz").unlink()
        (params / "vecnormalize.pkl").unlink()
    elif defect == "wrapper":
        _edit(params / "config.yml", env_wrapper=["rl_zoo3.wrappers.TimeFeatureWrapper"])
    elif defect == "frame-stack":
        _edit(params / "config.yml", frame_stack=4)
    elif defect == "observation":
        _edit(params / "config.yml", env_kwargs={"config": {"observation": list(OBS[:3])}})
    elif defect == "two-runs":
        shutil.copytree(run, run.with_name(f"{ENV_ID}_2"))
        target = run.parent
    with pytest.raises(ValueError, match=message):
        zoo_runs.load_zoo_run(target)


def test_env_mismatch_is_named(converted):
    from mr_isolation_env.envs.env import MRBaseIsolationEnv

    f = sb3_factory(converted["ppo"])
    assert f.env_config == {"observation": OBS, "sensor_noise": 0.0, "measurement_delay": 0}
    with pytest.raises(ValueError, match="lacks the agent's field"):
        f(MRBaseIsolationEnv())  # the default observation has no ground_acc
    with pytest.raises(ValueError, match="sensor_noise"):
        f(MRBaseIsolationEnv({"observation": OBS, "sensor_noise": 0.05}))
    policy = f(MRBaseIsolationEnv({"observation": ("ground_acc", *OBS[:3], "stroke")}))  # another order
    v = policy.act(np.zeros(2 + 22 + 16, dtype=np.float32))
    assert v.shape == (16,) and np.all((v >= 0) & (v <= 1))
