"""Robustness evaluation: J of every policy over draws of the uncertain plant and faults.

:func:`evaluate_robustness` runs every policy on every (record, orientation) of a suite
for each of ``draws`` realisations of the plant (:mod:`mr_isolation_env.plant.uncertainty`,
drawn from ``seed``) and/or a fixed scenario (device faults, :mod:`~mr_isolation_env.plant.faults`,
and fixed perturbations). The draws are common to all policies (paired): draw i is the
same building, sensors and latency for every policy. Per draw, all policies × cases are
one batched simulation on that draw's plant (:func:`~mr_isolation_env.sim.batch_runner.run_peaks_batch`).

The controllers are built once, on the env's nominal design model (``env.model``), never
on the perturbed plant. J is normalised by the uncontrolled response of the *same
perturbed building* (so J stays "relative to doing nothing on this building"); the
absolute peaks (:data:`~mr_isolation_env.criteria.indices.PEAK_NAMES`: base displacement
in m, drift ratio, floor acceleration in g) compare controllers across plants.
:func:`summarise` gives mean, 90th percentile (linear interpolation) and worst (max) over
draws × cases; :func:`paired_degradation` the paired change against the nominal plant
with a bootstrap interval over draws.
"""

from __future__ import annotations

import json
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..criteria.indices import J_NAMES, PEAK_NAMES, absolute_peaks, criteria
from ..ground_motions import ORIENTATIONS
from ..plant.faults import FaultScenario, get_scenario
from ..plant.observation import DEFAULT_FIELDS, Sensors
from ..plant.uncertainty import FACTORS, PlantDraw, draw, fixed_draw, perturbed_building, resolve
from ..sim.actuators import Actuators
from ..matrix_exp import on_disk
from ..sim.batch_runner import run_peaks_batch, uncontrolled_running_peaks
from ..policy import lane_kernel
from ..sim.simulation import DT, N_SUB
from .harness import _cases, _Lanes, _policy_config, lane_entry, make_env

METRICS = (*J_NAMES, *PEAK_NAMES)
STATS = ("mean", "p90", "worst")
ROW_COLUMNS = ("draw", "record", "orientation", "policy", "stand_in", *METRICS, "label")


#: bounds of a scenario's fixed perturbation (``KEY=V``): every scale factor within
#: [FACTOR_RANGE[0], FACTOR_RANGE[1]] (an order of magnitude either way of the nominal
#: plant; the presets stay within ±50 %), the added RMS sensor noise ≤ MAX_SENSOR_NOISE
#: (noise-to-signal), delays and latency ≤ MAX_DELAY_STEPS whole 0.005 s steps (2 s)
FACTOR_RANGE = (0.1, 10.0)
MAX_SENSOR_NOISE = 1.0
MAX_DELAY_STEPS = 400
#: most plant draws of one robustness evaluation (each draw is a whole evaluation: ~5 s
#: for the four scripted controllers on the benchmark here, so 1000 draws ≈ 1.5 h)
MAX_DRAWS = 1000


class ScenarioError(ValueError):
    """A ``scenario`` string that cannot be read or gives a plant that cannot be simulated;
    the message names the scenario and the part."""


def parse_scenario(spec: str | None) -> tuple[FaultScenario | None, PlantDraw | None]:
    """``"FAULTS+KEY=V,KEY=V"``: a fault scenario name (``NAME@T`` for an onset at T s ≥ 0)
    and/or a fixed perturbation (:func:`~mr_isolation_env.plant.uncertainty.fixed_draw`,
    within :data:`FACTOR_RANGE`, :data:`MAX_SENSOR_NOISE` and :data:`MAX_DELAY_STEPS`),
    joined by ``+``; either part may be missing, neither may appear twice. Raises
    :class:`ScenarioError` naming the part."""
    if spec is not None and not isinstance(spec, str):
        raise ScenarioError(f"scenario must be a string such as '2-of-16-disconnected+k_bearing=0.8', "
                            f"got {spec!r}")
    faults, fixed = None, None
    parts = [p.strip() for p in (spec or "").split("+") if p.strip()]
    for part in parts:
        try:
            if "=" in part:
                if fixed is not None:
                    raise ValueError("give the fixed perturbation once (KEY=V,KEY=V)")
                fixed = _bounded(fixed_draw(part))
            else:
                if faults is not None:
                    raise ValueError("give one fault scenario")
                name, at, onset = part.partition("@")
                if at:
                    try:
                        t = float(onset.rstrip("s"))
                    except ValueError:
                        t = float("nan")
                    if not (np.isfinite(t) and t >= 0):
                        raise ValueError(f"onset {onset!r} after '@' must be finite seconds ≥ 0")
                faults = get_scenario(part)
        except ScenarioError:
            raise
        except ValueError as exc:
            raise ScenarioError(f"scenario {spec!r}, part {part!r}: {exc}") from None
    return faults, fixed


def _bounded(d: PlantDraw) -> PlantDraw:
    """``d`` if within the bounds above, else a ``ValueError`` naming the key."""
    lo, hi = FACTOR_RANGE
    for k in FACTORS:
        v = getattr(d, k)
        if not lo <= v <= hi:
            raise ValueError(f"{k}={v:g} is outside the factors' range [{lo:g}, {hi:g}]")
    if d.sensor_noise > MAX_SENSOR_NOISE:
        raise ValueError(f"sensor_noise={d.sensor_noise:g} is above {MAX_SENSOR_NOISE:g} (RMS noise-to-signal)")
    for k in ("measurement_delay", "latency"):
        if getattr(d, k) > MAX_DELAY_STEPS:
            raise ValueError(f"{k}={getattr(d, k)} is above {MAX_DELAY_STEPS} steps of 0.005 s")
    return d


def check_plant(env, fixed: PlantDraw | None, scenario: str | None, n_sub: int = N_SUB) -> None:
    """Raise :class:`ScenarioError` if the plant of ``fixed`` on ``env``'s building cannot
    be built or simulated (a singular or over-damped plant): 1 s of ground with a 0.1 s
    pulse of 1 m/s² through the uncontrolled and the passive-off perturbed plant, checked
    finite (milliseconds)."""
    if fixed is None:
        return
    pulse = np.zeros((200, 2))
    pulse[1:21] = 1.0  # 0.1 s of 1 m/s² in both directions
    try:
        with np.errstate(all="raise"):
            plant, _, _ = _plant_of(env, fixed, None)
            for model in (plant.uncontrolled(), plant):
                pk = run_peaks_batch(model, [pulse], None, n_sub=n_sub)[0]
                if not all(np.all(np.isfinite(np.asarray(v, dtype=float)))
                           for v in absolute_peaks(pk).values()):
                    raise FloatingPointError("non-finite response to a 0.1 s pulse")
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        raise ScenarioError(f"scenario {scenario!r}: the perturbed plant cannot be simulated "
                            f"({type(exc).__name__}: {exc})") from None


def evaluate_robustness(policies: Mapping[str, Callable[[Any], Any]], *,
                        randomise: str | Mapping[str, Any] | None = None, draws: int = 20,
                        seed: int = 0, scenario: str | None = None, suite: str = "benchmark",
                        orientations: Iterable[str] = ORIENTATIONS, records_dir=None,
                        structure: str = "benchmark", intensity: float = 1.0,
                        records: Sequence[str] | None = None, n_sub: int = N_SUB,
                        config: Mapping[str, Any] | None = None,
                        progress: Callable[[int], None] | None = None) -> pd.DataFrame:
    """J1–J9 and absolute peaks per (draw, record, orientation, policy): :data:`ROW_COLUMNS`.

    ``randomise``: a preset name or dict (None: no random draw, one "draw" = the plant as
    configured); ``draws``: number of plant draws (≥ 1), from ``numpy.random.default_rng(seed)``;
    ``scenario``: faults and/or a fixed perturbation (:func:`parse_scenario`); ``config``:
    env config keys for every policy (as in :func:`.harness.evaluate`). ``df.attrs`` holds
    the labels (``randomise``, ``draws``, ``seed``, ``scenario``, ``structure``, ``n_sub``)
    and ``plant_draws`` (each draw's :meth:`PlantDraw.as_info`).
    """
    if isinstance(draws, bool) or not isinstance(draws, (int, np.integer)) or not 1 <= draws <= MAX_DRAWS:
        raise ValueError(f"draws must be a whole number in [1, {MAX_DRAWS}], got {draws!r}")
    widths = resolve(randomise)
    faults, fixed = parse_scenario(scenario)
    config = dict(config or {})
    for key in ("randomise", "faults"):
        if config.get(key) is not None:
            raise ValueError(f"evaluate_robustness: give {key!r} as an argument, not in config")
    rng = np.random.default_rng(seed)
    plant_draws: list[PlantDraw | None] = ([draw(widths, rng) for _ in range(int(draws))]
                                           if widths is not None else [None])
    cases = _cases(suite, records_dir, records, orientations)
    grounds = [np.ascontiguousarray(r.components(o, intensity)) for r, o in cases]
    groups: dict[str, tuple[dict[str, Any], list[str]]] = {}
    for name, factory in policies.items():
        cfg = _policy_config(name, factory, config)
        key = json.dumps({k: v for k, v in cfg.items() if k != "observation"}, sort_keys=True, default=str)
        g_cfg, names = groups.setdefault(key, (cfg, []))
        g_cfg["observation"] = tuple(dict.fromkeys([*g_cfg.get("observation", DEFAULT_FIELDS),
                                                    *cfg.get("observation", ())]))
        names.append(name)
    built = []  # (env, names, policies): controllers designed once, on the nominal model
    for cfg, names in groups.values():
        env = make_env(structure, records_dir, suite, n_sub, **cfg)
        check_plant(env, fixed, scenario, n_sub)
        pols = [policies[n](env) for n in names]
        pols = [lane_kernel(p) or p for p in pols]  # the compiled twins where there are (#28)
        built.append((env, names, pols))
    n = len(grounds)
    rows: list[dict[str, Any]] = []
    for i, d in enumerate(plant_draws):
        nominal = d is None and fixed is None
        with on_disk(nominal):  # a drawn plant's matrices stay in memory (matrix_exp.py)
            for env, names, pols in built:
                plant, sensors, latency = _plant_of(env, fixed, d)
                # the normalisers as the harness finds them (memory, the shipped table, the disk
                # cache): the nominal rows equal `evaluate`'s bit for bit on any machine; a
                # perturbed plant has its own key and is not written to disk
                unc = uncontrolled_running_peaks(plant, grounds, n_sub=n_sub, disk=nominal,
                                                 progress=progress)
                for p in pols:
                    if hasattr(p, "reset"):
                        try:
                            p.reset(n)
                        except TypeError:
                            p.reset()
                # side by side, policy-major; where every one is a compiled twin of a controller
                # with a whole-record loop, the sensors, latency and controllers run compiled
                all_policies = _Lanes([lane_entry(p) for p in pols], n)
                L = n * len(names)
                # state fields (elapsed time, running J) are filled against this draw's normalisers
                peaks = run_peaks_batch(plant, grounds * len(names), all_policies, sensors=sensors,
                                        layout=env.observation_layout,
                                        normalisers=list(unc) * len(names), n_sub=n_sub,
                                        rng=np.random.default_rng([seed, i]), progress=progress,
                                        actuators=Actuators(L, latency, faults, DT))
                for j, name in enumerate(names):
                    for (rec, o), pk, u in zip(cases, peaks[j * n:(j + 1) * n], unc):
                        rows.append({"draw": i, "record": rec.name, "orientation": o, "policy": name,
                                     "stand_in": bool(rec.stand_in), **criteria(pk, u),
                                     **absolute_peaks(pk), "label": rec.label})
    order = {p: k for k, p in enumerate(policies)}
    df = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    df = df.iloc[np.argsort(df["policy"].map(order).to_numpy(), kind="stable")].reset_index(drop=True)
    df.attrs.update({"randomise": randomise if isinstance(randomise, str) or randomise is None
                     else dict(randomise), "draws": len(plant_draws) if widths is not None else 0,
                     "seed": int(seed), "scenario": scenario,
                     "structure": built[0][0].building.superstructure.source if built else structure,
                     "n_sub": int(n_sub), "n_cases": n,
                     "plant_draws": [d.as_info() for d in plant_draws if d is not None]})
    return df


def _plant_of(env, fixed: PlantDraw | None, d: PlantDraw | None) -> tuple[Any, Sensors, int]:
    """The true plant, sensors and latency of one draw on ``env``'s configured building."""
    plant = env.building
    noise = env.sensors.noise
    delay = env.sensors.delay_steps
    latency = 0
    for x in (fixed, d):
        if x is not None:
            plant = perturbed_building(plant, x)
            noise += x.sensor_noise
            delay += x.measurement_delay
            latency += x.latency
    return plant, Sensors(env.observation_layout.sensor_layout, noise, delay), latency


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    """Mean, 90th percentile and worst (max) of every metric over draws × cases, per policy:
    rows (policy, stat), columns :data:`METRICS`."""
    out = []
    for pol, part in df.groupby("policy", sort=False):
        x = part[list(METRICS)].to_numpy(dtype=float)
        for stat, vals in zip(STATS, (x.mean(axis=0), np.percentile(x, 90, axis=0), x.max(axis=0))):
            out.append({"policy": pol, "stat": stat, **dict(zip(METRICS, vals))})
    res = pd.DataFrame(out, columns=["policy", "stat", *METRICS])
    res.attrs.update(df.attrs)
    res.attrs["n_values"] = int(len(df) // max(df["policy"].nunique(), 1))
    return res


def paired_degradation(df: pd.DataFrame, nominal: pd.DataFrame, metrics: Sequence[str] = J_NAMES,
                       level: float = 0.90, n_boot: int = 2000, seed: int = 0,
                       unit: str = "draw") -> pd.DataFrame:
    """Paired change of each policy's mean J against the nominal plant, ΔJ = J(draw, case) −
    J(nominal, case), with a bootstrap ``level`` interval resampling whole ``unit``s:
    ``"draw"`` (the cases of one draw move together) or ``"case"`` (a (record,
    orientation), e.g. for a single fault scenario). Rows (policy, metric): ``delta``,
    ``lo``, ``hi``."""
    if unit not in ("draw", "case"):
        raise ValueError(f"unit must be 'draw' or 'case', got {unit!r}")
    keys = ["record", "orientation", "policy"]
    nom = nominal.groupby(keys, sort=False)[list(metrics)].mean()
    rng = np.random.default_rng(seed)
    out = []
    for pol, part in df.groupby("policy", sort=False):
        base = nom.loc[[(r, o, pol) for r, o in zip(part["record"], part["orientation"])]].to_numpy()
        delta = part[list(metrics)].to_numpy(dtype=float) - base
        units = (part["draw"].to_numpy() if unit == "draw"
                 else (part["record"] + "|" + part["orientation"]).to_numpy())
        ids = np.unique(units)
        per = np.array([delta[units == i].mean(axis=0) for i in ids])  # (units, metrics)
        boot = per[rng.integers(len(ids), size=(n_boot, len(ids)))].mean(axis=1)
        lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)], axis=0)
        for k, m in enumerate(metrics):
            out.append({"policy": pol, "metric": m, "delta": float(per[:, k].mean()),
                        "lo": float(lo[k]), "hi": float(hi[k])})
    return pd.DataFrame(out)


def label(attrs: Mapping[str, Any]) -> str:
    """One line saying what a robustness table is."""
    r = attrs.get("randomise")
    parts = ["nominal plant (no randomisation)" if r is None or r == "none"
             else f"randomise={r if isinstance(r, str) else json.dumps(r)}"]
    if attrs.get("draws"):
        parts.append(f"{attrs['draws']} plant draws (seed {attrs.get('seed')})")
    parts.append(f"scenario={attrs.get('scenario') or 'none'}")
    n = attrs.get("n_values")
    return ("Robustness: " + ", ".join(parts) + f"; statistics over draws × cases"
            + (f" ({n} values per policy)" if n else "")
            + ": mean, 90th percentile, worst. J normalised by the uncontrolled response of the "
            "same perturbed building; peaks absolute (base displacement m, drift ratio, floor "
            f"acceleration g); structure: {attrs.get('structure', '?')}.")


_HEAD = {"base_disp_m": "base disp (m)", "drift_ratio": "drift ratio", "floor_acc_g": "floor acc (g)"}


def _cell(m: str, v: float) -> str:
    if m == "drift_ratio":
        return f"{v:.5f}"
    return f"**{v:.3f}**" if m in J_NAMES and v > 1 else f"{v:.3f}"


def render_summary(summary: pd.DataFrame, fmt: str) -> str:
    """The summary as ``csv``, ``json`` or ``markdown`` text, labelled (:func:`label`)."""
    cols = ["policy", "stat", *METRICS]
    text = label(summary.attrs)
    if fmt == "csv":
        return "# " + text + "\n" + summary[cols].to_csv(index=False, float_format="%.6f")
    if fmt == "json":
        meta = {k: v for k, v in summary.attrs.items()}
        return json.dumps({"label": text, **meta,
                           "rows": json.loads(summary[cols].to_json(orient="records"))}, indent=1)
    if fmt == "markdown":
        lines = ["| Case | Stat | " + " | ".join(_HEAD.get(m, m) for m in METRICS) + " |",
                 "|---|---|" + "---:|" * len(METRICS)]
        for _, r in summary.iterrows():
            lines.append(f"| {r['policy']} | {r['stat']} | "
                         + " | ".join(_cell(m, r[m]) for m in METRICS) + " |")
        return "\n".join(lines + ["", text, ""])
    raise ValueError(f"unknown format {fmt!r}; valid: table, csv, json, markdown")


def render_summary_rich(summary: pd.DataFrame, console=None) -> None:
    """Print the summary with rich (J above 1 in bold)."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console(width=max(Console().width, 170))
    t = Table(title="J1–J9 and absolute peaks under plant uncertainty / faults", title_justify="left")
    for c in ("Case", "Stat", *(_HEAD.get(m, m) for m in METRICS)):
        t.add_column(c, justify="left" if c in ("Case", "Stat") else "right")
    prev = None
    for _, r in summary.iterrows():
        t.add_row(r["policy"] if r["policy"] != prev else "", r["stat"],
                  *[_cell(m, r[m]).replace("**", "[bold]", 1).replace("**", "[/bold]", 1)
                    for m in METRICS])
        prev = r["policy"]
    console.print(t)
    console.print(label(summary.attrs), highlight=False, markup=False)
