"""Figures: the env's plan view and the thesis-style response figures (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..plant.building import BEARING_XY_M, DEVICE_LOCATIONS_XY_M
from ..plant.responses import OUTPUTS

#: outline of the L-shaped base (m, base coordinates), SPEC §1.3
BASE_OUTLINE_XY_M = np.array([(-17.25, -47.79), (12.53, -47.79), (12.53, -11.16), (32.83, -11.16),
                              (32.83, 30.69), (-17.25, 30.69), (-17.25, -47.79)])


def _pyplot():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            import matplotlib.pyplot as plt  # noqa: F401
        except Exception:  # pragma: no cover - headless fallback
            matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def render_plan_view(env: Any, fig=None):
    """Plan view of the base: bearings, devices with force arrows, and the base orbit.

    Returns ``(figure, rgb array (H, W, 3) uint8)``.
    """
    plt = _pyplot()
    if fig is None:
        fig, axes = plt.subplots(1, 2, figsize=(8, 4), dpi=80)
    axes = fig.axes
    for ax in axes:
        ax.clear()
    k = env._k
    y = env._y[: k + 1]
    base = y[:, OUTPUTS["base"]]
    ax = axes[0]
    ax.plot(*BASE_OUTLINE_XY_M.T, color="0.3", lw=1)
    ax.scatter(*BEARING_XY_M.T, s=4, color="0.6")
    forces = y[-1, OUTPUTS["force"]]
    scale = 15.0 / 1500.0  # 1500 kN ≙ 15 m arrow
    for i, (x0, y0) in enumerate(DEVICE_LOCATIONS_XY_M):
        ax.arrow(x0, y0, forces[i] * scale, 0.0, color="tab:red", width=0.4, length_includes_head=True)
        ax.arrow(x0, y0, 0.0, forces[8 + i] * scale, color="tab:blue", width=0.4, length_includes_head=True)
    ax.set_aspect("equal")
    ax.set_xlim(-40, 55)
    ax.set_ylim(-65, 50)
    ax.set_title(f"{env.record.label} {env.orientation}  t = {k * env.simulator.dt:.2f} s", fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax = axes[1]
    ax.plot(base[:, 0], base[:, 1], color="tab:green", lw=0.8)
    ax.plot(base[-1, 0], base[-1, 1], "o", color="tab:green")
    lim = max(0.2, float(np.abs(base[:, :2]).max()) * 1.1)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_title("base centre-of-mass orbit (m)", fontsize=9)
    fig.tight_layout()
    fig.canvas.draw()
    frame = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    return fig, frame


def save_figure(fig, path: str | Path) -> Path:
    """Save a figure as PNG atomically (temp file + rename) and close it."""
    from ..atomic import write_atomic_with

    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        return write_atomic_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    finally:
        plt.close(fig)


def damper_loops_figure(voltages=(0.0, 0.5, 1.0), amplitude: float = 0.5, freq: float = 0.25):
    """Force–displacement and force–velocity loops under a sinusoid (thesis fig. 2.13)."""
    from ..plant.damper import run_constant_voltage

    plt = _pyplot()
    dt = 5e-4
    t = np.arange(0.0, 2 / freq + dt / 2, dt)
    d = amplitude * np.sin(2 * np.pi * freq * t)
    vel = amplitude * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    steady = t >= 1 / freq
    for v in voltages:
        r, _ = run_constant_voltage(d, dt, v, velocity=vel)
        axes[0].plot(d[steady], r[steady], label=f"v = {v:g} ({10 * v:g} V)")
        axes[1].plot(vel[steady], r[steady])
    axes[0].set_xlabel("displacement (m)")
    axes[1].set_xlabel("velocity (m/s)")
    for ax in axes:
        ax.set_ylabel("force (kN)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"MR damper, {amplitude} m sinusoid at {freq} Hz (thesis fig. 2.13)", fontsize=10)
    fig.tight_layout()
    return fig
