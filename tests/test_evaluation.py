"""Evaluation harness (SPEC §6, thesis Tables 5.1/5.2): evaluate, render, write_atomic."""

from __future__ import annotations

import io
import json
import os
import re
import stat

import numpy as np
import pandas as pd
import pytest

from baselines import ClippedOptimal, Hierarchical, PassiveOff, PassiveOn
from mr_isolation_env.criteria.indices import J_NAMES, criteria
from mr_isolation_env.envs.env import MRBaseIsolationEnv
from mr_isolation_env.evaluation.harness import COLUMNS, evaluate, render, write_atomic
from mr_isolation_env.ground_motions import get_record
from mr_isolation_env.sim.simulation import simulate, uncontrolled_response

HEADER = ["record", "orientation", "policy", "stand_in", *[f"J{i}" for i in range(1, 10)]]
RECS = ["El Centro", "Rinaldi"]
ORIENTS = ("FP-x/FN-y", "FP-y/FN-x")
POLICIES = {"hierarchical": Hierarchical.from_env, "passive-on": PassiveOn.from_env,
            "clipped-optimal": ClippedOptimal.from_env,
            # the independent implementation's controller: relative velocity, ζ = 4000 kN
            "hierarchical-relative": lambda env: Hierarchical.from_env(env, velocity="relative",
                                                                       zeta=4000.0)}


@pytest.fixture(scope="module")
def df(records_dir):
    return evaluate(POLICIES, records_dir=records_dir, structure="benchmark", records=RECS,
                    orientations=ORIENTS)


def test_shape_and_columns(df):
    assert tuple(COLUMNS) == tuple(HEADER)
    assert list(df.columns[:13]) == HEADER
    assert len(df) == len(RECS) * len(ORIENTS) * len(POLICIES)
    cases = set(zip(df["record"], df["orientation"], df["policy"]))
    assert cases == {(r, o, p) for r in RECS for o in ORIENTS for p in POLICIES}
    assert not df["stand_in"].any()  # the benchmark's own files
    assert np.all(np.isfinite(df[list(J_NAMES)].to_numpy()))
    assert "benchmark's matrices" in df.attrs["structure"]
    assert df.attrs["footnotes"] == {}


@pytest.mark.parametrize("policy, cls, record, orientation", [
    ("hierarchical", Hierarchical, "Rinaldi", "FP-x/FN-y"),
    ("passive-on", PassiveOn, "El Centro", "FP-y/FN-x"),
    ("clipped-optimal", ClippedOptimal, "El Centro", "FP-x/FN-y"),
])
def test_values_equal_direct_simulation(df, records_dir, policy, cls, record, orientation):
    env = MRBaseIsolationEnv({"structure": "benchmark", "records_dir": str(records_dir)})
    g = np.ascontiguousarray(get_record(record, "benchmark", records_dir).components(orientation))
    pol = cls.from_env(env)
    pol.reset()
    h = simulate(env.building, g, pol.act, sensors=env.sensors)
    J = criteria(h, uncontrolled_response(env.building, g))
    row = df[(df.record == record) & (df.orientation == orientation) & (df.policy == policy)]
    assert len(row) == 1
    np.testing.assert_allclose(row[list(J_NAMES)].to_numpy()[0], [J[j] for j in J_NAMES], rtol=1e-9)


def test_hierarchical_rinaldi_matches_independent_values(df):
    row = df[(df.record == "Rinaldi") & (df.orientation == "FP-x/FN-y") & (df.policy == "hierarchical-relative")]
    ref = np.array("0.964 0.952 0.697 0.919 0.929 0.122 0.509 0.737 0.697".split(), float)
    np.testing.assert_allclose(row[list(J_NAMES)].to_numpy()[0], ref, atol=0.03)


def test_unknown_orientation_raises(records_dir):
    with pytest.raises(ValueError, match="FP-x/FN-y"):
        evaluate({"passive-off": PassiveOff.from_env}, records_dir=records_dir,
                 records=["Kobe"], orientations=("FN-x",))


# ---------------------------------------------------------------------------
# render
# ---------------------------------------------------------------------------
def test_render_csv_round_trips(df):
    text = render(df, "csv")
    assert text.splitlines()[0] == ",".join(HEADER + ["label"])
    back = pd.read_csv(io.StringIO(text))
    assert list(back.columns) == HEADER + ["label"] and len(back) == len(df)
    assert list(back["label"]) == list(df["label"])
    np.testing.assert_allclose(back[list(J_NAMES)].to_numpy(), df[list(J_NAMES)].to_numpy(),
                               atol=5e-7)
    assert list(back["record"]) == list(df["record"])
    assert back["stand_in"].dtype == bool


def test_render_json(df):
    data = json.loads(render(df, "json"))
    assert len(data["rows"]) == len(df)
    assert list(data["rows"][0]) == HEADER + ["label"]
    first = df.iloc[0]
    for j in J_NAMES:
        assert data["rows"][0][j] == pytest.approx(first[j], rel=1e-9)
    assert "benchmark's matrices" in data["structure"]
    assert data["footnotes"] == {}  # the benchmark's own records: no stand-in, no footnote


def _markdown_rows(text: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip("|").split("|")]
            for line in text.splitlines() if line.startswith("| ") and not line.startswith("| Earthq.")]


def _markdown_tables(text: str) -> dict[str, list[list[str]]]:
    """orientation -> table rows (label, policy, 9 cells) of a markdown rendering."""
    out = {}
    for block in re.split(r"^\*\*(FP-[xy]/FN-[xy])\*\*$", text, flags=re.M)[1:]:
        if block.startswith("FP-"):
            key = block
        else:
            out[key] = _markdown_rows(block)
    return out


def test_render_markdown_tables_and_bold(df):
    text = render(df, "markdown")
    tables = _markdown_tables(text)
    assert list(tables) == list(ORIENTS)
    assert text.count("| Earthq. | Case | J1 | J2 | J3 | J4 | J5 | J6 | J7 | J8 | J9 |") == len(ORIENTS)
    n_bold = 0
    for o, rows in tables.items():
        part = df[df.orientation == o]
        cases = [r for r in rows if r[0] != "Mean"]
        assert len(cases) == len(part) and len(rows) == len(part) + len(POLICIES)
        # grouped by earthquake, the policies in the given order within each
        assert [r[0] for r in cases] == [rec for rec in RECS for _ in POLICIES]
        assert [r[1] for r in cases] == list(POLICIES) * len(RECS)
        for rec, pol, *cells in cases:
            vals = part[(part.label == rec) & (part.policy == pol)][list(J_NAMES)].to_numpy()[0]
            for cell, x in zip(cells, vals):
                bold = cell.startswith("**") and cell.endswith("**")
                assert bold == (x > 1), (o, rec, pol, cell, x)
                assert float(cell.strip("*")) == pytest.approx(x, abs=5e-4)
                n_bold += bold
    assert n_bold > 0  # El Centro passive-on has J4, J5 > 1


def test_render_markdown_mean_rows_are_the_means(df):
    for o, rows in _markdown_tables(render(df, "markdown")).items():
        means = df[df.orientation == o].groupby("policy")[list(J_NAMES)].mean()
        mean_rows = [r for r in rows if r[0] == "Mean"]
        assert [r[1] for r in mean_rows] == list(POLICIES)
        assert rows[-len(POLICIES):] == mean_rows  # after the cases
        for _, pol, *cells in mean_rows:
            got = np.array([float(c.strip("*")) for c in cells])
            np.testing.assert_allclose(got, means.loc[pol].to_numpy(), atol=5e-4)
            for c, x in zip(cells, means.loc[pol]):
                assert c.startswith("**") == (x > 1), (pol, c, x)


def test_render_markdown_bold_threshold_exactly_one():
    base = {"orientation": "FP-x/FN-y", "policy": "p", "stand_in": False}
    rows = [dict(base, record="A", label="A", **{j: 1.0 for j in J_NAMES}),
            dict(base, record="B", label="B", **{j: 1.0004 for j in J_NAMES})]
    frame = pd.DataFrame(rows, columns=[*COLUMNS, "label"])
    frame.attrs["footnotes"] = {}
    lines = render(frame, "markdown").splitlines()
    a = next(line for line in lines if line.startswith("| A |"))
    b = next(line for line in lines if line.startswith("| B |"))
    assert "**" not in a and a.count("1.000") == 9
    assert b.count("**1.000**") == 9


def test_published_structure_is_labelled():
    """The reconstruction is a named variant, labelled in every table it produces."""
    pub = evaluate({"passive-off": PassiveOff.from_env}, structure="published", records=["Kobe"],
                   orientations=("FP-x/FN-y",))
    assert "published" in pub.attrs["structure"]
    text = render(pub, "markdown")
    assert "structure: 'published': reconstruction from published constants" in text
    assert "'published'" in json.loads(render(pub, "json"))["structure"]
    # and it is a different building: the same case gives other J than the benchmark's
    bench = evaluate({"passive-off": PassiveOff.from_env}, records=["Kobe"],
                     orientations=("FP-x/FN-y",))
    assert abs(pub["J4"].iloc[0] - bench["J4"].iloc[0]) > 1e-3


def test_render_unknown_format(df):
    with pytest.raises(ValueError, match="csv"):
        render(df, "xlsx")


# ---------------------------------------------------------------------------
# write_atomic
# ---------------------------------------------------------------------------
def test_write_atomic_replaces_content_and_leaves_no_temp(tmp_path):
    p = tmp_path / "results.csv"
    p.write_text("old content that is longer than the new one\n")
    assert write_atomic(p, "a,b\n1,2\n") == p
    assert p.read_text() == "a,b\n1,2\n"
    write_atomic(p, "x")
    assert p.read_text() == "x"
    assert sorted(os.listdir(tmp_path)) == ["results.csv"]


def test_write_atomic_missing_folder(tmp_path):
    target = tmp_path / "nope" / "out.csv"
    with pytest.raises(FileNotFoundError, match="nope"):
        write_atomic(target, "x")
    assert not (tmp_path / "nope").exists()


def test_write_atomic_failure_keeps_old_file(tmp_path):
    p = tmp_path / "out.json"
    p.write_text("keep me")
    with pytest.raises(TypeError):
        write_atomic(p, b"bytes are not text")  # fails inside the write
    assert p.read_text() == "keep me"
    assert os.listdir(tmp_path) == ["out.json"]


def test_write_atomic_file_mode_follows_umask(tmp_path):
    """Not mkstemp's 0600: a results file is readable like any other file."""
    p = tmp_path / "out.csv"
    umask = os.umask(0o022)
    os.umask(umask)
    write_atomic(p, "x")
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o666 & ~umask


def test_write_atomic_text_with_unicode(tmp_path):
    p = tmp_path / "t.md"
    write_atomic(p, "J1–J9, Kobe* †")
    assert p.read_text(encoding="utf-8") == "J1–J9, Kobe* †"
    assert re.fullmatch(r"t\.md", "".join(os.listdir(tmp_path)))
