"""``mr-isolation train``, ``search`` and ``compare``: thin commands over :mod:`agents`,
and the progress bar every long command shares (:func:`progress_bar`).

Registered on the main app by :func:`register` (so this module never imports
:mod:`.cli`). Every bad option is a ``typer.BadParameter`` naming it (exit code 2, no
traceback); the library raises ``ValueError``/``KeyError`` and this layer words them.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Any, Callable, Iterator, Optional

import typer

TRAIN_EXTRA = "the \\[train] extra (pip install torch==2.13.0 'mr-isolation-env\\[train]')"

# --- the progress bar of every long command (rich, on stderr) --------------------------
# Every command that can run past a minute (``evaluate``, with ``--randomise``/``--scenario``
# too, ``bench``, ``sweep``, ``search``, ``fidelity``) shows one bar on stderr with the
# counts done/total, the elapsed time and an ETA. The bar is off when stderr is not a
# terminal (a pipe, a file, CI logs: nothing is written) and with ``--no-progress``. The
# library functions take a ``progress`` callback; only the CLI draws.

PROGRESS_OPT = typer.Option(True, "--progress/--no-progress",
                            help="a progress bar with counts and an ETA on stderr (only when "
                            "stderr is a terminal)")


def progress_enabled(enabled: bool = True) -> bool:
    """Whether a bar is drawn: asked for and stderr is a terminal."""
    try:
        return bool(enabled) and sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


def progress_bar(description: str, enabled: bool = True):
    """A rich ``Progress`` on stderr (transient: erased when done), disabled unless
    :func:`progress_enabled`. Columns: description, bar, done/total, %, elapsed, ETA."""
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    on = progress_enabled(enabled)
    try:
        stdout_tty = sys.stdout.isatty()
    except (AttributeError, ValueError):
        stdout_tty = False
    return Progress(TextColumn(description), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), console=Console(stderr=True), transient=True,
                    disable=not on, redirect_stdout=stdout_tty, redirect_stderr=on)


def stroke_warning_lines(caught: list[warnings.WarningMessage]) -> Iterator[str]:
    """Warnings as one plain line each (``Category: message``), no source lines; identical
    messages once, with their count; deprecation notices left out."""
    counts: dict[str, int] = {}
    quiet = (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning)
    for w in caught:
        if issubclass(w.category, quiet):  # libraries' notices, hidden as Python hides them
            continue
        line = f"{w.category.__name__}: {' '.join(str(w.message).split())}"
        counts[line] = counts.get(line, 0) + 1
    for line, n in counts.items():
        yield line if n == 1 else f"{line} (×{n})"


def echo_warnings(caught: list[warnings.WarningMessage]) -> None:
    """Print :func:`stroke_warning_lines` to stderr."""
    for line in stroke_warning_lines(caught):
        typer.echo(f"warning: {line}", err=True)


def counter(bar, task: Any) -> Callable[[int], None]:
    """``progress(n)``: advance ``task`` by n."""
    return lambda n: bar.advance(task, n)


def _split(text: Optional[str]) -> tuple[str, ...]:
    return tuple(s.strip() for s in (text or "").split(",") if s.strip())


def _lags(text: str) -> list[int]:
    """``--history-lags``: comma-separated whole numbers of control steps."""
    try:
        return [int(x) for x in _split(text)]
    except ValueError:
        raise typer.BadParameter(f"cannot read {text!r}: give whole numbers of control steps, "
                                 "e.g. '1,2,4,8,24'", param_hint="--history-lags") from None


def _weights(text: Optional[str]) -> dict[str, float] | None:
    if not text:
        return None
    out = {}
    for item in _split(text):
        key, sep, val = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[key.strip()] = float(val)
        except ValueError:
            raise typer.BadParameter(f"cannot read {item!r}: give J=weight pairs, e.g. 'J3=1,J4=1,J5=1'",
                                     param_hint="--reward-weights") from None
    return out


def _intensity(text: str) -> float | tuple[float, float]:
    try:
        if ":" in text:
            lo, hi = (float(x) for x in text.split(":"))
            if not (0 < lo <= hi):
                raise ValueError
            return (lo, hi)
        v = float(text)
        if not v > 0:
            raise ValueError
        return v
    except ValueError:
        raise typer.BadParameter(f"cannot read {text!r}: give a factor > 0 or LOW:HIGH",
                                 param_hint="--intensity") from None


def _check_suites(suites: tuple[str, ...], hint: str) -> None:
    from .ground_motions import load_suites

    try:
        load_suites(suites)
    except (KeyError, ValueError, FileNotFoundError) as exc:
        raise typer.BadParameter(str(exc), param_hint=hint) from None


def register(app: typer.Typer, policy_factories: Callable[[str], dict]) -> None:
    """Add ``train`` and ``compare`` to ``app``; ``policy_factories`` resolves names."""

    @app.command()
    def train(algorithm: str = typer.Option("ppo", "--algo", help="ppo, sac, td3, a2c or recurrent-ppo"),
              timesteps: Optional[int] = typer.Option(None, "--timesteps", min=1,
                                                      help="agent steps (default: the YAML's n_timesteps)"),
              out: Path = typer.Option(Path("runs/ppo"), "--out", help="run folder"),
              n_envs: Optional[int] = typer.Option(None, "--n-envs", min=1),
              seed: int = typer.Option(0, "--seed"),
              suites: str = typer.Option("out-of-sample-train", "--suites",
                                         help="comma-separated training suites (never 'benchmark')"),
              record_names: Optional[str] = typer.Option(None, "--record-names",
                                                         help="train on these records of the suites only, "
                                                         "separated by ';' (FEMA names hold commas; "
                                                         "'rsn1063' works too)"),
              val_suite: str = typer.Option("out-of-sample-val", "--val-suite",
                                            help="validation suite ('none': no validation)"),
              observation: str = typer.Option("base_disp,base_vel,force", "--observation",
                                              help="observation fields (add ground_acc, floor_acc, …)"),
              features: str = typer.Option("", "--features", help="'lqg': the LQG desired forces"),
              frame_stack: int = typer.Option(1, "--frame-stack", min=1),
              action: str = typer.Option("voltage", "--action", help="voltage, residual, scaled, "
                                         "blend, gains or modulate (docs/agents.md \"Action forms\")"),
              base: Optional[str] = typer.Option(None, "--base", help="the policy the form acts on: "
                                                 "hierarchical, clipped-optimal, agent:cmaes, sb3:RUN …"),
              target: Optional[str] = typer.Option(None, "--target", help="blend: the policy at w = 1"),
              groups: Optional[str] = typer.Option(None, "--groups", help="blend/gains: direction "
                                                   "(default), location or (gains) device"),
              gain_range: float = typer.Option(1.0, "--gain-range", help="gains: g = 1 + range·a"),
              modulate: str = typer.Option("", "--modulate", help="modulate: comma-separated "
                                           "weights of the structured law, e.g. hier,sky"),
              modulate_scale: float = typer.Option(0.2, "--modulate-scale", help="modulate: θ = θ0 + scale·a"),
              action_smoothing: float = typer.Option(0.0, "--action-smoothing", help="first-order "
                                                     "filter α in [0, 1) of the agent's action"),
              action_rate_penalty: float = typer.Option(0.0, "--action-rate-penalty", help="reward −= "
                                                        "c·mean((a_t − a_t−1)²) (training only)"),
              residual_scale: float = typer.Option(0.5, "--residual-scale"),
              action_repeat: int = typer.Option(1, "--action-repeat", min=1),
              reward: str = typer.Option("objective", "--reward", help="objective or instantaneous"),
              reward_weights: Optional[str] = typer.Option(None, "--reward-weights", help="e.g. J3=1,J4=1,J5=1"),
              reward_shaping: float = typer.Option(0.0, "--reward-shaping", min=0.0),
              intensity: str = typer.Option("1.0", "--intensity", help="factor or LOW:HIGH drawn per episode"),
              n_sub: Optional[int] = typer.Option(None, "--n-sub", min=1, max=64,
                                                  help="integration sub-steps of the training env "
                                                  "(default 4; 2 meets SPEC §9, docs/speed.md); "
                                                  "validation and evaluation keep 4"),
              normalize: bool = typer.Option(True, "--normalize/--no-normalize"),
              randomise: Optional[str] = typer.Option(None, "--randomise", help="plant-uncertainty "
                                                      "preset of the training env (mild, moderate, "
                                                      "severe: docs/robustness.md); validation stays "
                                                      "nominal"),
              hyperparams: Optional[Path] = typer.Option(None, "--hyperparams", help="RL Zoo YAML file"),
              eval_freq: int = typer.Option(100_000, "--eval-freq", min=1),
              checkpoint_freq: int = typer.Option(50_000, "--checkpoint-freq", min=0,
                                                  help="steps between saves of the last model "
                                                  "(model.zip, checkpoints/); 0: only at the end"),
              progress: bool = typer.Option(True, "--progress/--no-progress",
                                            help="SB3's progress bar (the \\[train] extra's tqdm)"),
              time_limit: Optional[float] = typer.Option(None, "--time-limit", min=0.001,
                                                         help="stop after SECONDS of wall time: save "
                                                         "the last model, mark agent.json "
                                                         "\"interrupted\" (docs/training.md)"),
              torch_threads: int = typer.Option(1, "--torch-threads", min=1,
                                                help="PyTorch threads (1 is fastest for these small networks)"),
              privileged_critic: bool = typer.Option(False, "--privileged-critic/--no-privileged-critic",
                                                     help="the critic also sees the plant's true state, "
                                                     "draw and running criteria; the actor measurements "
                                                     "only (docs/training.md)"),
              history_lags: str = typer.Option("", "--history-lags", help="comma-separated lags of "
                                               "the measurements, in control steps (e.g. 1,2,4,8,24)"),
              history_stats: str = typer.Option("", "--history-stats", help="running 'peak' and/or "
                                                "'rms' of the measurements (docs/env.md)"),
              previous_action: bool = typer.Option(False, "--previous-action/--no-previous-action",
                                                   help="observe the action in force"),
              reward_energy: float = typer.Option(0.0, "--reward-energy", min=0.0, help="λ_E of the "
                                                  "dense dissipated-energy bonus (docs/env.md)"),
              reward_max_discount: Optional[float] = typer.Option(None, "--reward-max-discount",
                                                                  help="γ in (0, 1] of the max-reward "
                                                                  "form (Veviurko et al. 2024; docs/env.md)")) -> None:
        """Train an SB3 agent on the batched env, out of sample (needs the \\[train] extra).
        Ctrl-C saves the last model, prints where the models are and exits with code 130;
        --time-limit stops the same way at the limit and exits with 0. --timesteps rounds up
        to whole rollouts (n_steps × n_envs for PPO), and says so."""
        try:
            from agents.spec import AgentSpec
            from agents.sb3.train import TrainingInterrupted, train as run
        except ImportError as exc:
            raise typer.BadParameter(f"training needs {TRAIN_EXTRA}: {exc}", param_hint="--algo") from None
        suite_list = _split(suites)
        _check_suites(suite_list, "--suites")
        val = None if val_suite.lower() == "none" else val_suite
        if val is not None:
            _check_suites((val,), "--val-suite")
        if hyperparams is not None and not hyperparams.is_file():
            raise typer.BadParameter(f"no such file: {hyperparams}", param_hint="--hyperparams")
        names = tuple(s.strip() for s in (record_names or "").split(";") if s.strip()) or None
        try:
            spec = AgentSpec(algorithm=algorithm, observation=_split(observation), features=_split(features),
                             frame_stack=frame_stack, action=action, base=base, target=target,
                             groups=groups, gain_range=gain_range, modulate=_split(modulate),
                             modulate_scale=modulate_scale, action_smoothing=action_smoothing,
                             action_rate_penalty=action_rate_penalty,
                             residual_scale=residual_scale, action_repeat=action_repeat,
                             normalize=normalize, suites=suite_list, records=names, val_suite=val,
                             intensity=_intensity(intensity), reward=reward,
                             reward_weights=_weights(reward_weights), reward_shaping=reward_shaping,
                             privileged_critic=privileged_critic,
                             history_lags=tuple(_lags(history_lags)), history_stats=_split(history_stats),
                             previous_action=previous_action, reward_energy=reward_energy,
                             reward_max_discount=reward_max_discount,
                             env_extra={**({} if n_sub is None else {"n_sub": n_sub}),
                                        **({} if randomise is None else {"randomise": randomise})})
            from .envs.env import MRBaseIsolationEnv

            MRBaseIsolationEnv(spec.env_config(training=True))  # every env-side value, checked now
        except (ValueError, KeyError) as exc:
            msg = str(exc.args[0]) if exc.args else str(exc)
            raise typer.BadParameter(msg, param_hint=_hint(msg)) from None
        command = "mr-isolation train " + " ".join(sys.argv[2:]) if len(sys.argv) > 1 else None
        try:
            res = run(spec, timesteps, out=out, seed=seed, n_envs=n_envs, hyperparams=hyperparams,
                      eval_freq=eval_freq, checkpoint_freq=checkpoint_freq,
                      progress_bar=progress and progress_enabled(True),
                      command=command, torch_threads=torch_threads, time_limit_s=time_limit,
                      log=lambda m: typer.echo(m, err=True))
        except ValueError as exc:
            raise typer.BadParameter(str(exc), param_hint="--hyperparams/--algo") from None
        except TrainingInterrupted as exc:
            r = exc.result
            models = r.models()
            typer.echo(f"\ninterrupted at {r.timesteps} steps ({r.wall_s:.0f} s); {out}/agent.json says "
                       "\"interrupted\"", err=True)
            for kind, path in models.items():
                typer.echo(f"  {kind} model: {path}", err=True)
            if models:
                typer.echo(f"evaluate with: mr-isolation evaluate --policies sb3:{out}", err=True)
            raise typer.Exit(130) from None
        except KeyboardInterrupt:
            typer.echo(f"\ninterrupted before training started; nothing saved in {out}", err=True)
            raise typer.Exit(130) from None
        if res.status == "interrupted":
            typer.echo(f"stopped at the time limit of {time_limit:g} s after {res.timesteps:,} steps; "
                       f"{out}/agent.json says \"interrupted\"", err=True)
        score = "none (no validation)" if res.best_score is None else f"{res.best_score:.4f}"
        typer.echo(f"saved {res.folder} ({res.timesteps:,} steps in {res.wall_s:.0f} s, "
                   f"{res.env_steps_per_s:,.0f} env steps/s, {100 * res.env_time_share:.0f} % in the env; "
                   f"best validation score {score})")
        typer.echo(f"evaluate with: mr-isolation evaluate --policies sb3:{res.folder},hierarchical,clipped-optimal")

    @app.command()
    def search(seeds: str = typer.Option("0", "--seeds", help="comma-separated seeds"),
               generations: int = typer.Option(36, "--generations", min=1),
               val_every: int = typer.Option(3, "--val-every", min=1),
               time_limit: Optional[float] = typer.Option(None, "--time-limit", help="seconds per seed"),
               runs_dir: Optional[Path] = typer.Option(None, "--runs-dir", help="every seed's JSON here"),
               out: Optional[Path] = typer.Option(None, "--out", help="the best seed's JSON (by validation)"),
               randomise: Optional[str] = typer.Option(None, "--randomise", help="plant-uncertainty "
                                                       "preset for training and validation "
                                                       "(docs/robustness.md)"),
               x0_from: Optional[Path] = typer.Option(None, "--x0-from", help="start from the "
                                                      "weights of this result JSON"),
               objective: str = typer.Option("classical", "--objective", help="classical: J3/J4/J5 "
                                             "relative to the best classical controller on the same "
                                             "cases (O2); targets: the fixed targets of agent:cmaes (O1)"),
               progress: bool = PROGRESS_OPT) -> None:
        """Direct policy search (CMA-ES) of the structured controller, out of sample
        (docs/agents.md; needs the \\[train] extra for `cma`)."""
        try:
            from agents.search.cmaes import main as run
        except ImportError as exc:
            raise typer.BadParameter(f"the search needs {TRAIN_EXTRA}: {exc}", param_hint="--seeds") from None
        try:
            seed_list = [str(int(s)) for s in _split(seeds)]
        except ValueError:
            raise typer.BadParameter(f"cannot read {seeds!r}: give whole numbers, e.g. 0,1,2",
                                     param_hint="--seeds") from None
        argv = ["--seeds", *seed_list, "--generations", str(generations), "--val-every", str(val_every)]
        if time_limit is not None:
            if not (0 < time_limit < float("inf")):
                raise typer.BadParameter(f"{time_limit}: give a finite number of seconds > 0",
                                         param_hint="--time-limit")
            argv += ["--time-limit", str(time_limit)]
        if runs_dir is not None:
            argv += ["--runs-dir", str(runs_dir)]
        if out is not None:
            argv += ["--out", str(out)]
        if randomise is not None:
            from .plant.uncertainty import resolve

            try:
                resolve(randomise)
            except ValueError as exc:
                raise typer.BadParameter(str(exc), param_hint="--randomise") from None
            argv += ["--randomise", randomise]
        if x0_from is not None:
            from agents.search.cmaes import load_result

            try:
                load_result(x0_from)["params"]["weights"]
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
                raise typer.BadParameter(f"{x0_from}: not a search result JSON with params.weights "
                                         f"({type(exc).__name__}: {exc})", param_hint="--x0-from") from None
            argv += ["--x0-from", str(x0_from)]
        if objective not in ("classical", "targets"):
            raise typer.BadParameter(f"{objective!r}: give classical or targets", param_hint="--objective")
        argv += ["--objective", objective]
        try:
            with progress_bar("generations", progress) as bar:
                task = bar.add_task("search", total=len(seed_list) * generations)
                run(argv, progress=lambda done, total: bar.update(task, completed=done, total=total))
        except ValueError as exc:
            raise typer.BadParameter(str(exc), param_hint="option") from None

    @app.command()
    def compare(agents: str = typer.Option(..., "--agents", help="NAME=sb3:RUN1|sb3:RUN2|…, "
                                           "several agents separated by ';'"),
                controllers: str = typer.Option("passive-off,passive-on,hierarchical,clipped-optimal",
                                                "--controllers"),
                out: Optional[Path] = typer.Option(None, "--out", help="also write the tables (markdown)")) -> None:
        """An agent's seeds against the scripted controllers on the benchmark: mean J with
        95 % bootstrap intervals, and paired differences per controller."""
        from .atomic import write_text_atomic
        from .evaluation.comparison import paired_comparison, seed_summary, summary_markdown
        from .evaluation.harness import evaluate

        groups: dict[str, list[str]] = {}
        factories: dict[str, Any] = dict(policy_factories(controllers))
        for item in [s for s in agents.split(";") if s.strip()]:
            name, sep, members = item.partition("=")
            if not sep or not members.strip():
                raise typer.BadParameter(f"cannot read {item!r}: give NAME=sb3:RUN1|sb3:RUN2",
                                         param_hint="--agents")
            names = [m.strip() for m in members.split("|") if m.strip()]
            resolved = policy_factories(",".join(names))
            groups[name.strip()] = [f"{name.strip()}/{k}" for k in resolved]
            factories.update({f"{name.strip()}/{k}": f for k, f in resolved.items()})
        df = evaluate(factories)
        ctrl = list(policy_factories(controllers))
        summary = seed_summary(df, groups)
        paired = paired_comparison(df, groups, ctrl)
        text = ("Mean over the 14 benchmark cases, agents: mean [95 % bootstrap interval over seeds "
                "and cases]\n\n" + summary_markdown(summary, df, ctrl) +
                "\nPaired differences agent − controller (mean over cases [95 % interval], "
                "cases where the agent is lower):\n\n" + _paired_markdown(paired))
        typer.echo(text)
        if out is not None:
            write_text_atomic(out, text)


def _paired_markdown(paired) -> str:
    from .criteria.indices import J_NAMES

    lines = ["| Agent | Controller | " + " | ".join(J_NAMES) + " |", "|---|---|" + "---:|" * 9]
    for (agent, ctrl), g in paired.groupby(["agent", "controller"], sort=False):
        g = g.set_index("J")
        cells = [f"{g.loc[j, 'mean_diff']:+.3f} [{g.loc[j, 'low']:+.3f}, {g.loc[j, 'high']:+.3f}] "
                 f"{g.loc[j, 'wins']}/{g.loc[j, 'cases']}" for j in J_NAMES]
        lines.append(f"| {agent} | {ctrl} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _hint(message: str) -> str:
    """The CLI option a spec/env error message is about."""
    for key, opt in (("privileged_critic", "--privileged-critic"), ("history_lags", "--history-lags"),
                     ("history_stats", "--history-stats"), ("previous_action", "--previous-action"),
                     ("reward_energy", "--reward-energy"), ("reward_max_discount", "--reward-max-discount"),
                     ("algorithm", "--algo"), ("action_smoothing", "--action-smoothing"),
                     ("action_rate_penalty", "--action-rate-penalty"), ("action", "--action"),
                     ("base", "--base"), ("target", "--target"), ("groups", "--groups"),
                     ("gain_range", "--gain-range"), ("modulate_scale", "--modulate-scale"),
                     ("modulate", "--modulate"),
                     ("features", "--features"), ("observation", "--observation"),
                     ("frame_stack", "--frame-stack"), ("residual_scale", "--residual-scale"),
                     ("reward_weights", "--reward-weights"), ("reward_shaping", "--reward-shaping"),
                     ("reward", "--reward"), ("suites", "--suites"), ("record", "--record-names"),
                     ("intensity", "--intensity"), ("randomise", "--randomise")):
        if key in message:
            return opt
    return "option"
