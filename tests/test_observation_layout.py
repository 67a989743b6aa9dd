"""ObservationLayout works out its slices, size and scale once (cached): the cached values
are the ones the fields give, stay correct per instance, and cannot be changed by callers."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from baselines.base import MeasuredPolicy
from mr_isolation_env.evaluation.harness import make_env
from mr_isolation_env.plant.observation import _SCALES, ObservationLayout

LAYOUTS = [("base_disp", "base_vel", "force"),
           ("ground_acc", "force", "elapsed_time", "base_vel", "base_disp", "stroke_vel"),
           ("voltage",), ()]


def _expected(fields):
    sizes = [len(_SCALES[f]) for f in fields]
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    slices = {f: slice(int(a), int(b)) for f, a, b in zip(fields, starts[:-1], starts[1:])}
    scale = np.concatenate([_SCALES[f] for f in fields]) if fields else np.zeros(0)
    return slices, int(sum(sizes)), scale


@pytest.mark.parametrize("fields", LAYOUTS)
def test_cached_properties_equal_a_fresh_computation(fields):
    lay = ObservationLayout(fields)
    slices, size, scale = _expected(fields)
    for _ in range(2):  # the first call computes, the second reads the cache
        assert lay.slices == slices
        assert lay.size == size
        assert lay.scale.tobytes() == scale.tobytes()
    twin = ObservationLayout(fields)
    assert twin == lay and hash(twin) == hash(lay)  # equality still by the fields alone
    for other in (copy.deepcopy(lay), pickle.loads(pickle.dumps(lay))):
        assert other == lay and other.slices == slices and other.scale.tobytes() == scale.tobytes()


def test_callers_cannot_change_the_cached_values():
    lay = ObservationLayout(LAYOUTS[1])
    with pytest.raises(ValueError):
        lay.scale[0] = 2.0
    lay.slices["force"] = slice(0, 1)  # a fresh dict each time
    assert lay.slices["force"] == slice(2, 18)
    assert ObservationLayout(LAYOUTS[0]).scale is not lay.scale


def test_physical_of_named_fields_equals_the_whole_unscaling():
    lay = ObservationLayout(LAYOUTS[1])
    obs = np.random.default_rng(0).normal(size=(5, lay.size)).astype(np.float32)
    whole = lay.physical(obs)
    assert set(whole) == set(lay.fields)
    some = lay.physical(obs, ("base_vel", "ground_acc"))
    assert list(some) == ["base_vel", "ground_acc"]
    for f, v in some.items():
        assert v.tobytes() == whole[f].tobytes()
        assert v.tobytes() == (obs[:, lay.slices[f]].astype(float) * _SCALES[f]).tobytes()
    with pytest.raises(ValueError, match="floor_acc"):
        lay.physical(obs, ("floor_acc",))


def test_policy_measurements_are_the_unscaled_fields():
    env = make_env(observation=("ground_acc", "base_disp", "force", "base_vel"))
    pol = MeasuredPolicy.from_env(env)
    obs = np.random.default_rng(1).normal(size=(4, env.observation_layout.size)).astype(np.float32)
    m = pol.measurements(obs)
    sl = env.observation_layout.slices
    assert np.array_equal(m.base_disp, obs[:, sl["base_disp"]].astype(float) * [0.5, 0.5, 0.01])
    assert np.array_equal(m.base_vel, obs[:, sl["base_vel"]].astype(float) * [1.0, 1.0, 0.02])
    assert np.array_equal(m.force, obs[:, sl["force"]].astype(float) * 1000.0)
    assert np.array_equal(m.stroke, m.base_disp @ np.asarray(env.model.P).T)
    one = pol.measurements(obs[0])
    assert np.array_equal(one.force, m.force[:1])
