"""Agreement with an independent implementation on the exact benchmark structure (issue 2)."""

from __future__ import annotations

import numpy as np
import pytest

from mr_isolation_env.criteria.indices import criteria, response_peaks
from mr_isolation_env.plant.building import published_superstructure
from mr_isolation_env.plant.model import BuildingModel
from mr_isolation_env.sim.simulation import simulate, uncontrolled_response

from .conftest import BENCH_NAMES

# record, orientation, passive voltage, J1..J9 of the independent implementation
PASSIVE_CASES = [
    ("Rinaldi", "FP-x/FN-y", 1.0, "0.978 0.990 0.458 1.027 1.150 0.354 0.270 0.953 0.847"),
    ("Rinaldi", "FP-x/FN-y", 0.0, "1.003 1.002 0.884 1.002 1.009 0.048 0.823 0.887 0.373"),
    ("El Centro", "FP-y/FN-x", 1.0, "0.751 0.840 0.216 1.714 2.821 0.731 0.127 1.735 0.795"),
    ("Newhall", "FP-x/FN-y", 0.0, "0.954 0.944 0.847 0.968 0.964 0.046 0.764 0.812 0.411"),
]
UNCONTROLLED_PEAK_BASE_DISP = {"Newhall": 0.824, "Sylmar": 1.016, "El Centro": 0.448,
                               "Rinaldi": 0.974, "Kobe": 0.528, "Ji-Ji": 1.678, "Erzinkan": 1.191}


@pytest.mark.parametrize("name, orientation, v, ref", PASSIVE_CASES)
def test_passive_J_match_independent_values(exact_model, bench_ground, name, orientation, v, ref):
    g = bench_ground(name, orientation)
    unc = uncontrolled_response(exact_model, g)
    h = simulate(exact_model, g, lambda obs: np.full(16, v))
    J = np.array(list(criteria(h, unc).values()))
    np.testing.assert_allclose(J, np.array(ref.split(), float), atol=0.02)


@pytest.mark.parametrize("name", BENCH_NAMES)
def test_uncontrolled_peak_base_displacement(exact_model, bench_ground, name):
    h = uncontrolled_response(exact_model, bench_ground(name, "FP-x/FN-y"))
    assert response_peaks(h).iso == pytest.approx(UNCONTROLLED_PEAK_BASE_DISP[name], rel=0.02)


@pytest.fixture(scope="module")
def reconstructed_vs_exact(exact_model, bench_ground):
    rec = BuildingModel(superstructure=published_superstructure()).uncontrolled()
    ex = exact_model.uncontrolled()
    rows = []
    for name in BENCH_NAMES:
        for o in ("FP-x/FN-y", "FP-y/FN-x"):
            g = bench_ground(name, o)
            a, b = response_peaks(simulate(rec, g)), response_peaks(simulate(ex, g))
            rows.append((name, o, a.iso / b.iso, a.drift / b.drift, a.acc / b.acc))
    return rows


def test_reconstructed_base_displacement_within_5_percent(reconstructed_vs_exact):
    for name, o, iso, _, _ in reconstructed_vs_exact:
        assert abs(iso - 1) < 0.05, (name, o, iso)


def test_reconstructed_drift_and_acceleration_known_gap(reconstructed_vs_exact):
    """The uncoupled shear-chain reconstruction cannot reach 5 % on drift (see docs/physics.md).

    The published ω² force a soft storey on every shear chain that has them (the exact
    structure is not a shear chain: its stiffness has flexural terms beyond neighbouring
    storeys), so peak drift is 1.7–2.4× the exact model's and peak floor acceleration
    0.76–0.98 of it. This test pins the gap so a change in either model shows up; issue 2's
    5 % target for these two is not met (benchmarks/reconstruction_study.py).
    """
    drift = np.array([r[3] for r in reconstructed_vs_exact])
    acc = np.array([r[4] for r in reconstructed_vs_exact])
    # measured: drift 1.72–2.44, acceleration 0.76–0.98
    assert np.all((drift > 1.6) & (drift < 2.6)), drift.round(3)
    assert np.all((acc > 0.7) & (acc < 1.05)), acc.round(3)
