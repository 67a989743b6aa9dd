"""How close the four scripted controllers come to the thesis's Table 5.1 (``mr-isolation fidelity``).

The reference is A. Bahar's 2009 thesis, §5.3, Table 5.1: J1–J9 (SPEC §6, dimensionless)
of passive-on (``P-On``), passive-off (``P-Off``), the clipped-optimal controller of its
reference [27] (``Clip.``) and the proposed hierarchical controller (``Prop.``) on the
seven benchmark records at full intensity, orientation FP-x/FN-y, printed to two
decimals. The table ships as package data (``thesis_table_5_1.json`` beside this module,
record -> case -> [J1..J9]); see ``docs/fidelity.md`` for its provenance.

For one controller, with ΔJ_{q,j} = J_{q,j}(here) − J_{q,j}(thesis) over the records q and
criteria j:

* mean |ΔJ| = (1 / (N_q·9)) Σ_q Σ_j |ΔJ_{q,j}|   (the issue's fidelity figure);
* signed mean per J  = (1 / N_q) Σ_q ΔJ_{q,j}     (a bias: > 0 means worse than the thesis
  for J1–J8, more dissipation for J9).

The thesis rounds to 0.01, so a figure below ~0.003 cannot be resolved.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..criteria.indices import J_NAMES

#: orientation of Table 5.1 (the other one, Table 5.2, is kept back as a check)
TABLE_ORIENTATION = "FP-x/FN-y"
#: thesis case label -> the package's policy name
THESIS_CASES: dict[str, str] = {"P-On": "passive-on", "P-Off": "passive-off",
                                "Clip.": "clipped-optimal", "Prop.": "hierarchical"}
#: variants compared with the same thesis case as the controller they vary
ALIASES: dict[str, str] = {"hierarchical-relative": "hierarchical"}
#: the controllers in the order the report lists them
CONTROLLERS = ("passive-off", "passive-on", "hierarchical", "clipped-optimal")

Factory = Callable[[Any], Any]


def _key(name: str) -> str:
    """Record names compared without case and punctuation (``Ji-Ji`` = ``Jiji``)."""
    return re.sub(r"[^a-z0-9]", "", name.lower())


@lru_cache(maxsize=1)
def _raw_table() -> dict:
    text = resources.files(__package__).joinpath("thesis_table_5_1.json").read_text("utf-8")
    return json.loads(text)


def thesis_table() -> pd.DataFrame:
    """Table 5.1 as a tidy DataFrame: columns ``record``, ``policy``, J1..J9 (dimensionless).

    ``record`` is the thesis's spelling (``Jiji``); ``policy`` the package's name
    (:data:`THESIS_CASES`).
    """
    raw = _raw_table()
    if raw.get("orientation") != TABLE_ORIENTATION:
        raise ValueError(f"thesis table orientation {raw.get('orientation')!r}, "
                         f"expected {TABLE_ORIENTATION!r}")
    rows = []
    for record, cases in raw["J"].items():
        for case, values in cases.items():
            if len(values) != len(J_NAMES):
                raise ValueError(f"thesis table {record}/{case}: {len(values)} values, expected 9")
            rows.append({"record": record, "policy": THESIS_CASES[case],
                         **dict(zip(J_NAMES, map(float, values)))})
    return pd.DataFrame(rows, columns=["record", "policy", *J_NAMES])


@dataclass(frozen=True)
class Fidelity:
    """The comparison of one J table with Table 5.1.

    ``pairs``: one row per (policy, record, source) with J1..J9, ``source`` ∈ {``here``,
    ``thesis``}; ``delta``: ΔJ = here − thesis per (policy, record); ``summary``: per
    policy the mean |ΔJ| (column ``mean_abs``) and the signed mean per J (J1..J9).
    """

    pairs: pd.DataFrame
    delta: pd.DataFrame
    summary: pd.DataFrame

    def mean_abs(self, policy: str) -> float:
        """Mean |ΔJ| of ``policy`` over its records and the 9 criteria."""
        if policy not in self.summary.index:
            raise ValueError(f"policy {policy!r} not in the comparison; have {list(self.summary.index)}")
        return float(self.summary.loc[policy, "mean_abs"])

    def signed(self, policy: str) -> pd.Series:
        """Signed mean ΔJ per criterion (J1..J9) of ``policy``."""
        if policy not in self.summary.index:
            raise ValueError(f"policy {policy!r} not in the comparison; have {list(self.summary.index)}")
        return self.summary.loc[policy, list(J_NAMES)].astype(float)


def compare(df: pd.DataFrame, policies: Sequence[str] | None = None) -> Fidelity:
    """Compare an :func:`~.harness.evaluate` table with Table 5.1.

    Only the rows of orientation FP-x/FN-y and of policies named in Table 5.1 (or in
    ``policies``) are used; a variant is compared with its controller's case when its name
    is in :data:`ALIASES` or starts with the controller's name and ``@``
    (``"hierarchical@zeta5000"`` is compared with ``Prop.``). Raises ``ValueError`` if no row can be matched.
    """
    ref = thesis_table()
    ref_by = {(p, _key(r)): row for (p, r), row in
              zip(zip(ref["policy"], ref["record"]), ref[list(J_NAMES)].to_numpy())}
    thesis_name = {_key(r): r for r in ref["record"]}
    part = df[df["orientation"] == TABLE_ORIENTATION]
    if policies is not None:
        part = part[part["policy"].isin(list(policies))]
    pairs, deltas = [], []
    for _, row in part.iterrows():
        case = str(row["policy"]).split("@", 1)[0]
        case = ALIASES.get(case, case)
        k = (case, _key(str(row["record"])))
        if k not in ref_by:
            continue
        here = row[list(J_NAMES)].to_numpy(dtype=float)
        there = ref_by[k]
        rec = thesis_name[k[1]]
        pairs.append({"policy": row["policy"], "record": rec, "source": "here",
                      **dict(zip(J_NAMES, here))})
        pairs.append({"policy": row["policy"], "record": rec, "source": "thesis",
                      **dict(zip(J_NAMES, there))})
        deltas.append({"policy": row["policy"], "record": rec, **dict(zip(J_NAMES, here - there))})
    if not deltas:
        raise ValueError("no row of the J table matches Table 5.1 (orientation "
                         f"{TABLE_ORIENTATION}, policies {sorted(set(THESIS_CASES.values()))})")
    delta = pd.DataFrame(deltas, columns=["policy", "record", *J_NAMES])
    g = delta.groupby("policy", sort=False)
    summary = g[list(J_NAMES)].mean()
    summary.insert(0, "mean_abs", g[list(J_NAMES)].apply(lambda d: float(np.abs(d.to_numpy()).mean())))
    summary.insert(1, "n_records", g.size())
    return Fidelity(pd.DataFrame(pairs), delta, summary)


def run(policies: Mapping[str, Factory], records_dir: str | os.PathLike | None = None,
        structure: str | os.PathLike | None = None, progress: Callable[[int], None] | None = None
        ) -> tuple[pd.DataFrame, Fidelity]:
    """Evaluate controllers on the benchmark suite (FP-x/FN-y) and compare with Table 5.1.

    ``policies``: name -> factory (env -> policy), names as in :data:`THESIS_CASES`
    (variants ``"hierarchical@..."`` are compared with the same case); the evaluation
    wing takes factories, never names — ``mr-isolation fidelity`` resolves them.
    ``records_dir``/``structure``: as :func:`~.harness.evaluate` (``None``: the package's
    defaults). Returns the J table and its :class:`Fidelity`.
    """
    from .harness import evaluate

    if not policies:
        raise ValueError("policies must name at least one controller factory")
    kwargs: dict[str, Any] = {"orientations": (TABLE_ORIENTATION,), "progress": progress}
    if records_dir is not None:
        kwargs["records_dir"] = records_dir
    if structure is not None:
        kwargs["structure"] = structure
    df = evaluate(dict(policies), **kwargs)
    return df, compare(df)


# ---------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------
def render_summary(fid: Fidelity) -> str:
    """Markdown: per controller the mean |ΔJ| and the signed mean ΔJ per criterion."""
    lines = ["| controller | records | mean abs dJ | " + " | ".join(f"dJ{j[1:]}" for j in J_NAMES) + " |",
             "|---|---:|---:|" + "---:|" * len(J_NAMES)]
    for p, r in fid.summary.iterrows():
        lines.append(f"| {p} | {int(r['n_records'])} | {r['mean_abs']:.3f} | "
                     + " | ".join(f"{r[j]:+.3f}" for j in J_NAMES) + " |")
    return "\n".join(lines)


def render_side_by_side(fid: Fidelity) -> str:
    """Markdown: per record and controller the J's here and in the thesis (two rows)."""
    lines = ["| Earthq. | controller | source | " + " | ".join(J_NAMES) + " |",
             "|---|---|---|" + "---:|" * len(J_NAMES)]
    rec_order = {r: i for i, r in enumerate(dict.fromkeys(thesis_table()["record"]))}
    pol_order = {p: i for i, p in enumerate(dict.fromkeys(fid.pairs["policy"]))}
    src_order = {"here": 0, "thesis": 1}
    p = fid.pairs.sort_values(by=["record", "policy", "source"], key=lambda s: s.map(
        {"record": rec_order, "policy": pol_order, "source": src_order}[s.name]), kind="stable")
    prev = None
    for _, r in p.iterrows():
        lab = r["record"] if r["record"] != prev else ""
        prev = r["record"]
        cells = [f"{r[j]:.3f}" if r["source"] == "here" else f"{r[j]:.2f}" for j in J_NAMES]
        lines.append(f"| {lab} | {r['policy']} | {r['source']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_report(df: pd.DataFrame, fid: Fidelity) -> str:
    """The whole report: summary, then the side-by-side table."""
    return ("Fidelity against Table 5.1 of the thesis (FP-x/FN-y); dJ = here - thesis.\n\n"
            + render_summary(fid) + "\n\n" + render_side_by_side(fid)
            + f"\n\nStructure: {df.attrs.get('structure', '?')}.\n")
