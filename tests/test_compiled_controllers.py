"""The compiled controllers (baselines.kernels, baselines.lanes, agents.search.structured_lanes)
against their NumPy references (issue #28).

* one step of commands (and desired forces) for identical inputs agrees to 1e-12, per
  controller and velocity/measurement variant, per structured law (12 and 14 features,
  a population, reset lanes) and per action form — over 150 consecutive steps, so the
  estimators' states are compared too;
* whole episodes' J agree within 1e-9 (measured: ≤ 2e-15 over the 14 benchmark cases);
* ``evaluate`` and ``SB3VecEnv`` run the compiled path (the references' ``act`` is never
  called there);
* the LQG design is made once per design model and settings.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.search.structured import FEATURES, StructuredPolicy
from baselines import forms
from baselines.clipped_optimal import ClippedOptimal, clear_design_cache, design_lqg
from baselines.hierarchical import Hierarchical
from baselines.lanes import ClippedOptimalLanes, HierarchicalLanes
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.evaluation.harness import evaluate, make_env
from mr_isolation_env.policy import LaneKernel, lane_kernel

L, STEPS = 6, 150
FIELDS = ("base_disp", "base_vel", "force", "ground_acc", "floor_acc")
SHORT = "Gazli, USSR / Karakyr"  # 16.3 s, suite out-of-sample-val (as tests/test_action_forms.py)


@pytest.fixture(scope="module")
def env():
    return make_env(observation=FIELDS)


def _observations(env, seed: int = 0):
    """STEPS batches (L, n) float32 of plausible scaled observations (a random walk, so
    velocities and forces change sign now and then, as in an episode)."""
    rng = np.random.default_rng(seed)
    n = env.observation_layout.size
    walk = np.cumsum(rng.standard_normal((STEPS, L, n)) * 0.08, axis=0)
    return (walk + 0.05 * rng.standard_normal((STEPS, L, n))).astype(np.float32)


def _compare(ref, twin, env, attr="last_desired_force", seed=0):
    """Step both STEPS times on the same batches (lanes 1 and 4 restarted at step 60);
    returns the largest command difference and the largest relative ``attr`` difference."""
    ref.reset(L)
    twin.reset(L)
    dv = df = 0.0
    n_on = 0
    for k, obs in enumerate(_observations(env, seed)):
        if k == 60:
            mask = np.zeros(L, dtype=bool)
            mask[[1, 4]] = True
            ref.reset_lanes(mask)
            twin.reset_lanes(mask)
        a, b = ref.act(obs), twin.act(obs)
        dv = max(dv, float(np.abs(a - b).max()))
        n_on += int((a > 0).sum())
        if attr:
            fa, fb = np.asarray(getattr(ref, attr)), np.asarray(getattr(twin, attr))
            df = max(df, float(np.abs(fa - fb).max() / max(np.abs(fa).max(), 1.0)))
    assert n_on > 0  # some commands are on: the comparison can fail
    return dv, df


@pytest.mark.parametrize("kw", [{}, {"velocity": "relative"}, {"velocity": "absolute", "ground_gain": 0.7},
                                {"velocity": "estimated", "leak_time": 0.0}, {"zeta": 3000.0}])
def test_hierarchical_twin_steps_as_the_reference(env, kw):
    ref = Hierarchical.from_env(env, **kw)
    twin = lane_kernel(ref)
    assert isinstance(twin, HierarchicalLanes) and isinstance(twin, LaneKernel)
    dv, df = _compare(ref, twin, env)
    assert dv <= 1e-12 and df <= 1e-12


@pytest.mark.parametrize("kw", [{}, {"measurement": "acceleration"}, {"d_ref": 0.3, "acc_ref": 5.0}])
def test_clipped_optimal_twin_steps_as_the_reference(env, kw):
    ref = ClippedOptimal.from_env(env, **kw)
    twin = lane_kernel(ref)
    assert isinstance(twin, ClippedOptimalLanes)
    dv, df = _compare(ref, twin, env)
    assert dv <= 1e-12 and df <= 1e-12


@pytest.mark.parametrize("n_features", [12, 14])
def test_structured_twin_steps_as_the_reference(env, n_features):
    rng = np.random.default_rng(n_features)
    thetas = rng.uniform(-1.0, 1.0, (2, len(FEATURES)))  # a population of two, member-major
    thetas[:, n_features:] = 0.0
    ref = StructuredPolicy.population(env, thetas)
    twin = lane_kernel(ref)
    dv, df = _compare(ref, twin, env)
    assert dv <= 1e-12 and df <= 1e-12
    # the hooks of the modulate form: features and combine with per-lane weight offsets
    ref.reset(L)
    twin.reset(L)
    for obs in _observations(env, 5)[:40]:
        off = rng.uniform(-0.5, 0.5, (L, len(FEATURES)))
        a = ref.combine(ref.features(obs), off)
        b = twin.combine(twin.features(obs), off)
        assert np.abs(a - b).max() <= 1e-12


def test_a_twin_refuses_lanes_that_do_not_split_into_members(env):
    twin = lane_kernel(StructuredPolicy.population(env, np.eye(len(FEATURES))[:3]))
    with pytest.raises(ValueError, match="do not split into 3 members"):
        twin.reset(4)


FORMS = [
    (forms.Residual(0.5), ["hierarchical"]),
    (forms.Scaled(), ["clipped-optimal"]),
    (forms.Blend("location"), ["hierarchical", "clipped-optimal"]),
    (forms.Gains("device", 0.8), ["clipped-optimal"]),
    (forms.Modulate(("hier", "sky", "lqg"), 0.3), ["structured"]),
]


def _policy(name, env):
    if name == "structured":
        return StructuredPolicy.from_env(env, {"weights": {"hier": 1.0, "bias": 0.1}})
    return {"hierarchical": Hierarchical, "clipped-optimal": ClippedOptimal}[name].from_env(env)


@pytest.mark.parametrize("form,names", FORMS, ids=[f.name for f, _ in FORMS])
def test_each_form_on_the_compiled_path_gives_the_reference_commands(env, form, names):
    ref = forms.FormAdapter(form, [_policy(n, env) for n in names], compiled=False)
    import copy
    fast = forms.FormAdapter(copy.deepcopy(form), [_policy(n, env) for n in names])
    assert all(lane_kernel(p) is p for p in fast.policies)  # every inner policy is a twin
    assert not any(isinstance(p, (HierarchicalLanes, ClippedOptimalLanes)) for p in ref.policies)
    rng = np.random.default_rng(3)
    ref.reset(L)
    fast.reset(L)
    worst = 0.0
    for obs in _observations(env, 7):
        a = rng.uniform(-1.0, 1.0, (L, form.size))
        ref.observe(obs)
        fast.observe(obs)
        worst = max(worst, float(np.abs(ref.commands(a) - fast.commands(a)).max()))
    assert worst <= 1e-12


def _table(engine):
    from baselines.registry import policy_factory

    f = {n: policy_factory(n) for n in ("hierarchical", "clipped-optimal", "hierarchical-relative")}
    return evaluate(f, suite="out-of-sample-val", records=[SHORT], engine=engine)


def test_whole_episodes_give_the_reference_J():
    a, b = _table("compiled"), _table("reference")
    assert list(a.policy) == list(b.policy)
    d = np.abs(a[list(J_NAMES)].to_numpy() - b[list(J_NAMES)].to_numpy()).max()
    assert d <= 1e-9  # a switching law could split after a bit-level difference; none does here
    assert np.all(a[list(J_NAMES)].to_numpy() > 0.0)


def test_evaluate_runs_the_compiled_twins_and_never_the_references(monkeypatch):
    calls = {"twin": 0}
    orig = HierarchicalLanes.act_into

    def counted(self, obs, out):
        calls["twin"] += 1
        orig(self, obs, out)

    def refuse(self, obs):
        raise AssertionError("the NumPy reference ran in evaluate")

    monkeypatch.setattr(HierarchicalLanes, "act_into", counted)
    # the per-step path (the whole-record compiled loop: tests/test_closed_loop.py)
    monkeypatch.setattr(HierarchicalLanes, "closed_loop_block", lambda self: None)
    monkeypatch.setattr(Hierarchical, "act", refuse)
    monkeypatch.setattr(ClippedOptimal, "act", refuse)
    df = _table("compiled")
    assert calls["twin"] > 1000 and len(df) == 6
    with pytest.raises(AssertionError, match="reference ran"):
        _table("reference")
    with pytest.raises(ValueError, match="engine must be one of"):
        evaluate({}, engine="numba")


def test_sb3_vec_env_steps_the_compiled_twins(monkeypatch):
    pytest.importorskip("stable_baselines3")
    from agents.spec import AgentSpec
    from agents.sb3.vec_env import SB3VecEnv

    def refuse(self, obs):
        raise AssertionError("the NumPy reference ran in SB3VecEnv")

    monkeypatch.setattr(Hierarchical, "act", refuse)
    monkeypatch.setattr(ClippedOptimal, "act", refuse)
    spec = AgentSpec(suites=("out-of-sample-val",), records=(SHORT,), val_suite=None,
                     action="blend", base="hierarchical", target="clipped-optimal",
                     env_extra={"max_episode_steps": 50})
    venv = SB3VecEnv(3, spec=spec, seed=0)
    assert [type(p) for p in venv.interface.adapter.policies] == [HierarchicalLanes, ClippedOptimalLanes]
    venv.reset()
    for _ in range(60):  # past an episode's end: the twins' lanes restart
        obs, rew, dones, infos = venv.step(np.zeros((3, venv.action_space.shape[0]), np.float32))
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))


def test_the_lqg_design_is_made_once_per_design_model(monkeypatch, env):
    import baselines.clipped_optimal as co

    monkeypatch.setenv("MR_ISOLATION_CACHE", "off")  # the in-process cache alone
    clear_design_cache()
    made = []
    orig = co.compute_lqg
    monkeypatch.setattr(co, "compute_lqg", lambda *a, **k: made.append(1) or orig(*a, **k))
    d1 = design_lqg(env.model)
    d2 = ClippedOptimal.from_env(env).design
    s = StructuredPolicy.from_env(make_env(), {"weights": {"lqg": 1.0}})  # same design model
    assert d2 is d1 and s._lqg is d1 and len(made) == 1
    assert not d1.K.flags.writeable
    design_lqg(env.model, d_ref=0.3)  # other settings: another design
    design_lqg(make_env(bearing_stiffness=1500.0).model)  # as built: the design model is nominal
    assert len(made) == 2
    other = make_env(structure="published")  # another design model
    assert not np.array_equal(other.model.A, env.model.A)
    design_lqg(other.model)
    assert len(made) == 3
    np.testing.assert_array_equal(orig(env.model).K, d1.K)  # the cache returns the computed gains


def test_the_lqg_design_is_read_back_from_disk_bit_for_bit(monkeypatch, env, tmp_path):
    import baselines.clipped_optimal as co

    monkeypatch.setenv("MR_ISOLATION_CACHE", str(tmp_path))
    clear_design_cache()
    made = []
    orig = co.compute_lqg
    monkeypatch.setattr(co, "compute_lqg", lambda *a, **k: made.append(1) or orig(*a, **k))
    d1 = design_lqg(env.model, d_ref=0.2)
    files = list((tmp_path / "lqg").glob("*.npz"))
    assert len(files) == 1 and len(made) == 1
    clear_design_cache()  # a fresh process: memory empty, the file there
    d2 = design_lqg(env.model, d_ref=0.2)
    assert len(made) == 1 and d2 is not d1
    for f in ("K", "L", "Phi", "Gamma_F", "C"):
        np.testing.assert_array_equal(getattr(d2, f), getattr(d1, f))
    files[0].write_bytes(b"not a design")  # an unreadable file is ignored and rewritten
    clear_design_cache()
    np.testing.assert_array_equal(design_lqg(env.model, d_ref=0.2).K, d1.K)
    assert len(made) == 2
    monkeypatch.setenv("MR_ISOLATION_CACHE", "off")
    clear_design_cache()
    design_lqg(env.model, d_ref=0.2)
    assert len(made) == 3
