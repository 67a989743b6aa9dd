"""Validation of the MR-damper identification on real controlled runs (SPEC §8, thesis §2.6).

Identifies the package's damper model (the device under test) at v = 0, 0.05, …, 1
with the extended procedure (thesis §2.5, appendix A) and the original two-term
procedure, fits both sets of voltage functions, and compares them with the force the
simulator applied under the hierarchical controller on the seven benchmark records
(exact structure, both orientations): the 1-norm error ε of thesis eq. 2.22, pooled
over the eight devices of each direction (0–7 = x, 8–15 = y).

Printed (markdown, the numbers quoted in docs/identification.md):

1. the identified table next to thesis Table 2.3 and the model's own values;
2. the re-fitted voltage-function coefficients next to thesis Table 2.4;
3. ε per record, orientation and direction, with
   * ``floor``: the package's own model re-run on the recorded (0.005 s) history —
     what resampling alone costs (the simulator uses sub-steps and an in-step lag),
   * ``extended`` / ``two-term``: the re-fitted models against the applied force,
   * ``ratio`` = two-term / extended,
   * ``ext|model`` / ``2t|model``: the same models against the rerun (identification
     error alone),
   * ``thesis 2t``: the thesis's own two-term fit (eq. 2.24–2.28, identified from the
     benchmark's black-box device, for context only);
4. (``--noise``) robustness: parameter errors and ε when the constant-voltage tests
   carry Gaussian measurement noise;
5. (``--figures DIR``) one figure of each kind, re-encoded small for the docs.

Run: ``python benchmarks/identification_validation.py [--records DIR] [--noise]
[--figures docs/figures/identification]`` (about 15 s, 40 s with ``--noise``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mr_isolation_env.plant import damper as D
from mr_isolation_env import identification as I

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_RECORDS = ROOT.parent / "shared" / "benchmark" / "records"
ORIENTATIONS = ("FP-x/FN-y", "FP-y/FN-x")
DIRECTIONS = {"x": slice(0, 8), "y": slice(8, 16)}
PARAMS = ("kappa_x", "kappa_xdot", "kappa_w", "rho", "n", "sigma")
#: figure used for the force comparison: record, orientation, device, time window (s)
FIG_RECORD, FIG_ORIENTATION, FIG_DEVICE, FIG_WINDOW = "Kobe", "FP-x/FN-y", 0, (2.0, 17.0)
FIG_DPI, LIBRARY_DPI = 90, 110


# ----------------------------------------------------------------------------- runs
def controlled_runs(records_dir: Path, orientations=ORIENTATIONS) -> dict:
    """{(record, orientation): ResponseHistory} under the hierarchical controller."""
    from baselines import Hierarchical
    from mr_isolation_env.envs.env import MRBaseIsolationEnv
    from mr_isolation_env.ground_motions import load_suite
    from mr_isolation_env.sim.simulation import simulate_batch

    env = MRBaseIsolationEnv({"structure": "benchmark", "records_dir": str(records_dir)})
    pol = Hierarchical.from_env(env)
    records = load_suite("benchmark", records_dir)
    out = {}
    for o in orientations:
        hs = simulate_batch(env.building, [r.components(o) for r in records], pol.act,
                            labels=[r.name for r in records])
        out.update({(r.name, o): h for r, h in zip(records, hs)})
    return out


def device_forces(model, h) -> np.ndarray:
    """(N, 16) resisting force of ``model`` under each device's recorded history."""
    f = np.empty(h["stroke"].shape)
    for j in range(f.shape[1]):
        f[:, j] = I.model_force(model, h["stroke"][:, j], h["stroke_vel"][:, j], h.voltage[:, j],
                                h.dt)
    return f


def _eps(ref, f, sl) -> float:
    return I.validation_error(ref[:, sl].ravel(), f[:, sl].ravel())


def epsilon_table(runs: dict, models: dict) -> pd.DataFrame:
    """One row per (record, orientation, direction) with ε of every comparison."""
    rows = []
    for (name, o), h in runs.items():
        ref = -np.asarray(h["force"])
        f = {k: device_forces(m, h) for k, m in models.items()}
        for d, sl in DIRECTIONS.items():
            rows.append({
                "record": name, "orientation": o, "dir": d,
                "floor": _eps(ref, f["model"], sl),
                "extended": _eps(ref, f["extended"], sl),
                "two_term": _eps(ref, f["two_term"], sl),
                "ext|model": _eps(f["model"], f["extended"], sl),
                "2t|model": _eps(f["model"], f["two_term"], sl),
                "thesis_2t": _eps(ref, f["thesis_two_term"], sl),
                "_num": {k: float(np.abs(ref[:, sl] - f[k][:, sl]).sum()) for k in f},
                "_den": float(np.abs(ref[:, sl]).sum()),
            })
    df = pd.DataFrame(rows)
    df["ratio"] = df["two_term"] / df["extended"]
    return df


def pooled(df: pd.DataFrame, by) -> pd.DataFrame:
    """ε pooled (Σ|error| / Σ|reference|) over the rows of each group."""
    out = []
    for key, g in df.groupby(by, sort=False):
        den = g["_den"].sum()
        num = {k: sum(n[k] for n in g["_num"]) for k in g["_num"].iloc[0]}
        row = dict(zip(by, key if isinstance(key, tuple) else (key,)))
        row.update({"floor": num["model"] / den, "extended": num["extended"] / den,
                    "two_term": num["two_term"] / den, "thesis_2t": num["thesis_two_term"] / den})
        row["ratio"] = row["two_term"] / row["extended"]
        out.append(row)
    return pd.DataFrame(out)


# ----------------------------------------------------------------------------- printing
def pct(x: float, digits: int = 3) -> str:
    return f"{100 * x:.{digits}f}"


def md_table(headers, rows) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---:" for _ in headers) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def print_sweep(sweep: pd.DataFrame) -> None:
    table = I.thesis_table_2_3()
    model = D.voltage_functions(sweep["v"].to_numpy())
    dev = I.compare_with_table(sweep)
    print("## Identified parameters vs thesis Table 2.3 (identified / Table 2.3)\n")
    rows = []
    for i, r in sweep.iterrows():
        t = table.iloc[i]
        rows.append([f"{r['v']:.2f}", f"{r['kappa_x']:.3f} / {t['kappa_x']:.0f}",
                     f"{r['kappa_xdot']:.3f} / {t['kappa_xdot']:.3f}",
                     f"{r['kappa_w']:.3f} / {t['kappa_w']:.3f}", f"{r['rho']:.2f} / {t['rho']:.2f}",
                     f"{r['n']:.4f} / {t['n']:.4f}", f"{r['sigma']:.4f} / {t['sigma']:.4f}"])
    print(md_table(["v", "κ_x (kN/m)", "κ_ẋ (kN·s/m)", "κ_w (kN)", "ρ (1/m)", "n", "σ"], rows))
    print("\nLargest |relative deviation| per column (Table 2.3 misprint κ_ẋ(0.55) skipped; "
          "'model' = the package's §2 voltage functions, Table 2.4):\n")
    rows = []
    for k in PARAMS:
        e_model = np.abs(sweep[k].to_numpy() / np.asarray(model[k]) - 1.0)
        e_tab = np.abs(dev[k].to_numpy())
        rows.append([k, f"{np.max(e_model):.2e}", f"{sweep['v'][int(np.argmax(e_model))]:.2f}",
                     f"{np.nanmax(e_tab):.2e}", f"{dev['v'][int(np.nanargmax(e_tab))]:.2f}"])
    print(md_table(["parameter", "max vs model", "at v", "max vs Table 2.3", "at v"], rows))
    print()


def print_fit(params: D.DamperParameters, sweep: pd.DataFrame) -> None:
    print("## Re-fitted voltage functions vs thesis Table 2.4\n")
    fitted, thesis = params.as_dict(), D.DamperParameters.thesis().as_dict()
    rows = [[k, f"{fitted[k]:.6g}", f"{thesis[k]:.6g}"] for k in D.PARAMETER_NAMES]
    print(md_table(["coefficient", "re-fitted", "Table 2.4"], rows))
    res = I.fit_residuals(sweep, params)
    vv = np.linspace(0.0, 1.0, 1001)
    a, b = D.voltage_functions(vv, params), D.voltage_functions(vv)
    print("\nLargest |fit/identified − 1| on the sweep, and |fitted/Table-2.4 function − 1| on "
          "a 0.001 grid of [0, 1]:\n")
    rows = [[k, f"{np.max(np.abs(res[k])):.2e}",
             f"{np.max(np.abs(np.asarray(a[k]) / np.asarray(b[k]) - 1.0)):.2e}"] for k in PARAMS]
    print(md_table(["parameter", "fit residual", "vs Table 2.4 function"], rows))
    print()


def print_epsilon(df: pd.DataFrame) -> None:
    print("## ε (eq. 2.22) under the hierarchical controller, % (pooled over the direction's "
          "8 devices)\n")
    cols = ["floor", "extended", "two_term", "ratio", "ext|model", "2t|model", "thesis_2t"]
    rows = [[r["record"], r["orientation"], r["dir"]]
            + [f"{r[c]:.0f}" if c == "ratio" else pct(r[c], 3 if c in ("floor", "extended",
                                                                     "ext|model") else 2)
               for c in cols] for _, r in df.iterrows()]
    print(md_table(["record", "orientation", "dir", "floor", "extended", "two-term", "ratio",
                    "ext\\|model", "2t\\|model", "thesis 2t"], rows))
    print("\nPooled over the seven records:\n")
    p = pooled(df, ["orientation", "dir"])
    rows = [[r["orientation"], r["dir"], pct(r["floor"]), pct(r["extended"]),
             pct(r["two_term"], 2), f"{r['ratio']:.0f}", pct(r["thesis_2t"], 2)]
            for _, r in p.iterrows()]
    print(md_table(["orientation", "dir", "floor", "extended", "two-term", "ratio", "thesis 2t"],
                   rows))
    worst = df.loc[df["extended"].idxmax()]
    print(f"\nLargest extended ε: {pct(worst['extended'])} % ({worst['record']}, "
          f"{worst['orientation']}, {worst['dir']}); acceptance < 2 %: "
          f"{'PASS' if df['extended'].max() < 0.02 else 'FAIL'}; two-term worse everywhere: "
          f"{'yes' if (df['two_term'] > df['extended']).all() else 'NO'}\n")


def noise_study(runs: dict, levels=(0.01, 0.02, 0.03), seeds=(11, 12, 13)) -> None:
    print("## Robustness to measurement noise\n")
    print("Gaussian noise of RMS level × RMS(channel) on displacement, velocity and force of "
          "every constant-voltage test (20 Hz zero-phase prefilter and widened derivative "
          "window, the defaults when noise > 0). Max |identified/model − 1| over the 21 "
          "voltages, % ; ε (%) of the re-fitted models on the FP-x/FN-y runs, pooled over all "
          "records and devices.\n")
    sub = {k: h for k, h in runs.items() if k[1] == "FP-x/FN-y"}
    ref = {k: -np.asarray(h["force"]) for k, h in sub.items()}
    den = sum(float(np.abs(r).sum()) for r in ref.values())

    def eps(model):
        return sum(float(np.abs(ref[k] - device_forces(model, h)).sum())
                   for k, h in sub.items()) / den

    rows = []
    for lev in levels:
        for seed in seeds:
            s = I.identify_sweep(noise=lev, seed=seed)
            e = {k: np.max(np.abs(s[k].to_numpy() / np.asarray(D.voltage_functions(
                s["v"].to_numpy())[k]) - 1.0)) for k in PARAMS}
            try:
                e_ext = pct(eps(I.fit_voltage_functions(s)), 2)
            except ValueError as exc:
                e_ext = f"fit fails ({exc})"[:40]
            try:
                e_two = pct(eps(I.fit_two_term(I.identify_sweep(noise=lev, seed=seed,
                                                                 model="two_term"))), 2)
            except ValueError as exc:
                e_two = "fails: " + ("σ(v) < ½" if "σ(v) < 1/2" in str(exc) else
                                     str(exc).split(":")[0])
            rows.append([f"{100 * lev:.0f} %", seed] + [pct(e[k], 2) for k in PARAMS]
                        + [e_ext, e_two])
    print(md_table(["noise", "seed", "κ_x", "κ_ẋ", "κ_w", "ρ", "n", "σ", "ε extended",
                    "ε two-term"], rows))
    print()
    for lev in (0.04, 0.05):
        try:
            I.identify_sweep(noise=lev, seed=11)
            print(f"- {100 * lev:.0f} % noise (seed 11): identification succeeds")
        except ValueError as exc:
            print(f"- {100 * lev:.0f} % noise (seed 11): refused — {exc}")
    print()


# ----------------------------------------------------------------------------- figures
def _shrink(src: Path, dst: Path) -> int:
    """Re-encode a library PNG (saved at LIBRARY_DPI) at FIG_DPI with a 256-colour palette."""
    from PIL import Image

    with Image.open(src) as im:
        im = im.convert("RGB")
        f = FIG_DPI / LIBRARY_DPI
        im = im.resize((round(im.width * f), round(im.height * f)), Image.LANCZOS)
        im = im.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        dst.parent.mkdir(parents=True, exist_ok=True)
        im.save(dst, optimize=True)
    return dst.stat().st_size


def make_figures(folder: Path, sweep, params, models, runs) -> None:
    h = runs[FIG_RECORD, FIG_ORIENTATION]
    j = FIG_DEVICE
    ref = -np.asarray(h["force"][:, j])
    f_ext = device_forces(models["extended"], h)[:, j]
    f_two = device_forces(models["two_term"], h)[:, j]
    t = np.arange(len(ref)) * h.dt
    w = (t >= FIG_WINDOW[0]) & (t <= FIG_WINDOW[1])
    forces = {f"extended, re-fitted (ε = {pct(I.validation_error(ref, f_ext), 3)} %)": f_ext[w],
              f"two-term, re-fitted (ε = {pct(I.validation_error(ref, f_two), 2)} %)": f_two[w]}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        made = [I.plot_identification_steps(I.run_identification(0.0), tmp),
                I.plot_parameters(sweep, tmp, params)]
        made += I.plot_force_comparison(t[w], h["stroke"][w, j], h["stroke_vel"][w, j], ref[w],
                                        forces, tmp, prefix=f"hierarchical_{FIG_RECORD.lower()}")
        print("## Figures\n")
        print(f"Force comparison: {FIG_RECORD} ({FIG_ORIENTATION}), device {j} (x), "
              f"t = {FIG_WINDOW[0]}–{FIG_WINDOW[1]} s shown, ε over the whole record.\n")
        for p in made:
            size = _shrink(p, folder / p.name)
            print(f"- {folder / p.name} ({size / 1024:.0f} kB)")
    print()


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", type=Path, default=DEFAULT_RECORDS,
                    help="folder with the seven benchmark records")
    ap.add_argument("--noise", action="store_true", help="also run the measurement-noise study")
    ap.add_argument("--figures", type=Path, default=None,
                    help="write one figure of each kind to this folder")
    args = ap.parse_args(argv)
    if not args.records.is_dir():
        print(f"benchmark records not found at {args.records}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    sweep = I.identify_sweep()
    sweep2 = I.identify_sweep(model="two_term")
    params = I.fit_voltage_functions(sweep)
    models = {"model": D.DamperParameters.thesis(), "extended": params,
              "two_term": I.fit_two_term(sweep2), "thesis_two_term": I.THESIS_TWO_TERM}
    print_sweep(sweep)
    print_fit(params, sweep)
    runs = controlled_runs(args.records)
    df = epsilon_table(runs, models)
    print_epsilon(df)
    if args.noise:
        noise_study(runs)
    if args.figures is not None:
        make_figures(args.figures, sweep, params, models, runs)
    print(f"(run time {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
