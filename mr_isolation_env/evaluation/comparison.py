"""Honest comparison of an agent's seeds with the scripted controllers (CityLearn-style:
scores normalised by the uncontrolled building, on data unseen in training).

Input: the tidy J table of :func:`.harness.evaluate` holding one row per (case, policy),
where an agent's seeds are separate policies (``"ppo/s0"``, ``"ppo/s1"``, …) grouped by
``groups`` = {agent name: [policy names of its seeds]}.

* :func:`seed_summary` — per J, the mean over seeds of the mean over cases, with a 95 %
  bootstrap interval that resamples seeds and cases (two-level percentile bootstrap,
  ``n_boot`` draws, fixed RNG seed, so the same table gives the same interval);
* :func:`paired_comparison` — per J and scripted controller, the mean over cases of
  (agent − controller), the agent averaged over its seeds in each case, with a 95 %
  bootstrap interval over cases and the number of cases the agent is better (lower).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from ..criteria.indices import J_NAMES


def _case_matrix(df: pd.DataFrame, policy: str) -> np.ndarray:
    """(cases, 9) J of one policy, cases in (record, orientation) order."""
    sub = df[df["policy"] == policy].sort_values(["orientation", "record"])
    if sub.empty:
        raise ValueError(f"no rows of policy {policy!r} in the table")
    return sub[list(J_NAMES)].to_numpy(dtype=float)


def seed_summary(df: pd.DataFrame, groups: Mapping[str, Sequence[str]], n_boot: int = 2000,
                 seed: int = 0) -> pd.DataFrame:
    """Rows (agent, statistic ∈ mean/low/high), columns J1–J9 (see module docstring)."""
    rng = np.random.default_rng(seed)
    rows = []
    for name, members in groups.items():
        X = np.stack([_case_matrix(df, m) for m in members])  # (seeds, cases, 9)
        S, C = X.shape[:2]
        mean = X.mean(axis=(0, 1))
        boot = np.empty((n_boot, X.shape[2]))
        for b in range(n_boot):
            s = rng.integers(S, size=S)
            c = rng.integers(C, size=C)
            boot[b] = X[s][:, c].mean(axis=(0, 1))
        lo, hi = np.percentile(boot, [2.5, 97.5], axis=0)
        for stat, v in (("mean", mean), ("low", lo), ("high", hi)):
            rows.append({"agent": name, "seeds": S, "statistic": stat, **dict(zip(J_NAMES, v))})
    return pd.DataFrame(rows)


def paired_comparison(df: pd.DataFrame, groups: Mapping[str, Sequence[str]],
                      controllers: Sequence[str], n_boot: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Rows (agent, controller, J), columns mean_diff/low/high/wins/cases (agent − controller)."""
    rng = np.random.default_rng(seed)
    rows = []
    for name, members in groups.items():
        A = np.stack([_case_matrix(df, m) for m in members]).mean(axis=0)  # (cases, 9)
        for ctrl in controllers:
            D = A - _case_matrix(df, ctrl)
            C = D.shape[0]
            idx = rng.integers(C, size=(n_boot, C))
            boot = D[idx].mean(axis=1)
            lo, hi = np.percentile(boot, [2.5, 97.5], axis=0)
            for j, jn in enumerate(J_NAMES):
                rows.append({"agent": name, "controller": ctrl, "J": jn,
                             "mean_diff": float(D[:, j].mean()), "low": float(lo[j]),
                             "high": float(hi[j]), "wins": int(np.sum(D[:, j] < 0)), "cases": C})
    return pd.DataFrame(rows)


def summary_markdown(summary: pd.DataFrame, df: pd.DataFrame, controllers: Sequence[str]) -> str:
    """One table: the scripted controllers' mean J over cases and each agent's mean [95 %]."""
    head = "| Policy | " + " | ".join(J_NAMES) + " |\n|---|" + "---:|" * len(J_NAMES)
    lines = [head]
    for ctrl in controllers:
        m = _case_matrix(df, ctrl).mean(axis=0)
        lines.append(f"| {ctrl} | " + " | ".join(f"{v:.3f}" for v in m) + " |")
    for name, g in summary.groupby("agent", sort=False):
        st = g.set_index("statistic")
        cells = [f"{st.loc['mean', j]:.3f} [{st.loc['low', j]:.3f}, {st.loc['high', j]:.3f}]"
                 for j in J_NAMES]
        lines.append(f"| {name} ({int(st['seeds'].iloc[0])} seeds) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
