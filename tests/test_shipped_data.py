"""The benchmark's data shipped in the package (SPEC §1.2, §5, §9)."""

from __future__ import annotations

import time
from importlib import resources

import numpy as np
import pytest

from mr_isolation_env.ground_motions import BENCHMARK_RECORDS, get_record, load_suite
from mr_isolation_env.ground_motions.readers import read_benchmark_txt
from mr_isolation_env.ground_motions.suites import is_benchmark_related
from mr_isolation_env.plant.building import benchmark_superstructure, load_superstructure

from .conftest import SOURCE

DATA = resources.files("mr_isolation_env") / "data"


def _need_source() -> None:
    if not (SOURCE / "records").is_dir() or not (SOURCE / "structure" / "STRUC.mat").is_file():
        pytest.skip(f"the benchmark's source folder is not at {SOURCE} (only this check needs it)")


def test_shipped_records_equal_the_source_files():
    _need_source()
    for entry, shipped in zip(BENCHMARK_RECORDS, load_suite("benchmark")):
        src = read_benchmark_txt(SOURCE / "records" / entry.filename)
        assert shipped.name == src.name == entry.name
        np.testing.assert_array_equal(shipped.fn, src.fn)
        np.testing.assert_array_equal(shipped.fp, src.fp)
        assert shipped.dt == src.dt == 0.005
        assert shipped.metadata["header"] == src.metadata["header"]


def test_shipped_structure_equals_the_source_file():
    _need_source()
    src = load_superstructure(SOURCE / "structure" / "STRUC.mat")
    s = benchmark_superstructure()
    for a, b in ((s.M, src.M), (s.K, src.K), (s.C, src.C), (s.base_mass, src.base_mass),
                 (s.R, src.R), (s.storey_heights, src.storey_heights)):
        np.testing.assert_array_equal(a, b)


def test_shipped_data_are_the_benchmark():
    """Physical facts of the shipped copy, checked without the source folder."""
    s = benchmark_superstructure()
    np.testing.assert_allclose(np.diag(s.base_mass), [3565.73, 3565.73, 2706868.0])
    np.testing.assert_allclose(s.storey_heights, [4.42] * 4 + [3.66] * 4)
    # first fixed-base period in x: 0.897 s (published 0.892 s; the matrices differ by ~1 %)
    assert abs(2 * np.pi / np.sqrt(s.fixed_base_omega2()[0]) - 0.897) < 0.002
    recs = load_suite("benchmark")
    assert [r.name for r in recs] == [e.name for e in BENCHMARK_RECORDS]
    assert not any(r.stand_in or r.processing_differs for r in recs)
    assert all(r.label == r.name for r in recs)
    durations = {r.name: round(r.duration, 2) for r in recs}
    assert durations["Ji-Ji"] == 90.0 and durations["Rinaldi"] == 30.0
    # Rinaldi's benchmark file peaks at 0.87 g on its FN column (SPEC §5 / the file itself)
    rinaldi = get_record("Rinaldi")
    assert 0.8 < abs(rinaldi.fn).max() / 9.80665 < 0.9


def test_package_data_holds_notice_and_licence():
    notice = (DATA / "NOTICE").read_text()
    assert "Narasimhan" in notice and "Apache License" in notice and "lihongweiseu/FDZ" in notice
    licence = (DATA / "LICENSE-Apache-2.0").read_text()
    assert "Apache License" in licence and "Version 2.0" in licence and len(licence) > 10_000


def test_shipped_data_load_in_milliseconds():
    from mr_isolation_env.ground_motions import suites

    # the uncached loaders (``__wrapped__``): clearing the caches instead would hand later
    # tests new objects where a session fixture holds the old ones (identity checks)
    t = time.perf_counter()
    suites._shipped_benchmark.__wrapped__()
    benchmark_superstructure.__wrapped__()
    assert time.perf_counter() - t < 0.2


def test_records_env_var_overrides_the_shipped_copy(records_dir, monkeypatch, tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    for p in records_dir.iterdir():
        text = p.read_text()
        if p.name == "kobe.txt":  # a marked change in one file: the override is what is read
            lines = text.splitlines()
            i = next(k for k, ln in enumerate(lines) if not ln.startswith("%"))
            lines[i] = "1000.0\t0.0"
            text = "\n".join(lines) + "\n"
        (folder / p.name).write_text(text)
    monkeypatch.setenv("MR_ISOLATION_RECORDS", str(folder))
    kobe = get_record("Kobe")
    assert kobe.fn[0] == pytest.approx(10.0)  # 1000 cm/s²
    monkeypatch.delenv("MR_ISOLATION_RECORDS")
    assert get_record("Kobe").fn[0] == 0.0


def test_out_of_sample_suites_hold_no_benchmark_station_or_event():
    whole = load_suite("out-of-sample")
    train, val = load_suite("out-of-sample-train"), load_suite("out-of-sample-val")
    assert len(whole) == 35 and len(train) == 28 and len(val) == 7
    assert {r.name for r in train} | {r.name for r in val} == {r.name for r in whole}
    assert not {r.name for r in train} & {r.name for r in val}
    for r in whole:
        assert not is_benchmark_related(r), r.name
        for word in ("sylmar", "rinaldi", "newhall", "el centro", "erzincan", "kobe", "chi-chi"):
            assert word not in (r.event + " " + r.station).lower(), r.name
    # and the exclusion rule does catch the benchmark's records in the FEMA sets
    fema = load_suite("fema-nearfield") + load_suite("fema-farfield")
    excluded = sorted(int(r.metadata["rsn"]) for r in fema if is_benchmark_related(r))
    assert excluded == [174, 181, 182, 721, 821, 1063, 1086, 1111, 1116, 1244, 1485, 1503, 1504,
                        1517, 1529]


def test_gym_make_uses_the_shipped_benchmark_with_no_configuration(monkeypatch):
    import gymnasium as gym

    import mr_isolation_env  # noqa: F401
    from mr_isolation_env.plant.building import BENCHMARK_LABEL

    monkeypatch.delenv("MR_ISOLATION_RECORDS", raising=False)
    env = gym.make("MRBaseIsolation-v0")
    e = env.unwrapped
    assert e.building.superstructure.source == BENCHMARK_LABEL
    np.testing.assert_array_equal(e.building.superstructure.K, benchmark_superstructure().K)
    assert [r.name for r in e._records] == [x.name for x in BENCHMARK_RECORDS]
    assert all("mr_isolation_env/data" in r.source for r in e._records)
    _, info = env.reset(seed=0, options={"record": "Rinaldi", "orientation": "FP-x/FN-y"})
    assert info["record"] == "Rinaldi"
