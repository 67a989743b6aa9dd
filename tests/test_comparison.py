"""Seed summaries and paired comparisons (mr_isolation_env.evaluation.comparison)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.evaluation.comparison import paired_comparison, seed_summary, summary_markdown


def _table(rng):
    rows = []
    base = rng.uniform(0.4, 1.2, (14, 9))
    for c in range(14):
        rec, o = f"r{c % 7}", ("FP-x/FN-y", "FP-y/FN-x")[c // 7]
        rows.append({"record": rec, "orientation": o, "policy": "ctrl", **dict(zip(J_NAMES, base[c]))})
        for s in range(3):  # each seed 0.1 better than ctrl, with seed noise of ±0.01
            J = base[c] - 0.1 + rng.normal(0, 0.01, 9)
            rows.append({"record": rec, "orientation": o, "policy": f"a/s{s}", **dict(zip(J_NAMES, J))})
    return pd.DataFrame(rows)


def test_summary_and_paired_differences():
    df = _table(np.random.default_rng(0))
    groups = {"a": ["a/s0", "a/s1", "a/s2"]}
    s = seed_summary(df, groups)
    st = s.set_index("statistic")
    agent_mean = df[df.policy.str.startswith("a/")][list(J_NAMES)].mean()
    np.testing.assert_allclose(st.loc["mean", list(J_NAMES)].to_numpy(float), agent_mean.to_numpy(), rtol=1e-12)
    assert np.all(st.loc["low", list(J_NAMES)].to_numpy(float) < agent_mean.to_numpy())
    assert np.all(st.loc["high", list(J_NAMES)].to_numpy(float) > agent_mean.to_numpy())
    p = paired_comparison(df, groups, ["ctrl"])
    assert len(p) == 9 and set(p["wins"]) == {14}
    assert np.all(np.abs(p["mean_diff"] + 0.1) < 0.01)
    assert np.all(p["high"] < 0)  # the interval excludes "no difference"
    text = summary_markdown(s, df, ["ctrl"])
    assert "| a (3 seeds) |" in text and "| ctrl |" in text
    # same table, same interval (fixed bootstrap RNG)
    pd.testing.assert_frame_equal(s, seed_summary(df, groups))


def test_missing_policy_is_a_clear_error():
    df = _table(np.random.default_rng(1))
    with pytest.raises(ValueError, match="nope"):
        seed_summary(df, {"a": ["nope"]})
