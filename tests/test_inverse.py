"""Inverse MR-damper model with passivity and limitation (SPEC §3, thesis ch. 3).

The forward model the checks use is written out here from SPEC §3 (not taken from the
package), so a wrong coefficient or segment in ``mr_isolation_env.plant.inverse`` shows up.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mr_isolation_env.plant.inverse import THESIS_INVERSE, InverseModel, inverse_command

# SPEC §3: simplified model r ≈ κ_x d + (κ_ẋa + κ_ẋb v) ḋ + (κ_wa + κ_wb v) sgn(ḋ)
KX, KXD_A, KXD_B = 207.0, 89.64, 292.0
SEGMENTS = ((0.0, 0.52, 65.20, 1720.8), (0.52, 0.9, 902.1, 109.10), (0.9, 1.0, 349.1, 715.30))


def spec_force(v: float, d: float, dv: float, segment: int | None = None) -> float:
    """SPEC §3 forward model with a given κ_w segment (default: the one v lies in)."""
    if segment is None:
        segment = next(i for i, (lo, hi, *_) in enumerate(SEGMENTS) if v <= hi)
    _, _, a, b = SEGMENTS[segment]
    return KX * d + (KXD_A + KXD_B * v) * dv + (a + b * v) * np.sign(dv)


def spec_force_candidates(v: float, d: float, dv: float) -> list[float]:
    """Forces of every segment v belongs to (two at a shared segment end)."""
    return [spec_force(v, d, dv, i) for i, (lo, hi, *_) in enumerate(SEGMENTS) if lo <= v <= hi]


def matches(v: float, r: float, d: float, dv: float, rtol: float = 1e-9) -> bool:
    return any(abs(f - r) <= rtol * abs(r) for f in spec_force_candidates(v, d, dv))


# states: stroke (m), stroke velocity of either sign (m/s), away from ḋ = 0
strokes = st.floats(-0.6, 0.6, allow_nan=False)
speeds = st.floats(1e-4, 2.0, allow_nan=False)
signs = st.sampled_from([-1.0, 1.0])


def test_coefficients_are_thesis_table_3_1():
    m = THESIS_INVERSE
    assert (m.kx, m.kxd_a, m.kxd_b) == (KX, KXD_A, KXD_B)
    assert tuple(m.segments) == SEGMENTS


@pytest.mark.parametrize("v", [0.0, 0.1, 0.3, 0.52, 0.6, 0.75, 0.9, 0.95, 1.0])
@pytest.mark.parametrize("dv", [-0.7, -1e-3, 2e-3, 0.4])
def test_package_forward_model_is_spec_forward_model(v, dv):
    d = 0.13
    assert THESIS_INVERSE.force(v, d, dv) == pytest.approx(spec_force(v, d, dv), rel=1e-12)


@settings(max_examples=400, deadline=None)
@given(d=strokes, speed=speeds, sign=signs, segment=st.sampled_from([0, 1, 2]),
       frac=st.floats(0.001, 0.999))
def test_command_realises_requested_force_in_range(d, speed, sign, segment, frac):
    """Inside the realisable range (and passive), the model at the command gives r*."""
    dv = sign * speed
    lo, hi, *_ = SEGMENTS[segment]
    v_true = lo + frac * (hi - lo)
    r = spec_force(v_true, d, dv, segment)
    assume(r * dv > 0)  # passive targets only (the others are tested below)
    v = float(inverse_command(r, d, dv))
    assert 0.0 <= v <= 1.0
    assert matches(v, r, d, dv), (v, v_true, r, [spec_force(v, d, dv, i) for i in range(3)])


@settings(max_examples=300, deadline=None)
@given(d=strokes, speed=speeds, sign=signs,
       v_true=st.one_of(st.floats(0.02, 0.50), st.floats(0.55, 0.82), st.floats(0.93, 0.99)))
def test_command_is_unique_inverse_where_model_is_monotone(d, speed, sign, v_true):
    """Away from the two segment joints (where the table's κ_w steps down, so two
    commands give the same force) the command is the voltage that produced r*."""
    dv = sign * speed
    r = spec_force(v_true, d, dv)
    assume(r * dv > 0)
    assert float(inverse_command(r, d, dv)) == pytest.approx(v_true, abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(d=strokes, speed=speeds, sign=signs, excess=st.floats(1e-6, 3000.0))
def test_below_v0_surface_gives_zero(d, speed, sign, excess):
    dv = sign * speed
    r = spec_force(0.0, d, dv) - np.sign(dv) * excess  # less resistance than v = 0 gives
    assert float(inverse_command(r, d, dv)) == 0.0


@settings(max_examples=300, deadline=None)
@given(d=strokes, speed=speeds, sign=signs, excess=st.floats(1e-6, 5000.0))
def test_above_v1_surface_gives_one(d, speed, sign, excess):
    dv = sign * speed
    r = spec_force(1.0, d, dv) + np.sign(dv) * excess  # more than the device can give
    assume(r * dv > 0)
    assert float(inverse_command(r, d, dv)) == 1.0


@pytest.mark.parametrize("dv", [-0.3, 0.3])
def test_on_the_surfaces(dv):
    d = 0.05
    assert float(inverse_command(spec_force(0.0, d, dv), d, dv)) == pytest.approx(0.0, abs=1e-12)
    assert float(inverse_command(spec_force(1.0, d, dv), d, dv)) == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(d=strokes, dv=st.floats(-2.0, 2.0), r=st.floats(-5000.0, 5000.0))
def test_passivity_active_force_gives_zero(d, dv, r):
    """r*·ḋ ≤ 0: the device would have to push along its own motion → 0 (even if the
    simplified model, through κ_x d, could give that force)."""
    assume(r * dv <= 0)
    assert float(inverse_command(r, d, dv)) == 0.0


@pytest.mark.parametrize("r", [-800.0, -1e-3, 0.0, 1e-3, 800.0, 1e5])
@pytest.mark.parametrize("d", [-0.4, 0.0, 0.4])
def test_zero_velocity_gives_zero(r, d):
    assert float(inverse_command(r, d, 0.0)) == 0.0
    assert float(inverse_command(r, d, -0.0)) == 0.0


def test_passivity_overrides_stroke_term():
    # d large and negative: the v=0 surface is below zero for ḋ > 0, so r* = −50 kN lies
    # inside the model's range, but resisting with a negative force while ḋ > 0 is active
    d, dv = -0.6, 0.01
    assert spec_force(0.0, d, dv) < -50.0 < spec_force(1.0, d, dv)
    assert float(inverse_command(-50.0, d, dv)) == 0.0


def test_vectorised_over_lanes_and_devices():
    rng = np.random.default_rng(3)
    L = 37
    d = rng.uniform(-0.6, 0.6, (L, 16))
    dv = rng.uniform(-1.5, 1.5, (L, 16))
    dv[0, :4] = 0.0
    r = rng.uniform(-2500, 2500, (L, 16))
    v = inverse_command(r, d, dv)
    assert v.shape == (L, 16)
    assert np.all((v >= 0) & (v <= 1))
    each = np.array([[float(inverse_command(r[i, j], d[i, j], dv[i, j])) for j in range(16)]
                     for i in range(L)])
    np.testing.assert_array_equal(v, each)
    # every element obeys the rules
    for i in range(L):
        for j in range(16):
            ri, di, dvi, vi = r[i, j], d[i, j], dv[i, j], v[i, j]
            s = np.sign(dvi)
            if ri * dvi <= 0:
                assert vi == 0.0
            elif s * ri <= s * spec_force(0.0, di, dvi):
                assert vi == 0.0
            elif s * ri >= s * spec_force(1.0, di, dvi):
                assert vi == 1.0
            else:
                assert matches(vi, ri, di, dvi), (i, j, ri, di, dvi, vi)
    # a mix of the three outcomes is exercised
    inside = (v > 0) & (v < 1)
    assert inside.sum() > 50 and (v == 0).sum() > 50 and (v == 1).sum() > 20


def test_broadcasts_scalar_target():
    d = np.linspace(-0.3, 0.3, 16)[None, :].repeat(3, axis=0)
    dv = np.full((3, 16), 0.25)
    v = inverse_command(500.0, d, dv)
    assert v.shape == (3, 16)
    np.testing.assert_array_equal(v, inverse_command(np.full((3, 16), 500.0), d, dv))
    for vi, di in zip(v[0], d[0]):
        assert matches(vi, 500.0, di, 0.25)


def test_custom_model_coefficients_are_used():
    m = InverseModel(kx=0.0, kxd_a=0.0, kxd_b=0.0, segments=((0.0, 1.0, 100.0, 900.0),))
    # r = 100 + 900 v for ḋ > 0 → v = 0.5 for r* = 550
    assert float(m.command(550.0, 0.7, 0.2)) == pytest.approx(0.5, abs=1e-12)
    assert float(m.command(-550.0, 0.7, -0.2)) == pytest.approx(0.5, abs=1e-12)
