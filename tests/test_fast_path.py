"""The fast (modal, parallel) kernel against the plain dense reference (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

from mr_isolation_env.criteria.indices import criteria
from mr_isolation_env.sim.simulation import (
    Simulator,
    simulate,
    simulate_batch,
    uncontrolled_response,
)


@pytest.mark.parametrize("name, orientation", [("Rinaldi", "FP-x/FN-y"), ("Kobe", "FP-y/FN-x"),
                                               ("El Centro", "FP-x/FN-y")])
@pytest.mark.parametrize("v", [0.0, 1.0])
def test_passive_trajectories_agree_to_1e_8(exact_model, bench_ground, name, orientation, v):
    g = bench_ground(name, orientation)
    fast = simulate(exact_model, g, lambda o: np.full(16, v), fast=True)
    plain = simulate(exact_model, g, lambda o: np.full(16, v), fast=False)
    scale = np.abs(plain.y).max(axis=0)
    rel = (np.abs(fast.y - plain.y).max(axis=0) / np.where(scale > 0, scale, 1.0)).max()
    assert rel < 1e-8, rel


def test_switching_policy_J_agree(exact_model, bench_ground):
    from baselines import Hierarchical
    from mr_isolation_env.evaluation.harness import make_env

    env = make_env("benchmark")
    for name in ("Newhall", "Sylmar"):
        g = bench_ground(name, "FP-x/FN-y")
        unc = uncontrolled_response(exact_model, g)
        J = []
        for fast in (True, False):
            pol = Hierarchical.from_env(env)
            J.append(np.array(list(criteria(simulate(exact_model, g, pol.act, fast=fast), unc).values())))
        assert np.abs(J[0] / J[1] - 1).max() < 0.005, (name, J)


def test_batch_lanes_equal_single_runs(bench_ground):
    from mr_isolation_env.plant.model import BuildingModel

    m = BuildingModel()
    gs = [np.ascontiguousarray(bench_ground(n)[:1500]) for n in ("Kobe", "Sylmar", "Ji-Ji")]
    rng = np.random.default_rng(0)
    cmds = rng.uniform(0, 1, (1500, 16))
    k = {"i": 0}

    def pol_batch(obs):
        c = np.tile(cmds[k["i"]], (obs.shape[0], 1))
        k["i"] += 1
        return c

    batch = simulate_batch(m, gs * 4, pol_batch)  # 12 lanes: the parallel build
    for i, g in enumerate(gs):
        k2 = {"i": 0}

        def pol(obs):
            c = cmds[k2["i"]]
            k2["i"] += 1
            return c

        single = simulate(m, g, pol)
        np.testing.assert_allclose(batch[i].y, single.y, rtol=0, atol=1e-12 * np.abs(single.y).max())


def test_modal_state_reconstructs_dense_state():
    from mr_isolation_env.plant.model import BuildingModel

    m = BuildingModel()
    a, b = Simulator(m, 2, fast=True), Simulator(m, 2, fast=False)
    rng = np.random.default_rng(3)
    for _ in range(200):
        c = rng.uniform(0, 1, (2, 16))
        g0, g1 = rng.normal(0, 2, (2, 2)), rng.normal(0, 2, (2, 2))
        a.step(c, g0, g1)
        b.step(c, g0, g1)
    np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-9 * np.abs(b.z).max())
    np.testing.assert_allclose(a.outputs(), b.outputs(), rtol=1e-8, atol=1e-12)
