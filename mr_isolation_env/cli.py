"""``mr-isolation``: thin commands over the library (typer).

This is the one place that knows the plant, the baselines and the agents and resolves
policy names (ARCHITECTURE.md).
"""

from __future__ import annotations

import sys
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="MR-damper semi-active control of the smart base-isolated benchmark building.")


class Fmt(str, Enum):
    table = "table"
    csv = "csv"
    json = "json"
    markdown = "markdown"


class Orient(str, Enum):
    both = "both"
    fpx = "FP-x/FN-y"
    fpy = "FP-y/FN-x"


def _orientations(o: Orient) -> tuple[str, ...]:
    from .ground_motions import ORIENTATIONS

    return ORIENTATIONS if o == Orient.both else (o.value,)


def _policy_factories(names: str) -> dict:
    from .policy_names import policy_factory

    out = {}
    for name in [n.strip() for n in names.split(",") if n.strip()]:
        try:
            out[name] = policy_factory(name)
        except KeyError as exc:
            raise typer.BadParameter(str(exc.args[0]), param_hint="--policies") from None
    if not out:
        raise typer.BadParameter("no policy given", param_hint="--policies")
    return out


def _check_out(out: Optional[Path]) -> None:
    if out is not None and not out.parent.resolve().is_dir():
        raise typer.BadParameter(f"output folder does not exist: {out.parent}", param_hint="--out")


def _check_records(records: Optional[Path]) -> None:
    if records is None:
        return
    from .ground_motions import load_suite

    try:
        load_suite("benchmark", records)
    except (FileNotFoundError, ValueError) as exc:
        raise typer.BadParameter(str(exc), param_hint="--records") from None


def _check_structure(structure: str) -> None:
    from .plant.building import resolve_superstructure

    try:
        resolve_superstructure(structure)
    except (FileNotFoundError, ValueError) as exc:
        raise typer.BadParameter(str(exc), param_hint="--structure") from None


def _check_record(name: str, records: Optional[Path]) -> None:
    from .ground_motions import get_record

    try:
        get_record(name, "benchmark", records)
    except (KeyError, ValueError) as exc:
        raise typer.BadParameter(str(exc.args[0]) if exc.args else str(exc), param_hint="--record") from None


def _progress(total: int, description: str):
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn(description), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                    TimeElapsedColumn(), console=Console(stderr=True), transient=True)


RECORDS_OPT = typer.Option(None, "--records", help="folder with the benchmark's 7 record files "
                           "(default: $MR_ISOLATION_RECORDS, else the copy shipped in the package)")
STRUCTURE_OPT = typer.Option("benchmark", "--structure",
                             help="'benchmark' (the benchmark's matrices, shipped), 'published' "
                             "(reconstruction from published constants) or a STRUC.mat path")
POLICIES_OPT = typer.Option("passive-off,passive-on,hierarchical,clipped-optimal", "--policies",
                            help="comma-separated policy names (also sb3:PATH)")


@app.command()
def info(records: Optional[Path] = RECORDS_OPT, structure: str = STRUCTURE_OPT) -> None:
    """Model summary: periods, masses, devices, records available."""
    from rich.console import Console

    from .plant.building import resolve_superstructure
    from .ground_motions import load_suite, suite_names
    from .plant.model import BuildingModel

    _check_records(records)
    _check_structure(structure)
    console = Console()
    m = BuildingModel(superstructure=resolve_superstructure(structure))
    for k, v in m.summary().items():
        console.print(f"{k:>24}: {v}", highlight=False)
    console.print(f"{'suites':>24}: {', '.join(suite_names())}", highlight=False)
    for r in load_suite("benchmark", records):
        console.print(f"{'':>24}  {r.label:<10} {r.duration:6.1f} s  PGA {r.peak_acceleration / 9.80665:.2f} g"
                      f"  {r.station}", highlight=False, markup=False)


@app.command()
def evaluate(policies: str = POLICIES_OPT, records: Optional[Path] = RECORDS_OPT,
             structure: str = STRUCTURE_OPT,
             orientation: Orient = typer.Option(Orient.both, "--orientation"),
             fmt: Fmt = typer.Option(Fmt.table, "--format", help="table, csv, json or markdown"),
             out: Optional[Path] = typer.Option(None, "--out", help="write the results here (atomically)"),
             plots: Optional[Path] = typer.Option(None, "--plots", help="also write the figures of "
                                                  "El Centro (first orientation asked) to this folder"),
             intensity: float = typer.Option(1.0, "--intensity", min=1e-6),
             suite: str = typer.Option("benchmark", "--suite"),
             n_sub: Optional[int] = typer.Option(None, "--n-sub", min=1, help="integration "
                                                 "sub-steps per 0.005 s control step (default 4; "
                                                 "2 meets SPEC §9 too: docs/speed.md)")) -> None:
    """J1–J9 tables of the baselines (thesis Tables 5.1/5.2) on a suite of records."""
    from .evaluation.harness import evaluate as run
    from .evaluation.harness import progress_total, render, render_rich, write_atomic

    factories = _policy_factories(policies)
    _check_out(out)
    _check_records(records)
    _check_structure(structure)
    orients = _orientations(orientation)
    total = progress_total(suite, records, None, orients, len(factories))
    with _progress(total, "simulating") as bar:
        task = bar.add_task("sim", total=total)
        df = run(factories, suite=suite, orientations=orients, records_dir=records,
                 structure=structure, intensity=intensity, progress=lambda n: bar.advance(task, n),
                 **({} if n_sub is None else {"n_sub": n_sub}))
    if fmt == Fmt.table:
        render_rich(df)
        text = render(df, "markdown") if out else None
    else:
        text = render(df, fmt.value)
        if out is None:
            sys.stdout.write(text if text.endswith("\n") else text + "\n")
    if out is not None:
        write_atomic(out, text)
    if plots is not None:
        from .evaluation.figures import write_case_figures

        write_case_figures(plots, factories, records_dir=records, structure=structure,
                           record="El Centro", orientation=orients[0])


@app.command()
def plot(record: str = typer.Option("El Centro", "--record"),
         orientation: Orient = typer.Option(Orient.fpy, "--orientation"),
         policies: str = POLICIES_OPT, records: Optional[Path] = RECORDS_OPT,
         structure: str = STRUCTURE_OPT,
         out: Path = typer.Option(Path("figures"), "--out", help="folder for the PNG files")) -> None:
    """Thesis figs 5.6–5.14 for one record: responses, forces, commands, loops, J bars."""
    from .evaluation.figures import write_case_figures

    factories = _policy_factories(policies)
    if orientation == Orient.both:
        raise typer.BadParameter("plot takes one orientation", param_hint="--orientation")
    _check_records(records)
    _check_structure(structure)
    _check_record(record, records)
    paths = write_case_figures(out, factories, records_dir=records, structure=structure,
                               record=record, orientation=orientation.value)
    for p in paths:
        typer.echo(str(p))


@app.command()
def bench(policy: str = typer.Option("hierarchical", "--policy"),
          records: Optional[Path] = RECORDS_OPT, structure: str = STRUCTURE_OPT,
          smoke: bool = typer.Option(False, "--smoke", help="tiny sizes, for CI"),
          out: Optional[Path] = typer.Option(None, "--out", help="also write the figures as JSON")) -> None:
    """Speed figures: decision time of a policy, env steps/s, vector env, full evaluation."""
    from .evaluation.bench import run_bench
    from .policy_names import scripted_factories

    factories = _policy_factories(policy)
    _check_out(out)
    report = run_bench(factories, scripted_factories(), records_dir=records, structure=structure, smoke=smoke)
    typer.echo(report.text)
    if out is not None:
        from .evaluation.harness import write_atomic

        write_atomic(out, report.json)


@app.command()
def identify(voltages: str = typer.Option("0:1:0.05", "--voltages", help="start:stop:step or a comma list"),
             fmt: Fmt = typer.Option(Fmt.table, "--format"),
             out: Optional[Path] = typer.Option(None, "--out"),
             plots: Optional[Path] = typer.Option(None, "--plots", help="folder for figures 2.14–2.30")) -> None:
    """Identify the extended Bouc–Wen parameters (thesis Table 2.3) of the package's damper."""
    import numpy as np

    from .identification import identify_command_impl

    _check_out(out)
    try:
        if ":" in voltages:
            a, b, s = map(float, voltages.split(":"))
            if not (s > 0 and b >= a):
                raise ValueError
            v = np.round(np.arange(a, b + s / 2, s), 10)
        else:
            v = np.array([float(x) for x in voltages.split(",")])
    except ValueError:
        raise typer.BadParameter(f"cannot read {voltages!r}: give start:stop:step with step > 0 "
                                 "and stop ≥ start, or a comma list", param_hint="--voltages") from None
    if v.size == 0 or not np.all(np.isfinite(v)) or v.min() < 0:
        raise typer.BadParameter(f"voltages must be finite and ≥ 0, got {voltages!r}", param_hint="--voltages")
    if plots is not None:
        try:
            plots.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise typer.BadParameter(f"cannot create {plots}: {exc}", param_hint="--plots") from None
    if fmt == Fmt.markdown:
        raise typer.BadParameter("identify writes table, csv or json", param_hint="--format")
    text = identify_command_impl(v, fmt.value, out, plots)
    if out is None:
        typer.echo(text)


@app.command()
def fidelity(policies: str = typer.Option("passive-off,passive-on,hierarchical,clipped-optimal",
                                          "--policies", help="comma-separated policy names; "
                                          "'hierarchical-relative' and other variants compare "
                                          "with their controller's thesis case"),
             records: Optional[Path] = RECORDS_OPT, structure: str = STRUCTURE_OPT,
             fmt: Fmt = typer.Option(Fmt.markdown, "--format", help="markdown (= table), csv or json"),
             out: Optional[Path] = typer.Option(None, "--out", help="write the report here (atomically)")) -> None:
    """Mean |dJ| and signed mean dJ per criterion against the thesis's Table 5.1 (FP-x/FN-y),
    and the side-by-side table (docs/fidelity.md)."""
    import json as _json

    from .evaluation import fidelity as fid
    from .evaluation.harness import progress_total, write_atomic

    factories = _policy_factories(policies)
    _check_out(out)
    _check_records(records)
    _check_structure(structure)
    total = progress_total("benchmark", records, None, (fid.TABLE_ORIENTATION,), len(factories))
    with _progress(total, "simulating") as bar:
        task = bar.add_task("sim", total=total)
        try:
            df, result = fid.run(factories, records_dir=records, structure=structure,
                                 progress=lambda n: bar.advance(task, n))
        except ValueError as exc:
            raise typer.BadParameter(str(exc), param_hint="--policies") from None
    if fmt == Fmt.csv:
        text = result.delta.to_csv(index=False, float_format="%.6f")
    elif fmt == Fmt.json:
        text = _json.dumps({"summary": _json.loads(result.summary.reset_index().to_json(orient="records")),
                            "pairs": _json.loads(result.pairs.to_json(orient="records")),
                            "structure": df.attrs.get("structure")}, indent=1)
    else:
        text = fid.render_report(df, result)
    if out is not None:
        write_atomic(out, text)
    else:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")


from .cli_train import register as _register_training  # noqa: E402

_register_training(app, lambda names: _policy_factories(names))


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
