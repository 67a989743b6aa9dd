"""Run a sweep's trials serially or as Ray tasks — through one function, so the numbers agree.

:func:`run_trial` is the only code that runs a trial; :func:`run_sweep` calls it in this
process (serial) or in Ray workers (``use_ray=True``: one task per trial, one CPU and one
thread each), and concatenates the trials' tables in trial order. Same spec, same table,
bit for bit (tests/test_ray.py).

* ``evaluate`` trials call :func:`mr_isolation_env.evaluation.harness.evaluate` (with
  ``randomise`` or ``scenario``: :func:`~mr_isolation_env.evaluation.robustness.evaluate_robustness`,
  whose rows add ``draw`` and the absolute peaks); their rows have evaluate's columns
  (:data:`~mr_isolation_env.evaluation.harness.COLUMNS`, ``label``) then ``trial``, any
  further columns of the run, and one column per swept axis that is not already a column
  (``intensity``, ``config.sensor_noise``, …; dict and list values as JSON text).
* ``train`` trials call :func:`agents.sb3.train.train` into ``out_dir/trial-NNN`` (a run
  folder loadable as ``sb3:out_dir/trial-NNN``), one row each: ``trial``, the axes,
  ``policy`` (the ``sb3:`` name), ``timesteps``, ``wall_s``, ``env_steps_per_s``, ``best_score``.
* ``search`` trials call :func:`agents.search.cmaes.search` (result JSON ``out_dir/trial-NNN.json``):
  ``trial``, the axes, ``val_score``, ``wall_s``, ``path``.

Ray: a local Ray with ``workers`` CPUs (default: the cores here) unless ``address`` (or
``$RAY_ADDRESS``) names a cluster; no dashboard, no usage-stats report, workers' logs not
forwarded. A session this module starts it also shuts down; one already running (a test
fixture, a cluster driver) is used as it is.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Sequence

import pandas as pd

from mr_isolation_env.atomic import write_text_atomic
from mr_isolation_env.evaluation.harness import COLUMNS, EXTRA_COLUMNS

from .spec import SweepSpec, Trial

Resolver = Callable[[str], Callable[[Any], Any]]
#: environment of every Ray worker: one thread per trial (docs/speed.md)
WORKER_ENV = {"MR_ISOLATION_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: axes that are already columns of evaluate's table
_EVAL_COLUMN_AXES = ("policy", "record", "orientation")


class SweepError(RuntimeError):
    """A trial failed; the message names the trial and its axes."""


def _cell(value: Any) -> Any:
    return json.dumps(value, sort_keys=True) if isinstance(value, (dict, list, tuple)) else value


def _listed(args: dict[str, Any], one: str, many: str) -> list | None:
    if one in args:
        return [args[one]]
    value = args.get(many)
    if value is None:
        return None
    return [value] if isinstance(value, str) else list(value)


def _evaluate_trial(trial: Trial, resolve: Resolver) -> pd.DataFrame:
    from mr_isolation_env.evaluation.harness import evaluate
    from mr_isolation_env.ground_motions import ORIENTATIONS

    a = trial.args
    names = _listed(a, "policy", "policies")
    if not names:
        raise ValueError("an evaluate trial needs policy or policies")
    kwargs: dict[str, Any] = {k: a[k] for k in ("suite", "structure", "records_dir", "n_sub") if k in a}
    kwargs.update(records=_listed(a, "record", "records"), intensity=float(a.get("intensity", 1.0)),
                  orientations=_listed(a, "orientation", "orientations") or ORIENTATIONS,
                  config=a.get("config"))
    factories = {n: resolve(n) for n in names}
    if a.get("randomise") is not None or a.get("scenario") is not None:
        from mr_isolation_env.evaluation.robustness import evaluate_robustness

        df = evaluate_robustness(factories, randomise=a.get("randomise"), draws=int(a.get("draws", 1)),
                                 seed=int(a.get("seed", 0)), scenario=a.get("scenario"), **kwargs)
        df.attrs.pop("plant_draws", None)  # per-draw details: in the robustness command's JSON
    else:
        stray = [k for k in ("draws", "seed") if k in a]
        if stray:
            raise ValueError(f"{', '.join(stray)} apply to randomised trials only: add randomise "
                             "(a preset such as mild) or scenario")
        df = evaluate(factories, **kwargs)
    df["trial"] = trial.index
    for name, value in trial.axes.items():
        if name not in _EVAL_COLUMN_AXES:
            df[name] = [_cell(value)] * len(df)
    return df


def _train_trial(trial: Trial, resolve: Resolver) -> pd.DataFrame:
    from agents.spec import AgentSpec
    from agents.sb3.train import train
    from agents.sb3.zoo import load_hyperparams

    a = trial.args
    spec = AgentSpec.from_dict(dict(a.get("spec") or {}))
    source = a.get("hyperparams")
    hp = dict(source) if isinstance(source, dict) else load_hyperparams(source or spec.algorithm)
    hp.update(a.get("hp") or {})
    folder = Path(a.get("out_dir", "runs/sweep")) / f"trial-{trial.index:03d}"
    steps = a.get("timesteps")  # YAML reads 3e5 as text: accept it as a number
    res = train(spec, None if steps is None else int(float(steps)), out=folder, seed=int(a.get("seed", 0)),
                n_envs=a.get("n_envs"), hyperparams=hp, eval_freq=int(a.get("eval_freq", 100_000)),
                tensorboard=False, torch_threads=1)
    row = {"trial": trial.index, **{k: _cell(v) for k, v in trial.axes.items()},
           "policy": f"sb3:{folder}", "timesteps": res.timesteps, "wall_s": res.wall_s,
           "env_steps_per_s": res.env_steps_per_s, "best_score": res.best_score}
    return pd.DataFrame([row])


def _search_trial(trial: Trial, resolve: Resolver) -> pd.DataFrame:
    from agents.search.cmaes import search

    a = dict(trial.args)
    out_dir = Path(a.pop("out_dir", "runs/sweep"))
    path = out_dir / f"trial-{trial.index:03d}.json"
    out_dir.mkdir(parents=True, exist_ok=True)
    res = search(**a, out=path, log=None)
    prov = res["provenance"]
    row = {"trial": trial.index, **{k: _cell(v) for k, v in trial.axes.items()},
           "val_score": prov["val_score"], "wall_s": prov.get("wall_s"), "path": str(path)}
    return pd.DataFrame([row])


_RUNNERS = {"evaluate": _evaluate_trial, "train": _train_trial, "search": _search_trial}


def run_trial(trial: Trial, resolve: Resolver) -> pd.DataFrame:
    """The table of one trial (the one code path of serial and Ray sweeps)."""
    try:
        return _RUNNERS[trial.kind](trial, resolve)
    except Exception as exc:  # noqa: BLE001 - reworded with the trial it came from
        raise SweepError(f"trial {trial.index} {trial.axes}: {type(exc).__name__}: {exc}") from exc


def _collect(trial: Trial, resolve: Resolver) -> tuple[pd.DataFrame, list[tuple[type, str]]]:
    """:func:`run_trial` and the warnings it raised (re-issued by the driver, so a Ray
    worker's warnings — a stroke beyond the bearings' — reach the user as serial ones do)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = run_trial(trial, resolve)
    return df, [(w.category, str(w.message)) for w in caught]


def _worker_trial(trial: Trial, resolve: Resolver) -> tuple[pd.DataFrame, list[tuple[type, str]]]:
    """:func:`_collect` in a Ray worker, on one thread (set here too: a cluster's workers
    may not see :data:`WORKER_ENV`)."""
    from mr_isolation_env import compiled

    compiled.set_threads(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    return _collect(trial, resolve)


def init_ray(address: str | None = None, workers: int | None = None) -> bool:
    """Start (or connect to) Ray unless a session is running; True if this call started it.

    ``address``: a cluster (``ray://host:10001`` or ``host:6379``; default ``$RAY_ADDRESS``),
    else a local Ray with ``workers`` CPUs (default: the cores here).
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report over the network
    try:
        import ray
    except ImportError:
        raise ImportError("Ray sweeps need the [ray] extra: pip install torch==2.13.0 "
                          "'mr-isolation-env[train,ray]'") from None
    if ray.is_initialized():
        return False
    address = address or os.environ.get("RAY_ADDRESS") or None
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                              "logging_level": logging.WARNING,
                              "runtime_env": {"env_vars": dict(WORKER_ENV)}}
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=int(workers or len(os.sched_getaffinity(0))), **kwargs)
    return True


def _ray_tables(trials: Sequence[Trial], resolve: Resolver, address: str | None,
                workers: int | None, progress: Callable[[int, int], None] | None) -> list[tuple]:
    started = init_ray(address, workers)  # first: a clear error without the [ray] extra
    import ray

    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_worker_trial)
        cap = int(workers) if workers else len(trials)  # in flight at once (a cluster: the cap asked)
        pending: dict[Any, int] = {}
        tables: dict[int, tuple] = {}
        queue = list(trials)
        while queue or pending:
            while queue and len(pending) < cap:
                t = queue.pop(0)
                pending[task.remote(t, resolve)] = t.index
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                index = pending.pop(ref)
                try:
                    tables[index] = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    cause = exc.cause if isinstance(getattr(exc, "cause", None), Exception) else exc
                    raise SweepError(str(cause).splitlines()[0] if str(cause) else repr(cause)) from None
                if progress is not None:
                    progress(len(tables), len(trials))
        return [tables[t.index] for t in trials]
    finally:
        if started:
            ray.shutdown()


def run_sweep(spec: SweepSpec, resolve: Resolver, *, use_ray: bool = False,
              address: str | None = None, workers: int | None = None,
              progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """Every trial of ``spec`` (serially, or as Ray tasks with ``use_ray``), one table.

    ``resolve``: policy name -> factory (e.g. :func:`mr_isolation_env.policy_names.policy_factory`;
    with Ray it must be picklable — a module-level function is); ``workers``: CPUs of the
    local Ray (tasks in flight on a cluster); ``progress(done, total)`` after each trial.
    ``df.attrs``: ``footnotes``, ``structure``, ``n_sub`` (evaluate sweeps) and ``sweep``.
    """
    if workers is not None and not (int(workers) == workers and workers >= 1):
        raise ValueError(f"workers must be a whole number ≥ 1, got {workers!r}")
    trials = spec.trials()
    if use_ray:
        results = _ray_tables(trials, resolve, address, workers, progress)
    else:
        results = []
        for t in trials:
            results.append(_collect(t, resolve))
            if progress is not None:
                progress(len(results), len(trials))
    for t, (_, caught) in zip(trials, results):
        for category, message in caught:
            warnings.warn(f"trial {t.index} {t.axes}: {message}", category, stacklevel=2)
    tables = [df for df, _ in results]
    df = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    if spec.kind == "evaluate" and tables:
        first = list(COLUMNS) + list(EXTRA_COLUMNS) + ["trial"]
        df = df[first + [c for c in df.columns if c not in first]]
        df.attrs["footnotes"] = {k: v for t in tables for k, v in t.attrs.get("footnotes", {}).items()}
        df.attrs["structure"] = tables[0].attrs.get("structure")
        df.attrs["n_sub"] = tables[0].attrs.get("n_sub")
    df.attrs["sweep"] = {"kind": spec.kind, "search": spec.search, "trials": len(trials),
                         "axes": list(spec.axes), "ray": bool(use_ray)}
    return df


def render(df: pd.DataFrame, fmt: str) -> str:
    """``csv`` or ``json`` text of a sweep table; floats written exactly (shortest repr that
    reads back to the same double), so two runs' files compare byte for byte."""
    if fmt == "csv":
        return df.to_csv(index=False)
    if fmt == "json":
        meta = {k: v for k, v in df.attrs.items() if k != "sweep"}
        meta["sweep"] = {k: v for k, v in df.attrs.get("sweep", {}).items() if k != "ray"}
        return json.dumps({"rows": df.to_dict(orient="records"), **meta}, indent=1, default=str)
    raise ValueError(f"unknown format {fmt!r}; valid: csv, json")


def write_table(path: str | Path, df: pd.DataFrame, fmt: str | None = None) -> Path:
    """Write the table atomically; ``fmt`` defaults to the suffix (``.json``, else csv)."""
    path = Path(path)
    fmt = fmt or ("json" if path.suffix.lower() == ".json" else "csv")
    return write_text_atomic(path, render(df, fmt))
