"""The training pipeline: every algorithm trains, saves, reloads and evaluates as trained.

CI smoke sizes (a few thousand steps on one short out-of-sample record); nothing here
checks that an agent learns — docs/agents.md reports that, with several seeds.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.sb3.loading import AgentPolicy, load_run, sb3_factory  # noqa: E402
from agents.spec import AgentSpec  # noqa: E402
from agents.sb3.train import train  # noqa: E402
from mr_isolation_env.criteria.indices import J_NAMES  # noqa: E402
from mr_isolation_env.envs.env import MRBaseIsolationEnv  # noqa: E402
from mr_isolation_env.evaluation.harness import evaluate  # noqa: E402

SHORT = "Gazli, USSR / Karakyr"  # 16.3 s, FEMA near-field, no benchmark station or event
TINY = {
    "ppo": {"n_steps": 128, "batch_size": 128, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[16])"},
    "a2c": {"n_steps": 8, "policy_kwargs": "dict(net_arch=[16])"},
    "sac": {"learning_starts": 200, "batch_size": 64, "train_freq": 8, "gradient_steps": 1,
            "buffer_size": 5000, "policy_kwargs": "dict(net_arch=[16])"},
    "td3": {"learning_starts": 200, "batch_size": 64, "train_freq": 8, "gradient_steps": 1,
            "buffer_size": 5000, "noise_type": "normal", "noise_std": 0.1,
            "policy_kwargs": "dict(net_arch=[16])"},
    "recurrent-ppo": {"n_steps": 64, "batch_size": 128, "n_epochs": 1,
                      "policy": "MlpLstmPolicy", "policy_kwargs": "dict(net_arch=[16], lstm_hidden_size=8)"},
}


def _spec(algorithm: str, **kw) -> AgentSpec:
    return AgentSpec(algorithm=algorithm, suites=("out-of-sample-val",), records=(SHORT,),
                     val_suite=None, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", list(TINY))
def test_each_algorithm_trains_saves_and_reloads_identically(algorithm, tmp_path):
    if algorithm == "recurrent-ppo":
        pytest.importorskip("sb3_contrib")
    res = train(_spec(algorithm), 1024, out=tmp_path / algorithm, n_envs=4, seed=0,
                hyperparams=TINY[algorithm], tensorboard=False)
    assert res.timesteps >= 1024 and (tmp_path / algorithm / "model.zip").is_file()
    meta = json.loads((tmp_path / algorithm / "agent.json").read_text())
    assert meta["spec"]["algorithm"] == algorithm and meta["normalize"] is True
    model, spec, normalizer, _ = load_run(tmp_path / algorithm / "model.zip")
    assert normalizer is not None and not normalizer.training
    env = MRBaseIsolationEnv({"records": ["Kobe"]})
    p1 = AgentPolicy(model, spec, env, normalizer)
    p2 = sb3_factory(tmp_path / algorithm / "model.zip")(env)
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.3, (5, 22)).astype(np.float32)
    p1.reset(5)
    p2.reset(5)
    a1, a2 = p1.act(obs), p2.act(obs)
    np.testing.assert_array_equal(a1, a2)
    assert a1.shape == (5, 16) and np.all((a1 >= 0) & (a1 <= 1))
    # the normalisation is applied: the same model without it acts differently
    raw = AgentPolicy(model, spec, env, None)
    raw.reset(5)
    assert not np.array_equal(raw.act(obs), a1)


def test_validation_keeps_the_best_model_by_J(tmp_path):
    spec = AgentSpec(algorithm="ppo", suites=("out-of-sample-val",), records=(SHORT,),
                     val_suite="out-of-sample-val", val_records=(SHORT,))
    res = train(spec, 512, out=tmp_path / "run", n_envs=2, seed=1, eval_freq=256,
                hyperparams=TINY["ppo"] | {"n_steps": 128}, tensorboard=True)
    meta = json.loads((tmp_path / "run" / "agent.json").read_text())
    scores = [c["score"] for c in meta["learning_curve"]]
    assert len(scores) >= 2 and meta["best"]["score"] == min(scores) == res.best_score
    # each point's wall clock since training began: increasing, validation time excluded in
    # train_s, and within the run's wall time
    walls = [c["wall_s"] for c in meta["learning_curve"]]
    assert walls == sorted(walls) and walls[-1] <= meta["wall_s"]
    assert all(0 <= c["train_s"] <= c["wall_s"] for c in meta["learning_curve"])
    assert meta["learning_curve"][-1]["train_s"] < walls[-1]  # an earlier validation took time
    assert (tmp_path / "run" / "best_model.zip").is_file()
    assert (tmp_path / "run" / "best_vecnormalize.npz").is_file()
    assert not list((tmp_path / "run").rglob("*.pkl"))  # nothing pickled (docs/trust.md)
    assert meta["status"] == "done"
    assert any((tmp_path / "run" / "tb").rglob("events.out.tfevents*"))
    assert 0 < meta["env_time_share"] <= 1 and meta["env_steps_per_s"] > 0
    # sb3:RUN loads the best model, and its J on the validation record is the recorded one
    df = evaluate({"a": sb3_factory(tmp_path / "run")}, suite="out-of-sample-val", records=[SHORT])
    J = df[list(J_NAMES)].mean()
    best = meta["best"]
    np.testing.assert_allclose([J[j] for j in J_NAMES], [best[j] for j in J_NAMES], rtol=1e-9)


@pytest.fixture(scope="module")
def structured_run(tmp_path_factory):
    """A PPO agent with a non-default observation, LQG features, frame stack, residual action
    over clipped-optimal and action repeat."""
    out = tmp_path_factory.mktemp("agents") / "residual"
    spec = _spec("ppo", observation=("base_disp", "base_vel", "force", "ground_acc"),
                 features=("lqg",), frame_stack=2, action="residual", base="clipped-optimal",
                 action_repeat=2)
    train(spec, 1024, out=out, n_envs=4, seed=0, hyperparams=TINY["ppo"], tensorboard=False)
    return out


def test_nondefault_agent_evaluates_the_same_through_the_cli(structured_run):
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    lib = evaluate({"agent": sb3_factory(structured_run), "hierarchical":
                    __import__("baselines").Hierarchical.from_env}, records=["Erzinkan"])
    res = CliRunner().invoke(app, ["evaluate", "--policies", f"sb3:{structured_run},hierarchical",
                                   "--records-names" if False else "--format", "csv"])
    assert res.exit_code == 0, res.output
    import io

    import pandas as pd

    cli = pd.read_csv(io.StringIO(res.stdout))
    cli = cli[(cli.record == "Erzinkan") & (cli.policy == f"sb3:{structured_run}")]
    got = lib[lib.policy == "agent"]
    np.testing.assert_allclose(cli[list(J_NAMES)].to_numpy(), got[list(J_NAMES)].to_numpy(), atol=5e-7)


def test_loaded_agent_mismatches_are_clear_errors(structured_run, tmp_path):
    f = sb3_factory(structured_run)
    assert set(f.env_config["observation"]) >= {"ground_acc", "base_disp"}
    with pytest.raises(ValueError, match="ground_acc"):
        f(MRBaseIsolationEnv())  # the default observation lacks the agent's field
    with pytest.raises(ValueError, match="sensor_noise"):
        f(MRBaseIsolationEnv({"observation": f.env_config["observation"], "sensor_noise": 0.05}))
    with pytest.raises(ValueError, match="agent.json"):
        (tmp_path / "bare").mkdir()
        (tmp_path / "bare" / "model.zip").write_bytes((structured_run / "model.zip").read_bytes())
        sb3_factory(tmp_path / "bare")
    with pytest.raises(ValueError, match="no trained agent"):
        sb3_factory(tmp_path / "nothing.zip")
    # a model whose spec was edited to another observation is refused, not evaluated wrongly
    meta = json.loads((structured_run / "agent.json").read_text())
    meta["spec"]["frame_stack"] = 3
    (tmp_path / "edited").mkdir()
    for name in ("model.zip", "vecnormalize.npz"):
        (tmp_path / "edited" / name).write_bytes((structured_run / name).read_bytes())
    (tmp_path / "edited" / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="shape"):
        sb3_factory(tmp_path / "edited")(MRBaseIsolationEnv({"observation": f.env_config["observation"]}))


@pytest.mark.parametrize("kw, word", [({"algorithm": "dqn"}, "algorithm"), ({"action": "torque"}, "action"),
                                      ({"action": "residual"}, "base"), ({"suites": ("benchmark",)}, "benchmark"),
                                      ({"val_suite": "benchmark"}, "val_suite"), ({"frame_stack": 0}, "frame_stack"),
                                      ({"features": ("kalman",)}, "features")])
def test_bad_spec_is_a_clear_error(kw, word):
    with pytest.raises(ValueError, match=word):
        AgentSpec(**kw)


@pytest.mark.parametrize("args, word", [
    (["--algo", "dqn"], "dqn"), (["--suites", "nope"], "nope"), (["--suites", "benchmark"], "benchmark"),
    (["--action", "residual"], "base"), (["--observation", "base_disp,wind"], "wind"),
    (["--reward-weights", "J3:1"], "J=weight"), (["--reward-weights", "J12=1"], "J12"),
    (["--intensity", "2:1"], "LOW:HIGH"), (["--hyperparams", "missing.yml"], "missing.yml"),
    (["--val-suite", "nope"], "nope"), (["--history-lags", "1,x"], "--history-lags"),
    (["--history-lags", "0"], "1…1000"), (["--history-stats", "max"], "--history-stats"),
    (["--reward-max-discount", "2"], "--reward-max-discount"),
    (["--reward-energy", "-1"], "--reward-energy")])
def test_train_cli_bad_options_are_clear_errors(args, word, tmp_path):
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    res = CliRunner().invoke(app, ["train", "--timesteps", "10", "--out", str(tmp_path / "r"), *args])
    assert res.exit_code == 2 and isinstance(res.exception, SystemExit), res.output
    assert word in " ".join(res.output.split()).replace("│", "")


def test_train_cli_runs_and_help_names_the_extra(tmp_path):
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    help_text = CliRunner().invoke(app, ["train", "--help"]).output
    assert "[train]" in help_text
    res = CliRunner().invoke(app, ["train", "--timesteps", "256", "--n-envs", "2", "--no-progress",
                                   "--suites", "out-of-sample-val", "--record-names", SHORT,
                                   "--val-suite", "none", "--out", str(tmp_path / "r"),
                                   "--hyperparams", str(_yaml(tmp_path))])
    assert res.exit_code == 0, res.output
    assert "env steps/s" in res.output and (tmp_path / "r" / "model.zip").is_file()


def test_train_cli_issue_27_options_reach_the_spec_and_the_run_evaluates(tmp_path):
    """--privileged-critic, --history-*, --previous-action, --reward-* set the run's spec; the
    deployed policy observes measurements only and evaluates."""
    from typer.testing import CliRunner

    from agents.sb3.loading import policy_factory
    from agents.spec import CRITIC_FIELDS
    from mr_isolation_env.cli import app

    out = tmp_path / "r"
    res = CliRunner().invoke(app, ["train", "--timesteps", "256", "--n-envs", "2", "--no-progress",
                                   "--suites", "out-of-sample-val", "--record-names", SHORT,
                                   "--val-suite", "none", "--out", str(out), "--hyperparams", str(_yaml(tmp_path)),
                                   "--privileged-critic", "--history-lags", "1,24", "--history-stats", "peak,rms",
                                   "--previous-action", "--reward-energy", "0.5", "--reward-max-discount", "0.99"])
    assert res.exit_code == 0, res.output
    spec = json.loads((out / "agent.json").read_text())["spec"]
    assert spec["privileged_critic"] is True and list(spec["history_lags"]) == [1, 24]
    assert list(spec["history_stats"]) == ["peak", "rms"] and spec["previous_action"] is True
    assert spec["reward_energy"] == 0.5 and spec["reward_max_discount"] == 0.99
    pol = policy_factory(f"sb3:{out}")
    assert not any(f in pol.env_config["observation"] for f in CRITIC_FIELDS)


def test_train_n_sub_is_a_training_only_setting(tmp_path):
    """``--n-sub 2`` integrates the training env with 2 sub-steps, is kept in agent.json,
    and the loaded agent is evaluated on the default plant (4 sub-steps)."""
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    res = CliRunner().invoke(app, ["train", "--timesteps", "128", "--n-envs", "2", "--no-progress",
                                   "--suites", "out-of-sample-val", "--record-names", SHORT,
                                   "--val-suite", "none", "--out", str(tmp_path / "r"), "--n-sub", "2",
                                   "--hyperparams", str(_yaml(tmp_path))])
    assert res.exit_code == 0, res.output
    spec = AgentSpec.from_dict(json.loads((tmp_path / "r" / "agent.json").read_text())["spec"])
    assert spec.env_extra == {"n_sub": 2}
    assert MRBaseIsolationEnv(spec.env_config(training=True)).simulator.n_sub == 2
    assert "n_sub" not in spec.env_config(training=False)
    assert "n_sub" not in sb3_factory(tmp_path / "r").env_config
    bad = CliRunner().invoke(app, ["train", "--timesteps", "10", "--out", str(tmp_path / "b"), "--n-sub", "0"])
    assert bad.exit_code == 2 and "--n-sub" in " ".join(bad.output.split()).replace("│", "")


def _yaml(tmp_path):
    path = tmp_path / "ppo.yml"
    path.write_text("MRBaseIsolation-v0:\n  n_steps: 128\n  batch_size: 128\n  n_epochs: 1\n"
                    "  policy_kwargs: 'dict(net_arch=[16])'\n")
    return path


@pytest.mark.slow
def test_interrupted_train_leaves_a_run_that_evaluates(tmp_path):
    """Ctrl-C (SIGINT) of `mr-isolation train` after its first checkpoint: the last model is
    saved, agent.json says "interrupted", the command names the models and exits 130, and
    `mr-isolation evaluate --policies sb3:RUN` works on what it left (issue 20, defect 3)."""
    import os
    import signal
    import time

    out = tmp_path / "r"
    exe = Path(sys.executable).with_name("mr-isolation")
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-c", "from mr_isolation_env.cli import app; app()"]
    cmd += ["train", "--timesteps", "10000000", "--n-envs", "2", "--no-progress", "--suites",
            "out-of-sample-val", "--record-names", SHORT, "--val-suite", "none", "--checkpoint-freq", "256",
            "--out", str(out), "--hyperparams", str(_yaml(tmp_path))]
    # a job started in the background of a non-interactive shell inherits SIGINT ignored,
    # and Python then installs no KeyboardInterrupt handler: give the child Ctrl-C back
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 300
        while not (out / "checkpoints").is_dir() or not list((out / "checkpoints").glob("*.zip")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no checkpoint within 300 s"
            time.sleep(0.2)
        assert json.loads((out / "agent.json").read_text())["status"] == "running"
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stdout + stderr
    assert "interrupted at" in stderr and f"last model: {out / 'model.zip'}" in stderr, stderr
    assert "Traceback" not in stderr
    meta = json.loads((out / "agent.json").read_text())
    assert meta["status"] == "interrupted" and meta["timesteps"] >= 256
    assert (out / "vecnormalize.npz").is_file() and not list(out.rglob("*.pkl"))
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    res = CliRunner().invoke(app, ["evaluate", "--policies", f"sb3:{out}", "--orientation", "FP-x/FN-y",
                                   "--format", "csv"])
    assert res.exit_code == 0, res.output
    import io

    import pandas as pd

    df = pd.read_csv(io.StringIO(res.stdout))
    assert len(df) == 7 and np.isfinite(df[list(J_NAMES)].to_numpy()).all()


@pytest.mark.slow
def test_rl_zoo3_trains_the_registered_env(tmp_path):
    pytest.importorskip("rl_zoo3")
    from importlib import resources

    conf = resources.files("agents") / "hyperparams" / "ppo.yml"
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "MRBaseIsolation-v0",
           "--gym-packages", "mr_isolation_env", "-conf", str(conf), "-n", "512", "--eval-freq", "-1",
           "-f", str(tmp_path), "--seed", "0", "--hyperparams", "n_envs:2", "n_steps:128",
           "batch_size:128", "n_epochs:1"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert list(tmp_path.rglob("MRBaseIsolation-v0.zip")) and list(tmp_path.rglob("vecnormalize.pkl"))


def test_compare_cli_prints_intervals_and_paired_differences(structured_run, tmp_path):
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    out = tmp_path / "cmp.md"
    res = CliRunner().invoke(app, ["compare", "--agents", f"res=sb3:{structured_run}|sb3:{structured_run}/model.zip",
                                   "--controllers", "passive-off,hierarchical", "--out", str(out)])
    assert res.exit_code == 0, res.output
    text = out.read_text()
    assert "| res (2 seeds) |" in text and "| res | hierarchical |" in text and "/14" in text
    bad = CliRunner().invoke(app, ["compare", "--agents", "res"])
    assert bad.exit_code == 2 and "NAME=sb3" in " ".join(bad.output.split())


def test_time_limit_stops_saves_marks_interrupted_and_loads(tmp_path):
    """``train --time-limit``: the run stops at the first step past the limit (no signal),
    saves the last model, agent.json says "interrupted" (stopped by the time limit), the
    command exits 0, and the folder loads through ``sb3:RUN`` (issue 27, item 6)."""
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app
    from mr_isolation_env.policy_names import policy_factory

    out = tmp_path / "r"
    res = CliRunner().invoke(app, ["train", "--timesteps", "10000000", "--n-envs", "2", "--no-progress",
                                   "--suites", "out-of-sample-val", "--record-names", SHORT,
                                   "--val-suite", "none", "--out", str(out), "--time-limit", "3",
                                   "--hyperparams", str(_yaml(tmp_path))])
    assert res.exit_code == 0, res.output
    assert "stopped at the time limit of 3 s" in res.output and "Traceback" not in res.output
    meta = json.loads((out / "agent.json").read_text())
    assert meta["status"] == "interrupted" and meta["stopped_by"] == "time limit"
    assert meta["time_limit_s"] == 3 and 0 < meta["timesteps"] < 10_000_000
    assert 3 <= meta["wall_s"] < 60  # stopped at the limit, not at the end of 10 M steps
    factory = policy_factory(f"sb3:{out}")
    env = MRBaseIsolationEnv({"records": ["Kobe"]})
    policy = factory(env)
    policy.reset(1)
    obs, _ = env.reset(seed=0)
    v = policy.act(obs[None].astype(np.float32))
    assert v.shape == (1, 16) and np.all((v >= 0) & (v <= 1))
    bad = CliRunner().invoke(app, ["train", "--timesteps", "10", "--out", str(tmp_path / "b"),
                                   "--time-limit", "0"])
    assert bad.exit_code == 2 and "--time-limit" in " ".join(bad.output.split()).replace("│", "")


def test_timesteps_round_up_to_whole_rollouts_and_say_so(tmp_path):
    """PPO collects whole rollouts of n_steps × n_envs: ``--timesteps 200`` with 128 × 2
    trains 256 steps, says so on stderr, and agent.json keeps both numbers; a multiple is
    trained exactly, without the note."""
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    args = ["--n-envs", "2", "--no-progress", "--suites", "out-of-sample-val", "--record-names", SHORT,
            "--val-suite", "none", "--hyperparams", str(_yaml(tmp_path))]
    res = CliRunner().invoke(app, ["train", "--timesteps", "200", "--out", str(tmp_path / "a"), *args])
    assert res.exit_code == 0, res.output
    assert "whole rollouts of 256 steps" in res.output and "200 steps asked, 256 trained" in res.output
    meta = json.loads((tmp_path / "a" / "agent.json").read_text())
    assert meta["timesteps"] == 256 and meta["requested_timesteps"] == 200
    assert "256 steps in" in res.output
    res = CliRunner().invoke(app, ["train", "--timesteps", "512", "--out", str(tmp_path / "b"), *args])
    assert res.exit_code == 0 and "whole rollouts" not in res.output, res.output
    assert json.loads((tmp_path / "b" / "agent.json").read_text())["timesteps"] == 512


def test_best_validation_score_prints_with_four_decimals(tmp_path, monkeypatch):
    """The final line gives the score as 1.0929, not 1.0929081677617039 (issue 29, item 7)."""
    from typer.testing import CliRunner

    import agents.sb3.train
    from agents.sb3.train import TrainResult
    from mr_isolation_env.cli import app

    def fake(spec, timesteps, *, out, **kw):
        return TrainResult(Path(out), 4096, 12.3, 1234.5, 0.5, 1.0929081677617039)

    monkeypatch.setattr(agents.sb3.train, "train", fake)
    res = CliRunner().invoke(app, ["train", "--timesteps", "2000", "--no-progress", "--out", str(tmp_path / "r"),
                                   "--suites", "out-of-sample-val", "--val-suite", "out-of-sample-val"])
    assert res.exit_code == 0, res.output
    assert "best validation score 1.0929)" in res.output and "1.09290816" not in res.output
    assert "4,096 steps in 12 s" in res.output
