"""The structured controller (agents.search.structured), its CMA-ES search (agents.search.cmaes) and the
shipped result (agents/shipped/cmaes.json)."""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from agents.search.cmaes import CaseSet, classical_targets, load_result, objective, search
from agents.search.structured import FEATURES, StructuredPolicy, default_params, validate_params
from baselines.clipped_optimal import ClippedOptimal, design_lqg
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.evaluation.harness import evaluate, make_env

SHIPPED = Path(__file__).resolve().parents[1] / "agents" / "shipped" / "cmaes.json"
SHORT_TRAIN = ["Nahanni, Canada / Site 2", "Northridge / Canyon Country-WLC"]
SHORT_VAL = ["Gazli, USSR / Karakyr"]


@pytest.fixture(scope="module")
def env():
    return make_env()


def _obs_sequence(env, n_steps: int = 20, n_lanes: int = 3) -> np.ndarray:
    rng = np.random.default_rng(7)
    size = env.unwrapped.observation_layout.size
    return rng.normal(scale=0.3, size=(n_steps, n_lanes, size)).astype(np.float32)


def _run(policy, seq: np.ndarray) -> np.ndarray:
    policy.reset(seq.shape[1])
    return np.stack([policy.act(o) for o in seq])


def test_policy_acts_in_range_and_is_deterministic(env):
    w = {f: 0.3 * (-1) ** i for i, f in enumerate(FEATURES)}
    p = StructuredPolicy.from_env(env, default_params(w))
    seq = _obs_sequence(env)
    a = _run(p, seq)
    b = _run(p, seq)
    assert a.shape == (20, 3, 16)
    assert np.all((a >= 0) & (a <= 1))
    assert np.array_equal(a, b)
    assert 0 < a.mean() < 1 and len(np.unique(a)) > 10     # continuous, not constant
    p.reset(1)
    assert p.act(seq[0, 0]).shape == (16,)


def test_special_cases_are_the_scripted_controllers(env):
    seq = _obs_sequence(env)
    on = _run(StructuredPolicy.from_env(env, default_params({"bias": 1.0})), seq)
    assert np.all(on == 1.0)
    lqg = default_params({"lqg": 1.0})["lqg"]
    co = ClippedOptimal(env.model, env.observation_layout,
                        design=design_lqg(env.model, **{**lqg, "noise_rms": tuple(lqg["noise_rms"])}))
    s = StructuredPolicy.from_env(env, default_params({"lqg": 1.0}))
    assert np.array_equal(_run(s, seq), _run(co, seq))


def test_population_lanes_are_members(env):
    seq = _obs_sequence(env, n_lanes=2)
    th = np.zeros((2, len(FEATURES)))
    th[0, FEATURES.index("sky_velocity")] = 1.5
    th[1, FEATURES.index("stroke")] = 2.0
    pop = StructuredPolicy.population(env, th)
    both = _run(pop, np.concatenate([seq, seq], axis=1))
    for m in range(2):
        single = StructuredPolicy.from_env(env, {"weights": dict(zip(FEATURES, th[m]))})
        np.testing.assert_allclose(both[:, 2 * m:2 * m + 2], _run(single, seq), rtol=0, atol=1e-12)


def test_reset_lanes_restarts_only_those_lanes(env):
    seq = _obs_sequence(env, n_lanes=2)
    w = {"sky_velocity": 1.0, "lqg_force": 0.5, "hier": 0.5}
    p = StructuredPolicy.from_env(env, {"weights": w})
    first = _run(p, seq)
    p.reset_lanes(np.array([True, False]))
    again = np.stack([p.act(o) for o in seq])
    np.testing.assert_array_equal(again[:, 0], first[:, 0])      # lane 0 starts afresh
    assert not np.array_equal(again[:, 1], first[:, 1])          # lane 1 keeps its estimate


@pytest.mark.parametrize("params", [
    {"weights": {"nope": 1.0}},
    {"weights": {"bias": float("nan")}},
    {"scales": {"stroke_m": -0.1}},
    {"lqg": {"d_ref": 0.0}},
    {"zeta_kn": -1.0},
    {"leak_time_s": -1.0},
    {"colour": 1},
])
def test_bad_parameters_raise(params):
    with pytest.raises(ValueError):
        validate_params(params)


def test_bad_thetas_raise(env):
    with pytest.raises(ValueError):
        StructuredPolicy.population(env, np.zeros((2, 3)))
    with pytest.raises(ValueError):
        StructuredPolicy.population(env, np.zeros((2, len(FEATURES)))).reset(3)


def test_objective_is_the_target_minimax():
    J = {"J3": 0.55, "J4": 0.85, "J5": 0.90}
    assert objective(J) == pytest.approx(1.5)
    assert objective({**J, "J5": 1.8}) == pytest.approx(2.0 + 0.5 * 4 / 3)


def test_tiny_search_writes_valid_json(tmp_path):
    pytest.importorskip("cma")  # the [train] extra
    out = tmp_path / "r.json"
    ticks = []
    r = search(seed=3, generations=2, popsize=3, batch_records=1, features=["bias", "sky"],
               x0={"sky": 0.5}, train_records=SHORT_TRAIN, val_records=SHORT_VAL, val_every=1,
               train_max_duration_s=8.0, out=out, log=None,
               progress=lambda gen, total: ticks.append((gen, total)))
    assert ticks == [(1, 2), (2, 2)]  # one call per generation (the CLI's progress bar)
    data = load_result(out)
    assert data == json.loads(json.dumps(r))
    assert data["policy"] == "agents.search.structured:StructuredPolicy"
    assert data["env_config"]["observation"] == ["base_disp", "base_vel", "force"]
    prov = data["provenance"]
    assert prov["seed"] == 3 and prov["generations"] == 2
    assert prov["evaluations"] == 2 * 3 * 2          # generations × popsize × cases
    assert len(data["learning_curve"]) == 3           # gen 0, 1, 2
    assert prov["val_score"] == pytest.approx(min(s for _, s in data["learning_curve"]), abs=1e-5)
    w = data["params"]["weights"]
    assert set(w) == set(FEATURES)
    assert all(w[f] == 0.0 for f in FEATURES if f not in ("bias", "sky"))
    # the recorded validation J is what the selected parameters give
    val = CaseSet("out-of-sample-val", SHORT_VAL)
    J = val.run(np.array([[w[f] for f in FEATURES]]), data["params"])[0]
    assert prov["objective_form"] == "classical"
    refs = classical_targets(val.reference())
    assert data["objective"]["validation_references"] == {k: round(v, 5) for k, v in refs.items()}
    assert objective(J, refs) == pytest.approx(prov["val_score"], abs=1e-9)


def test_classical_reference_is_the_best_controller_per_index():
    """(O2)'s references are the hierarchical / clipped-optimal runs on the same cases:
    they equal the harness's J for those controllers, and the per-index minimum is taken."""
    from mr_isolation_env.evaluation.harness import evaluate
    from mr_isolation_env.policy_names import policy_factory

    val = CaseSet("out-of-sample-val", SHORT_VAL)
    ref = val.reference()
    assert ref.shape == (2, len(val), 9)
    df = evaluate({n: policy_factory(n) for n in ("hierarchical", "clipped-optimal")},
                  suite="out-of-sample-val", records=SHORT_VAL)
    for p, name in enumerate(("hierarchical", "clipped-optimal")):
        sub = df[df.policy == name][list(J_NAMES)].to_numpy()
        np.testing.assert_allclose(ref[p], sub, rtol=0, atol=1e-12)
    t = classical_targets(ref)
    means = ref.mean(axis=1)
    for k in ("J3", "J4", "J5"):
        j = J_NAMES.index(k)
        assert t[k] == min(means[0, j], means[1, j])
    # a law equal to the best controller on every index scores exactly 1.5
    assert objective(t, t) == pytest.approx(1.5)


def test_search_refuses_an_unknown_objective_form():
    pytest.importorskip("cma")  # the [train] extra: search() imports it first
    with pytest.raises(ValueError, match="objective_form"):
        search(objective_form="fixed", generations=1, log=None)


@pytest.mark.parametrize("name", ["cmaes.json", "cmaes-classical.json"])
def test_shipped_agent_reproduces_its_benchmark_numbers(name):
    data = load_result(SHIPPED.with_name(name))
    assert data["provenance"]["train_suite"] == "out-of-sample-train"
    assert data["provenance"]["val_suite"] == "out-of-sample-val"
    df = evaluate({"cmaes": partial(StructuredPolicy.from_env, params=data["params"])},
                  suite="benchmark")
    assert len(df) == 14
    for k in ("J3", "J4", "J5"):
        assert df[k].mean() == pytest.approx(data["benchmark"][k], abs=0.005), k
    if name == "cmaes-classical.json":  # (O2): no fixed targets, references of the same cases
        assert data["provenance"]["objective_form"] == "classical"
        assert data["seeds"]["seeds"] == [0, 1, 2]


def test_a_structured_agent_loads_by_the_module_name_it_was_shipped_with(env, tmp_path, monkeypatch):
    """Shipped JSONs (and users' result files) name ``agents.structured:StructuredPolicy``,
    the law's module before ``agents/`` was split into wings; the alias table of the loader
    resolves it to the class the new name gives, with its parameter check; a name that was
    never a module still fails with the JSON's key."""
    from agents.sb3 import loading

    shipped = [json.loads(p.read_text()) for p in sorted(loading.shipped_dir().rglob("*.json"))]
    structured = [d for d in shipped if d.get("kind") == "structured"]
    assert len(structured) >= 3 and {d["policy"] for d in structured} == {"agents.structured:StructuredPolicy"}
    assert loading.POLICY_MODULE_ALIASES == {"agents.structured": "agents.search.structured"}
    monkeypatch.setattr(loading, "shipped_dir", lambda: tmp_path)
    params = {"weights": {"hier": 1.0, "sky": 0.5}}
    seq = _obs_sequence(env)
    acts = {}
    for name, policy in (("old", "agents.structured:StructuredPolicy"),
                         ("new", "agents.search.structured:StructuredPolicy")):
        (tmp_path / f"{name}.json").write_text(json.dumps({"kind": "structured", "policy": policy,
                                                           "params": params}))
        policy_obj = loading.agent_factory(name)(env)
        assert type(policy_obj) is StructuredPolicy
        acts[name] = _run(policy_obj, seq)
    np.testing.assert_array_equal(acts["old"], acts["new"])
    (tmp_path / "bad.json").write_text(json.dumps({"kind": "structured", "params": {"weights": {"nope": 1.0}},
                                                   "policy": "agents.structured:StructuredPolicy"}))
    with pytest.raises(ValueError, match="key 'params'.*nope"):
        loading.agent_factory("bad")
    (tmp_path / "gone.json").write_text(json.dumps({"kind": "structured", "params": params,
                                                    "policy": "agents.cmaes:StructuredPolicy"}))
    with pytest.raises(ValueError, match="key 'policy'"):
        loading.agent_factory("gone")


def test_seeds_run_apart_combine_like_one_run(tmp_path):
    """``--combine``: the best seed by validation, every seed's numbers beside it."""
    from agents.search.cmaes import combine_seeds, main

    base = load_result(SHIPPED)
    runs = []
    for seed, score in ((0, 1.5), (1, 1.2), (2, 1.4)):
        r = json.loads(json.dumps(base))
        r["provenance"]["seed"], r["provenance"]["val_score"] = seed, score
        r["benchmark"] = {k: 0.1 * (seed + 1) for k in J_NAMES}
        path = tmp_path / f"seed{seed}.json"
        path.write_text(json.dumps(r))
        runs.append(path)
    assert main(["--combine", *map(str, runs), "--out", str(tmp_path / "best.json")]) == 0
    best = json.loads((tmp_path / "best.json").read_text())
    assert best["provenance"]["seed"] == 1
    assert best["seeds"]["seeds"] == [0, 1, 2] and best["seeds"]["val_score"] == [1.5, 1.2, 1.4]
    assert best["seeds"]["benchmark"]["J3"] == pytest.approx([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="repeat"):
        combine_seeds([json.loads(runs[0].read_text())] * 2, log=None)
    no_bench = json.loads(runs[0].read_text())
    del no_bench["benchmark"]
    with pytest.raises(ValueError, match="no benchmark"):
        combine_seeds([no_bench], log=None)


def test_history_features_are_the_laws_clock_and_running_peaks():
    """``elapsed`` is the env's ``elapsed_time`` field (clipped at 1); ``peak_stroke`` is the
    stroke over its running peak (at least d_s); both restart with the lane."""
    env = make_env(suite="out-of-sample-val", observation=("base_disp", "base_vel", "force", "elapsed_time"))
    pol = StructuredPolicy.from_env(env, {"weights": {"elapsed": 0.5, "peak_stroke": 0.5}})
    obs, _ = env.reset(seed=0, options={"record": SHORT_VAL[0], "orientation": "FP-x/FN-y"})
    sl = env.observation_layout.slices
    peak = np.zeros(16)
    for k in range(3000):
        phi = pol.features(obs[None])
        np.testing.assert_allclose(phi["elapsed"][0], obs[sl["elapsed_time"]][0], rtol=1e-6)
        d = np.abs(pol.measurements(obs[None]).stroke[0])
        peak = np.maximum(peak, d)
        np.testing.assert_allclose(phi["peak_stroke"][0], d / np.maximum(peak, 0.3), rtol=1e-12)
        obs, *_ = env.step(np.full(16, 0.5, dtype=np.float32))
    assert peak.max() > 0.01  # the record moved the base
    pol.reset_lanes(np.array([True]))
    assert pol.features(obs[None])["elapsed"][0, 0] == 0.0
    # the new features at weight 0 leave the law unchanged: θ_hier = 1 is the controller
    hier = StructuredPolicy.from_env(env, {"weights": {"hier": 1.0}})
    assert not hier._used["elapsed"] and not hier._used["peak_stroke"]
