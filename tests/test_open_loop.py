"""The compiled open-loop run (sim.open_loop) and the evaluation's split of a batch into
open-loop and feedback lanes give the Python loop's peaks and J bit for bit (issue #22)."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from baselines.hierarchical import Hierarchical
from baselines.passive import PassiveOff, PassiveOn
from mr_isolation_env import compiled
from mr_isolation_env.evaluation import harness
from mr_isolation_env.ground_motions import get_record
from mr_isolation_env.sim.actuators import Actuators
from mr_isolation_env.sim.batch_runner import run_peaks_batch
from mr_isolation_env.sim.open_loop import BLOCK_STEPS, run_open_loop_peaks
from mr_isolation_env.sim.simulation import Simulator


@pytest.fixture(autouse=True)
def _restore_threads(restore_threads):
    """Every test here may change the thread setting (conftest.restore_threads)."""


@pytest.fixture(scope="module")
def env():
    return harness.make_env()


@pytest.fixture(scope="module")
def grounds():
    """Strong-motion windows of different lengths (so lanes end at different steps; the
    longest spans more than one compiled block)."""
    out = []
    for name, n in (("El Centro", 2 * BLOCK_STEPS + 37), ("Kobe", 420), ("El Centro", 260),
                    ("Kobe", 700)):
        g = np.asarray(get_record(name).components("FP-x/FN-y"))
        k = int(np.argmax(np.abs(g).sum(axis=1)))
        start = max(0, k - n // 2)
        out.append(np.ascontiguousarray(g[start:start + n]))
    return out


def _bits(peaks) -> bytes:
    return np.array([list(vars(p).values()) for p in peaks]).tobytes()


def _feedback(obs: np.ndarray) -> np.ndarray:
    """A per-lane deterministic feedback rule (commands from the lane's own observation)."""
    return np.clip(np.abs(obs[:, 6:22]) * 3.0 + 0.2 * np.sign(obs[:, 3:4]), 0.0, 1.0)


@pytest.mark.parametrize("threads", [1, 2])
def test_open_loop_equals_the_python_loop_bitwise(env, grounds, threads):
    compiled.set_threads(threads)
    L = len(grounds)
    cmd = np.zeros((2 * L, 16))
    cmd[L:] = 1.0
    cmd[L, 3] = 0.37  # not only 0 and 1
    fused = run_open_loop_peaks(env.building, grounds * 2, cmd)
    loop = run_peaks_batch(env.building, grounds * 2, lambda obs: cmd, sensors=env.sensors)
    assert _bits(fused) == _bits(loop)
    # each lane alone (never a frozen lane in its batch) gives the same peaks too
    alone = [run_peaks_batch(env.building, [g], lambda obs, c=c: c[None], sensors=env.sensors)[0]
             for g, c in zip(grounds * 2, cmd)]
    assert _bits(fused) == _bits(alone)
    assert fused[0] != fused[L]  # the commands matter: passive-off and passive-on differ


def test_uncontrolled_batch_takes_the_open_loop_and_keeps_its_bits(env, grounds):
    unc = env.building.uncontrolled()
    fused = run_peaks_batch(unc, grounds, None)
    # a latency of one step delays zero commands (nothing changes) but keeps the Python loop
    loop = run_peaks_batch(unc, grounds, None, actuators=Actuators(len(grounds), latency=1))
    assert _bits(fused) == _bits(loop)
    assert _bits(fused) == _bits(run_open_loop_peaks(unc, grounds, np.ones(16)))  # no devices


def test_feedback_loop_skips_frozen_lanes_outputs_bitwise(env, grounds):
    """run_peaks_batch forms only the active lanes' samples: each lane equals its run alone."""
    batch = run_peaks_batch(env.building, grounds, _feedback, sensors=env.sensors)
    alone = [run_peaks_batch(env.building, [g], _feedback, sensors=env.sensors)[0] for g in grounds]
    assert _bits(batch) == _bits(alone)


def test_outputs_of_active_lanes(env, grounds):
    sim = Simulator(env.building, 3)
    G = np.stack([g[:50] for g in grounds[:3]], axis=1)
    rng = np.random.default_rng(0)
    for k in range(40):
        sim.step(rng.uniform(0, 1, (3, 16)), G[k], G[k + 1])
    full = sim.outputs().copy()
    sim._y[:] = -1.0
    active = np.array([True, False, True])
    part = sim.outputs(active)
    assert part[~active].tolist() == [[-1.0] * full.shape[1]]
    assert part[active].tobytes() == full[active].tobytes()


def test_open_loop_commands_are_checked_and_clipped(env, grounds):
    g = [grounds[1][:120]]
    with pytest.raises(ValueError, match="finite"):
        run_open_loop_peaks(env.building, g, np.full(16, np.nan))
    assert _bits(run_open_loop_peaks(env.building, g, np.full(16, 1.7))) == \
        _bits(run_open_loop_peaks(env.building, g, np.ones(16)))
    assert _bits(run_open_loop_peaks(env.building, g, np.full(16, -2.0))) == \
        _bits(run_open_loop_peaks(env.building, g, None))


def test_open_loop_progress_counts_every_step(env, grounds):
    steps: list[int] = []
    run_open_loop_peaks(env.building, grounds, None, progress=steps.append)
    assert sum(steps) == max(len(g) for g in grounds) - 1
    assert len(steps) == -(-max(len(g) for g in grounds) // BLOCK_STEPS)


def test_open_loop_raises_on_a_diverging_lane(env, grounds):
    g = [grounds[1][:100].copy(), grounds[2][:80].copy()]
    g[1][40:] = 1e300  # finite input, non-finite response
    with pytest.raises(FloatingPointError):
        run_open_loop_peaks(env.building, g, None)


class _Hidden:
    """A passive policy without ``open_loop_command``: the batch's Python loop runs it."""

    def __init__(self, inner) -> None:
        self.act = inner.act


def _cases_and_grounds(grounds):
    rec = get_record("Kobe")
    return [(rec, "FP-x/FN-y")] * len(grounds), list(grounds)


def test_harness_split_gives_the_same_rows_and_progress(env, grounds):
    cases, gs = _cases_and_grounds(grounds)
    unc = run_peaks_batch(env.building.uncontrolled(), gs, None)
    split = {"passive-off": PassiveOff.from_env, "hierarchical": Hierarchical.from_env,
             "passive-on": PassiveOn.from_env}
    hidden = {"passive-off": lambda e: _Hidden(PassiveOff()), "hierarchical": Hierarchical.from_env,
              "passive-on": lambda e: _Hidden(PassiveOn())}
    steps: list[int] = []
    a = harness._run_group(env, split, cases, gs, unc, 4, steps.append)
    b = harness._run_group(env, hidden, cases, gs, unc, 4, None)
    assert a == b
    assert list(a) == list(split)
    assert sum(steps) == max(len(g) for g in gs) - 1
    assert a["passive-off"][0]["J1"] != a["passive-on"][0]["J1"]


def test_harness_keeps_noisy_sensors_in_the_python_loop(grounds, monkeypatch):
    """Sensor noise draws for every lane of the batch: passive lanes stay in it then."""
    noisy = harness.make_env(sensor_noise=0.02)
    monkeypatch.setattr(harness, "run_open_loop_peaks", lambda *a, **k: pytest.fail("open loop"))
    cases, gs = _cases_and_grounds([g[:200] for g in grounds[:2]])
    unc = run_peaks_batch(noisy.building.uncontrolled(), gs, None)
    rows = harness._run_group(noisy, {"passive-on": PassiveOn.from_env}, cases, gs, unc, 4, None)
    assert len(rows["passive-on"]) == 2


def test_scaled_progress_parts_add_up():
    told: list[int] = []
    for part in (7, 13):
        tell = harness._scaled(told.append, 20, part)
        for k in (6, 6, 6, 2):
            tell(k)
    assert sum(told) == 20
    assert harness._scaled(None, 20, 7) is None
