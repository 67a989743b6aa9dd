"""Matrix exponentials are computed once per machine (mr_isolation_env/matrix_exp.py): the
plant's ZOH and the hierarchical observer read them from the disk cache bit for bit.

Every test points ``MR_ISOLATION_CACHE`` at its own temporary folder and empties the
in-process memories, so the user's cache is neither read nor written.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from mr_isolation_env import matrix_exp
from mr_isolation_env.disk_cache import CACHE_ENV_VAR
from mr_isolation_env.plant.model import BuildingModel, ControlModel
from mr_isolation_env.sim import simulation
from mr_isolation_env.sim.simulation import DT, N_SUB, Simulator

H = DT / N_SUB  # the integration step the simulator discretises at (s)


@pytest.fixture(autouse=True)
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV_VAR, str(tmp_path / "cache"))
    matrix_exp.clear_memory()
    simulation._DISCRETE_CACHE.clear()
    yield tmp_path / "cache"
    matrix_exp.clear_memory()
    simulation._DISCRETE_CACHE.clear()


def _files(cache):
    return sorted((cache / "expm").glob("*.npz"))


def _no_scipy(monkeypatch):
    def refuse(*_a, **_k):
        raise AssertionError("scipy.linalg.expm was called, not read from the cache")

    monkeypatch.setattr(scipy.linalg, "expm", refuse)


def test_a_disk_entry_is_scipys_exponential_bit_for_bit(tmp_cache, monkeypatch):
    aug = np.zeros((59, 59))
    aug[:54, :54] = BuildingModel().continuous[0] * H
    fresh = scipy.linalg.expm(aug)
    first = matrix_exp.expm(aug)
    assert len(_files(tmp_cache)) == 1
    matrix_exp.clear_memory()  # a fresh process: memory empty, the file there
    with monkeypatch.context() as m:
        _no_scipy(m)
        again = matrix_exp.expm(aug)
        again[0, 0] = 7.0  # the caller's own copy: the cache keeps its value
        assert matrix_exp.expm(aug)[0, 0] == fresh[0, 0]
    assert fresh.tobytes() == first.tobytes()
    assert np.array_equal(again[1:], fresh[1:])


def test_the_plant_discretisation_is_an_exact_zoh_from_the_cache(tmp_cache, monkeypatch):
    model = BuildingModel()
    Phi, Gg, Gf = model.discretize(H)
    matrix_exp.clear_memory()
    with monkeypatch.context() as m:
        _no_scipy(m)
        again = model.discretize(H)
    assert all(a.tobytes() == b.tobytes() for a, b in zip((Phi, Gg, Gf), again))
    assert Phi.shape == (54, 54) and Gg.shape == (54, 2) and Gf.shape == (54, 3)
    # two steps of h under a held input are one step of 2h (Φ₂ = Φ², Γ₂ = ΦΓ + Γ)
    Phi2, Gg2, Gf2 = model.discretize(2 * H)
    assert np.max(np.abs(Phi2 - Phi @ Phi)) < 1e-10 * np.max(np.abs(Phi2))
    assert np.max(np.abs(Gg2 - (Phi @ Gg + Gg))) < 1e-10 * np.max(np.abs(Gg2))
    assert np.max(np.abs(Gf2 - (Phi @ Gf + Gf))) < 1e-10 * np.max(np.abs(Gf2))
    # and a stiffer bearing is another matrix, another entry
    stiff = BuildingModel(bearing_stiffness=1000.0).discretize(H)
    assert not np.array_equal(stiff[0], Phi)
    assert len(_files(tmp_cache)) == 3


@pytest.mark.parametrize("damage", ["garbage", "nan", "shape"])
def test_a_corrupt_entry_is_ignored_and_rewritten(tmp_cache, damage):
    a = np.diag([0.1, -0.2, 0.3]) + 0.01
    fresh = scipy.linalg.expm(a)
    path = matrix_exp.disk_path(a)
    path.parent.mkdir(parents=True)
    if damage == "garbage":
        path.write_bytes(b"not an npz file")
    else:
        bad = fresh.copy()
        if damage == "nan":
            bad[1, 2] = np.nan
        else:
            bad = bad[:, :2]
        np.savez(path, expm=bad)
    assert matrix_exp.expm(a).tobytes() == fresh.tobytes()
    with np.load(path) as f:  # rewritten with the good exponential
        assert f["expm"].tobytes() == fresh.tobytes()


def test_off_writes_nothing_and_bad_input_is_named(tmp_cache, monkeypatch):
    monkeypatch.setenv(CACHE_ENV_VAR, "off")
    assert matrix_exp.disk_path(np.eye(2)) is None
    Simulator(BuildingModel(), 1, DT, N_SUB)
    assert not tmp_cache.exists()
    with pytest.raises(ValueError, match="square matrix"):
        matrix_exp.expm(np.zeros((2, 3)))


def test_a_new_process_builds_the_simulator_and_the_observer_without_scipy(tmp_cache, monkeypatch):
    from baselines.hierarchical import AbsoluteVelocityObserver

    control = ControlModel.from_building(BuildingModel(), DT)
    Simulator(BuildingModel(), 1, DT, N_SUB)
    first = AbsoluteVelocityObserver(control)
    assert len(_files(tmp_cache)) == 2  # the plant's ZOH and the observer's FOH
    matrix_exp.clear_memory()
    simulation._DISCRETE_CACHE.clear()
    _no_scipy(monkeypatch)
    Simulator(BuildingModel(), 1, DT, N_SUB)
    again = AbsoluteVelocityObserver(control)
    for name in ("_PhiT", "_G0T", "_G1T"):
        assert getattr(first, name).tobytes() == getattr(again, name).tobytes()


def test_drawn_plants_stay_in_memory(tmp_cache):
    """``randomise`` draws a plant per episode: its matrices are not written to disk, only
    the nominal plant's and the observers' (a training run would write one file a reset)."""
    import gymnasium as gym

    import mr_isolation_env  # noqa: F401 - registers the env

    env = gym.make("MRBaseIsolation-v0", config={"randomise": "moderate"})
    env.reset(seed=0)
    nominal = set(_files(tmp_cache))
    for s in range(1, 4):
        env.reset(seed=s)
        assert env.unwrapped.plant_draw is not None
    assert set(_files(tmp_cache)) == nominal
    with matrix_exp.on_disk(False):
        assert matrix_exp.disk_path(np.eye(3)) is None
        with matrix_exp.on_disk(True):  # cannot switch back on inside an off block
            assert matrix_exp.disk_path(np.eye(3)) is None
    assert matrix_exp.disk_path(np.eye(3)) is not None


def test_a_full_folder_takes_no_new_entry(tmp_cache, monkeypatch):
    monkeypatch.setattr(matrix_exp, "MAX_DISK_ENTRIES", 2)
    for k in range(4):
        matrix_exp.expm(np.eye(2) * 0.1 * (k + 1))
    assert len(_files(tmp_cache)) == 2
    assert abs(matrix_exp.expm(np.eye(2) * 0.4)[0, 0] - np.exp(0.4)) < 1e-14  # still computed
