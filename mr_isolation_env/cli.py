"""``mr-isolation``: thin commands over the library (typer).

This is the one place that knows the plant, the baselines and the agents and resolves
policy names (ARCHITECTURE.md).
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from .cli_train import PROGRESS_OPT
from .errors import StrokeWarning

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
    """``--out`` must be a file path in an existing, writable folder: checked before the run
    (by creating and removing a probe file there), so no result is lost at the end."""
    if out is None:
        return
    if out.is_dir():
        raise typer.BadParameter(f"{out} is a folder; give a file name (e.g. {out / 'results.csv'})",
                                 param_hint="--out")
    parent = out.parent.resolve()
    if not parent.is_dir():
        raise typer.BadParameter(f"output folder does not exist: {out.parent}", param_hint="--out")
    import tempfile

    try:
        with tempfile.NamedTemporaryFile(dir=parent, prefix=".mr-isolation-probe-"):
            pass
    except OSError as exc:
        raise typer.BadParameter(f"cannot write to the folder {parent}: {exc.strerror or exc}",
                                 param_hint="--out") from None


def _check_folder(folder: Optional[Path], hint: str) -> None:
    """A figures folder: created now (with its parents), so a bad path fails before the run."""
    if folder is None:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise typer.BadParameter(f"cannot create the folder {folder}: {exc.strerror or exc}",
                                 param_hint=hint) from None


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


def _check_suite(suite: str, records: Optional[Path]) -> None:
    from .ground_motions import load_suite

    try:
        load_suite(suite, records)
    except (KeyError, ValueError, FileNotFoundError) as exc:
        raise typer.BadParameter(str(exc.args[0]) if exc.args else str(exc), param_hint="--suite") from None


def _check_record(name: str, records: Optional[Path]) -> None:
    from .ground_motions import get_record

    try:
        get_record(name, "benchmark", records)
    except (KeyError, ValueError) as exc:
        raise typer.BadParameter(str(exc.args[0]) if exc.args else str(exc), param_hint="--record") from None


def _progress(description: str, enabled: bool = True):
    """The commands' progress bar (:func:`.cli_train.progress_bar`: stderr, off when
    stderr is not a terminal or with ``--no-progress``)."""
    from .cli_train import progress_bar

    return progress_bar(description, enabled)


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
             intensity: float = typer.Option(1.0, "--intensity", min=1e-6, max=1000.0),
             suite: str = typer.Option("benchmark", "--suite"),
             n_sub: Optional[int] = typer.Option(None, "--n-sub", min=1, max=64, help="integration "
                                                 "sub-steps per 0.005 s control step (default 4; "
                                                 "2 meets SPEC §9 too: docs/speed.md)"),
             randomise: Optional[str] = typer.Option(None, "--randomise", help="plant-uncertainty "
                                                     "preset (mild, moderate, severe): J as mean, "
                                                     "90th percentile and worst over draws × cases "
                                                     "(docs/robustness.md)"),
             draws: int = typer.Option(20, "--draws", min=1, help="plant draws with --randomise"),
             seed: int = typer.Option(0, "--seed", min=0, help="seed of the plant draws"),
             scenario: Optional[str] = typer.Option(None, "--scenario", help="device faults "
                                                    "(e.g. 2-of-16-disconnected, NAME@T) and/or a "
                                                    "fixed perturbation KEY=V,… joined by '+'; "
                                                    "factors within [0.1, 10], docs/trust.md)"),
             progress: bool = PROGRESS_OPT) -> None:
    """J1–J9 tables of the baselines (thesis Tables 5.1/5.2) on a suite of records."""
    from .evaluation.harness import evaluate as run
    from .evaluation.harness import progress_total, render, render_rich

    factories = _policy_factories(policies)
    _check_out(out)
    _check_records(records)
    _check_structure(structure)
    _check_suite(suite, records)
    _check_folder(plots, "--plots")
    orients = _orientations(orientation)
    if randomise is not None or scenario is not None:
        return _evaluate_robust(factories, suite, orients, records, structure, intensity, n_sub,
                                randomise, draws, seed, scenario, fmt, out, progress)
    total = progress_total(suite, records, None, orients, len(factories))
    with _progress("simulating (steps)", progress) as bar, _frozen_heap():
        task = bar.add_task("sim", total=total)
        with warnings.catch_warnings():  # reported below, as one plain line
            warnings.simplefilter("ignore", StrokeWarning)
            df = run(factories, suite=suite, orientations=orients, records_dir=records,
                     structure=structure, intensity=intensity,
                     progress=lambda n: bar.advance(task, n),
                     **({} if n_sub is None else {"n_sub": n_sub}))
    _warn_stroke(df)
    _emit(fmt, out, lambda: render_rich(df), lambda f: render(df, f))
    if plots is not None:
        from .evaluation.figures import write_case_figures

        write_case_figures(plots, factories, records_dir=records, structure=structure,
                           record="El Centro", orientation=orients[0])


@contextlib.contextmanager
def _frozen_heap():
    """Keep every object alive on entry (the imported modules: ~10⁶ objects with pandas,
    numba, scipy, Gymnasium) out of the garbage collector's reach while the block runs
    (``gc.freeze``; ``gc.unfreeze`` on exit).

    The simulation loop allocates small containers at every step, and each collection of
    the oldest generation walked the whole import heap: 6 % of the default ``evaluate``'s
    samples on the development VM (perf: ``gc_collect_main``, ``visit_decref``,
    ``visit_reachable``), 6.35 s → 5.5 s with one thread (issue #22). Objects created in
    the block are collected as usual.

    There is no ``gc.collect()`` before the freeze (the pattern of the ``gc.freeze`` docs):
    a full collection of that heap cost ~0.08 s of the default ``evaluate``'s ~2.4 s, to
    free the little cyclic garbage the imports leave, which the unfreeze hands back."""
    import gc

    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _emit(fmt: Fmt, out: Optional[Path], show_rich, text_of) -> None:
    """Print a result in ``fmt`` (``table``: rich on the terminal, markdown in ``--out``)
    and write ``--out`` atomically; ``text_of(format_name)`` renders the text."""
    from .evaluation.harness import write_atomic

    if fmt == Fmt.table:
        show_rich()
        text = text_of("markdown") if out else None
    else:
        text = text_of(fmt.value)
        if out is None:
            sys.stdout.write(text if text.endswith("\n") else text + "\n")
    if out is not None:
        write_atomic(out, text)
        typer.echo(f"wrote {out} ({'markdown' if fmt == Fmt.table else fmt.value})", err=True)


def _warn_stroke(df) -> None:
    """One stderr line when some case passes the isolators' stroke (docs/trust.md)."""
    over = df.attrs.get("beyond_stroke")
    if over:
        from .envs.termination import PHYSICAL_STROKE

        worst = max(over, key=lambda r: r["peak_base_disp_m"])
        typer.echo(f"warning: {len(over)} case(s) pass the isolators' stroke of {PHYSICAL_STROKE} m "
                   f"(worst {worst['peak_base_disp_m']:.2f} m: {worst['policy']} on "
                   f"{worst['label']}, {worst['orientation']}); see the note under the table",
                   err=True)


def _evaluate_robust(factories, suite, orients, records, structure, intensity, n_sub,
                     randomise, draws, seed, scenario, fmt, out, progress=True) -> None:
    """``evaluate --randomise/--scenario``: the robustness summary (docs/robustness.md)."""
    from .evaluation.harness import make_env, progress_total
    from .evaluation.robustness import (MAX_DRAWS, ScenarioError, check_plant, evaluate_robustness,
                                        parse_scenario, render_summary, render_summary_rich,
                                        summarise)
    from .plant.uncertainty import resolve
    from .sim.simulation import N_SUB

    try:
        widths = resolve(randomise)
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--randomise") from None
    if draws > MAX_DRAWS:
        raise typer.BadParameter(f"{draws} plant draws: at most {MAX_DRAWS} (each draw is a whole "
                                 "evaluation)", param_hint="--draws")
    try:
        _, fixed = parse_scenario(scenario)
        check_plant(make_env(structure, records, suite), fixed, scenario, n_sub or N_SUB)
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--scenario") from None
    n_draws = draws if widths is not None else 1
    total = progress_total(suite, records, None, orients, len(factories)) * n_draws
    with _progress("simulating (steps)", progress) as bar:
        task = bar.add_task("sim", total=total)
        try:
            df = evaluate_robustness(factories, randomise=randomise, draws=draws, seed=seed,
                                     scenario=scenario, suite=suite, orientations=orients,
                                     records_dir=records, structure=structure, intensity=intensity,
                                     progress=lambda n: bar.advance(task, n),
                                     **({} if n_sub is None else {"n_sub": n_sub}))
        except ScenarioError as e:
            raise typer.BadParameter(str(e), param_hint="--scenario") from None
    summary = summarise(df)
    _emit(fmt, out, lambda: render_summary_rich(summary), lambda f: render_summary(summary, f))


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
    _check_folder(out, "--out")
    paths = write_case_figures(out, factories, records_dir=records, structure=structure,
                               record=record, orientation=orientation.value)
    for p in paths:
        typer.echo(str(p))


@app.command()
def bench(policy: str = typer.Option("hierarchical", "--policy"),
          records: Optional[Path] = RECORDS_OPT, structure: str = STRUCTURE_OPT,
          smoke: bool = typer.Option(False, "--smoke", help="tiny sizes, for CI"),
          out: Optional[Path] = typer.Option(None, "--out", help="also write the figures as JSON"),
          progress: bool = PROGRESS_OPT) -> None:
    """Speed figures: decision time of a policy, env steps/s, vector env, full evaluation."""
    from .evaluation.bench import bench_stages, run_bench
    from .policy_names import scripted_factories

    factories = _policy_factories(policy)
    _check_out(out)
    _check_records(records)
    _check_structure(structure)
    with _progress("bench stages", progress) as bar:
        task = bar.add_task("bench", total=bench_stages(len(factories)))
        report = run_bench(factories, scripted_factories(), records_dir=records, structure=structure,
                           smoke=smoke, progress=lambda done, total, _label: bar.update(task, completed=done))
    typer.echo(report.text)
    if out is not None:
        from .evaluation.harness import write_atomic

        write_atomic(out, report.json)
        typer.echo(f"wrote {out}", err=True)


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
             out: Optional[Path] = typer.Option(None, "--out", help="write the report here (atomically)"),
             progress: bool = PROGRESS_OPT) -> None:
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
    with _progress("simulating (steps)", progress) as bar:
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
        typer.echo(f"wrote {out} ({fmt.value})", err=True)
    else:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")


@app.command()
def sweep(spec: Path = typer.Argument(..., help="sweep spec (YAML: kind, search, fixed, axes; docs/scale.md)"),
          use_ray: bool = typer.Option(False, "--ray", help="run the trials as Ray tasks (the \\[ray] extra)"),
          address: Optional[str] = typer.Option(None, "--address", help="Ray cluster address "
                                                "(default $RAY_ADDRESS, else a local Ray)"),
          workers: Optional[int] = typer.Option(None, "--workers", min=1, help="CPUs of the local "
                                                "Ray (default: the cores here); tasks in flight on a cluster"),
          fmt: Optional[str] = typer.Option(None, "--format", help="csv or json (default: --out's "
                                            "suffix, else csv)"),
          out: Optional[Path] = typer.Option(None, "--out", help="write the table here (atomically)"),
          max_trials: int = typer.Option(10_000, "--max-trials", min=1, help="refuse a spec of more "
                                         "trials than this (counted before any runs)"),
          progress: bool = PROGRESS_OPT) -> None:
    """A grid or random sweep of evaluations, training runs or searches, serially or on Ray;
    one tidy table (evaluate's columns, then trial and the swept axes)."""
    from sweeps.runner import SweepError, render, run_sweep, write_table
    from sweeps.spec import load_spec

    from .cli_train import echo_warnings
    from .policy_names import policy_factory

    _check_out(out)
    if fmt is not None and fmt not in ("csv", "json"):
        raise typer.BadParameter(f"{fmt!r}: give csv or json", param_hint="--format")
    if not use_ray and (workers is not None or address is not None):
        raise typer.BadParameter("--workers and --address are for Ray runs: add --ray",
                                 param_hint="--workers/--address")
    if not spec.is_file():
        raise typer.BadParameter(f"no such file: {spec}", param_hint="SPEC")
    try:
        parsed = load_spec(spec, max_trials=max_trials)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="SPEC") from None
    trials = parsed.trials()
    if parsed.kind == "evaluate":  # policy names, scenarios, presets: read before any trial runs
        from .evaluation.robustness import parse_scenario
        from .plant.uncertainty import resolve

        for t in trials:
            try:
                for key in ("policy", "policies"):
                    names = t.args.get(key)
                    for name in [names] if isinstance(names, str) else (names or []):
                        policy_factory(name)
                key = "scenario"
                parse_scenario(t.args.get("scenario"))
                key = "randomise"
                resolve(t.args.get("randomise"))
            except (KeyError, ValueError) as exc:
                raise typer.BadParameter(f"{spec}: trial {t.index}: {key}: "
                                         f"{exc.args[0] if exc.args else exc}", param_hint="SPEC") from None
    total = len(trials)
    with _progress("trials", progress) as bar, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        task = bar.add_task("trials", total=total)
        try:
            df = run_sweep(parsed, policy_factory, use_ray=use_ray, address=address, workers=workers,
                           progress=lambda done, _n: bar.update(task, completed=done))
        except ImportError as exc:
            raise typer.BadParameter(str(exc).replace("[ray]", "\\[ray]"), param_hint="--ray") from None
        except SweepError as exc:
            typer.echo(f"Error: {' '.join(str(exc).split())}", err=True)
            raise typer.Exit(1) from None
    echo_warnings(caught)
    if out is not None:
        write_table(out, df, fmt)
        typer.echo(f"{len(df)} rows from {total} trials written to {out}", err=True)
    else:
        sys.stdout.write(render(df, fmt or "csv"))


from .cli_train import register as _register_training  # noqa: E402

_register_training(app, lambda names: _policy_factories(names))


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
