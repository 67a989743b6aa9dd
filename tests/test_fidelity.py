"""Fidelity to the thesis's Table 5.1 (issue #14; docs/fidelity.md).

The comparison arithmetic on hand-made tables, the shipped copy of the table, the
absolute-velocity observer of the hierarchical controller against the true absolute
velocity, and the pinned fidelity figures of the four controllers on the benchmark's own
structure and records (the package defaults), so a change that worsens them fails.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from baselines import Hierarchical
from baselines.hierarchical import AbsoluteVelocityObserver
from baselines.registry import policy_factory
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.envs.env import MRBaseIsolationEnv
from mr_isolation_env.evaluation import fidelity

REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference" / "thesis_table_5_1.json"
THESIS_RECORDS = ("Newhall", "Sylmar", "El Centro", "Rinaldi", "Kobe", "Jiji", "Erzinkan")


# ---------------------------------------------------------------------------
# the table and the arithmetic
# ---------------------------------------------------------------------------
def test_thesis_table_has_the_published_values():
    t = fidelity.thesis_table()
    assert len(t) == 7 * 4
    assert tuple(dict.fromkeys(t["record"])) == THESIS_RECORDS
    assert set(t["policy"]) == {"passive-on", "passive-off", "clipped-optimal", "hierarchical"}

    def cell(rec, pol, j):
        return float(t[(t.record == rec) & (t.policy == pol)][j].iloc[0])

    # spot checks against Table 5.1 as printed (bold = above 1)
    assert cell("El Centro", "clipped-optimal", "J1") == 1.25
    assert cell("El Centro", "passive-on", "J5") == 2.85
    assert cell("Jiji", "hierarchical", "J9") == 0.48
    assert cell("Rinaldi", "passive-off", "J1") == 1.00
    v = t[list(J_NAMES)].to_numpy()
    assert np.all((v > 0) & (v < 3))


@pytest.mark.skipif(not REFERENCE.is_file(), reason="reference folder not present")
def test_shipped_table_equals_the_reference_copy():
    shipped = json.loads((Path(fidelity.__file__).parent / "thesis_table_5_1.json").read_text())
    assert shipped == json.loads(REFERENCE.read_text())


def _as_results(offsets: dict[str, np.ndarray] | None = None) -> pd.DataFrame:
    """Table 5.1 laid out as evaluate() returns it (package record names), plus offsets."""
    t = fidelity.thesis_table()
    rows = []
    for _, r in t.iterrows():
        J = r[list(J_NAMES)].to_numpy(float) + (offsets or {}).get(r["policy"], 0.0)
        rec = "Ji-Ji" if r["record"] == "Jiji" else r["record"]
        rows.append({"record": rec, "orientation": "FP-x/FN-y", "policy": r["policy"],
                     **dict(zip(J_NAMES, J))})
        rows.append({"record": rec, "orientation": "FP-y/FN-x", "policy": r["policy"],
                     **dict(zip(J_NAMES, J + 5.0))})  # the other orientation is not compared
    return pd.DataFrame(rows)


def test_compare_is_zero_on_the_table_itself():
    f = fidelity.compare(_as_results())
    for p in fidelity.CONTROLLERS:
        assert f.mean_abs(p) == pytest.approx(0.0, abs=1e-12)
        assert int(f.summary.loc[p, "n_records"]) == 7


def test_compare_mean_abs_and_signed_mean():
    off = np.zeros(9)
    off[0], off[4] = 0.09, -0.18
    f = fidelity.compare(_as_results({"hierarchical": off}))
    assert f.mean_abs("hierarchical") == pytest.approx((0.09 + 0.18) / 9, rel=1e-9)
    s = f.signed("hierarchical")
    assert s["J1"] == pytest.approx(0.09) and s["J5"] == pytest.approx(-0.18)
    assert np.abs(s.drop(["J1", "J5"]).to_numpy()).max() < 1e-12
    assert f.mean_abs("passive-on") == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="policy"):
        f.mean_abs("skyhook")


def test_compare_maps_variants_and_rejects_unmatched():
    df = _as_results()
    h = df[df.policy == "hierarchical"]
    variants = pd.concat([h.assign(policy="hierarchical@zeta5000"),
                          h.assign(policy="hierarchical-relative")])
    variants.loc[variants.policy == "hierarchical-relative", "J2"] += 0.45
    f = fidelity.compare(variants)
    assert f.mean_abs("hierarchical@zeta5000") == pytest.approx(0.0, abs=1e-12)
    assert f.mean_abs("hierarchical-relative") == pytest.approx(0.05, rel=1e-9)
    with pytest.raises(ValueError, match="Table 5.1"):
        fidelity.compare(df.assign(policy="skyhook"))
    with pytest.raises(ValueError, match="at least one"):
        fidelity.run({})


# ---------------------------------------------------------------------------
# the hierarchical controller's velocity source
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def env_with_ground():
    return MRBaseIsolationEnv({"observation": ("base_disp", "base_vel", "force", "ground_acc")})


def test_estimated_velocity_is_the_absolute_base_velocity(env_with_ground):
    """The observer (no leak) reproduces relative + ∫a_g dt from the default measurements."""
    env = env_with_ground
    exact = Hierarchical.from_env(env, velocity="absolute")
    est0 = Hierarchical.from_env(env, velocity="estimated", leak_time=0.0)
    est = Hierarchical.from_env(env)  # default: estimated, 30 s leak
    rel = Hierarchical.from_env(env, velocity="relative")
    obs, _ = env.reset(options={"record": "El Centro", "orientation": "FP-x/FN-y"})
    rng = np.random.default_rng(3)
    V = {k: [] for k in ("exact", "est0", "est", "rel")}
    for _ in range(3000):  # 15 s, through the strong motion
        for k, p in (("exact", exact), ("est0", est0), ("est", est), ("rel", rel)):
            V[k].append(p.drive_velocity(obs)[0, :2])
        obs, *_ = env.step(rng.uniform(0, 1, 16).astype(np.float32))
    V = {k: np.array(v) for k, v in V.items()}
    peak = np.abs(V["exact"]).max()
    assert peak > 0.2  # m/s: a real test, not a building at rest
    assert np.abs(V["est0"] - V["exact"]).max() < 1e-3 * peak / 0.2
    assert np.abs(V["est"] - V["exact"]).max() < 0.05 * peak  # the leak's phase lead
    assert np.abs(V["rel"] - V["exact"]).max() > 0.2 * peak   # the ground velocity matters


def test_observer_leak_bounds_a_constant_bias(env_with_ground):
    """A force bias of 100 kN on every device integrates to b/M·τ, not b/M·t."""
    m = env_with_ground.model
    obs = AbsoluteVelocityObserver(m, leak_time=30.0)
    free = AbsoluteVelocityObserver(m, leak_time=0.0)
    z = np.zeros((1, 3))
    F = np.zeros((1, 16))
    F[0, :8] = 100.0  # kN along +x on the base
    for _ in range(int(120 / m.dt)):  # 120 s
        v, v_free = obs.update(z, z, F), free.update(z, z, F)
    mass = m.building.mass_matrix[24, 24]  # t (kN·s²/m), whole building
    assert v_free[0, 0] == pytest.approx(800.0 / mass * 120.0, rel=0.01)
    assert v[0, 0] == pytest.approx(800.0 / mass * 30.0 * (1 - np.exp(-4.0)), rel=0.02)


def test_reset_lanes_restarts_only_the_masked_lanes(env_with_ground):
    """A lane restarted mid-run (vector env autoreset) estimates as a fresh policy would."""
    env = env_with_ground
    rng = np.random.default_rng(8)
    layout = env.observation_layout
    seq = rng.normal(0, 0.2, (40, 2, layout.size))
    for velocity in ("estimated", "absolute"):
        pol = Hierarchical.from_env(env, velocity=velocity)
        fresh = Hierarchical.from_env(env, velocity=velocity)
        pol.reset(2)
        for k in range(20):
            pol.drive_velocity(seq[k])
        pol.reset_lanes(np.array([False, True]))
        fresh.reset(1)
        for k in range(20, 40):
            v = pol.drive_velocity(seq[k])
            np.testing.assert_allclose(v[1], fresh.drive_velocity(seq[k][1:])[0], atol=1e-12)
        assert np.abs(v[0] - v[1]).max() > 1e-6  # the other lane kept its history


def test_velocity_parameter_is_checked(env_with_ground):
    plain = MRBaseIsolationEnv()
    with pytest.raises(ValueError, match="velocity"):
        Hierarchical.from_env(plain, velocity="ground")
    with pytest.raises(ValueError, match="ground_acc"):
        Hierarchical.from_env(plain, velocity="absolute")
    with pytest.raises(ValueError, match="leak_time"):
        Hierarchical.from_env(plain, leak_time=-1.0)
    with pytest.raises(ValueError, match="zeta"):
        Hierarchical.from_env(plain, zeta=float("nan"))
    assert Hierarchical.from_env(plain).velocity == "estimated"  # default fields suffice


# ---------------------------------------------------------------------------
# the pinned figures (benchmark structure and records, the package defaults)
# ---------------------------------------------------------------------------
#: mean |ΔJ| against Table 5.1 measured with the defaults, and the issue's "before"
PINNED = {"passive-off": 0.028, "passive-on": 0.079, "hierarchical": 0.048,
          "clipped-optimal": 0.103, "hierarchical-relative": 0.073}


@pytest.fixture(scope="module")
def report():
    names = ("passive-off", "passive-on", "hierarchical", "clipped-optimal", "hierarchical-relative")
    return fidelity.run({n: policy_factory(n) for n in names})


def test_fidelity_figures_do_not_worsen(report):
    _, f = report
    got = {p: round(f.mean_abs(p), 4) for p in PINNED}
    for p, pinned in PINNED.items():
        assert f.mean_abs(p) <= pinned + 0.0015, (p, got)
        assert int(f.summary.loc[p, "n_records"]) == 7
    # the acceptance
    assert f.mean_abs("hierarchical") <= 0.050
    assert f.mean_abs("passive-off") <= 0.030
    assert f.mean_abs("clipped-optimal") <= 0.105
    # the evidence for the default velocity source: it closes a third of the gap
    assert f.mean_abs("hierarchical-relative") - f.mean_abs("hierarchical") > 0.02


def test_fidelity_biases_are_the_documented_ones(report):
    """The signed means docs/fidelity.md explains (each can fail if the physics moves)."""
    _, f = report
    s = {p: f.signed(p) for p in PINNED}
    assert -0.22 < s["passive-on"]["J5"] < -0.16       # peak acceleration low under passive-on
    assert abs(s["passive-on"]["J1"]) < 0.03 and abs(s["passive-on"]["J3"]) < 0.03
    assert s["hierarchical-relative"]["J8"] > 0.09      # relative velocity: RMS acceleration high
    assert np.abs(s["hierarchical"].to_numpy()).max() < 0.10
    assert s["clipped-optimal"]["J1"] < -0.08           # thesis's clipped-optimal: J1 > 1 on 3 records
    J_here = report[0]
    ec = J_here[(J_here.record == "El Centro") & (J_here.policy == "clipped-optimal")]
    assert float(ec["J1"].iloc[0]) < 1.0                # not reproduced (docs/fidelity.md)


def test_fidelity_report_renders_both_tables(report):
    df, f = report
    text = fidelity.render_report(df, f)
    assert "| hierarchical | 7 | " in text
    assert text.count("| thesis |") == 7 * len(PINNED)
    assert f"{f.mean_abs('clipped-optimal'):.3f}" in text


def test_cli_fidelity_csv():
    from mr_isolation_env.cli import app

    res = CliRunner().invoke(app, ["fidelity", "--policies", "passive-off", "--format", "csv"])
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stdout.splitlines() if ln.strip()]
    assert lines[0] == "policy,record," + ",".join(J_NAMES)
    assert len(lines) == 1 + 7
    delta = np.array([[float(x) for x in ln.split(",")[2:]] for ln in lines[1:]])
    assert np.abs(delta).mean() == pytest.approx(PINNED["passive-off"], abs=0.0015)
    bad = CliRunner().invoke(app, ["fidelity", "--policies", "skyhook"])
    assert bad.exit_code != 0

