"""Figures of the identification (thesis figs. 2.14–2.23 and 2.25–2.30), saved as PNG.

Matplotlib is used through ``matplotlib.figure.Figure`` with the Agg canvas, so
no global backend is touched. Every function takes an output folder (created if
missing) and returns the written paths.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..plant.damper import DamperParameters, voltage_functions
from .procedure import RECORD_COLUMNS, IdentificationResult
from .thesis_data import thesis_table_2_3

_LABELS = {
    "kappa_x": r"$\kappa_x$ (kN/m)", "kappa_xdot": r"$\kappa_{\dot x}$ (kN·s/m)",
    "kappa_w": r"$\kappa_w$ (kN)", "rho": r"$\rho$ (1/m)", "n": r"$n$ (-)", "sigma": r"$\sigma$ (-)",
}


def _save(fig: Figure, folder: Path, name: str) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    path = folder / name
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


def plot_parameters(sweep: pd.DataFrame, out_dir: Path, params: DamperParameters | None = None,
                    *, show_thesis: bool = True, name: str = "identified_parameters.png") -> Path:
    """Identified parameters versus voltage with the fitted voltage functions
    (thesis figs. 2.20–2.23) and, optionally, the thesis Table 2.3 values."""
    fig = Figure(figsize=(12, 7))
    axes = fig.subplots(2, 3).ravel()
    vv = np.linspace(0.0, max(1.0, float(sweep["v"].max())), 401)
    fitted = voltage_functions(vv, params) if params is not None else None
    table = thesis_table_2_3() if show_thesis else None
    for ax, col in zip(axes, RECORD_COLUMNS[1:]):
        ax.plot(sweep["v"], sweep[col], "o", ms=4, label="identified")
        if fitted is not None:
            ax.plot(vv, np.broadcast_to(fitted[col], vv.shape), "-", lw=1.2, label="fitted function")
        if table is not None:
            ax.plot(table["v"], table[col], "x", ms=4, color="0.4", label="thesis Table 2.3")
        ax.set_xlabel("v (normalised voltage)")
        ax.set_ylabel(_LABELS[col])
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Extended normalised Bouc–Wen parameters versus voltage")
    return _save(fig, out_dir, name)


def plot_identification_steps(result: IdentificationResult, out_dir: Path) -> Path:
    """One voltage's identification steps (thesis figs. 2.14–2.19): force–displacement
    with κ_x, (F − κ_x x)–velocity, T-wave time history, plastic regression, θ(x), w̄(x)."""
    fig = Figure(figsize=(13, 7.5))
    ax = fig.subplots(2, 3).ravel()
    st, rec = result.steps, result.record
    if result.sine is not None:
        s = result.sine
        ax[0].plot(s.displacement, s.force, lw=0.8, label=r"$F_e$")
        xs = np.array([s.displacement.min(), s.displacement.max()])
        ax[0].plot(xs, rec.kappa_x * xs, "--", label=rf"$\kappa_x$ = {rec.kappa_x:.1f} kN/m")
        ax[1].plot(s.velocity, s.force, lw=0.6, alpha=0.6, label=r"$F_e$")
        ax[1].plot(s.velocity, s.force - rec.kappa_x * s.displacement, lw=0.8,
                   label=r"$F_n = F_e - \kappa_x x$")
        ax[1].legend(fontsize=8)
    ax[0].set(xlabel="displacement (m)", ylabel="force (kN)", title="fig. 2.14: κ_x")
    ax[0].legend(fontsize=8)
    ax[1].set(xlabel="velocity (m/s)", ylabel="force (kN)", title="fig. 2.15: plastic branch check")
    w = result.wave
    t = np.arange(len(w.force)) * w.dt
    ax[2].plot(t, w.force, lw=0.8, label=r"$F_e$")
    ax[2].plot(t, w.force - rec.kappa_x * w.displacement, lw=0.8, label=r"$F_n$")
    ax2 = ax[2].twinx()
    ax2.plot(t, w.displacement, color="0.6", lw=0.6)
    ax2.set_ylabel("displacement (m)")
    ax[2].set(xlabel="t (s)", ylabel="force (kN)", title="figs. 2.16–2.17: T-wave response")
    ax[2].legend(fontsize=8)
    ax[3].plot(st.velocity, st.f_n, lw=0.8, label=r"$F_n$ (loading)")
    vx = np.linspace(0.0, st.velocity.max(), 10)
    ax[3].plot(vx, st.kappa_xdot * vx + st.kappa_w, "--",
               label=rf"$\kappa_{{\dot x}}$={st.kappa_xdot:.2f}, $\kappa_w$={st.kappa_w:.2f}")
    ax[3].set(xlabel="velocity (m/s)", ylabel=r"$F_n$ (kN)", title="fig. 2.18: plastic regression")
    ax[3].legend(fontsize=8)
    ax[4].plot(st.x, st.theta, lw=0.8)
    for xp, lab in ((st.x_star, "x*"), (st.x1, "x*1"), (st.x2, "x*2"), (st.x3, "x*3")):
        ax[4].axvline(xp, color="0.5", lw=0.6, ls=":")
        ax[4].annotate(lab, (xp, 0.0), fontsize=8)
    ax[4].set(xlabel="x (m)", ylabel=r"$\theta$ (kN)", title="fig. 2.19 (top): θ(x)")
    ax[5].plot(st.x, st.w_bar, lw=0.8)
    ax[5].set(xlabel="x (m)", ylabel=r"$\bar w$", ylim=(-1.1, 1.1),
              title=rf"fig. 2.19 (bottom): ρ={st.rho:.1f}, n={st.n:.3f}, σ={st.sigma:.3f}")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"Identification steps at v = {rec.v:.2f} ({result.model} model)")
    fig.tight_layout()
    return _save(fig, out_dir, f"identification_steps_v{rec.v:.2f}.png")


def plot_force_comparison(t: np.ndarray, displacement: np.ndarray, velocity: np.ndarray,
                          f_ref: np.ndarray, forces: dict[str, np.ndarray], out_dir: Path,
                          *, prefix: str = "validation") -> list[Path]:
    """Reference versus identified forces (thesis figs. 2.25–2.30).

    ``forces`` maps a label (e.g. "extended (ε = 0.1 %)") to a force history.
    Writes ``{prefix}_force.png`` (time histories and errors, figs. 2.25–2.28)
    and ``{prefix}_hysteresis.png`` (force–time, –displacement and –velocity,
    figs. 2.29–2.30).
    """
    k = len(forces)
    fig = Figure(figsize=(12, 2.6 * 2 * k))
    axes = fig.subplots(2 * k, 1, sharex=True, squeeze=False)[:, 0]
    for i, (label, f) in enumerate(forces.items()):
        axes[2 * i].plot(t, f_ref, "--", lw=0.8, color="k", label="reference")
        axes[2 * i].plot(t, f, lw=0.7, label=label)
        axes[2 * i].set_ylabel("force (kN)")
        axes[2 * i].legend(fontsize=8, loc="upper right")
        axes[2 * i + 1].plot(t, f - f_ref, lw=0.6, color="C3")
        axes[2 * i + 1].set_ylabel("error (kN)")
    axes[-1].set_xlabel("t (s)")
    for a in axes:
        a.grid(alpha=0.3)
    p1 = _save(fig, out_dir, f"{prefix}_force.png")
    fig = Figure(figsize=(14, 4))
    ax = fig.subplots(1, 3)
    ax[0].plot(t, f_ref, "k", lw=0.8, label="reference")
    ax[1].plot(displacement, f_ref, "k", lw=0.6)
    ax[2].plot(velocity, f_ref, "k", lw=0.6)
    for label, f in forces.items():
        ax[0].plot(t, f, "--", lw=0.7, label=label)
        ax[1].plot(displacement, f, "--", lw=0.6)
        ax[2].plot(velocity, f, "--", lw=0.6)
    ax[0].set(xlabel="t (s)", ylabel="force (kN)")
    ax[1].set(xlabel="displacement (m)", ylabel="force (kN)")
    ax[2].set(xlabel="velocity (m/s)", ylabel="force (kN)")
    ax[0].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    p2 = _save(fig, out_dir, f"{prefix}_hysteresis.png")
    return [p1, p2]
