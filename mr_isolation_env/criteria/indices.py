"""Benchmark evaluation criteria J1–J9 and their per-step integrands (SPEC §6, thesis app. B).

Peak and RMS quantities are taken over every sample of the record; ‖·‖ is the
magnitude of the (x, y) vector at each instant. Hatted quantities (the normaliser)
come from the uncontrolled building under the same excitation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..plant.responses import ResponseHistory, xy_norm

J_NAMES = tuple(f"J{i}" for i in range(1, 10))


@dataclass(frozen=True)
class ResponsePeaks:
    """Peak and RMS response quantities of one history (the J numerators/denominators).

    ``V0``, ``V1`` (kN), ``iso`` (m), ``drift`` (-), ``acc`` (m/s²): max over t (and
    points/floors) of ‖·‖; ``iso_rms`` (m), ``acc_rms`` (m/s²): max over points/floors of
    the RMS over t of ‖·‖; ``device_force``: max_t ‖Σ_k F_k‖ (kN); ``device_energy``:
    Σ_k ∫ r_k ḋ_k dt (kN·m); ``input_energy``: −∫⟨V_0, U̇_g⟩ dt (kN·m).
    """

    V0: float
    V1: float
    iso: float
    drift: float
    acc: float
    iso_rms: float
    acc_rms: float
    device_force: float
    device_energy: float
    input_energy: float


#: standard gravity (m/s²), for floor accelerations in g
G_ACC = 9.80665
#: the absolute peaks reported beside J (keys of :func:`absolute_peaks`)
PEAK_NAMES = ("base_disp_m", "drift_ratio", "floor_acc_g")


def absolute_peaks(p: ResponsePeaks) -> dict[str, float]:
    """Peaks comparable across plants (not normalised): isolator (base) displacement at the
    monitored points (m), interstorey drift ratio (-), absolute floor acceleration (g)."""
    return {"base_disp_m": p.iso, "drift_ratio": p.drift, "floor_acc_g": p.acc / G_ACC}


def response_peaks(h: ResponseHistory) -> ResponsePeaks:
    """Reduce a history to the quantities J1–J9 need."""
    from scipy.integrate import trapezoid  # here: scipy.integrate costs ~0.4 s to import

    iso = xy_norm(h["iso"], 8)
    acc = xy_norm(h["acc"], 8)
    force = h["force"]
    sum_f = np.hypot(force[:, :8].sum(axis=1), force[:, 8:].sum(axis=1))
    # r ḋ = −F ḋ (F = −r is the force on the base)
    power = -(force * h["stroke_vel"]).sum(axis=1)
    v_g = h.ground_velocity
    input_power = -(h["V0"] * v_g).sum(axis=1)
    return ResponsePeaks(
        V0=float(np.hypot(*h["V0"].T).max()),
        V1=float(np.hypot(*h["V1"].T).max()),
        iso=float(iso.max()),
        drift=float(xy_norm(h["drift"], 8).max()),
        acc=float(acc.max()),
        iso_rms=float(np.sqrt((iso**2).mean(axis=0)).max()),
        acc_rms=float(np.sqrt((acc**2).mean(axis=0)).max()),
        device_force=float(sum_f.max()),
        device_energy=float(trapezoid(power, dx=h.dt)),
        input_energy=float(trapezoid(input_power, dx=h.dt)),
    )


def criteria(controlled: ResponsePeaks | ResponseHistory,
             uncontrolled: ResponsePeaks | ResponseHistory) -> dict[str, float]:
    """J1–J9 of a controlled response normalised by the uncontrolled one (SPEC §6)."""
    c = controlled if isinstance(controlled, ResponsePeaks) else response_peaks(controlled)
    u = uncontrolled if isinstance(uncontrolled, ResponsePeaks) else response_peaks(uncontrolled)
    for name in ("V0", "V1", "iso", "drift", "acc", "iso_rms", "acc_rms"):
        if not getattr(u, name) > 0:
            raise ValueError(f"uncontrolled {name} is zero: the excitation does not move the building")
    return {
        "J1": c.V0 / u.V0,
        "J2": c.V1 / u.V1,
        "J3": c.iso / u.iso,
        "J4": c.drift / u.drift,
        "J5": c.acc / u.acc,
        "J6": c.device_force / c.V0 if c.V0 > 0 else 0.0,
        "J7": c.iso_rms / u.iso_rms,
        "J8": c.acc_rms / u.acc_rms,
        "J9": c.device_energy / c.input_energy if c.input_energy > 0 else 0.0,
    }


#: names of the per-step reward terms, one per criterion
TERM_NAMES = ("q1_base_shear", "q2_storey_shear", "q3_base_disp", "q4_drift", "q5_floor_acc",
              "q6_device_force", "q7_base_disp_sq", "q8_floor_acc_sq", "q9_device_power")


def terms_by_name(v) -> dict[str, float]:
    """``{TERM_NAMES[j]: v[j]}`` for the nine per-step terms ``v`` (a list of floats).

    Spelled out as a dict display with constant keys, which Python builds in one step:
    0.3 µs against 0.6 µs for ``dict(zip(TERM_NAMES, v))`` on the development VM, once per
    env step (issue #22). ``tests/test_env_fast_step.py`` checks the keys equal
    :data:`TERM_NAMES` in order."""
    return {"q1_base_shear": v[0], "q2_storey_shear": v[1], "q3_base_disp": v[2],
            "q4_drift": v[3], "q5_floor_acc": v[4], "q6_device_force": v[5],
            "q7_base_disp_sq": v[6], "q8_floor_acc_sq": v[7], "q9_device_power": v[8]}
