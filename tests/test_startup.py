"""Startup cost: what ``import mr_isolation_env``, the env and the evaluation pull in (issue #22).

Each check runs in a fresh interpreter (``sys.modules`` of this one is already full) with
its own empty normaliser cache.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: heavy modules no command needs at import (plots, tables, training, the integrators)
HEAVY = ("matplotlib", "pandas", "torch", "stable_baselines3", "scipy.integrate", "scipy.optimize")


def loaded_after(code: str, tmp_path: Path) -> list[str]:
    """The HEAVY modules present in sys.modules after running ``code`` in a fresh python."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    env = {**os.environ, "MR_ISOLATION_CACHE": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_pulls_no_heavy_module(tmp_path):
    assert loaded_after("import mr_isolation_env", tmp_path) == []


def test_env_and_first_reset_pull_no_heavy_module(tmp_path):
    code = ("import gymnasium as gym, mr_isolation_env\n"
            "env = gym.make('MRBaseIsolation-v0'); env.reset(seed=0); env.step(env.action_space.sample())")
    assert loaded_after(code, tmp_path) == []


def test_evaluate_command_does_not_import_plotting(tmp_path):
    """What ``mr-isolation evaluate`` imports before it simulates: pandas for the table,
    neither matplotlib nor scipy's integrators."""
    code = ("import mr_isolation_env.cli, mr_isolation_env.evaluation.harness as h\n"
            "from mr_isolation_env.policy_names import policy_factory\n"
            "[policy_factory(n) for n in ('passive-off', 'passive-on', 'hierarchical', 'clipped-optimal')]\n"
            "h.make_env()")
    loaded = loaded_after(code, tmp_path)
    assert "matplotlib" not in loaded and "scipy.integrate" not in loaded and "torch" not in loaded
    assert "pandas" in loaded  # the table is a DataFrame: a probe that sees imports at all


def test_first_reset_of_the_benchmark_does_not_simulate(tmp_path):
    """The default env's normalisers come from the shipped table: the first reset of a
    fresh process (cold disk cache) runs no uncontrolled simulation."""
    code = ("import gymnasium as gym, mr_isolation_env\n"
            "import mr_isolation_env.sim.simulation as s\n"
            "def refuse(*a, **k):\n    raise SystemExit('simulated the uncontrolled building')\n"
            "s.simulate_batch = refuse\n"
            "env = gym.make('MRBaseIsolation-v0')\n"
            "for o in ('FP-x/FN-y', 'FP-y/FN-x'):\n"
            "    for r in env.unwrapped._records:\n"
            "        env.reset(seed=0, options={'record': r, 'orientation': o})")
    assert loaded_after(code, tmp_path) == []
    # no normaliser had to be written either; only the plant's and the observers' matrix
    # exponentials, which a fresh machine computes once (mr_isolation_env/matrix_exp.py)
    written = sorted(p.relative_to(tmp_path / "cache").parts[0]
                     for p in (tmp_path / "cache").rglob("*") if p.is_file())
    assert set(written) <= {"expm"}, written


@pytest.mark.parametrize("value", ["off", "0"])
def test_cache_off_simulates_on_first_reset(tmp_path, value, monkeypatch):
    """The probe above can fail: with the cache off the same reset does simulate."""
    monkeypatch.setenv("MR_ISOLATION_CACHE", value)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    code = ("import gymnasium as gym, mr_isolation_env\n"
            "import mr_isolation_env.sim.simulation as s\n"
            "def refuse(*a, **k):\n    raise SystemExit(3)\n"
            "s.simulate_batch = refuse\n"
            "gym.make('MRBaseIsolation-v0').reset(seed=0)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                         timeout=300)
    assert out.returncode == 3
