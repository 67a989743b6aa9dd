"""Criteria J1–J9 (SPEC §6)."""

from __future__ import annotations

import numpy as np
import pytest

from mr_isolation_env.criteria import criteria, instantaneous_terms, response_peaks
from mr_isolation_env.model import BuildingModel
from mr_isolation_env.simulation import DT, simulate, uncontrolled_response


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


def test_instantaneous_terms_match_peaks(elcentro):
    m = BuildingModel()
    unc = uncontrolled_response(m, elcentro)
    u = response_peaks(unc)
    terms = np.array([instantaneous_terms(y, u, DT, u.input_energy) for y in unc.y])
    # the uncontrolled response normalised by itself peaks at exactly 1 for J1–J5
    np.testing.assert_allclose(terms[:, :5].max(axis=0), 1.0, rtol=1e-12)
    # the squared terms average to the squared RMS ratio of the dominant point/floor
    assert terms[:, 6].mean() >= 1.0 - 1e-9


def test_zero_excitation_is_rejected():
    m = BuildingModel()
    g = np.zeros((400, 2))
    unc = uncontrolled_response(m, g)
    with pytest.raises(ValueError, match="does not move"):
        criteria(unc, unc)
