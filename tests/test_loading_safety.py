"""Loading a run folder runs no code from it (issue 20, defects 2 and 7).

A crafted run folder — a ``vecnormalize.pkl`` whose unpickling calls ``os.system``, a
model zip whose ``:serialized:`` entries do the same — must not execute on ``sb3:PATH``;
old pickled runs load only on an explicit opt-in, with a warning; every defect of a file
is a ``ValueError`` naming the file and the key.
"""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.sb3.loading import (ALLOW_PICKLE_ENV, convert_pickled_run, load_run,  # noqa: E402
                            sb3_factory, shipped_dir)
from agents.sb3.safe_files import load_normalizer, normalizer_state  # noqa: E402
from agents.sb3.zoo import kwargs_expression  # noqa: E402
from mr_isolation_env.envs.env import MRBaseIsolationEnv  # noqa: E402

SHIPPED = "ppo-s0"


class _Payload:
    """Unpickling this writes ``marker`` (through ``os.system``, as an attacker would)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        import os

        return (os.system, (f"touch '{self.marker}'",))


def _evil_pickle(marker: Path) -> bytes:
    return pickle.dumps(_Payload(marker))


def _evil_zip(src: Path, dest: Path, marker: Path) -> None:
    """``src`` with every ``:serialized:`` entry of its data (and a new one) a payload."""
    blob = base64.b64encode(_evil_pickle(marker)).decode()
    with zipfile.ZipFile(src) as z:
        members = {n: z.read(n) for n in z.namelist()}
    data = json.loads(members["data"])
    n = 0
    for entry in data.values():
        if isinstance(entry, dict) and ":serialized:" in entry:
            entry[":serialized:"] = blob
            n += 1
    assert n >= 5  # policy_class, spaces, schedules, buffers
    data["extra_entry"] = {":type:": "<class 'object'>", ":serialized:": blob}
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(dest, "w") as z:
        for name, content in members.items():
            z.writestr(name, content)


@pytest.fixture()
def run(tmp_path) -> Path:
    """A copy of a shipped run (agent.json, best_model.zip, best_vecnormalize.npz)."""
    dest = tmp_path / "run"
    dest.mkdir()
    for name in ("agent.json", "best_model.zip", "best_vecnormalize.npz"):
        shutil.copyfile(shipped_dir() / SHIPPED / name, dest / name)
    return dest


def _acts(factory) -> np.ndarray:
    env = MRBaseIsolationEnv(factory.env_config)
    obs, _ = env.reset(seed=0, options={"record": "El Centro"})
    return factory(env).act(obs)


def test_crafted_model_zip_does_not_run_code(run, tmp_path):
    marker = tmp_path / "pwned"
    good = _acts(sb3_factory(run))
    _evil_zip(run / "best_model.zip", run / "best_model.zip.tmp", marker)
    (run / "best_model.zip.tmp").replace(run / "best_model.zip")
    factory = sb3_factory(run)  # every serialized entry replaced: a safe load
    assert not marker.exists()
    np.testing.assert_array_equal(_acts(factory), good)  # the weights are what decides
    assert not marker.exists()


def test_crafted_pickled_normaliser_is_refused_without_running(run, tmp_path):
    marker = tmp_path / "pwned"
    (run / "best_vecnormalize.npz").unlink()
    (run / "best_vecnormalize.pkl").write_bytes(_evil_pickle(marker))
    with pytest.raises(ValueError) as e:
        sb3_factory(run)
    msg = str(e.value)
    assert "best_vecnormalize.pkl" in msg and ALLOW_PICKLE_ENV in msg and "allow_pickle" in msg
    assert not marker.exists()
    # through the policy names (the CLI's route): the same refusal, a KeyError
    from mr_isolation_env.policy_names import policy_factory

    with pytest.raises(KeyError, match="pickled normaliser"):
        policy_factory(f"sb3:{run}")
    assert not marker.exists()


def test_old_pickled_run_loads_only_on_opt_in_with_a_warning(run, monkeypatch):
    """The shipped run as it was (a pickled normaliser) — the opt-in loads it, with a
    warning, to the same statistics as the converted ``.npz``."""
    npz = load_normalizer(run / "best_vecnormalize.npz")
    (run / "best_vecnormalize.npz").unlink()
    pkl = run / "best_vecnormalize.pkl"
    pkl.write_bytes(pickle.dumps(npz))  # a VecNormalize pickled as SB3 saved them
    with pytest.raises(ValueError, match="pickled"):
        load_run(run)
    with pytest.warns(UserWarning, match="unpickling"):
        _, _, norm, _ = load_run(run, allow_pickle=True)
    monkeypatch.setenv(ALLOW_PICKLE_ENV, "1")
    with pytest.warns(UserWarning, match="unpickling"):
        load_run(run)
    monkeypatch.delenv(ALLOW_PICKLE_ENV)
    obs = np.random.default_rng(0).normal(0, 3, (7, npz.obs_rms.mean.size)).astype(np.float32)
    np.testing.assert_array_equal(norm.normalize_obs(obs), npz.normalize_obs(obs))
    with pytest.warns(UserWarning):
        written = convert_pickled_run(run)
    assert written == [run / "best_vecnormalize.npz"]
    pkl.unlink()
    _, _, again, _ = load_run(run)  # converted: loads without the opt-in
    np.testing.assert_array_equal(again.normalize_obs(obs), npz.normalize_obs(obs))


def test_npz_normaliser_is_bitwise_the_vecnormalize(run):
    """The statistics round-trip exactly, and normalise as SB3's VecNormalize does."""
    norm = load_normalizer(run / "best_vecnormalize.npz")
    state = normalizer_state(norm)
    assert set(state) >= {"obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var", "ret_count",
                          "clip_obs", "clip_reward", "epsilon", "gamma", "norm_obs", "norm_reward"}
    assert not norm.training and norm.clip_obs == 10.0 and norm.epsilon == 1e-8
    obs = np.random.default_rng(1).normal(0, 5, (9, state["obs_mean"].size)).astype(np.float32)
    want = np.clip((obs - state["obs_mean"]) / np.sqrt(state["obs_var"] + 1e-8), -10.0, 10.0)
    np.testing.assert_array_equal(norm.normalize_obs(obs), want.astype(np.float32))


def test_agent_json_without_spec_names_the_file_and_key(run):
    meta = json.loads((run / "agent.json").read_text())
    del meta["spec"]
    (run / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"agent\.json: no key 'spec'"):
        sb3_factory(run)
    (run / "agent.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"agent\.json: not valid JSON"):
        sb3_factory(run)


@pytest.mark.parametrize("corrupt", ["truncated", "garbage", "object-array", "nan", "missing-key", "shape"])
def test_corrupt_normaliser_names_the_file(run, corrupt):
    path = run / "best_vecnormalize.npz"
    with np.load(path) as d:
        state = {k: d[k] for k in d.files}
    if corrupt == "truncated":
        path.write_bytes(path.read_bytes()[:700])
    elif corrupt == "garbage":
        path.write_bytes(b"\x93NUMPY garbage" * 20)
    else:
        if corrupt == "object-array":
            state["obs_mean"] = np.array([object()] * 3, dtype=object)
        elif corrupt == "nan":
            state["obs_var"] = state["obs_var"] * np.nan
        elif corrupt == "missing-key":
            del state["epsilon"]
        elif corrupt == "shape":
            state["obs_mean"] = state["obs_mean"][:-1]
        with open(path, "wb") as f:
            np.savez(f, **state)
    with pytest.raises(ValueError) as e:
        sb3_factory(run)
    assert "best_vecnormalize.npz" in str(e.value) and len(str(e.value)) < 600


def test_cli_reports_a_corrupt_run_in_one_message(run):
    from typer.testing import CliRunner

    from mr_isolation_env.cli import app

    (run / "best_vecnormalize.npz").write_bytes(b"PK\x03\x04 not really a zip")
    res = CliRunner().invoke(app, ["evaluate", "--policies", f"sb3:{run}"])
    assert res.exit_code == 2 and isinstance(res.exception, SystemExit), res.output
    flat = "".join(res.output.split()).replace("│", "")  # rich wraps long paths
    assert "best_vecnormalize.npz" in flat and "Traceback" not in res.output


@pytest.mark.parametrize("text", ["__import__('os').system('true')", "().__class__.__base__",
                                  "dict(a=open('x'))", "nn.Module.__subclasses__", "lambda: 0",
                                  "dict(**globals())", "[x for x in ()]"])
def test_kwargs_expressions_never_run_code(text):
    with pytest.raises(ValueError, match="policy_kwargs"):
        kwargs_expression(text)


def test_kwargs_expressions_read_the_zoo_forms():
    import torch

    assert kwargs_expression("dict(net_arch=[64, 64], log_std_init=-1.5)") == \
        {"net_arch": [64, 64], "log_std_init": -1.5}
    got = kwargs_expression("dict(net_arch=dict(pi=[8], vf=[8]), activation_fn=nn.Tanh, "
                            "optimizer_class=th.optim.RMSprop)")
    assert got["activation_fn"] is torch.nn.Tanh and got["optimizer_class"] is torch.optim.RMSprop
    assert kwargs_expression("{'norm_obs': True, 'clip_obs': 5.0}") == {"norm_obs": True, "clip_obs": 5.0}
