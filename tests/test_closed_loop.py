"""The plant and a scripted controller compiled as one whole-record loop (baselines/closed_loop.py).

* the compiled loop's peaks and J equal the batch runner's per-step Python loop (the
  compiled twins called once a step) bit for bit, on two records (both orientations) ×
  hierarchical (two velocity sources) and clipped-optimal — lanes are independent and
  every lane runs the same compiled functions in the same order on one-lane slices;
* ``evaluate`` runs these controllers through the compiled loop (the per-step path is
  patched to raise), noisy sensors included, and falls back to the per-step path where
  the loop does not apply (state fields in the observation, a policy without a compiled
  twin);
* a non-finite response raises the per-step path's error, naming the same lane.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest

import mr_isolation_env.sim.batch_runner as batch_runner
from baselines.registry import policy_factory
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.evaluation import harness
from mr_isolation_env.evaluation.harness import evaluate, make_env
from mr_isolation_env.ground_motions.suites import get_record
from mr_isolation_env.policy import closed_loop_block, lane_kernel

RECORDS = ["Kobe", "El Centro"]
NAMES = ("hierarchical", "clipped-optimal", "hierarchical-relative")


def _table(per_step: bool, **kw):
    f = {n: policy_factory(n) for n in NAMES}
    if not per_step:
        return evaluate(f, records=RECORDS, **kw)
    with mock.patch.object(batch_runner, "closed_loop_block", lambda policy: None):
        return evaluate(f, records=RECORDS, **kw)


@pytest.fixture(scope="module")
def tables():
    return _table(False), _table(True)


def test_compiled_loop_gives_the_per_step_J_bit_for_bit(tables):
    a, b = tables
    assert len(a) == len(NAMES) * len(RECORDS) * 2
    assert list(a.policy) == list(b.policy) and list(a.record) == list(b.record)
    ja, jb = a[list(J_NAMES)].to_numpy(), b[list(J_NAMES)].to_numpy()
    assert np.all(np.isfinite(ja)) and np.all(ja > 0.0)
    assert np.array_equal(ja, jb)  # same functions, same order, per lane: the same bits
    assert a.equals(b)


def test_peaks_equal_bit_for_bit_on_the_runner():
    """run_peaks_batch itself, one twin, two records: the compiled loop's peaks against
    the per-step loop's (ResponsePeaks compare every field exactly)."""
    env = make_env()
    grounds = [get_record(r).components("FP-x/FN-y", 1.0, dt=0.005) for r in RECORDS]
    for name in ("hierarchical", "clipped-optimal"):
        runs = []
        for patched in (False, True):
            twin = lane_kernel(policy_factory(name)(env))
            twin.reset(len(grounds))
            assert closed_loop_block(twin) is not None
            if patched:
                with mock.patch.object(batch_runner, "closed_loop_block", lambda policy: None):
                    runs.append(batch_runner.run_peaks_batch(env.building, grounds, twin))
            else:
                with mock.patch.object(type(twin), "act_into", side_effect=AssertionError):
                    runs.append(batch_runner.run_peaks_batch(env.building, grounds, twin))
        assert runs[0] == runs[1], name
        assert runs[0][0].iso > 0.0 and runs[0][0] != runs[0][1]


def test_evaluate_uses_the_compiled_loop(tables):
    """With the per-step paths raising, the default controllers still evaluate."""
    with mock.patch.object(harness._Lanes, "act_into", side_effect=AssertionError("per step")), \
            mock.patch.object(batch_runner, "policy_commands", side_effect=AssertionError("per step")):
        got = _table(False)
    assert got.equals(tables[0])


def test_falls_back_where_the_loop_does_not_apply():
    """State fields in the observation (filled in Python) take the per-step path; noisy
    sensors no longer do (tests/test_compiled_randomised.py checks them bit for bit)."""
    from mr_isolation_env.plant.observation import DEFAULT_FIELDS

    f = {"hierarchical": policy_factory("hierarchical")}
    with mock.patch.object(batch_runner, "closed_loop_block", side_effect=AssertionError("called")):
        t = evaluate(f, records=RECORDS[:1], orientations=("FP-x/FN-y",),
                     config={"observation": (*DEFAULT_FIELDS, "elapsed_time")})
    assert np.all(np.isfinite(t[list(J_NAMES)].to_numpy()))
    with mock.patch.object(batch_runner, "policy_commands", side_effect=AssertionError("per step")), \
            mock.patch.object(harness._Lanes, "act_into", side_effect=AssertionError("per step")):
        noisy = evaluate(f, records=RECORDS[:1], orientations=("FP-x/FN-y",),
                         config={"sensor_noise": 0.02})
    assert np.all(np.isfinite(noisy[list(J_NAMES)].to_numpy()))
    env = make_env()
    plain = harness._Lanes([lane_kernel(policy_factory("hierarchical")(env)),
                            lambda obs: np.zeros((obs.shape[0], 16))], 1)
    assert plain.closed_loop_block() is None


def test_non_finite_response_raises_as_the_per_step_path():
    """A ground acceleration of 1e300 m/s² from sample 300 on overflows the response:
    both paths raise the same error, naming the same lane."""
    env = make_env()
    g = get_record("Kobe").components("FP-x/FN-y", 1.0, dt=0.005).copy()
    g[300:] = 1e300
    grounds = [get_record("El Centro").components("FP-x/FN-y", 1.0, dt=0.005), g]
    errors = []
    for patched in (False, True):
        twin = lane_kernel(policy_factory("hierarchical")(env))
        with mock.patch.object(batch_runner, "closed_loop_block",
                               (lambda policy: None) if patched else closed_loop_block):
            with pytest.raises((FloatingPointError, ValueError)) as e:
                batch_runner.run_peaks_batch(env.building, grounds, twin)
        errors.append((type(e.value), str(e.value)))
    assert errors[0] == errors[1]
    assert "lane(s) [1]" in errors[0][1]  # sim.check_finite names the lane first
