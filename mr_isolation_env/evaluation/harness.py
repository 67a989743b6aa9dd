"""Evaluation harness: J1–J9 of policies over a suite of records (SPEC §6; thesis Tables 5.1/5.2).

:func:`evaluate` takes policy *factories* (env -> policy), never names — the CLI resolves
names. Every (policy, record, orientation) is one lane of one batched simulation, so the
whole table is one pass over the longest record (plus one for the uncontrolled building). The uncontrolled building (no devices) is
simulated once per case and normalises every J.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..atomic import write_text_atomic
from ..envs.termination import PHYSICAL_STROKE
from ..errors import StrokeWarning
from ..sim.batch_runner import run_peaks_batch, uncontrolled_running_peaks
from ..sim.normaliser_cache import cached_open_loop_peaks
from ..sim.open_loop import run_open_loop_peaks
from ..criteria.indices import J_NAMES, criteria
from ..ground_motions import ORIENTATIONS, get_record, load_suite
from ..plant.observation import DEFAULT_FIELDS
from ..policy import closed_loop_block, lane_kernel
from ..plant.damper import W_STEP
from ..sim.simulation import DT, N_SUB

Factory = Callable[[Any], Any]
#: how :func:`evaluate` steps the policies: their compiled twins where they have one, or
#: the NumPy references throughout
ENGINES = ("compiled", "reference")
COLUMNS = ("record", "orientation", "policy", "stand_in", *J_NAMES)
#: written to csv/json after COLUMNS: the display label (``Kobe*``, ``Sylmar†``) the footnotes key
EXTRA_COLUMNS = ("label",)


def make_env(structure: str | os.PathLike = "benchmark", records_dir: str | os.PathLike | None = None,
             suite: str = "benchmark", n_sub: int = N_SUB, **config: Any):
    """An env configured for evaluation (the model and layout the policies are built from)."""
    from ..envs.env import MRBaseIsolationEnv

    return MRBaseIsolationEnv({"structure": str(structure),
                               "records_dir": str(records_dir) if records_dir else None,
                               "suite": suite, "n_sub": n_sub, **config})


def _cases(suite: str, records_dir, records: Sequence[str] | None, orientations: Iterable[str]):
    recs = ([get_record(n, suite, records_dir) for n in records] if records
            else list(load_suite(suite, records_dir)))
    orientations = tuple(orientations)
    bad = [o for o in orientations if o not in ORIENTATIONS]
    if bad:
        raise ValueError(f"unknown orientation(s) {bad}; valid: {', '.join(ORIENTATIONS)}")
    return [(r, o) for o in orientations for r in recs]


def evaluate(policies: Mapping[str, Factory], suite: str = "benchmark",
             orientations: Iterable[str] = ORIENTATIONS, records_dir: str | os.PathLike | None = None,
             structure: str | os.PathLike = "benchmark", intensity: float = 1.0,
             records: Sequence[str] | None = None, n_sub: int = N_SUB,
             progress: Callable[[int], None] | None = None,
             config: Mapping[str, Any] | None = None, engine: str = "compiled") -> pd.DataFrame:
    """J1–J9 of every policy on every (record, orientation) of a suite.

    ``policies``: name -> factory(env) -> policy (``act(obs batch) -> commands``,
    ``reset(n_lanes)``). A factory may carry ``env_config`` (a dict of env config keys it
    needs, e.g. a learned agent's observation fields and sensors); ``config`` applies to
    every policy's env (e.g. ``{"sensor_noise": 0.02}``). Policies whose configs agree run
    in one batch, on an env whose observation holds every field any of them asks for
    (the policies read their own fields out of it); a policy that asks for a value
    ``config`` sets otherwise raises ``ValueError``. Returns a tidy DataFrame with columns
    :data:`COLUMNS` plus ``label`` (the record's display label); ``df.attrs["footnotes"]``
    maps labels to their footnotes, ``df.attrs["structure"]`` names the structure.

    ``engine``: ``"compiled"`` (default) steps every policy that has a compiled twin
    (:func:`~mr_isolation_env.policy.lane_kernel`: the scripted controllers, the structured
    law) in numba; ``"reference"`` runs the policies' own ``act`` (the NumPy references).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    cases = _cases(suite, records_dir, records, orientations)
    grounds = [np.ascontiguousarray(r.components(o, intensity)) for r, o in cases]
    groups: dict[str, tuple[dict[str, Any], list[str]]] = {}
    for name, factory in policies.items():
        cfg = _policy_config(name, factory, config or {})
        key = json.dumps({k: v for k, v in cfg.items() if k != "observation"}, sort_keys=True, default=str)
        if key not in groups:
            groups[key] = (cfg, [])
        g_cfg, names = groups[key]
        fields = list(g_cfg.get("observation", DEFAULT_FIELDS))
        fields += [f for f in cfg.get("observation", ()) if f not in fields]
        g_cfg["observation"] = tuple(fields)
        names.append(name)
    if not groups:  # no policy: the table is empty, but the env (and its structure) is checked
        groups[""] = (dict(config or {}), [])
    by_name: dict[str, list[dict[str, Any]]] = {}
    uncontrolled: dict[tuple, list] = {}  # per isolation system (the devices do not enter)
    for cfg, names in groups.values():
        env = make_env(structure, records_dir, suite, n_sub, **cfg)
        key = (cfg.get("bearing_stiffness"), cfg.get("bearing_damping"))
        if key not in uncontrolled:
            uncontrolled[key] = uncontrolled_running_peaks(env.building, grounds, n_sub=n_sub,
                                                           progress=progress)
        for name, rows in _run_group(env, {n: policies[n] for n in names}, cases, grounds,
                                     uncontrolled[key], n_sub, progress, engine).items():
            by_name[name] = rows
    rows = [row for name in policies for row in by_name[name]]
    over = _beyond_stroke(rows)
    df = pd.DataFrame(rows, columns=[*COLUMNS, "label"])
    df.attrs["footnotes"] = {r.label: r.footnote for r, _ in cases if r.footnote}
    df.attrs["structure"] = env.building.superstructure.source
    df.attrs["n_sub"] = int(n_sub)
    if over:  # only then: the default tables stay as they were
        df.attrs["beyond_stroke"] = over
    return df


def _policy_config(name: str, factory: Factory, config: Mapping[str, Any]) -> dict[str, Any]:
    """The env config one policy runs under: ``config`` plus what the factory asks for."""
    from ..policy import join_env_config

    def conflict(k: str, have: Any, want: Any) -> ValueError:
        return ValueError(f"policy {name!r} needs env config {k}={want!r}, but the evaluation "
                          f"sets {k}={have!r}")

    return join_env_config(config, getattr(factory, "env_config", None), conflict, DEFAULT_FIELDS)


def _run_group(env, factories: Mapping[str, Factory], cases, grounds, unc_peaks, n_sub: int,
               progress, engine: str = "compiled") -> dict[str, list[dict[str, Any]]]:
    """One batch: every policy of ``factories`` on every case, on ``env``'s plant and sensors.

    Policies with an ``open_loop_command`` (16 commands whatever they observe: the passive
    ones) run in one compiled loop (:func:`~..sim.open_loop.run_open_loop_peaks`) when the
    sensors pass measurements through (no noise to draw, no delay), their peaks cached in
    memory and on disk (:func:`~..sim.normaliser_cache.cached_open_loop_peaks`); the others
    in the batch's Python loop, each policy with a compiled twin (``engine="compiled"``)
    as one numba call per step (:class:`_Lanes`). Lanes are independent: the J are the same
    either way, bit for bit.
    """
    names = list(factories)
    n = len(grounds)
    acts: dict[str, Callable] = {}
    fixed: dict[str, np.ndarray] = {}
    for name in names:
        policy = factories[name](env)
        if engine == "reference" and callable(getattr(policy, "as_reference", None)):
            policy = policy.as_reference()  # a form over compiled policies: over their references
        if hasattr(policy, "reset"):
            try:
                policy.reset(n)
            except TypeError:
                policy.reset()
        command = getattr(policy, "open_loop_command", None)
        kernel = lane_kernel(policy) if engine == "compiled" else None
        if command is not None and env.sensors.passthrough:
            fixed[name] = np.broadcast_to(np.asarray(command, dtype=float), (16,))
        elif kernel is not None:
            kernel.reset(n)
            acts[name] = kernel
        else:
            acts[name] = lane_entry(policy) if engine == "compiled" else (
                policy.act if hasattr(policy, "act") else policy)
    total = _batch_steps(grounds)
    part = total * len(fixed) // max(len(names), 1)
    peaks: dict[str, list] = {}
    if fixed:
        cmd = np.concatenate([np.tile(c, (n, 1)) for c in fixed.values()])

        def simulate(gs: list[np.ndarray], cmds: np.ndarray, prog) -> list:
            return run_open_loop_peaks(env.building, gs, cmds, n_sub=n_sub, progress=prog)

        # the same numbers on every run for this building, case, command and n_sub: looked
        # up in memory and the disk cache first (sim.normaliser_cache), like the normalisers
        got = cached_open_loop_peaks(env.building, grounds * len(fixed), cmd, simulate,
                                     dt=DT, n_sub=n_sub, w_step=W_STEP,
                                     progress=_scaled(progress, total, part))
        peaks.update({name: got[i * n:(i + 1) * n] for i, name in enumerate(fixed)})
    if acts:
        all_policies = _Lanes(list(acts.values()), n)
        got = run_peaks_batch(env.building, grounds * len(acts), all_policies, sensors=env.sensors,
                              n_sub=n_sub, rng=env.np_random, layout=env.observation_layout,
                              normalisers=list(unc_peaks) * len(acts),
                              progress=_scaled(progress, total, total - part))
        peaks.update({name: got[i * n:(i + 1) * n] for i, name in enumerate(acts)})
    out: dict[str, list[dict[str, Any]]] = {}
    for name in names:
        out[name] = [{"record": rec.name, "orientation": o, "policy": name,
                      "stand_in": bool(rec.stand_in), **criteria(h, u), "label": rec.label,
                      "_iso": float(h.iso)}
                     for (rec, o), h, u in zip(cases, peaks[name], unc_peaks)]
    return out


def lane_entry(policy: Any) -> Any:
    """What :class:`_Lanes` steps for a policy: the policy itself where it steps lanes
    (``act_into``) or has a compiled whole-record loop (``closed_loop_block``: a passive
    policy under noisy sensors or latency), else its ``act`` (or the callable)."""
    if callable(getattr(policy, "act_into", None)) or (
            callable(policy) and callable(getattr(policy, "closed_loop_block", None))):
        return policy
    return policy.act if hasattr(policy, "act") else policy


class _Lanes:
    """The batch's policies side by side, policy-major (lanes [i·n, (i+1)·n) are policy
    i's): ``act_into(obs, out)`` gives each its rows — a compiled twin writes them in one
    numba call, any other policy's ``act`` is called and copied in."""

    def __init__(self, policies: list, n: int) -> None:
        self.policies, self.n = policies, n
        self.compiled = [callable(getattr(p, "act_into", None)) for p in policies]

    def closed_loop_block(self):
        """Every policy's whole-record compiled loop on its rows
        (:func:`~mr_isolation_env.policy.closed_loop_block`), or None unless all have one."""
        blocks = [closed_loop_block(p) for p in self.policies]
        if not blocks or any(b is None for b in blocks):
            return None
        n = self.n

        def block(sim, G, lengths, lo, hi, k0, k1, run, bad_obs, bad_cmd, io=None) -> None:
            for i, b in enumerate(blocks):
                b(sim, G, lengths, lo + i * n, lo + (i + 1) * n, k0, k1, run, bad_obs, bad_cmd, io)
        return block

    def act_into(self, obs: np.ndarray, out: np.ndarray) -> None:
        n = self.n
        for i, (p, fast) in enumerate(zip(self.policies, self.compiled)):
            rows = slice(i * n, (i + 1) * n)
            if fast:
                p.act_into(obs[rows], out[rows])
            else:
                out[rows] = np.asarray(p(obs[rows]), dtype=float).reshape(n, 16)


def _batch_steps(grounds: Sequence[np.ndarray]) -> int:
    """Steps one batch over ``grounds`` reports to ``progress``: the longest record's, less one."""
    return max(len(g) for g in grounds) - 1


def _scaled(progress: Callable[[int], None] | None, total: int, part: int):
    """A progress callback for one part of a batch that runs in parts one after another:
    each part is told all ``total`` steps and passes on ``part`` of them, pro rata (whole
    numbers; the parts' ``part`` add up to ``total``, so the bar ends where it did)."""
    if progress is None:
        return None
    seen = [0, 0]  # steps told, steps passed on

    def tell(k: int) -> None:
        seen[0] += k
        now = seen[0] * part // total if total else part
        if now > seen[1]:
            progress(now - seen[1])
            seen[1] = now
    return tell


def _beyond_stroke(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The cases whose peak isolator displacement passes :data:`PHYSICAL_STROKE` (m); warns
    (:class:`~mr_isolation_env.errors.StrokeWarning`) naming them."""
    over = [{"label": r["label"], "orientation": r["orientation"], "policy": r["policy"],
             "peak_base_disp_m": round(r["_iso"], 4)} for r in rows if r["_iso"] > PHYSICAL_STROKE]
    if over:
        worst = max(over, key=lambda r: r["peak_base_disp_m"])
        warnings.warn(f"{len(over)} case(s) pass the isolators' stroke of {PHYSICAL_STROKE} m "
                      f"(worst {worst['peak_base_disp_m']} m: {worst['policy']} on {worst['label']}, "
                      f"{worst['orientation']}); their J describe a building beyond its bearings' "
                      "range (docs/trust.md)", StrokeWarning, stacklevel=3)
    return over


def progress_total(suite: str = "benchmark", records_dir=None, records=None,
                   orientations: Iterable[str] = ORIENTATIONS, n_policies: int = 4) -> int:
    """Number of steps :func:`evaluate` reports to ``progress`` (for a progress bar)."""
    cases = _cases(suite, records_dir, records, orientations)
    n_max = max(len(r.components(o)) for r, o in cases)
    return 2 * (n_max - 1) if n_policies else n_max - 1


# ---------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------
def _thesis_order(part: pd.DataFrame) -> pd.DataFrame:
    """Rows grouped by earthquake (suite order), policies in the given order within each."""
    rec = {r: i for i, r in enumerate(dict.fromkeys(part["record"]))}
    pol = {p: i for i, p in enumerate(dict.fromkeys(part["policy"]))}
    key = part["record"].map(rec) * 1000 + part["policy"].map(pol)
    return part.iloc[np.argsort(key.to_numpy(), kind="stable")]


def _with_means(df: pd.DataFrame) -> pd.DataFrame:
    means = df.groupby("policy", sort=False)[list(J_NAMES)].mean().reset_index()
    means["label"] = "Mean"
    return means


def render_markdown(df: pd.DataFrame) -> str:
    """One table per orientation (Earthq. | Case | J1 … J9), values above 1 in bold."""
    out = []
    for o, part in df.groupby("orientation", sort=False):
        out.append(f"**{o}**\n")
        out.append("| Earthq. | Case | " + " | ".join(J_NAMES) + " |")
        out.append("|---|---|" + "---:|" * len(J_NAMES))
        for _, r in pd.concat([_thesis_order(part), _with_means(part)]).iterrows():
            cells = [f"**{r[j]:.3f}**" if r[j] > 1 else f"{r[j]:.3f}" for j in J_NAMES]
            out.append(f"| {r['label']} | {r['policy']} | " + " | ".join(cells) + " |")
        out.append("")
    out.extend(_footnote_lines(df))
    return "\n".join(out)


def _footnote_lines(df: pd.DataFrame) -> list[str]:
    lines = [note if note.startswith(lab) else f"{lab}: {note}"
             for lab, note in df.attrs.get("footnotes", {}).items()]
    lines.append("Values above 1 (worse than the uncontrolled building) in bold; "
                 f"structure: {df.attrs.get('structure', '?')}.")
    over = df.attrs.get("beyond_stroke")
    if over:
        lines.append(f"Beyond the isolators' stroke of {PHYSICAL_STROKE} m (docs/trust.md): "
                     + "; ".join(f"{r['policy']} on {r['label']} {r['orientation']} "
                                 f"({r['peak_base_disp_m']:.2f} m)" for r in over) + ".")
    n_sub = df.attrs.get("n_sub", N_SUB)
    if n_sub != N_SUB:
        lines.append(f"Integration: {n_sub} sub-step(s) per 0.005 s (default {N_SUB}; SPEC §1.4, "
                     "docs/speed.md).")
    return lines


def render_rich(df: pd.DataFrame, console=None) -> None:
    """Print the thesis-layout tables with rich (bold above 1)."""
    from rich.console import Console
    from rich.table import Table

    if console is None:
        width = Console().width
        console = Console(width=max(width, 150))  # never elide J values on narrow/piped output
    for o, part in df.groupby("orientation", sort=False):
        t = Table(title=f"J1–J9, {o}", title_justify="left")
        t.add_column("Earthq.")
        t.add_column("Case")
        for j in J_NAMES:
            t.add_column(j, justify="right")
        prev = None
        for _, r in pd.concat([_thesis_order(part), _with_means(part)]).iterrows():
            lab = r["label"] if r["label"] != prev else ""
            prev = r["label"]
            t.add_row(lab, r["policy"], *[f"[bold]{r[j]:.3f}[/bold]" if r[j] > 1 else f"{r[j]:.3f}"
                                          for j in J_NAMES])
        console.print(t)
    for line in _footnote_lines(df):
        console.print(line, highlight=False, markup=False)


def render(df: pd.DataFrame, fmt: str) -> str:
    """Text of the results in ``csv``, ``json`` or ``markdown``."""
    cols = list(COLUMNS) + list(EXTRA_COLUMNS)
    if fmt == "csv":
        return df[cols].to_csv(index=False, float_format="%.6f")
    if fmt == "json":
        return json.dumps({"rows": json.loads(df[cols].to_json(orient="records")),
                           "footnotes": df.attrs.get("footnotes", {}),
                           "structure": df.attrs.get("structure"),
                           "n_sub": df.attrs.get("n_sub", N_SUB),
                           **({"beyond_stroke": df.attrs["beyond_stroke"]}
                              if df.attrs.get("beyond_stroke") else {})}, indent=1)
    if fmt == "markdown":
        return render_markdown(df)
    raise ValueError(f"unknown format {fmt!r}; valid: table, csv, json, markdown")


def write_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write text to ``path`` atomically (UTF-8; temp file in the same folder, then rename)."""
    return write_text_atomic(path, text)
