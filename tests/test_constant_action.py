"""The best-constant-action control of issue #18 (agents/sb3/constant.py)."""
from __future__ import annotations

import numpy as np
import pytest

from agents.sb3.constant import constant_grid, form_name, grid_points
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.evaluation.harness import evaluate
from mr_isolation_env.policy_names import policy_factory

SHORT_VAL = ["Gazli, USSR / Karakyr"]
FORM = "blend:hierarchical+agent:cmaes"


def test_grid_is_the_product_for_two_values_and_the_diagonal_beyond():
    pts, kind = grid_points(FORM, [0, 0.5, 1])
    assert kind == "product" and len(pts) == 9 and (0.0, 1.0) in pts and (1.0, 0.0) in pts
    pts, kind = grid_points("blend:hierarchical+agent:cmaes@0/0/0/0/0/0/0/0", [0, 1])
    assert kind == "diagonal" and pts == [(0.0,) * 8, (1.0,) * 8]
    pts, kind = grid_points("residual:hierarchical", [-0.1, 0.1])
    assert kind == "product" and pts == [(-0.1,), (0.1,)]
    assert form_name(FORM, (0.25, 0.75)) == "blend:hierarchical+agent:cmaes@0.25/0.75"
    assert form_name(FORM + "@0.5", (1, 0)) == "blend:hierarchical+agent:cmaes@1/0"


def test_grid_points_score_what_the_harness_gives_their_names():
    res = constant_grid(FORM, [0.0, 1.0], records=SHORT_VAL, weights={"J3": 1, "J4": 1, "J5": 1})
    assert len(res["points"]) == 4 and res["cases"] == 2
    names = {p["name"]: p for p in res["points"]}
    # the corners are the two policies themselves; a mixed corner is a blend name
    checks = {"hierarchical": names[f"{FORM}@0/0"], "agent:cmaes": names[f"{FORM}@1/1"],
              f"{FORM}@1/0": names[f"{FORM}@1/0"]}
    df = evaluate({n: policy_factory(n) for n in checks}, suite="out-of-sample-val", records=SHORT_VAL)
    for n, p in checks.items():
        means = df[df.policy == n][list(J_NAMES)].mean()
        for j in J_NAMES:
            assert p["J"][j] == pytest.approx(means[j], abs=1e-9), (n, j)
        assert p["score"] == pytest.approx(means["J3"] + means["J4"] + means["J5"], abs=1e-9)
    assert res["best"]["score"] == min(p["score"] for p in res["points"])
    # the two directions matter separately: x-only and y-only blends differ from both corners
    assert names[f"{FORM}@1/0"]["J"]["J3"] != names[f"{FORM}@0/0"]["J"]["J3"]
    assert names[f"{FORM}@1/0"]["J"]["J3"] != names[f"{FORM}@1/1"]["J"]["J3"]


@pytest.mark.parametrize("kwargs, match", [
    ({"suite": "benchmark"}, "test records"),
    ({"weights": {"J10": 1}}, "unknown index"),
    ({"chunk": 0}, "chunk"),
])
def test_bad_requests_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        constant_grid(FORM, [0.0], **kwargs)


def test_a_name_that_is_not_a_form_is_refused():
    with pytest.raises(ValueError, match="not an action form"):
        grid_points("hierarchical", [0.0])
