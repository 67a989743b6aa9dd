"""Thesis-style figures for one record (thesis figs 5.6–5.14), written as PNG files.

* ``responses_<policy>.png`` — base centre-of-mass displacement, 8th-floor absolute
  acceleration and 8th-floor (8th/7th) drift, x and y, controlled vs uncontrolled (5.6–5.8);
* ``desired_force_<policy>.png`` — desired vs total device force per direction (5.9),
  for policies that expose ``last_desired_force``;
* ``device_forces_<policy>.png`` — per-device forces and commands (5.10–5.11);
* ``hysteresis_<policy>.png`` — force–stroke and force–velocity loops of device x1 and y1;
* ``J_bars.png`` — J1–J9 of all policies for the record (5.13–5.14).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..criteria.indices import J_NAMES, criteria
from .harness import make_env
from ..ground_motions import get_record
from ..envs.rendering import _pyplot, save_figure
from ..plant.responses import ResponseHistory
from ..sim.simulation import simulate, uncontrolled_response


def run_case(factory: Callable[[Any], Any], env, ground: np.ndarray) -> tuple[ResponseHistory, np.ndarray | None]:
    """Simulate one policy on one record; also return its desired forces (N, k) if it has any."""
    policy = factory(env)
    if hasattr(policy, "reset"):
        policy.reset()
    desired: list[np.ndarray] = []

    def act(obs):
        c = policy.act(obs)
        if hasattr(policy, "last_desired_force"):
            desired.append(np.array(policy.last_desired_force).ravel())
        return c

    h = simulate(env.building, ground, act, sensors=env.sensors)
    d = np.array(desired) if desired else None
    return h, d


def _response_figure(h: ResponseHistory, u: ResponseHistory, title: str):
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True)
    t = h.time
    series = [("base displacement (m)", lambda r: (r["base"][:, 0], r["base"][:, 1])),
              ("8th-floor abs. acceleration (m/s²)", lambda r: (r["acc"][:, 7], r["acc"][:, 15])),
              ("8th/7th-floor drift ratio (-)", lambda r: (r["drift"][:, 7], r["drift"][:, 15]))]
    for i, (lab, get) in enumerate(series):
        for j, d in enumerate("xy"):
            ax = axes[i, j]
            ax.plot(t, get(u)[j], color="0.6", lw=0.8, label="uncontrolled")
            ax.plot(t, get(h)[j], color="tab:red", lw=0.8, label="controlled")
            ax.set_ylabel(f"{lab}, {d}", fontsize=8)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _desired_figure(h: ResponseHistory, desired: np.ndarray, title: str):
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    t = h.time[: len(desired)]
    f = h["force"][: len(desired)]
    if desired.shape[1] == 2:
        fd = desired
    else:  # 16 desired device forces: sum per direction
        fd = np.column_stack([desired[:, :8].sum(1), desired[:, 8:].sum(1)])
    for j, d in enumerate("xy"):
        axes[j].plot(t, fd[:, j], color="0.5", lw=0.8, label="desired")
        axes[j].plot(t, f[:, 8 * j:8 * j + 8].sum(1), color="tab:blue", lw=0.8, label="total devices")
        axes[j].set_ylabel(f"force on base, {d} (kN)")
        axes[j].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _devices_figure(h: ResponseHistory, title: str):
    plt = _pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    t = h.time
    for j, d in enumerate("xy"):
        for i in range(8):
            axes[2 * j].plot(t, h["force"][:, 8 * j + i], lw=0.6, label=f"{d}{i + 1}")
            axes[2 * j + 1].plot(t, h.command[:, 8 * j + i], lw=0.6)
        axes[2 * j].set_ylabel(f"{d}-device force (kN)", fontsize=8)
        axes[2 * j + 1].set_ylabel(f"{d} command (-)", fontsize=8)
    axes[0].legend(fontsize=6, ncol=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _loops_figure(h: ResponseHistory, title: str):
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for k, lab in ((0, "x1"), (8, "y1")):
        r = -h["force"][:, k]
        axes[0].plot(h["stroke"][:, k], r, lw=0.6, label=lab)
        axes[1].plot(h["stroke_vel"][:, k], r, lw=0.6, label=lab)
    axes[0].set_xlabel("stroke (m)")
    axes[1].set_xlabel("velocity (m/s)")
    for ax in axes:
        ax.set_ylabel("resisting force (kN)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def j_bar_figure(J: Mapping[str, Mapping[str, float]], title: str):
    """Grouped bars of J1–J9 per policy (thesis figs 5.13–5.14); a line at 1."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    n = len(J)
    width = 0.8 / max(n, 1)
    x = np.arange(len(J_NAMES))
    for i, (name, vals) in enumerate(J.items()):
        ax.bar(x + (i - (n - 1) / 2) * width, [vals[j] for j in J_NAMES], width, label=name)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xticks(x, J_NAMES)
    ax.set_ylabel("J (controlled / uncontrolled)")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def write_case_figures(out_dir: str | os.PathLike, factories: Mapping[str, Callable[[Any], Any]], *,
                       records_dir=None, structure="benchmark", record: str = "El Centro",
                       orientation: str = "FP-y/FN-x") -> list[Path]:
    """Write all figures of one record and orientation for the given policies."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    env = make_env(structure, records_dir)
    rec = get_record(record, "benchmark", records_dir)
    g = np.ascontiguousarray(rec.components(orientation))
    unc = uncontrolled_response(env.building, g)
    paths, J = [], {}
    for name, factory in factories.items():
        h, desired = run_case(factory, env, g)
        J[name] = criteria(h, unc)
        title = f"{rec.label}, {orientation}: {name}"
        safe = name.replace(":", "_").replace("/", "_")
        paths.append(save_figure(_response_figure(h, unc, title), out_dir / f"responses_{safe}.png"))
        if desired is not None:
            paths.append(save_figure(_desired_figure(h, desired, title), out_dir / f"desired_force_{safe}.png"))
        paths.append(save_figure(_devices_figure(h, title), out_dir / f"device_forces_{safe}.png"))
        paths.append(save_figure(_loops_figure(h, title), out_dir / f"hysteresis_{safe}.png"))
    paths.append(save_figure(j_bar_figure(J, f"{rec.label}, {orientation}"), out_dir / "J_bars.png"))
    return paths
