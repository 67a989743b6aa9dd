"""Put a trained run into the package as a named agent (``agent:NAME``).

``ship_run("runs/ppo_s0", "ppo")`` copies the run's ``agent.json`` and its best model (and
its normaliser, ``.npz``: a run with a pickled one is refused — convert it first with
:func:`agents.sb3.loading.convert_pickled_run`) to ``agents/shipped/ppo/`` and writes
``agents/shipped/ppo.json``
(``{"kind": "sb3", "run": "ppo", …}`` with the provenance: command, seed, steps, wall time,
validation score). The last model and the checkpoints stay behind, to keep the package
small (a 64×64 MLP is ~0.2 MB).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from mr_isolation_env.atomic import write_text_atomic

from .loading import run_files, shipped_dir


def ship_run(run: str | Path, name: str, note: str = "", extra: dict[str, Any] | None = None) -> Path:
    """Copy ``run`` (its best model) into the package as ``agent:name``; returns the JSON path."""
    if not name.replace("-", "").replace("_", "").isalnum():
        raise ValueError(f"agent name {name!r}: letters, digits, '-' and '_' only")
    meta_path, model, norm = run_files(run)
    if norm is not None and norm.suffix != ".npz":
        raise ValueError(f"{norm}: a pickled normaliser; the package ships only pickle-free runs "
                         "(agents.sb3.loading.convert_pickled_run writes its .npz)")
    meta = json.loads(meta_path.read_text())
    dest = shipped_dir() / name
    dest.mkdir(parents=True, exist_ok=True)
    prefix = "best_" if model.name.startswith("best_") else ""
    shutil.copyfile(meta_path, dest / "agent.json")
    shutil.copyfile(model, dest / f"{prefix}model.zip")
    if norm is not None:
        shutil.copyfile(norm, dest / norm.name)
    entry = {"kind": "sb3", "run": name, "note": note,
             "provenance": {k: meta.get(k) for k in ("command", "seed", "timesteps", "env_steps",
                                                    "wall_s", "algorithm")},
             "validation": meta.get("best"), **(extra or {})}
    out = shipped_dir() / f"{name}.json"
    write_text_atomic(out, json.dumps(entry, indent=1, default=str))
    return out
