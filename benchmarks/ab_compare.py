"""A/B speed comparison: a git revision against the working tree, interleaved in one call.

    python benchmarks/ab_compare.py                        # bc99858 vs the tree, 3 rounds
    python benchmarks/ab_compare.py --rev HEAD~3 --repeats 5 --json ab.json
    python benchmarks/ab_compare.py --only single,evaluate --cache cold

The revision is extracted with ``git archive`` into a temporary folder; both sides run
in fresh subprocesses (``PYTHONPATH`` = their root, so each imports its own package),
alternating base, tree, base, tree … for every figure, so a load change on a shared
machine hits both alike. Each side gets one untimed warm-up run first (numba's on-disk
cache, the OS file cache). Figures (medians over the rounds):

* ``single``: ``gym.make("MRBaseIsolation-v0")``, random actions, resets included,
  steps/s (median of 3 passes of 10 000 steps inside each run, after one reset on every
  case — the normalisers — and a warm-up pass: the per-step cost);
* ``vector``: the native vector env, N = 256, env-steps/s (300 steps after 50);
* ``evaluate``: wall time of ``python -m mr_isolation_env.cli evaluate`` (the default
  table), the whole process — the user's figure; its stdout's md5 is compared;
* ``passive-off``: the same with ``--policies passive-off``;
* ``evaluate-random``: ``evaluate --policies hierarchical,clipped-optimal --randomise
  moderate --draws 3 --seed 0`` (the robustness summary), the whole process, s;
* ``vector-hier``: the native vector env, N = 256, with the hierarchical controller in
  the loop (its compiled twin where the side has one, else its NumPy ``act``),
  env-steps/s (300 steps after 50; compare with ``vector``, the plant alone);
* ``training-base``: PPO training over a base controller (``bench_training.py``'s second
  line: residual over hierarchical with the LQG features, action repeat 4),
  :data:`TRAIN_STEPS` agent steps, env-steps/s of the whole training (wall; CPU: env
  steps per process CPU second); at this length the first calls (numba's cache loads in
  the first reset, PyTorch's first passes) are about half the time;
* ``training-base-long``: the same at :data:`TRAIN_STEPS_LONG` agent steps,
  bench_training.py's default length (the figure issue #28 quotes);
* ``import``: ``import mr_isolation_env`` in a fresh interpreter, s;
* ``first-reset``: ``gym.make`` + the first ``reset`` after the import, s.

Every figure is reported by wall time and by CPU time (the timed part's
``time.process_time``, or the CLI child's user + system time): on a shared machine the
CPU figure, with ``--threads 1`` (``MR_ISOLATION_THREADS`` for both sides: the serial
kernels), is the steadier one. ``--tree DIR`` compares another folder instead of the
working tree.

``--cache`` sets the tree's on-disk normaliser cache (``MR_ISOLATION_CACHE``, see
docs/speed.md): ``warm`` (default; one folder primed by the warm-up — a user's second
run), ``cold`` (an empty folder per run — CI's first run; shipped normalisers still
apply) or ``off`` (no cache and no shipped normalisers: everything computed). The
base revision sees the same variable (older revisions ignore it).

``--bytecode`` (``default``): both sides' children run without ``PYTHONDONTWRITEBYTECODE``,
so the warm-up writes each side's ``.pyc`` files and the timed runs read them, as in any
Python install; a shell that sets the variable (this project's development VMs do)
otherwise makes every run compile the ~60 project modules it imports from source
(~0.13 s of the default ``evaluate``). ``env`` keeps the caller's setting: the figures
of earlier notes (before 2026-12-21's third session) were taken that way. Ratios are tree/base:
above 1 is faster for rates (steps/s), below 1 is faster for times (s).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: every snippet prints [wall, cpu]: the figure from wall time and from process CPU time
#: (time.process_time: all threads; on a shared machine the CPU figure is the steadier one)
CLOCKS = """
import json, time
def clocks():
    return time.perf_counter(), time.process_time()
"""

SINGLE = CLOCKS + """
import numpy as np, gymnasium as gym, mr_isolation_env
env = gym.make("MRBaseIsolation-v0")
acts = np.random.default_rng(0).uniform(0, 1, (10_000, 16)).astype(np.float32)
for rec in env.unwrapped._records:  # the normalisers of every case first (as bench.py)
    for o in env.unwrapped.config["orientations"]:
        env.reset(seed=0, options={"record": rec, "orientation": o})
env.reset(seed=0)
def run():
    w, c = clocks()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    w2, c2 = clocks()
    return len(acts) / (w2 - w), len(acts) / (c2 - c)
run()
rates = [run() for _ in range(3)]
print(json.dumps([sorted(r[0] for r in rates)[1], sorted(r[1] for r in rates)[1]]))
"""

VECTOR = CLOCKS + """
import numpy as np, gymnasium as gym, mr_isolation_env
env = gym.make_vec("MRBaseIsolation-v0", num_envs=256, vectorization_mode="vector_entry_point")
env.reset(seed=0)
acts = np.random.default_rng(0).uniform(0, 1, (350, 256, 16)).astype(np.float32)
for a in acts[:50]:
    env.step(a)
w, c = clocks()
for a in acts[50:]:
    env.step(a)
w2, c2 = clocks()
print(json.dumps([300 * 256 / (w2 - w), 300 * 256 / (c2 - c)]))
"""

IMPORT = CLOCKS + """
w, c = clocks()
import mr_isolation_env
w2, c2 = clocks()
print(json.dumps([w2 - w, c2 - c]))
"""

FIRST_RESET = CLOCKS + """
import gymnasium as gym, mr_isolation_env
w, c = clocks()
env = gym.make("MRBaseIsolation-v0")
env.reset(seed=0)
w2, c2 = clocks()
print(json.dumps([w2 - w, c2 - c]))
"""

VECTOR_HIER = CLOCKS + """
import numpy as np, gymnasium as gym, mr_isolation_env
from baselines.registry import policy_factory
env = gym.make_vec("MRBaseIsolation-v0", num_envs=256, vectorization_mode="vector_entry_point")
obs, _ = env.reset(seed=0)
pol = policy_factory("hierarchical")(env)
pol = pol.lane_kernel() if hasattr(pol, "lane_kernel") else pol  # the compiled twin, where there is one
pol.reset(256)
def steps(obs, n):
    for _ in range(n):
        obs, _, term, trunc, _ = env.step(np.asarray(pol.act(obs), dtype=np.float32))
        done = term | trunc
        if done.any():
            pol.reset_lanes(done)
    return obs
obs = steps(obs, 50)
w, c = clocks()
steps(obs, 300)
w2, c2 = clocks()
print(json.dumps([300 * 256 / (w2 - w), 300 * 256 / (c2 - c)]))
"""

#: agent steps of the short training figure (x 4 control steps each: action_repeat 4)
TRAIN_STEPS = 8192
#: agent steps of the long one: bench_training.py's default, the issue's figure
TRAIN_STEPS_LONG = 200_000
TRAINING_BASE = CLOCKS + """
import os, tempfile
from agents.spec import AgentSpec
# the side's own layout: agents/train.py before issue #27's wings, agents/sb3/train.py after
# (an editable install maps agents.sb3 to the working tree, so look in this side's root)
root = os.environ["PYTHONPATH"].split(os.pathsep)[0]
if os.path.isfile(os.path.join(root, "agents", "sb3", "train.py")):
    from agents.sb3.train import train
else:
    from agents.train import train
spec = AgentSpec(algorithm="ppo", val_suite=None, action="residual", base="hierarchical",
                 features=("lqg",), action_repeat=4)
with tempfile.TemporaryDirectory() as out:
    w, c = clocks()
    res = train(spec, STEPS, out=out, seed=0, tensorboard=False)
    w2, c2 = clocks()
env_steps = res.env_steps_per_s * res.wall_s
print(json.dumps([res.env_steps_per_s, env_steps / (c2 - c)]))
"""
TRAINING_BASE_SHORT = TRAINING_BASE.replace("STEPS", str(TRAIN_STEPS))
TRAINING_BASE_LONG = TRAINING_BASE.replace("STEPS", str(TRAIN_STEPS_LONG))

CLOCK_NAMES = ("wall", "cpu")
#: name -> (how: a snippet printing [wall, cpu], or CLI arguments timed whole (wall, and
#: the child's user + system CPU time); unit; higher is better?)
FIGURES = {
    "single": (SINGLE, "steps/s", True),
    "vector": (VECTOR, "env-steps/s", True),
    "evaluate": (["evaluate"], "s", False),
    "passive-off": (["evaluate", "--policies", "passive-off"], "s", False),
    "evaluate-random": (["evaluate", "--policies", "hierarchical,clipped-optimal", "--randomise",
                         "moderate", "--draws", "3", "--seed", "0"], "s", False),
    "vector-hier": (VECTOR_HIER, "env-steps/s", True),
    "training-base": (TRAINING_BASE_SHORT, "env-steps/s", True),
    "training-base-long": (TRAINING_BASE_LONG, "env-steps/s", True),
    "import": (IMPORT, "s", False),
    "first-reset": (FIRST_RESET, "s", False),
}


def extract(rev: str, dest: Path) -> str:
    """``git archive rev`` into ``dest``; returns the full commit hash."""
    sha = subprocess.run(["git", "rev-parse", rev], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout.strip()
    archive = subprocess.run(["git", "archive", sha], cwd=ROOT, check=True, capture_output=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return sha


def run_once(root: Path, figure: str, env: dict[str, str]) -> tuple[float, float, str]:
    """One measurement in a fresh interpreter: (wall figure, CPU figure, md5 of a CLI's
    stdout or '')."""
    how = FIGURES[figure][0]
    cmd = [sys.executable, "-c", how] if isinstance(how, str) else \
        [sys.executable, "-m", "mr_isolation_env.cli", *how]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run(cmd, cwd=root, env=env, capture_output=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise RuntimeError(f"{figure} failed in {root}:\n{res.stderr.decode()[-3000:]}")
    if isinstance(how, str):
        w, c = json.loads(res.stdout.decode().strip().splitlines()[-1])
        return float(w), float(c), ""
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, hashlib.md5(res.stdout).hexdigest()


def side_env(root: Path, cache: str, cache_dir: Path, threads: str = "",
             bytecode: str = "default") -> dict[str, str]:
    """The environment of one run: its root first on PYTHONPATH, the cache setting,
    if given ``MR_ISOLATION_THREADS``, and (``bytecode="default"``) no
    ``PYTHONDONTWRITEBYTECODE``."""
    drop = {"PYTHONPATH"} | ({"PYTHONDONTWRITEBYTECODE"} if bytecode == "default" else set())
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env["PYTHONPATH"] = str(root)
    if threads:
        env["MR_ISOLATION_THREADS"] = threads
    if cache == "off":
        env["MR_ISOLATION_CACHE"] = "off"
    elif cache == "cold":
        env["MR_ISOLATION_CACHE"] = tempfile.mkdtemp(prefix="cold-", dir=cache_dir)
    else:
        env["MR_ISOLATION_CACHE"] = str(cache_dir / "warm")
    return env


def compare(rev: str, figures: list[str], repeats: int, cache: str, tree: Path = ROOT,
            threads: str = "", bytecode: str = "default") -> dict:
    """Run every figure ``repeats`` times per side, interleaved; medians, ratios, md5s."""
    with tempfile.TemporaryDirectory(prefix="ab-") as tmp:
        base = Path(tmp) / "base"
        base.mkdir()
        sha = extract(rev, base)
        sides = {"base": base, "tree": tree}
        caches = {s: Path(tmp) / f"cache-{s}" for s in sides}
        for c in caches.values():
            c.mkdir()
        out: dict = {"rev": sha, "tree": str(tree), "repeats": repeats, "cache": cache,
                     "threads": threads or "default", "bytecode": bytecode, "figures": {},
                     "load_before": os.getloadavg()}
        for fig in figures:
            for s, root in sides.items():  # warm-up: numba cache, file cache, warm normalisers
                run_once(root, fig, side_env(root, cache, caches[s], threads, bytecode))
            vals: dict[str, dict[str, list[float]]] = {s: {"wall": [], "cpu": []} for s in sides}
            md5s: dict[str, set[str]] = {s: set() for s in sides}
            for _ in range(repeats):
                for s, root in sides.items():
                    w, c, md5 = run_once(root, fig, side_env(root, cache, caches[s], threads, bytecode))
                    vals[s]["wall"].append(w)
                    vals[s]["cpu"].append(c)
                    if md5:
                        md5s[s].add(md5)
            unit, higher = FIGURES[fig][1:]
            med = {clock: {s: statistics.median(vals[s][clock]) for s in sides} for clock in CLOCK_NAMES}
            out["figures"][fig] = {
                "unit": unit, "higher_is_better": higher, "runs": vals, "median": med,
                "ratio": {clock: med[clock]["tree"] / med[clock]["base"] for clock in CLOCK_NAMES},
                "md5": {s: sorted(m) for s, m in md5s.items()}}
            print(f"  {fig}: wall base {med['wall']['base']:.4g}, tree {med['wall']['tree']:.4g} {unit}",
                  file=sys.stderr)
        out["load_after"] = os.getloadavg()
    return out


def _fmt(v: float) -> str:
    return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.3g}"


def table(res: dict) -> str:
    """Markdown table: medians and tree/base ratios, by wall time and by CPU time."""
    lines = [f"A/B: {res['rev'][:10]} (base) vs {res.get('tree', 'the working tree')}, "
             f"{res['repeats']} interleaved "
             f"rounds, medians; cache {res['cache']}; threads {res.get('threads', 'default')}; "
             f"bytecode {res.get('bytecode', 'env')}; load {res['load_before'][0]:.2f} → "
             f"{res['load_after'][0]:.2f}",
             "",
             "| figure | unit | base (wall) | tree (wall) | tree/base wall | tree/base CPU "
             "| runs base (wall) | runs tree (wall) | same output |",
             "|---|---|---:|---:|---:|---:|---|---|---|"]
    for fig, r in res["figures"].items():
        runs = {s: ", ".join(_fmt(v) for v in r["runs"][s]["wall"]) for s in ("base", "tree")}
        same = "" if not r["md5"]["base"] else \
            ("yes" if r["md5"]["base"] == r["md5"]["tree"] and len(r["md5"]["base"]) == 1 else "NO")
        med = r["median"]["wall"]
        lines.append(f"| {fig} | {r['unit']} | {_fmt(med['base'])} | {_fmt(med['tree'])} | "
                     f"{r['ratio']['wall']:.2f} | {r['ratio']['cpu']:.2f} | {runs['base']} | "
                     f"{runs['tree']} | {same} |")
    lines.append("")
    lines.append("Ratios are tree/base: above 1 is faster for rates, below 1 for times. CPU: "
                 "process CPU time of the timed part (snippets) or of the whole child (CLI).")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rev", default="bc99858", help="git revision to compare against")
    p.add_argument("--repeats", type=int, default=3, help="interleaved rounds (≥ 1)")
    p.add_argument("--only", default=",".join(FIGURES), help=f"comma list of {list(FIGURES)}")
    p.add_argument("--cache", choices=("warm", "cold", "off"), default="warm")
    p.add_argument("--json", type=Path, help="also write the results here (atomically)")
    p.add_argument("--threads", default="", help="MR_ISOLATION_THREADS for both sides (e.g. 1: "
                   "serial kernels, the steadiest CPU figures on a shared machine)")
    p.add_argument("--bytecode", choices=("default", "env"), default="default",
                   help="default: the children write and read .pyc files as Python does "
                   "unless told otherwise (PYTHONDONTWRITEBYTECODE dropped; the warm-up writes "
                   "them); env: keep this shell's setting")
    p.add_argument("--tree", type=Path, default=ROOT,
                   help="the folder to compare with the revision (default: this working tree)")
    a = p.parse_args(argv)
    figures = [f.strip() for f in a.only.split(",") if f.strip()]
    bad = [f for f in figures if f not in FIGURES]
    if bad or a.repeats < 1:
        p.error(f"--only: unknown {bad}; valid: {list(FIGURES)}" if bad else "--repeats must be ≥ 1")
    res = compare(a.rev, figures, a.repeats, a.cache, a.tree.resolve(), a.threads, a.bytecode)
    print(table(res))
    if a.json:
        from mr_isolation_env.atomic import write_text_atomic

        write_text_atomic(a.json, json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
