"""Sensor noise, measurement delay and actuator latency inside the compiled record loop.

* one (steps, L, n) draw of normals is the stream of ``steps`` draws of (L, n), bit for
  bit (the loop's noise is drawn a block at a time, the per-step path a step at a time);
* per controller (hierarchical with two velocity sources, clipped-optimal) and per
  imperfection (noise, delay, latency, all three), the compiled loop's peaks equal the
  per-step path's bit for bit, and the RNG ends in the same state (same normals drawn);
* the randomised robustness evaluation (``moderate``: plant draws, noise, delay,
  latency) of the two controllers and passive-on (a constant command through the
  latency) gives the same table as the per-step path, bit for bit, and runs through the
  compiled loop (the per-step paths patched to raise); faults stay per step.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest

import mr_isolation_env.sim.batch_runner as batch_runner
from baselines.registry import policy_factory
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.evaluation import harness
from mr_isolation_env.evaluation.harness import make_env
from mr_isolation_env.evaluation.robustness import evaluate_robustness
from mr_isolation_env.ground_motions.suites import get_record
from mr_isolation_env.plant.observation import Sensors
from mr_isolation_env.policy import closed_loop_block, lane_kernel
from mr_isolation_env.sim.actuators import Actuators

#: short records (the strong motion of each), so the per-step path stays quick
STEPS = {"Kobe": 1400, "El Centro": 1000}
CASES = {"noise": (0.03, 0, 0), "delay": (0.0, 2, 0), "latency": (0.0, 0, 2),
         "all": (0.05, 1, 3)}
CONTROLLERS = ("hierarchical", "clipped-optimal", "hierarchical-relative")


@pytest.fixture(scope="module")
def setting():
    env = make_env()
    grounds = [np.ascontiguousarray(get_record(r).components("FP-x/FN-y", 1.0, dt=0.005)[:n])
               for r, n in STEPS.items()]
    return env, grounds


def test_a_block_of_normals_is_the_per_step_stream():
    a = np.random.default_rng(7)
    b = np.random.default_rng(7)
    block = a.standard_normal((5, 3, 4))
    steps = np.stack([b.standard_normal((3, 4)) for _ in range(5)])
    assert np.array_equal(block, steps)
    assert a.standard_normal() == b.standard_normal()


def _run(env, grounds, name, noise, delay, latency, per_step):
    twin = lane_kernel(policy_factory(name)(env))
    twin.reset(len(grounds))
    assert closed_loop_block(twin) is not None
    rng = np.random.default_rng(11)
    sensors = Sensors(env.observation_layout, noise, delay)
    acts = Actuators(len(grounds), latency)
    if per_step:
        with mock.patch.object(batch_runner, "closed_loop_block", lambda policy: None):
            peaks = batch_runner.run_peaks_batch(env.building, grounds, twin, sensors=sensors,
                                                 rng=rng, actuators=acts)
    else:
        with mock.patch.object(type(twin), "act_into", side_effect=AssertionError("per step")):
            peaks = batch_runner.run_peaks_batch(env.building, grounds, twin, sensors=sensors,
                                                 rng=rng, actuators=acts)
    return peaks, rng.standard_normal()


@pytest.mark.parametrize("name", CONTROLLERS)
def test_compiled_sensors_and_latency_bit_for_bit(setting, name):
    env, grounds = setting
    clean = _run(env, grounds, name, 0.0, 0, 0, per_step=False)[0]
    for case, (noise, delay, latency) in CASES.items():
        fast, after_fast = _run(env, grounds, name, noise, delay, latency, per_step=False)
        ref, after_ref = _run(env, grounds, name, noise, delay, latency, per_step=True)
        assert fast == ref, (name, case)  # every field of every lane's peaks, exactly
        assert after_fast == after_ref, (name, case)  # the same normals were drawn
        assert fast[0].iso > 0.0 and fast[0] != fast[1]
        assert fast != clean, (name, case)  # the imperfection did act


def _robust(per_step: bool, scenario: str | None = None):
    f = {n: policy_factory(n) for n in ("hierarchical", "clipped-optimal", "passive-on")}
    kw = dict(randomise="moderate", draws=3, seed=3, records=["El Centro"],
              orientations=("FP-x/FN-y",), scenario=scenario)
    if per_step:
        with mock.patch.object(batch_runner, "closed_loop_block", lambda policy: None):
            return evaluate_robustness(f, **kw)
    return evaluate_robustness(f, **kw)


def test_randomised_evaluation_is_compiled_and_bit_identical():
    fast = _robust(False)
    with mock.patch.object(harness._Lanes, "act_into", side_effect=AssertionError("per step")), \
            mock.patch.object(batch_runner, "policy_commands", side_effect=AssertionError("per step")):
        again = _robust(False)
    ref = _robust(True)
    draws = fast.attrs["plant_draws"]
    assert len(draws) == 3
    assert any(d["measurement_delay"] > 0 for d in draws) and any(d["latency"] > 0 for d in draws)
    assert all(d["sensor_noise"] > 0 for d in draws)
    j = fast[list(J_NAMES)].to_numpy()
    assert np.all(np.isfinite(j)) and np.all(j > 0.0)
    assert fast.equals(ref) and fast.equals(again)
    on = fast[fast.policy == "passive-on"]
    assert len(on) == 3 and not np.array_equal(on[list(J_NAMES)].to_numpy()[0],
                                                on[list(J_NAMES)].to_numpy()[1])


def test_faults_stay_per_step():
    """A stuck device acts on the commands in Python (:class:`Actuators`), so a fault
    scenario takes the per-step path; a latency alone does not."""
    called = []

    def spy(policy):
        called.append(policy)
        return closed_loop_block(policy)

    with mock.patch.object(batch_runner, "closed_loop_block", spy):
        t = evaluate_robustness({"hierarchical": policy_factory("hierarchical")}, draws=1,
                                records=["El Centro"], orientations=("FP-x/FN-y",),
                                scenario="2-of-16-stuck-on")
    assert not called and np.all(np.isfinite(t[list(J_NAMES)].to_numpy()))
    acts = Actuators(2, 1, None)
    assert not acts.faults and not acts.passthrough
