"""Criteria J1–J9 (SPEC §6)."""

from __future__ import annotations

import numpy as np
import pytest

from mr_isolation_env.criteria.indices import criteria, response_peaks
from mr_isolation_env.plant.model import BuildingModel
from mr_isolation_env.sim.simulation import DT, simulate, uncontrolled_response


@pytest.fixture(scope="module")
def elcentro(bench_ground):
    return np.ascontiguousarray(bench_ground("El Centro", "FP-x/FN-y")[:3000])


def test_uncontrolled_normalises_to_one(elcentro):
    m = BuildingModel()
    unc = uncontrolled_response(m, elcentro)
    J = criteria(unc, unc)
    for j in ("J1", "J2", "J3", "J4", "J5", "J7", "J8"):
        assert J[j] == pytest.approx(1.0, abs=1e-12)
    assert J["J6"] == 0.0 and J["J9"] == 0.0


@pytest.mark.parametrize("v", [0.0, 1.0])
def test_passive_energy_ratio_between_0_and_1(elcentro, v):
    m = BuildingModel()
    h = simulate(m, elcentro, lambda obs: np.full(16, v))
    J = criteria(h, uncontrolled_response(m, elcentro))
    assert 0.0 < J["J9"] < 1.0
    assert J["J6"] > 0.0
    # more voltage, more force: passive-on J6 well above passive-off
    if v == 1.0:
        assert J["J6"] > 0.3


def test_devices_take_a_large_share_of_input_energy(elcentro):
    """Passive-on: the devices dissipate 30–100 % of the ground's work (J9)."""
    m = BuildingModel()
    h = simulate(m, elcentro, lambda obs: np.ones(16))
    p = response_peaks(h)
    # the devices take a large part of the input, never more than all of it
    assert 0.3 < p.device_energy / p.input_energy < 1.0


def test_running_criteria_equal_history_criteria(elcentro):
    """The env's step-by-step accumulators give the J of the stored history, and the
    reward terms peak at exactly 1 for the uncontrolled building normalised by itself."""
    from mr_isolation_env.criteria.running import (
        N_ACC,
        accumulate_lanes,
        criteria_from_running,
        normaliser,
        peaks_from_running,
    )

    m = BuildingModel()
    unc = uncontrolled_response(m, elcentro)
    u = response_peaks(unc)
    h = simulate(m, elcentro, lambda obs: np.full(16, 0.5))
    for hist in (unc, h):
        acc = np.zeros((1, N_ACC))
        terms = np.zeros((1, 9))
        reward = np.zeros(1)
        weights = np.ones(9) / 9
        norm = normaliser(u)[None]
        T = []
        for k in range(hist.y.shape[0]):
            first = np.array([k == 0])
            accumulate_lanes(hist.y[k:k + 1], hist.ground[k:k + 1], first, np.ones(1, bool), acc,
                             norm, weights, DT, terms, reward)
            T.append(terms[0].copy())
            assert reward[0] == pytest.approx(-terms[0].mean(), rel=1e-12)
        p_run, p_hist = peaks_from_running(acc[0]), response_peaks(hist)
        for f in p_hist.__dataclass_fields__:
            assert getattr(p_run, f) == pytest.approx(getattr(p_hist, f), rel=1e-10, abs=1e-12), f
        J = criteria_from_running(acc[0], u)
        assert J == pytest.approx(criteria(hist, u), rel=1e-10)
    T = np.array(T)
    assert T[:, 5].max() > 0  # device force term
    # Σ_t q9 = device energy / uncontrolled input energy (trapezoid vs rectangle sum)
    assert T[:, 8].sum() == pytest.approx(p_run.device_energy / u.input_energy, rel=0.01)


def test_uncontrolled_terms_peak_at_one(elcentro):
    from mr_isolation_env.criteria.running import N_ACC, accumulate_lanes, normaliser

    m = BuildingModel()
    unc = uncontrolled_response(m, elcentro)
    u = response_peaks(unc)
    n = unc.y.shape[0]
    acc, terms, reward = np.zeros((1, N_ACC)), np.zeros((1, 9)), np.zeros(1)
    T = np.zeros((n, 9))
    for k in range(n):
        accumulate_lanes(unc.y[k:k + 1], unc.ground[k:k + 1], np.array([k == 0]), np.ones(1, bool),
                         acc, normaliser(u)[None], np.ones(9), DT, terms, reward)
        T[k] = terms[0]
    np.testing.assert_allclose(T[:, :5].max(axis=0), 1.0, rtol=1e-12)
    assert T[:, 6].mean() >= 1.0 - 1e-9  # ≥ the dominant point's mean square ratio (= 1)


def test_zero_excitation_is_rejected():
    m = BuildingModel()
    g = np.zeros((400, 2))
    unc = uncontrolled_response(m, g)
    with pytest.raises(ValueError, match="does not move"):
        criteria(unc, unc)
