"""Published identification results of the thesis (Bahar 2009, §2.6.2 Table 2.3)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .procedure import RECORD_COLUMNS

# v, κ_x (kN/m), κ_ẋ (kN·s/m), κ_w (kN), ρ (1/m), n, σ — thesis Table 2.3 verbatim.
# The κ_ẋ entry 205.25 at v = 0.55 is a misprint: the column is linear with step
# 14.60 per 0.05 V (235.64 → 264.84 around it), i.e. ≈ 250.24 (see TABLE_2_3_MISPRINTS).
_TABLE_2_3 = np.array([
    [0.00, 207, 89.643, 54.652, 644.92, 1.4557, 0.7733],
    [0.05, 207, 104.24, 125.97, 647.34, 1.4436, 0.7674],
    [0.10, 207, 118.84, 214.49, 648.11, 1.4398, 0.7656],
    [0.15, 207, 133.44, 313.47, 648.45, 1.4381, 0.7648],
    [0.20, 207, 148.04, 416.96, 648.64, 1.4372, 0.7643],
    [0.25, 207, 162.64, 519.87, 648.75, 1.4366, 0.7641],
    [0.30, 207, 177.24, 617.94, 648.82, 1.4362, 0.7639],
    [0.35, 207, 191.84, 707.73, 648.87, 1.4360, 0.7638],
    [0.40, 207, 206.44, 786.63, 648.90, 1.4358, 0.7637],
    [0.45, 207, 221.04, 852.86, 648.92, 1.4357, 0.7636],
    [0.50, 207, 235.64, 905.48, 648.94, 1.4357, 0.7636],
    [0.55, 207, 205.25, 944.37, 648.95, 1.4356, 0.7636],
    [0.60, 207, 264.84, 970.24, 648.96, 1.4356, 0.7636],
    [0.65, 207, 279.44, 984.64, 648.96, 1.4355, 0.7636],
    [0.70, 207, 294.04, 989.94, 648.96, 1.4355, 0.7636],
    [0.75, 207, 308.64, 989.34, 648.96, 1.4355, 0.7636],
    [0.80, 207, 323.24, 986.89, 648.96, 1.4355, 0.7636],
    [0.85, 207, 337.84, 987.43, 648.96, 1.4355, 0.7636],
    [0.90, 207, 352.44, 996.67, 648.96, 1.4355, 0.7638],
    [0.95, 207, 367.04, 1021.1, 648.96, 1.4355, 0.7636],
    [1.00, 207, 381.64, 1068.2, 648.98, 1.4355, 0.7635],
])
#: (v, column) entries of Table 2.3 known to be misprinted
TABLE_2_3_MISPRINTS = {(0.55, "kappa_xdot")}


def thesis_table_2_3() -> pd.DataFrame:
    """Thesis Table 2.3 as a DataFrame with the identification columns."""
    return pd.DataFrame(_TABLE_2_3.copy(), columns=list(RECORD_COLUMNS))


def compare_with_table(sweep: pd.DataFrame, skip_misprints: bool = True) -> pd.DataFrame:
    """Relative deviation sweep/Table 2.3 − 1 at the voltages both contain (NaN for misprints)."""
    ref = thesis_table_2_3()
    s = sweep.copy()
    s["v"] = np.round(s["v"].astype(float), 6)
    ref["v"] = np.round(ref["v"], 6)
    m = s.merge(ref, on="v", suffixes=("", "_thesis"))
    out = pd.DataFrame({"v": m["v"]})
    for c in RECORD_COLUMNS[1:]:
        out[c] = m[c] / m[c + "_thesis"] - 1.0
        if skip_misprints:
            for v, col in TABLE_2_3_MISPRINTS:
                if col == c:
                    out.loc[np.isclose(out["v"], v), c] = np.nan
    return out
