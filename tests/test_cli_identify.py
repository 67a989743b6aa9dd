"""`mr-isolation identify` end to end through the typer app (SPEC §8, thesis Table 2.3)."""

from __future__ import annotations

import io
import json
import os
import re
import stat

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mr_isolation_env.plant import damper as D
from mr_isolation_env.cli import app

COLUMNS = ["v", "kappa_x", "kappa_xdot", "kappa_w", "rho", "n", "sigma"]
FEW = ["--voltages", "0,0.5,1"]
DEFAULT_V = np.round(np.arange(0.0, 1.0001, 0.05), 10)


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    return CliRunner()


def invoke(runner, *args):
    return runner.invoke(app, ["identify", *args])


def flat(text: str) -> str:
    """Error text without rich's box drawing and line wrapping."""
    return re.sub(r"[\s│╭╮╰╯─]+", "", text)


def check_frame(df: pd.DataFrame, voltages) -> None:
    assert list(df.columns) == COLUMNS
    assert np.allclose(df["v"], voltages)
    ref = D.voltage_functions(df["v"].to_numpy())
    for c in COLUMNS[1:]:
        assert np.allclose(df[c], ref[c], rtol=1e-3), c
    assert df["kappa_w"].iloc[-1] == pytest.approx(1068.28, rel=1e-6)


def test_default_table_is_the_full_sweep(runner):
    res = invoke(runner)
    assert res.exit_code == 0, res.output
    assert "Table 2.3" in res.output
    for c in COLUMNS:
        assert c in res.output
    rows = [line for line in res.output.splitlines() if re.match(r"^\s*[│|]\s*\d", line)]
    assert len(rows) == 21
    vs = [float(re.findall(r"-?\d+\.\d+", r)[0]) for r in rows]
    assert np.allclose(vs, DEFAULT_V)
    assert "1068.280" in rows[-1] and "55.380" in rows[0]


def test_csv_default_sweep_has_21_rows_and_7_columns(runner):
    res = invoke(runner, "--format", "csv")
    assert res.exit_code == 0, res.output
    df = pd.read_csv(io.StringIO(res.output))
    assert df.shape == (21, 7)
    check_frame(df, DEFAULT_V)


def test_range_syntax_and_comma_list(runner):
    a = pd.read_csv(io.StringIO(invoke(runner, "--voltages", "0:1:0.5", "--format", "csv").output))
    b = pd.read_csv(io.StringIO(invoke(runner, *FEW, "--format", "csv").output))
    check_frame(a, [0.0, 0.5, 1.0])
    pd.testing.assert_frame_equal(a, b)


def test_json(runner):
    res = invoke(runner, *FEW, "--format", "json")
    assert res.exit_code == 0, res.output
    js = json.loads(res.output)
    assert js["units"] == {"v": "-", "kappa_x": "kN/m", "kappa_xdot": "kN*s/m", "kappa_w": "kN",
                           "rho": "1/m", "n": "-", "sigma": "-"}
    assert [list(r) for r in js["rows"]] == [COLUMNS] * 3
    check_frame(pd.DataFrame(js["rows"]), [0.0, 0.5, 1.0])


def test_out_into_missing_folder_fails_clearly(runner, tmp_path):
    missing = tmp_path / "no_such_folder"
    res = invoke(runner, *FEW, "--format", "csv", "--out", str(missing / "table.csv"))
    assert res.exit_code != 0
    assert "--out" in res.output
    assert flat(str(missing)) in flat(res.output)
    assert not missing.exists()


def test_out_writes_the_file(runner, tmp_path):
    for fmt, name in (("csv", "t.csv"), ("json", "t.json"), ("table", "t.txt")):
        out = tmp_path / name
        res = invoke(runner, *FEW, "--format", fmt, "--out", str(out))
        assert res.exit_code == 0, res.output
        text = out.read_text(encoding="utf-8")
        assert "kappa_w" in text
        assert res.output.strip() == ""  # written, not echoed as well
    check_frame(pd.read_csv(tmp_path / "t.csv"), [0.0, 0.5, 1.0])
    check_frame(pd.DataFrame(json.loads((tmp_path / "t.json").read_text())["rows"]), [0, 0.5, 1])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.json", "t.txt"]  # no temps
    umask = os.umask(0o022)
    os.umask(umask)
    for p in tmp_path.iterdir():  # an ordinary file, not mkstemp's private 0o600
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask, p


def test_bad_arguments(runner):
    res = invoke(runner, "--voltages", "0,a")
    assert res.exit_code != 0 and "--voltages" in res.output
    res = invoke(runner, "--voltages", "0,-0.5", "--format", "csv")
    assert res.exit_code != 0
    res = invoke(runner, "--format", "xml")
    assert res.exit_code != 0 and "xml" in res.output


@pytest.mark.parametrize("voltages", ["0,-0.5", "0:1:0", "1:0:0.1"])
def test_invalid_voltage_lists_are_usage_errors(runner, voltages):
    res = invoke(runner, "--voltages", voltages, "--format", "csv")
    assert res.exit_code == 2 and "--voltages" in res.output, (res.exit_code, res.exception)


def _pngs(folder):
    files = sorted(folder.glob("*.png"))
    for p in files:
        assert p.stat().st_size > 10_000, p
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p
    return [p.name for p in files]


def test_plots_few_voltages(runner, tmp_path):
    """Too few voltages to fit the functions: the steps and the identified points only."""
    res = invoke(runner, *FEW, "--format", "csv", "--plots", str(tmp_path / "figs"))
    assert res.exit_code == 0, res.output
    assert _pngs(tmp_path / "figs") == ["identification_steps_v0.00.png",
                                        "identified_parameters.png"]


def test_plots_full_sweep(runner, tmp_path):
    """The default sweep: steps (figs. 2.14–2.19), parameters with the fitted functions
    (2.20–2.23) and the validation of both models (2.25–2.30)."""
    res = invoke(runner, "--format", "csv", "--plots", str(tmp_path / "figs"))
    assert res.exit_code == 0, res.output
    assert len(pd.read_csv(io.StringIO(res.output))) == 21
    assert _pngs(tmp_path / "figs") == ["identification_steps_v0.00.png",
                                        "identified_parameters.png", "validation_force.png",
                                        "validation_hysteresis.png"]
