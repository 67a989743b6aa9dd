"""The building as built: plant draws, the true plant vs the design model, device faults."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.clipped_optimal import ClippedOptimal
from mr_isolation_env.envs.env import MRBaseIsolationEnv
from mr_isolation_env.plant.faults import DEVICE_NAMES, SCENARIOS, get_scenario
from mr_isolation_env.plant.model import BuildingModel
from mr_isolation_env.plant.uncertainty import (FORCE_INDEX, PARAMETERS, PRESETS, draw,
                                                fixed_draw, perturbed_building, resolve)

KOBE = {"record": "Kobe", "orientation": "FP-x/FN-y"}
#: bc99858 (before this module): Kobe FP-x/FN-y, seed 3, constant commands linspace(0, 1, 16)
TODAY_J = {"J1": 0.8777887932290553, "J2": 0.8281130339315527, "J3": 0.8081163227020789,
           "J4": 0.9407267216222187, "J5": 1.481648630696869, "J6": 0.2910893279596305,
           "J7": 0.3799288949910274, "J8": 0.9490915391982329, "J9": 0.8266810262296579}
TODAY_RETURN = -0.8950591337672906


def _episode(env, options=None, seed=3, steps=None, action=None):
    obs, info0 = env.reset(seed=seed, options=options)
    a = np.linspace(0, 1, 16).astype(np.float32) if action is None else action
    ret, k = 0.0, 0
    while True:
        obs, r, te, tr, info = env.step(a)
        ret += r
        k += 1
        if te or tr or (steps is not None and k >= steps):
            return info0, info, ret


@pytest.mark.parametrize("spec", [None, "none", "nominal", {"k_super": 0.0}])
def test_nominal_preset_reproduces_todays_J_bitwise(spec):
    env = MRBaseIsolationEnv({"records": ["Kobe"], "randomise": spec})
    info0, info, ret = _episode(env, {"orientation": "FP-x/FN-y"})
    # bit for bit against the env without the key, run here (the kernels reassociate, so
    # another CPU rounds differently from the one that recorded TODAY_J) ...
    _, plain, plain_ret = _episode(MRBaseIsolationEnv({"records": ["Kobe"]}),
                                   {"orientation": "FP-x/FN-y"})
    assert info["J"] == plain["J"]
    assert ret == plain_ret
    # ... and to 1e-12 against bc99858's figures
    for j, v in TODAY_J.items():
        assert info["J"][j] == pytest.approx(v, rel=1e-12, abs=0)
    assert ret == pytest.approx(TODAY_RETURN, rel=1e-12, abs=0)
    assert "plant" not in info0


def test_draws_reproducible_from_seed_and_different_across_seeds():
    env = MRBaseIsolationEnv({"randomise": "moderate"})
    a = env.reset(seed=11, options=KOBE)[1]["plant"]
    b = env.reset(seed=12, options=KOBE)[1]["plant"]
    c = MRBaseIsolationEnv({"randomise": "moderate"}).reset(seed=11, options=KOBE)[1]["plant"]
    assert a == c
    assert a["k_super"] != b["k_super"] and a["damper_device"] != b["damper_device"]
    # the next episode of the same env draws a new plant
    d = env.reset(options=KOBE)[1]["plant"]
    assert d != b
    w = PRESETS["moderate"]
    assert abs(a["k_super"] - 1) <= w["k_super"] and 0 <= a["latency"] <= w["latency"]


def test_nominal_is_the_mean_of_the_draws():
    widths = resolve("severe")
    rng = np.random.default_rng(0)
    ds = [draw(widths, rng) for _ in range(4000)]
    for k in ("k_super", "c_super", "mass", "k_bearing", "c_bearing", "damper", "eta"):
        x = np.array([getattr(d, k) for d in ds])
        # uniform on 1 ± a: standard error a/√(3·4000) < 0.004 for a ≤ 0.5
        assert abs(x.mean() - 1.0) < 0.015, k
        assert x.min() >= 1 - widths[k] and x.max() <= 1 + widths[k]
    dev = np.array([d.damper_device for d in ds])
    assert abs(dev.mean() - 1.0) < 0.005 and dev.std() > 0.05
    assert {d.measurement_delay for d in ds} == set(range(5))


def test_perturbed_building_scales_what_it_says():
    nom = BuildingModel()
    d = fixed_draw("k_super=1.1,c_super=0.8,mass=1.05,k_bearing=0.9,c_bearing=1.2,damper=0.7,eta=2")
    p = perturbed_building(nom, d)
    s0, s1 = nom.superstructure, p.superstructure
    np.testing.assert_allclose(s1.K, 1.1 * s0.K)
    np.testing.assert_allclose(s1.C, 0.8 * s0.C)
    np.testing.assert_allclose(s1.M, 1.05 * s0.M)
    np.testing.assert_allclose(s1.base_mass, 1.05 * s0.base_mass)
    assert p.bearing_stiffness == pytest.approx(0.9 * nom.bearing_stiffness)
    assert p.bearing_damping == pytest.approx(1.2 * nom.bearing_damping)
    assert p.damper.eta == pytest.approx(2 * nom.damper.eta)
    ratio = p.device_p / nom.device_p
    np.testing.assert_allclose(ratio[:, FORCE_INDEX], 0.7)
    rest = np.setdiff1d(np.arange(25), FORCE_INDEX)
    np.testing.assert_array_equal(p.device_p[:, rest], nom.device_p[:, rest])
    assert p.key != nom.key and p.uncontrolled().key != nom.uncontrolled().key


@pytest.mark.parametrize("bad, match", [("moderatee", "unknown preset"), ({"k_sup": 0.1}, "k_sup"),
                                        ({"k_super": 1.5}, "< 1"), ({"latency": 1.5}, "whole"),
                                        ({"eta": float("nan")}, "eta")])
def test_bad_randomise_names_the_key(bad, match):
    with pytest.raises(ValueError, match=match):
        MRBaseIsolationEnv({"randomise": bad})


def test_fixed_draw_errors_name_the_item():
    with pytest.raises(ValueError, match="k_bearing=x"):
        fixed_draw("k_bearing=x")
    with pytest.raises(ValueError, match="stiff"):
        fixed_draw("stiff=0.8")
    assert set(PARAMETERS) >= {"k_super", "latency"}


def _gains(env):
    pol = ClippedOptimal(env.unwrapped.model, env.unwrapped.observation_layout)
    return pol.design.K, pol.design.L


def test_design_model_unchanged_under_perturbation():
    K0, L0 = _gains(MRBaseIsolationEnv())
    fixed = MRBaseIsolationEnv({"bearing_stiffness": 0.8 * BuildingModel().bearing_stiffness,
                                "eta": 30.0})
    rand = MRBaseIsolationEnv({"randomise": "severe"})
    rand.reset(seed=0, options=KOBE)
    for env in (fixed, rand):
        K, L = _gains(env)
        np.testing.assert_array_equal(K, K0)
        np.testing.assert_array_equal(L, L0)
        assert env.building.key != env.nominal_building.key  # but the plant is perturbed
    oracle = MRBaseIsolationEnv({"bearing_stiffness": 0.8 * BuildingModel().bearing_stiffness,
                                 "design_model": "oracle"})
    assert not np.allclose(_gains(oracle)[0], K0)
    with pytest.raises(ValueError, match="design_model"):
        MRBaseIsolationEnv({"design_model": "perfect"})


def test_perturbed_plant_changes_the_response_and_the_normaliser():
    env = MRBaseIsolationEnv({"randomise": "severe"})
    _, info, _ = _episode(env, KOBE, seed=5)
    nominal = MRBaseIsolationEnv()
    _, info_n, _ = _episode(nominal, KOBE, seed=5)
    assert info["J"]["J3"] != info_n["J"]["J3"]
    assert info["peaks"]["base_disp_m"] != info_n["peaks"]["base_disp_m"]
    # J is normalised by the same perturbed building's uncontrolled response
    from mr_isolation_env.sim.simulation import uncontrolled_peaks
    rec = env.record
    g = rec.components(env.orientation, 1.0)
    unc = uncontrolled_peaks(env.building, [g], [("check", rec.label, env.orientation)])[0]
    assert info["J"]["J3"] == pytest.approx(info["peaks"]["base_disp_m"] / unc.iso, rel=1e-12)


@pytest.mark.parametrize("name", [n for n in SCENARIOS if n != "none"])
def test_each_fault_scenario_changes_only_the_devices_it_names(name):
    sc = get_scenario(name + "@0.5")
    named = sc.devices()
    cmd = np.full(16, 0.5, dtype=np.float32)
    n = 400  # 2 s
    ref = MRBaseIsolationEnv()
    _episode(ref, KOBE, steps=n, action=cmd)
    env = MRBaseIsolationEnv({"faults": name + "@0.5"})
    info0, _, _ = _episode(env, KOBE, steps=n, action=cmd)
    assert info0["faults"].startswith(name)
    h, h0 = env.history(), ref.history()
    other = np.setdiff1d(np.arange(16), named)
    # commands and voltages of the devices not named are untouched
    np.testing.assert_array_equal(h.command[:, other], h0.command[:, other])
    np.testing.assert_array_equal(h.voltage[:, other], h0.voltage[:, other])
    # the device parameters of the devices not named are untouched
    p, p0 = env.simulator._p, ref.simulator._p
    np.testing.assert_array_equal(p[other], p0[other])
    # before the onset (0.5 s = step 100) nothing differs at all
    np.testing.assert_array_equal(h.y[:101], h0.y[:101])
    force = h["force"]
    for f in sc.faults:
        d = list(f.devices)
        if f.mode == "disconnected":
            assert np.all(force[101:, d] == 0.0) and np.any(h0["force"][101:, d] != 0.0)
            assert np.all(p[d][:, FORCE_INDEX] == 0.0)
        else:
            level = 0.0 if f.mode == "stuck-off" else 1.0
            assert np.all(h.command[100:, d] == level)
            assert np.all(np.abs(h.voltage[-1, d] - level) < 1e-6)
            np.testing.assert_array_equal(p[d], p0[d])
    assert set(named) <= set(range(16)) and len(DEVICE_NAMES) == 16


def test_disconnected_devices_reconnect_on_reset():
    env = MRBaseIsolationEnv({"faults": "2-of-16-disconnected@1"})
    _episode(env, KOBE, steps=300)
    assert np.all(env.simulator._p[0, FORCE_INDEX] == 0)
    env.reset(seed=0, options=KOBE)
    np.testing.assert_array_equal(env.simulator._p, env.building.device_p)


def test_latency_delays_commands_by_whole_steps():
    from mr_isolation_env.sim.actuators import Actuators

    act = Actuators(2, latency=2)
    seq = [np.full((2, 16), float(k + 1)) for k in range(5)]
    out = [act.apply(c, k, None)[0, 0] for k, c in enumerate(seq)]
    assert out == [0.0, 0.0, 1.0, 2.0, 3.0]


@pytest.mark.parametrize("bad", ["broken", "2-of-16-disconnected@soon"])
def test_bad_fault_scenario_is_named(bad):
    with pytest.raises(ValueError, match="fault scenario"):
        MRBaseIsolationEnv({"faults": bad})


def _vector_episode(cfg, lanes=2, seed=0):
    from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv

    v = MRBaseIsolationVectorEnv(lanes, {"records": ["Kobe"], "orientations": ("FP-x/FN-y",), **cfg})
    v.reset(seed=seed)
    a = np.tile(np.linspace(0, 1, 16).astype(np.float32).astype(float), (lanes, 1))  # as _episode
    while True:
        _, _, te, tr, info = v.step(a)
        if (te | tr).all():
            return v, info


def test_vector_env_draws_one_plant_per_lane_reproducibly():
    v, info = _vector_episode({"randomise": "moderate"})
    d = [x.as_info() for x in v.simulator.draws]
    assert d[0] != d[1] and info["J"]["J3"][0] != info["J"]["J3"][1]
    assert np.all(np.isfinite([info["J"][j] for j in TODAY_J]))
    again, info2 = _vector_episode({"randomise": "moderate"})
    assert [x.as_info() for x in again.simulator.draws] == d
    np.testing.assert_array_equal(info["J"]["J3"], info2["J"]["J3"])


def test_vector_env_faults_match_the_single_env():
    _, info = _vector_episode({"faults": "2-of-16-disconnected"}, lanes=1)
    env = MRBaseIsolationEnv({"faults": "2-of-16-disconnected"})
    _, single, _ = _episode(env, KOBE)
    for j in TODAY_J:
        assert info["J"][j][0] == pytest.approx(single["J"][j], rel=1e-12, abs=1e-15)
