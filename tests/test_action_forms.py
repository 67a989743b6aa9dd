"""Structured action forms (baselines.forms; issue #18): each form at its neutral value is
its base policy bit for bit — through the harness, the SB3 vector env and a loaded agent —
the names parse and round-trip, and the rate penalty and filter are what the spec says.

One short out-of-sample record (Gazli, 16.3 s; never a benchmark record), one orientation.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines import forms
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.evaluation.harness import evaluate
from mr_isolation_env.policy_names import policy_factory

SHORT = "Gazli, USSR / Karakyr"  # 16.3 s, suite out-of-sample-val
H, C = "hierarchical", "agent:cmaes"
#: name -> the policy its neutral (or end) value must reproduce exactly
SAME_AS = {
    f"residual:{H}@0": H, f"residual:{C}@0": C, f"scaled:{H}@1": H,
    f"gains:{H}@" + "/".join(["1"] * 8): H, f"gains:{C}@" + "/".join(["1"] * 16): C,
    f"blend:{H}+{C}@0/0": H, f"blend:{H}+{C}@1": C,  # w = 0: A; w = 1: B
    f"modulate:{C}@hier=0/sky=0/bias=0": C,
}
MOVED = f"gains:{H}@1.2/0.8"  # not neutral: must differ
#: episode length of the vector-env checks (control steps of 0.005 s)
STEPS = 600


@pytest.fixture(scope="module")
def table():
    names = [H, C, *SAME_AS, MOVED]
    return evaluate({n: policy_factory(n) for n in names}, suite="out-of-sample-val",
                    records=[SHORT], orientations=["FP-x/FN-y"])


def _J(df, name):
    return df[df.policy == name][list(J_NAMES)].to_numpy()


@pytest.mark.parametrize("name", list(SAME_AS))
def test_each_form_at_its_neutral_value_reproduces_its_base_exactly(table, name):
    np.testing.assert_array_equal(_J(table, name), _J(table, SAME_AS[name]))


def test_a_form_away_from_neutral_changes_the_J(table):
    assert np.max(np.abs(_J(table, MOVED) - _J(table, H))) > 1e-3
    assert not np.array_equal(_J(table, H), _J(table, C))  # the two bases differ, so the checks can fail


def test_grammar_round_trips_and_bad_names_are_clear_key_errors():
    for name in [f"blend:{H}+{C}@0.25/0.75", f"gains:{C}@1.5", f"residual:sb3:runs/a@b@0.1",
                 f"modulate:{C}@hier=0.1/sky=-0.2", f"blend:[blend:{H}+passive-on@0.5]+{C}@0.3",
                 f"residual:gains:{H}@1.2@0.05"]:
        p = forms.parse_form_name(name)
        assert forms.parse_form_name(forms.form_name(p)) == p
    p = forms.parse_form_name(f"blend:[blend:{H}+passive-on@0.5]+{C}@0.3")
    assert p.inner == (f"blend:{H}+passive-on@0.5", C) and p.values == (0.3,)
    assert forms.parse_form_name("residual:sb3:runs/a@b@0.1").inner == ("sb3:runs/a@b",)
    bad = {f"blend:{H}@0.5": "two policies", f"blend:{H}+{C}+{H}@0.5": "brackets",
           f"gains:{H}": "@VALUES", f"gains:{H}@-1": r"\[0, inf\]", f"blend:{H}+{C}@1.5": r"\[0, 1\]",
           f"residual:{H}@1/2/3": "1 or 16 values", f"gains:{H}@x": "not a number",
           f"modulate:{C}@hier": "feature=", f"blend:{H}+nope@0.5": "inner policy 'nope'",
           f"blend:[{H}+{C}@0.5": "unbalanced"}
    for name, msg in bad.items():
        with pytest.raises(KeyError, match=msg):
            policy_factory(name)


def test_forms_need_the_right_policies():
    from mr_isolation_env.evaluation.harness import make_env

    with pytest.raises(ValueError, match="structured law"):
        policy_factory(f"modulate:{H}@hier=0.1")(make_env())
    with pytest.raises(ValueError, match="unknown feature"):
        policy_factory(f"modulate:{C}@nope=0.1")(make_env())
    with pytest.raises(ValueError, match="groups"):
        forms.Gains("floor")


def test_form_maths_on_a_hand_made_batch():
    rng = np.random.default_rng(0)
    va, vb = rng.uniform(0, 1, (3, 16)), rng.uniform(0, 1, (3, 16))
    w = np.array([[0.25, 0.75]] * 3)
    got = forms.Blend().commands(2 * w - 1, va, vb)
    np.testing.assert_allclose(got[:, :8], 0.75 * va[:, :8] + 0.25 * vb[:, :8], atol=1e-15)
    np.testing.assert_allclose(got[:, 8:], 0.25 * va[:, 8:] + 0.75 * vb[:, 8:], atol=1e-15)
    loc = np.arange(8) / 7.0  # per location: device l and l + 8 share the value (SPEC §1.3)
    g = forms.Gains("location", gain_range=1.0).commands(np.tile(loc, (3, 1)), va)
    np.testing.assert_allclose(g, np.clip(va * np.tile(1 + loc, 2), 0, 1), atol=1e-15)
    assert forms.Gains("device").size == 16 and forms.Blend("location").size == 8


def _spec(**kw):
    """A spec on the short record; the SB3 tests skip without the [train] extra."""
    pytest.importorskip("stable_baselines3")
    from agents.spec import AgentSpec

    return AgentSpec(suites=("out-of-sample-val",), records=(SHORT,), val_suite=None,
                     env_extra={"max_episode_steps": STEPS}, **kw)


def _episode_J(step, n_lanes):
    """J of each lane's first episode, stepping ``step() -> (infos, dones)`` until all end."""
    got: dict[int, dict] = {}
    while len(got) < n_lanes:
        infos, dones = step()
        for i in np.flatnonzero(dones):
            got.setdefault(int(i), infos[i]["J"])
    return [[got[i][j] for j in J_NAMES] for i in range(n_lanes)]


@pytest.mark.parametrize("kw,base", [
    (dict(action="blend", base=H, target=C), H),
    (dict(action="gains", base=C, groups="location"), C),
    (dict(action="modulate", base=C, modulate=("hier", "sky")), C),
])
def test_sb3_vec_env_at_the_neutral_action_reproduces_the_base(kw, base):
    pytest.importorskip("stable_baselines3")  # the [train] extra (agents.sb3.vec_env needs it)
    from gymnasium.vector import AutoresetMode

    from agents.sb3.vec_env import SB3VecEnv
    from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv

    spec = _spec(**kw)
    env = SB3VecEnv(2, spec=spec, seed=3)
    assert env.action_space.shape == (spec.action_size,)
    env.reset()
    a = np.tile(env.interface.neutral_action(), (2, 1))

    def sb3_step():
        _, _, dones, infos = env.step(a)
        return infos, dones

    venv = MRBaseIsolationVectorEnv(2, spec.env_config(training=True), autoreset_mode=AutoresetMode.SAME_STEP)
    venv.warm_normalisers()  # as SB3VecEnv does
    from mr_isolation_env.policy import lane_kernel

    pol = policy_factory(base)(venv)
    pol = lane_kernel(pol) or pol  # the compiled twin, as the form steps it (bit for bit)
    pol.reset(2)
    obs, _ = venv.reset(seed=3)
    box = [obs]

    def direct_step():
        obs, _, term, trunc, info = venv.step(np.asarray(pol.act(box[0]), dtype=float))
        box[0] = obs
        done = term | trunc
        if not done.any():
            return [{}, {}], done
        pol.reset_lanes(done)
        return [{"J": {j: info["J"][j][i] for j in J_NAMES}} for i in range(2)], done

    np.testing.assert_array_equal(_episode_J(sb3_step, 2), _episode_J(direct_step, 2))


def test_rate_penalty_and_smoothing_on_a_hand_made_sequence():
    pytest.importorskip("stable_baselines3")  # the [train] extra (agents.sb3.vec_env needs it)
    from agents.sb3.vec_env import SB3VecEnv

    seq = np.array([[-1.0, 0.5], [0.0, 0.5], [1.0, -0.5]])
    rewards = {}
    for c in (0.0, 0.3):
        env = SB3VecEnv(1, spec=_spec(action="blend", base=H, target="passive-on", action_rate_penalty=c), seed=0)
        env.reset()
        rewards[c] = [float(env.step(a[None])[1][0]) for a in seq]
    want = [0.0, 0.3 * np.mean((seq[1] - seq[0]) ** 2), 0.3 * np.mean((seq[2] - seq[1]) ** 2)]
    np.testing.assert_allclose(np.subtract(rewards[0.0], rewards[0.3]), want, atol=1e-6)
    assert want[1] == pytest.approx(0.15) and want[2] == pytest.approx(0.3)  # c·mean((1, 0)²), c·mean((1, −1)²)
    env = SB3VecEnv(1, spec=_spec(action="blend", base=H, target="passive-on", action_smoothing=0.5), seed=0)
    env.reset()
    out = [env.interface.smooth(a[None])[0] for a in seq]
    np.testing.assert_allclose(out, [seq[0], 0.5 * seq[0] + 0.5 * seq[1],
                                     0.25 * seq[0] + 0.25 * seq[1] + 0.5 * seq[2]], atol=1e-15)


def test_spec_checks_the_form_fields_and_old_specs_load():
    import json

    from agents.sb3.loading import shipped_dir
    from agents.spec import AgentSpec

    old = json.loads((shipped_dir() / "ppo-s0" / "agent.json").read_text())["spec"]
    assert "target" not in old and AgentSpec.from_dict(old).action_size == 16
    spec = _spec(action="modulate", base=C, modulate=["hier", "sky"], action_smoothing=0.5)
    assert AgentSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec and spec.action_size == 2
    for kw, msg in [(dict(action="blend", base=H), "target"), (dict(action="gains", base=H, groups="floor"), "groups"),
                    (dict(action="modulate", base=C, modulate=("nope",)), "modulate"),
                    (dict(action="residual", base=H, action_smoothing=1.0), "action_smoothing"),
                    (dict(action="residual", base=H, action_rate_penalty=-1), "action_rate_penalty"),
                    (dict(action="residual", base="a,b"), "base")]:
        with pytest.raises(ValueError, match=msg):
            _spec(**kw)
    from agents.interface import AgentInterface
    from mr_isolation_env.envs.env import MRBaseIsolationEnv

    e = MRBaseIsolationEnv()
    with pytest.raises(ValueError, match="base: unknown policy 'nope'"):
        AgentInterface(_spec(action="residual", base="nope"), e.model, e.observation_layout)


@pytest.mark.slow
def test_a_tiny_ppo_trains_on_blend_and_loads_back(tmp_path):
    from agents.sb3.train import train

    spec = _spec(action="blend", base=H, target=C, action_repeat=4)
    train(spec, 256, out=tmp_path / "run", n_envs=2, seed=0, tensorboard=False,
          hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"})
    factory = policy_factory(f"sb3:{tmp_path / 'run'}")
    from mr_isolation_env.evaluation.harness import make_env

    policy = factory(make_env())
    assert policy.model.action_space.shape == (2,) and policy.interface.action_size == 2
    policy.reset(3)
    v = policy.act(np.zeros((3, make_env().observation_layout.size), dtype=np.float32))
    assert v.shape == (3, 16) and np.all((v >= 0) & (v <= 1))


def test_sb3_vec_env_refuses_an_action_of_the_wrong_size_and_keeps_the_last():
    """A wrong-size action batch names the form's size and leaves the env as it was."""
    pytest.importorskip("stable_baselines3")
    from agents.sb3.vec_env import SB3VecEnv

    env = SB3VecEnv(2, spec=_spec(action="blend", base="hierarchical", target="agent:cmaes"), seed=0)
    env.reset()
    good = np.array([[0.5, -0.5], [0.0, 1.0]])
    env.step_async(good)
    with pytest.raises(ValueError, match="'blend' form takes 2"):
        env.step_async(np.zeros((2, 16)))
    np.testing.assert_array_equal(env._actions, good)
    obs, rew, dones, infos = env.step_wait()  # the good batch still steps
    assert obs.shape[0] == 2 and np.all(np.isfinite(rew))
    env.close()
