"""The uncontrolled normalisers are computed once: shipped table, disk cache, keys (issue #22).

Every test runs with ``MR_ISOLATION_CACHE`` pointing at its own temporary folder, so the
user's cache is neither read nor written.
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from mr_isolation_env.criteria.indices import response_peaks
from mr_isolation_env.ground_motions import ORIENTATIONS, get_record
from mr_isolation_env.plant.damper import DamperParameters
from mr_isolation_env.plant.model import BuildingModel
from mr_isolation_env.sim import normaliser_cache as nc
from mr_isolation_env.sim.batch_runner import run_peaks_batch, uncontrolled_running_peaks
from mr_isolation_env.sim.simulation import simulate_batch, uncontrolled_peaks


@pytest.fixture(autouse=True)
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(nc.CACHE_ENV_VAR, str(tmp_path / "cache"))
    nc.clear_memory()
    yield tmp_path / "cache"
    nc.clear_memory()


@pytest.fixture(scope="module")
def short_ground():
    """2 s of El Centro (401 samples): quick to simulate, not in the shipped table."""
    return np.ascontiguousarray(get_record("El Centro").components("FP-x/FN-y")[:401])


def fresh(model, grounds, method="history", n_sub=4):
    unc = model.uncontrolled()
    if method == "running":
        return run_peaks_batch(unc, grounds, None, n_sub=n_sub)
    return [response_peaks(h) for h in simulate_batch(unc, grounds, None, n_sub=n_sub)]


class Counting:
    """A compute function that simulates for real and counts the grounds it was asked for."""

    def __init__(self, method="history", n_sub=4):
        self.method, self.n_sub, self.grounds = method, n_sub, 0

    def __call__(self, unc, grounds, progress):
        self.grounds += len(grounds)
        assert not unc.with_devices
        return fresh(unc, grounds, self.method, self.n_sub)


def peaks(model, ground, compute, **kw):
    kw = {"dt": 0.005, "n_sub": compute.n_sub, "method": compute.method, **kw}
    return nc.cached_peaks(model, [ground], compute, **kw)[0]


def test_disk_cache_equals_fresh_computation_bitwise(short_ground, tmp_cache):
    model = BuildingModel(bearing_stiffness=1000.0)  # not the shipped building
    want = fresh(model, [short_ground])[0]
    c = Counting()
    first = peaks(model, short_ground, c)
    assert c.grounds == 1 and first == want
    files = list((tmp_cache / "normalisers").glob("*.json"))
    assert len(files) == 1
    nc.clear_memory()
    again = peaks(model, short_ground, c)
    assert c.grounds == 1, "the second lookup must come from disk"
    assert again == want  # dataclass equality: every float bit for bit
    assert dataclasses.astuple(again) == dataclasses.astuple(want)


@pytest.mark.parametrize("change", ["bearing_stiffness", "bearing_damping", "damper", "sample",
                                    "n_sub", "dt", "method"])
def test_a_changed_input_misses_the_cache(short_ground, change):
    model = BuildingModel(bearing_stiffness=1000.0)
    c = Counting()
    peaks(model, short_ground, c)
    nc.clear_memory()  # only the disk entry remains
    g, kw = short_ground, {}
    if change == "bearing_stiffness":
        model = BuildingModel(bearing_stiffness=1000.0 * (1 + 1e-12))
    elif change == "bearing_damping":
        model = BuildingModel(bearing_stiffness=1000.0, bearing_damping=model.bearing_damping + 1e-9)
    elif change == "damper":
        model = BuildingModel(bearing_stiffness=1000.0, damper=DamperParameters.thesis(95.0))
    elif change == "sample":
        g = short_ground.copy()
        g[200, 1] = np.nextafter(g[200, 1], np.inf)
    elif change == "n_sub":
        c.n_sub = 2
    elif change == "dt":
        kw = {"dt": 0.005 + 1e-15}
    else:
        c.method = "running"
    peaks(model, g, c, **kw)
    assert c.grounds == 2, f"a changed {change} must not hit the old entry"


def test_edited_kernel_source_misses_the_disk_cache(short_ground, monkeypatch):
    model = BuildingModel(bearing_stiffness=1000.0)
    c = Counting()
    peaks(model, short_ground, c)
    nc.clear_memory()
    monkeypatch.setattr(nc, "code_digest", lambda: "another version of the kernels")
    peaks(model, short_ground, c)
    assert c.grounds == 2


@pytest.mark.parametrize("damage", ["garbage", "truncated", "wrong key", "nan", "missing field"])
def test_corrupt_cache_file_is_recomputed(short_ground, tmp_cache, damage):
    model = BuildingModel(bearing_stiffness=1000.0)
    c = Counting()
    want = peaks(model, short_ground, c)
    (path,) = (tmp_cache / "normalisers").glob("*.json")
    text = path.read_text()
    data = json.loads(text)
    if damage == "garbage":
        path.write_bytes(b"\x00\xffnot json")
    elif damage == "truncated":
        path.write_text(text[: len(text) // 2])
    elif damage == "wrong key":
        path.write_text(json.dumps({**data, "key": "0" * 64}))
    elif damage == "nan":
        path.write_text(json.dumps({**data, "peaks": {**data["peaks"], "V0": float("nan")}}))
    else:
        del data["peaks"]["acc_rms"]
        path.write_text(json.dumps(data))
    nc.clear_memory()
    got = peaks(model, short_ground, c)
    assert c.grounds == 2 and got == want
    assert json.loads(path.read_text())["peaks"] == dataclasses.asdict(want)  # rewritten


def test_cache_off_computes_and_writes_nothing(short_ground, tmp_cache, monkeypatch):
    monkeypatch.setenv(nc.CACHE_ENV_VAR, "off")
    assert nc.cache_dir() is None and not nc.enabled()
    c = Counting()
    model = BuildingModel(bearing_stiffness=1000.0)
    peaks(model, short_ground, c)
    nc.clear_memory()
    peaks(model, short_ground, c)
    assert c.grounds == 2 and not tmp_cache.exists()
    # the shipped entries are not used either
    g = np.ascontiguousarray(get_record("Kobe").components("FP-x/FN-y"))
    assert nc.shipped_table()
    with pytest.raises(AssertionError, match="computed"):
        def refuse(unc, grounds, progress):
            raise AssertionError("computed")
        nc.cached_peaks(BuildingModel(), [g], refuse, dt=0.005, n_sub=4, method="history")


def test_disk_false_leaves_the_disk_alone(short_ground, tmp_cache):
    c = Counting()
    model = BuildingModel(bearing_stiffness=1000.0)
    peaks(model, short_ground, c, disk=False)
    assert not tmp_cache.exists()
    peaks(model, short_ground, c, disk=False)
    assert c.grounds == 1  # memory still holds it


def test_cache_dir_default_and_relocation(monkeypatch, tmp_path):
    monkeypatch.delenv(nc.CACHE_ENV_VAR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert nc.cache_dir() == tmp_path / "xdg" / "mr-isolation-env"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert nc.cache_dir() == tmp_path / "home" / ".cache" / "mr-isolation-env"
    for off in ("0", "off", "OFF", "false", "no"):
        monkeypatch.setenv(nc.CACHE_ENV_VAR, off)
        assert nc.cache_dir() is None


def test_shipped_table_equals_a_fresh_computation():
    """The 28 shipped entries are the benchmark suite's normalisers as computed now (both
    reductions): bit for bit on the CPU that built the table (rebuild with
    ``benchmarks/build_normalisers.py``), else to 1e-12 (kernels compiled with
    reassociation may round differently on another CPU)."""
    import mr_isolation_env.evaluation.harness as harness

    table = nc.shipped_table()
    assert len(table) == 28
    with np.load(nc.SHIPPED) as z:
        same_cpu = str(z["cpu"]) == nc.host_cpu()
    building = harness.make_env().building
    cases = harness._cases("benchmark", None, None, ORIENTATIONS)
    grounds = [np.ascontiguousarray(r.components(o)) for r, o in cases]
    m = nc.model_digest(building)
    for method in nc.METHODS:
        for g, p in zip(grounds, fresh(building, grounds, method)):
            key = nc.entry_key(m, nc.ground_digest(g), 0.005, 4, method)
            assert key in table, ("the shipped table misses the benchmark building as built "
                                  "now: rebuild it (benchmarks/build_normalisers.py)")
            got = table[key]
            if same_cpu:
                assert got == p, method
            else:
                np.testing.assert_allclose(dataclasses.astuple(got), dataclasses.astuple(p),
                                           rtol=1e-12, atol=0)


def test_callers_use_the_cache_with_their_own_reduction(short_ground):
    """uncontrolled_peaks (envs) reduces histories, uncontrolled_running_peaks (evaluation)
    accumulates running criteria; each equals its own fresh computation bit for bit."""
    model = BuildingModel(bearing_stiffness=1000.0)
    h = uncontrolled_peaks(model, [short_ground])[0]
    r = uncontrolled_running_peaks(model, [short_ground])[0]
    assert h == fresh(model, [short_ground], "history")[0]
    assert r == fresh(model, [short_ground], "running")[0]
    steps = []
    nc.clear_memory()
    uncontrolled_running_peaks(model, [short_ground, short_ground[:300]], progress=steps.append)
    assert sum(steps) == len(short_ground) - 1  # from disk: the progress bar still completes


def test_model_digest_sees_every_field():
    base = nc.model_digest(BuildingModel())
    assert nc.model_digest(BuildingModel()) == base
    assert nc.model_digest(BuildingModel().uncontrolled()) == base  # devices do not enter
    xy = BuildingModel().device_xy.copy()
    xy[0, 0] += 1e-9
    assert nc.model_digest(BuildingModel(device_xy=xy)) != base


# -- the passive policies' runs (constant commands), cached like the normalisers ---------
class CountingOpenLoop:
    """An open-loop compute function that simulates for real and counts its lanes."""

    def __init__(self, model, n_sub=4, w_step=0.05):
        self.model, self.n_sub, self.w_step, self.lanes = model, n_sub, w_step, 0

    def __call__(self, grounds, commands, progress):
        from mr_isolation_env.sim.open_loop import run_open_loop_peaks

        self.lanes += len(grounds)
        return run_open_loop_peaks(self.model, grounds, commands, n_sub=self.n_sub,
                                   w_step=self.w_step)


def open_loop(model, grounds, commands, compute):
    return nc.cached_open_loop_peaks(model, grounds, np.asarray(commands, dtype=float), compute,
                                     dt=0.005, n_sub=compute.n_sub, w_step=compute.w_step)


def test_open_loop_cache_equals_fresh_runs_bitwise(short_ground, tmp_cache):
    from mr_isolation_env.sim.open_loop import run_open_loop_peaks

    model = BuildingModel()
    cmds = np.stack([np.zeros(16), np.ones(16), np.full(16, 0.37)])
    grounds = [short_ground] * 3
    want = run_open_loop_peaks(model, grounds, cmds)
    c = CountingOpenLoop(model)
    first = open_loop(model, grounds, cmds, c)
    assert c.lanes == 3 and first == want
    assert len(list((tmp_cache / "normalisers").glob("*.json"))) == 3
    nc.clear_memory()
    again = open_loop(model, grounds, cmds, c)
    assert c.lanes == 3, "the second lookup must come from disk"
    assert [dataclasses.astuple(p) for p in again] == [dataclasses.astuple(p) for p in want]
    # a controlled run is not an uncontrolled one: passive-off (0 V) has its own entry
    unc = nc.cached_peaks(model, [short_ground], Counting(method="running"), dt=0.005, n_sub=4,
                          method="running")[0]
    assert unc != first[0]


@pytest.mark.parametrize("change", ["command", "damper", "device_parameters", "w_step", "n_sub",
                                    "sample"])
def test_open_loop_cache_misses_on_every_input(short_ground, change):
    model = BuildingModel()
    cmd = np.full((1, 16), 0.5)
    c = CountingOpenLoop(model)
    base = open_loop(model, [short_ground], cmd, c)[0]
    ground, w_step, n_sub = short_ground, 0.05, 4
    if change == "command":
        cmd = cmd.copy()
        cmd[0, 7] = np.nextafter(0.5, 1.0)
    elif change == "damper":
        d = model.damper
        model = dataclasses.replace(model, damper=DamperParameters(
            values=tuple(d.values[:3]) + (d.values[3] * (1 + 1e-12),) + tuple(d.values[4:]),
            eta=d.eta))
    elif change == "device_parameters":
        p = model.device_p.copy()
        p[5, 0] *= 1.0 + 1e-12
        model = dataclasses.replace(model, device_parameters=p)
    elif change == "w_step":
        w_step = 0.025
    elif change == "n_sub":
        n_sub = 2
    else:
        ground = ground.copy()
        ground[200, 1] = np.nextafter(ground[200, 1], np.inf)
    c2 = CountingOpenLoop(model, n_sub=n_sub, w_step=w_step)
    other = open_loop(model, [ground], cmd, c2)[0]
    assert c2.lanes == 1, f"changing {change} must miss the cache"
    if change in ("w_step", "n_sub"):  # changes the integration: other numbers
        assert other != base


def test_evaluation_rows_are_the_same_from_the_cache(monkeypatch, tmp_cache):
    """The passive rows of the evaluation come from the disk cache on a second run (no
    simulation) and equal a run with the cache off, bit for bit."""
    from baselines import PassiveOff, PassiveOn
    from mr_isolation_env.evaluation import harness
    from mr_isolation_env.sim import open_loop as ol

    kw = {"records": ["Kobe", "El Centro"], "orientations": ("FP-x/FN-y",)}
    pol = {"passive-off": PassiveOff.from_env, "passive-on": PassiveOn.from_env}
    first = harness.evaluate(pol, **kw)
    nc.clear_memory()
    calls = []
    real = ol.run_open_loop_peaks
    monkeypatch.setattr(harness, "run_open_loop_peaks",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    cached = harness.evaluate(pol, **kw)
    assert calls == [], "a warm cache must not simulate the passive lanes"
    monkeypatch.setenv(nc.CACHE_ENV_VAR, "off")
    nc.clear_memory()
    off = harness.evaluate(pol, **kw)
    assert calls == [1]
    js = list(harness.J_NAMES)
    assert cached.to_csv() == first.to_csv()
    assert cached[js].to_numpy().tobytes() == first[js].to_numpy().tobytes()
    # with the cache off the normalisers are simulated here: bit for bit on the CPU that
    # built the shipped table, else to 1e-12 (reassociating kernels round per CPU)
    with np.load(nc.SHIPPED) as z:
        same_cpu = str(z["cpu"]) == nc.host_cpu()
    if same_cpu:
        assert off[js].to_numpy().tobytes() == first[js].to_numpy().tobytes()
    else:
        np.testing.assert_allclose(off[js].to_numpy(), first[js].to_numpy(), rtol=1e-12, atol=0)


def test_open_loop_cache_rejects_bad_commands_and_stores_nothing(short_ground, tmp_cache):
    model = BuildingModel()
    c = CountingOpenLoop(model)
    with pytest.raises(ValueError, match=r"commands must have shape \(16,\) or \(2, 16\)"):
        open_loop(model, [short_ground] * 2, np.zeros((3, 16)), c)
    bad = np.zeros(16)
    bad[4] = np.nan
    with pytest.raises(ValueError, match="commands must be finite"):
        open_loop(model, [short_ground], bad, c)
    assert c.lanes == 1 and not (tmp_cache / "normalisers").exists()
    assert not nc._MEMORY
