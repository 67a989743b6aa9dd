"""CLI-ready implementation of ``identify`` (the main CLI wraps :func:`identify_command_impl`)."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from ..atomic import write_text_atomic
from ..plant.damper import DamperParameters
from .excitation import synthetic_history
from .plots import plot_force_comparison, plot_identification_steps, plot_parameters
from .procedure import (
    RECORD_COLUMNS,
    check_voltages,
    identify_sweep,
    run_identification,
)
from .two_term import fit_two_term
from .validation import compare_models
from .voltage_fit import fit_voltage_functions

FORMATS = ("table", "csv", "json")
UNITS = {"v": "-", "kappa_x": "kN/m", "kappa_xdot": "kN*s/m", "kappa_w": "kN", "rho": "1/m",
         "n": "-", "sigma": "-"}
_DIGITS = {"v": 2, "kappa_x": 3, "kappa_xdot": 3, "kappa_w": 3, "rho": 2, "n": 4, "sigma": 4}


def render_table(df: pd.DataFrame, title: str = "Identified parameters (thesis Table 2.3)") -> str:
    """Fixed-width text table; uses ``rich`` when available."""
    cells = [[f"{row[c]:.{_DIGITS[c]}f}" for c in RECORD_COLUMNS] for _, row in df.iterrows()]
    heads = [f"{c} ({UNITS[c]})" for c in RECORD_COLUMNS]
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is a dependency of the CLI
        widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(heads)]
        lines = [title, "  ".join(h.rjust(w) for h, w in zip(heads, widths))]
        lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
        return "\n".join(lines) + "\n"
    table = Table(title=title)
    for h in heads:
        table.add_column(h, justify="right")
    for r in cells:
        table.add_row(*r)
    buf = io.StringIO()
    Console(file=buf, width=160, color_system=None, force_terminal=False).print(table)
    return buf.getvalue()


def render(df: pd.DataFrame, fmt: str) -> str:
    """Render a sweep as "table", "csv" or "json" text."""
    if fmt == "table":
        return render_table(df)
    if fmt == "csv":
        return df.to_csv(index=False, float_format="%.10g")
    if fmt == "json":
        rows = [{c: float(r[c]) for c in RECORD_COLUMNS} for _, r in df.iterrows()]
        return json.dumps({"units": UNITS, "rows": rows}, indent=2) + "\n"
    raise ValueError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, creating its folder (see :mod:`mr_isolation_env.atomic`)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, text)


def _write_plots(df: pd.DataFrame, v: np.ndarray, folder: Path) -> list[Path]:
    try:
        params = fit_voltage_functions(df)
    except ValueError:  # too few voltages per κ_w segment: plot the points only
        params = None
    paths = [plot_parameters(df, folder, params),
             plot_identification_steps(run_identification(float(v[0])), folder)]
    if params is not None:
        try:
            params2 = fit_two_term(identify_sweep(v, model="two_term"))
        except ValueError:
            params2 = None
        h = synthetic_history()
        ref = DamperParameters.thesis()
        ext = compare_models(ref, params, h)
        forces = {f"extended (ε = {100 * ext.epsilon:.2f} %)": ext.f_id}
        if params2 is not None:
            two = compare_models(ref, params2, h)
            forces[f"two-term (ε = {100 * two.epsilon:.2f} %)"] = two.f_id
        paths += plot_force_comparison(h.t, h.displacement, h.velocity, ext.f_ref, forces, folder)
    return paths


def identify_command_impl(voltages: Sequence[float] | np.ndarray, fmt: str = "table",
                          out: Path | None = None, plots: Path | None = None) -> str:
    """Identify the §2 model at ``voltages`` and return the rendered text.

    ``fmt``: "table" (rich/fixed width), "csv" or "json"; ``out``: also write the
    text there atomically; ``plots``: folder for the figures — the steps at the
    first voltage, parameters versus voltage and, when the voltages suffice to
    fit the voltage functions (≥ 9, enough in every κ_w segment), the fitted
    functions and the validation figures of both models under
    :func:`excitation.synthetic_history`.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    v = check_voltages(voltages)
    df = identify_sweep(v)
    if plots is not None:
        _write_plots(df, v, Path(plots))
    text = render(df, fmt)
    if out is not None:
        write_atomic(Path(out), text)
    return text
