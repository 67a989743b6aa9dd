"""Seeded fuzzing of the ``sb3:PATH`` and ``agent:NAME`` loaders (issue 20).

Mutated ``agent.json`` files (missing keys, wrong types, unknown algorithms, code in
``policy_kwargs``, truncated or nested text), truncated or corrupt model zips, corrupt
normaliser ``.npz`` files, absent files and path escapes in ``agent:NAME``: each case
ends in a successful load or a documented error — ``ValueError`` naming the run's file
(``sb3:``), ``KeyError``/``ValueError`` naming the agent (``agent:``) — never an exception
from inside zipfile, numpy, torch or json, and never a NaN in what loaded. ``-s`` prints
the counts by outcome.
"""

from __future__ import annotations

import io
import json
import random
import shutil
import time
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import agents.sb3.loading as loading  # noqa: E402
from agents.sb3.loading import agent_factory, load_run  # noqa: E402

SEED = 20
CASES = {"agent.json": 90, "model zip": 70, "normaliser": 50, "files": 15, "agent:NAME": 40}
PLAIN = (None, True, 0, -1, 3.5, 1e308, float("nan"), "", "x", "ppo", [], [1, "a"], {}, {"a": 1})
CODE = ("__import__('os').system('touch PWNED')", "dict(net_arch=[8], activation_fn=nn.Tanh)",
        "dict(net_arch=[8])", "dict(net_arch=[64, 64])", "().__class__", "dict(net_arch=open('x'))",
        "[[[[[[", "dict(" * 500 + ")" * 500, "lambda: 1", "dict(net_arch=[8], optimizer_class=th.optim.SGD)")


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """A small valid run: a PPO zip (8-unit MLP, 40 inputs as the shipped spec), the shipped
    ppo-s0 agent.json and normaliser."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Spaces(gym.Env):
        observation_space = gym.spaces.Box(-100, 100, (40,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (16,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(40, np.float32), {}

        def step(self, action):
            return np.zeros(40, np.float32), 0.0, False, False, {}

    folder = tmp_path_factory.mktemp("fuzz") / "base"
    folder.mkdir()
    PPO("MlpPolicy", DummyVecEnv([Spaces]), n_steps=8, batch_size=8, device="cpu",
        policy_kwargs={"net_arch": [8]}).save(folder / "best_model.zip")
    shipped = loading.shipped_dir() / "ppo-s0"
    meta = json.loads((shipped / "agent.json").read_text())
    meta["hyperparams"]["policy_kwargs"] = "dict(net_arch=[8])"
    (folder / "agent.json").write_text(json.dumps(meta))
    shutil.copyfile(shipped / "best_vecnormalize.npz", folder / "best_vecnormalize.npz")
    load_run(folder)  # the base loads
    return folder


def _mutate_meta(rng: random.Random, meta: dict) -> str:
    op = rng.randrange(9)
    spec = meta["spec"]
    if op == 0:
        del meta[rng.choice(sorted(meta))]
    elif op == 1:
        meta[rng.choice(sorted(meta))] = rng.choice(PLAIN)
    elif op == 2:
        del spec[rng.choice(sorted(spec))]
    elif op == 3:
        spec[rng.choice(sorted(spec))] = rng.choice(PLAIN)
    elif op == 4:
        spec["algorithm"] = rng.choice(["dqn", "sac", "td3", "a2c", "recurrent-ppo", "PPO", "", 7])
    elif op == 5:
        meta["hyperparams"]["policy"] = rng.choice(["CnnPolicy", "MlpLstmPolicy", "os.system", 3, None])
    elif op == 6:
        meta["hyperparams"]["policy_kwargs"] = rng.choice(CODE)
    elif op == 7:
        spec[rng.choice(["bogus", "__class__", "observation"])] = rng.choice(PLAIN)
    else:
        return rng.choice(["[" * 100_000, "{\"spec\": ", "\ufeff{}", "[]", "null", "\xff\xfe"])
    text = json.dumps(meta)
    return text[:rng.randrange(len(text))] if rng.random() < 0.15 else text


def _mutate_zip(rng: random.Random, path: Path) -> None:
    blob = path.read_bytes()
    op = rng.randrange(6)
    if op == 0:
        path.write_bytes(blob[:rng.randrange(len(blob))])
        return
    if op == 1:
        b = bytearray(blob)
        for _ in range(rng.randrange(1, 40)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        path.write_bytes(bytes(b))
        return
    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        members = {n: z.read(n) for n in z.namelist()}
    if op == 2:
        del members[rng.choice(sorted(members))]
    elif op == 3:
        members[rng.choice(["policy.pth", "pytorch_variables.pth", "policy.optimizer.pth"])] = \
            rng.choice([b"", b"garbage", __import__("pickle").dumps({"a": 1}), blob[:500]])
    else:
        data = json.loads(members["data"])
        key = rng.choice(sorted(data))
        choice = rng.randrange(4)
        if choice == 0:
            del data[key]
        elif choice == 1:
            data[key] = rng.choice(PLAIN)
        elif choice == 2:
            data[rng.choice(["observation_space", "action_space"])] = {":serialized:": "AAAA", "_shape": rng.choice(
                [[39], [16], [0], [-1], "40", None, [40, 40], [10 ** 9]])}
        else:
            data[rng.choice(["predict", "learn", "save"])] = 1
        members["data"] = json.dumps(data).encode() if op == 4 else rng.choice(
            [b"[1, 2]", b"{", b"\xff\xfe", json.dumps(data).encode()])
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for name, content in members.items():
            z.writestr(name, content)
    path.write_bytes(out.getvalue())


def _mutate_npz(rng: random.Random, path: Path) -> None:
    op = rng.randrange(5)
    if op == 0:
        blob = path.read_bytes()
        path.write_bytes(blob[:rng.randrange(len(blob))])
        return
    if op == 1:
        b = bytearray(path.read_bytes())
        for _ in range(rng.randrange(1, 20)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        path.write_bytes(bytes(b))
        return
    with np.load(path) as d:
        state = {k: d[k] for k in d.files}
    key = rng.choice(sorted(state))
    if op == 2:
        del state[key]
    elif op == 3:
        state[key] = rng.choice([np.array("text"), np.array([np.nan]), np.array(-1.0), np.zeros(39),
                                 np.zeros((2, 40)), np.array([object()], dtype=object), np.array(np.inf),
                                 np.array(0.0), np.array(True), np.array([], dtype=float)])
    else:
        with np.errstate(over="ignore"):
            state[key] = state[key] * rng.choice([-1.0, 0.0, 1e308, 1.0])
    with open(path, "wb") as f:
        np.savez(f, **state)


def _sb3_case(rng: random.Random, family: str, base: Path, folder: Path) -> Path:
    shutil.copytree(base, folder)
    if family == "agent.json":
        (folder / "agent.json").write_text(_mutate_meta(rng, json.loads((base / "agent.json").read_text())),
                                           encoding="utf-8", errors="surrogatepass")
    elif family == "model zip":
        _mutate_zip(rng, folder / "best_model.zip")
    elif family == "normaliser":
        _mutate_npz(rng, folder / "best_vecnormalize.npz")
    else:
        op = rng.randrange(5)
        if op < 3:
            (folder / ("agent.json", "best_model.zip", "best_vecnormalize.npz")[op]).unlink()
        elif op == 3:
            (folder / "best_model.zip").unlink()
            (folder / "best_model.zip").mkdir()
        else:
            return folder / rng.choice(["nope.zip", "best_model", "../base/best_model.zip", "x" * 300])
    return folder


def _agent_case(rng: random.Random, shipped: Path, i: int) -> str:
    op = rng.randrange(4)
    if op == 0:
        return rng.choice(["../x", "/etc/passwd", "a/b/c", "tiny/../tiny", "", "\x00", "~", "tiny\\..\\x",
                           "ti ny", "a" * 5000, "tiny/", "/tiny", ".", "tiny.json", "TINY", "tiny\n"])
    name = f"a{i}"
    entry = rng.choice([
        {"kind": "sb3", "run": "tiny"}, {"kind": "sb3", "run": "../tiny"}, {"kind": "sb3", "run": 5},
        {"kind": "sb3"}, {"kind": "sb3", "run": "/etc"}, {"kind": None}, {"kind": "pickle"},
        {"kind": "structured", "policy": "os:system", "params": {}},
        {"kind": "structured", "policy": "agents.search.structured:StructuredPolicy", "params": {"weights": {"bias": 1.0}}},
        {"kind": "structured", "policy": "agents.search.structured:StructuredPolicy",
         "params": rng.choice([None, [], {"weights": {"nope": 1}}, {"weights": {"bias": "a"}}, {"colour": 1}])},
        {"kind": "structured", "policy": "agents.nothere:X", "params": {}},
        {"kind": "structured", "policy": 3, "params": {}}, [], "text"])
    text = json.dumps(entry)
    if op == 1:
        text = text[:rng.randrange(len(text) + 1)]
    (shipped / f"{name}.json").write_text(text)
    return name


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")  # torch, on a mutated .pth
def test_fuzz_sb3_and_agent_loaders(base, tmp_path, monkeypatch):
    rng = random.Random(SEED)
    outcomes: Counter = Counter()
    foreign: list[str] = []
    slowest = 0.0
    t_start = time.perf_counter()
    for family, n in CASES.items():
        if family == "agent:NAME":
            shipped = tmp_path / "shipped"
            shipped.mkdir()
            shutil.copytree(base, shipped / "tiny")
            (shipped / "tiny.json").write_text(json.dumps({"kind": "sb3", "run": "tiny"}))
            monkeypatch.setattr(loading, "shipped_dir", lambda: shipped)
        for i in range(n):
            t0 = time.perf_counter()
            if family == "agent:NAME":
                target = _agent_case(rng, shipped, i)
                call, names = (lambda: agent_factory(target)), (repr(target)[1:-1][:50], str(shipped))
            else:
                target = _sb3_case(rng, family, base, tmp_path / f"{family.replace(' ', '_')}{i}")
                call, names = (lambda: load_run(target)), (str(tmp_path),)
            try:
                got = call()
                if family != "agent:NAME":
                    _, _, norm, _ = got
                    assert norm is None or np.isfinite(norm.obs_rms.var).all()
                outcomes[(family, "loaded")] += 1
            except (ValueError, KeyError) as exc:
                msg = str(exc.args[0]) if exc.args else ""
                outcomes[(family, type(exc).__name__)] += 1
                if not any(n in msg for n in names) or len(msg) > 2000 or "Traceback" in msg:
                    foreign.append(f"{family} {str(target)[:80]!r}: {type(exc).__name__} without the name: "
                                   f"{msg[:300]}")
            except Exception as exc:  # noqa: BLE001 - what the test is for
                outcomes[(family, "foreign")] += 1
                foreign.append(f"{family} {str(target)[:80]!r}: {type(exc).__name__}: {str(exc)[:300]}")
            slowest = max(slowest, time.perf_counter() - t0)
    wall = time.perf_counter() - t_start
    total = sum(outcomes.values())
    print(f"\nloader fuzz: {total} cases in {wall:.1f} s (slowest {slowest:.2f} s), seed {SEED}")
    for (family, outcome), count in sorted(outcomes.items()):
        print(f"  {family:<12} {outcome:<10} {count}")
    assert not foreign, "\n".join(foreign[:20])
    assert total == sum(CASES.values()) and not Path("PWNED").exists()
    for family in CASES:  # the generator reaches both outcomes, not only one
        assert outcomes[(family, "ValueError")] + outcomes[(family, "KeyError")] > 0, family
    assert sum(v for (f, o), v in outcomes.items() if o == "loaded") > 20
    assert slowest < 30, f"a case took {slowest:.1f} s"
