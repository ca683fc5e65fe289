"""paper-sim's claims, measured apart from everything else so that they can fail.

The coupling-induced pitch error of a variant is its pitch error with roll and azimuth moving minus,
sample by sample, the same run with them held still: a counterfactual run of the same profile, seed
and lockstep pacing, so every sample before roll first moves is bit-identical and the pitch step's
tail cancels. It is taken over the coupling window (`coupling_window_s`). Each claim is judged at
each of `claims.friction_scales`: the plant's friction torques (F_c, F_m, k_v) × scale, 0 friction
off, 1 the profile's own; the controllers' model scales with it where it copies the plant (no
`model:`), as their knowledge of the plant they are given. The claims, their measurements (limits:
`protocols.paper-sim.limits`) and what they compare:

- `decoupling_coupling_reduction_pct` = 100·(1 − e_on / e_off), e the RMS coupling-induced error of
  CMAC-PID with decoupling on and off;
- `smc_cmac_coupling_margin_pct` = 100·(1 − e_SMC-CMAC / min(e_off, e_on));
- `smc_cmac_overshoot_margin_pct` = min(others' overshoot) − SMC-CMAC's overshoot, percentage points
  of the 1° step, measured in the still runs (the step alone).

A ratio over a zero error is 0 when both are zero and −∞ (never within limits) when only the other
is. A failing claim fails the run (exit 1) at the `claims.binding_friction_scales` (always 0); at the
other scales it is reported. Runs: per friction scale each of the three variants moving and still, 6
per scale, lockstep, without injected faults or CAN log; in a lockstep run without injected faults
the variants' own runs are the moving runs at scale 1. They need a simulated plant: on an external
backend the claims are not evaluated and the record says why.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from arssp_hil.control.knowledge import FRICTION_TORQUE_KEYS, controller_knowledge
from arssp_hil.model.plant import PlantParams
from arssp_hil.profile import Profile
from arssp_hil.protocols import metrics
from arssp_hil.protocols.variants import Variant
from arssp_hil.protocols.references import PAPER_STEP_RAD, PAPER_STEP_TIME_S, paper_sim_references, zero
from arssp_hil.protocols.paper_sim_record import Claim, ClaimAnalysis
from arssp_hil.runtime.loop import evaluate
from arssp_hil.runtime.record import Measurement, RunRecord, VariantRecord
from arssp_hil.runtime.recorder import read_cycles
from arssp_hil.units import rad_to_deg

OFF, ON, SMC = "cmac-pid-decoupling-off", "cmac-pid-decoupling-on", "smc-cmac-decoupling-on"
CLAIM_TEXT = {
    "decoupling_coupling_reduction_pct": "Decoupling cuts CMAC-PID's coupling-induced pitch error",
    "smc_cmac_coupling_margin_pct": "SMC-CMAC with decoupling has the least coupling-induced pitch error",
    "smc_cmac_overshoot_margin_pct": "SMC-CMAC with decoupling has the least overshoot",
}
NOT_EVALUATED = ("the claim analysis needs the virtual bench: its counterfactual and friction-scale runs "
                 "need a simulated plant (backend: virtual, or --bare); only the paper's three variants ran")


def measurement_name(claim: str, scale: float) -> str:
    """The record's name of `claim`'s measurement at a friction scale: `<claim>@friction_<scale>`."""
    return f"{claim}@friction_{scale:g}"


def analyse(opts, record: RunRecord, progress, stop, run_session) -> None:
    """Run the counterfactual and friction-scale runs, judge the claims at each scale, add the
    binding claims' measurements to the run's; `run_session(opts, variant, result, progress, stop,
    refs)` runs one session (paper_sim.py)."""
    cfg = opts.profile.data["protocols"]["paper-sim"]
    scales = [float(s) for s in cfg["claims"]["friction_scales"]]
    binding = [float(s) for s in cfg["claims"]["binding_friction_scales"]]
    analysis = ClaimAnalysis(friction_scales=scales, binding_friction_scales=binding)
    record.claim_analysis = analysis
    if not opts.bare and opts.profile.data["backend"] == "external":
        analysis.not_evaluated = NOT_EVALUATED
        record.notes.append(f"claims not evaluated: {NOT_EVALUATED}")
        return
    window = tuple(cfg["coupling_window_s"])
    analysis.breakaway_friction_Nm, analysis.coupling_torque_rms_Nm, analysis.coupling_torque_peak_Nm = \
        _pitch_torques(opts.profile.data, window)
    variants = {v.slug: v for v in record.variants}
    reuse = opts.pacing == "lockstep" and not opts.faults
    claims = []
    for scale in scales:
        claim_opts = replace(opts, profile=friction_scaled(opts.profile, scale), pacing="lockstep", faults=[],
                             can_log="none")
        errors, overshoot = {}, {}
        for slug, variant in variants.items():
            moving = (Path(opts.out_dir) / variant.data if reuse and scale == 1.0 else
                      _claim_run(claim_opts, record, variant, scale, False, progress, stop, run_session))
            still = _claim_run(claim_opts, record, variant, scale, True, progress, stop, run_session)
            errors[slug], overshoot[slug], settled = _compare(moving, still, window, cfg["settling_band_pct"])
            if not settled <= window[0]:
                record.notes.append(f"warning: at friction ×{scale:g} the pitch step of {variant.label} is not "
                                    f"settled when the coupling window opens at {window[0]:g} s (its tail "
                                    "cancels in the coupling-induced error all the same)")
        claims += _judge(scale, scale in binding, errors, overshoot, cfg["limits"])
    record.claims = claims
    record.measurements += [c.measurement for c in claims if c.binding]


def friction_scaled(profile: Profile, scale: float) -> Profile:
    """`profile` with the plant's friction torques × `scale` (speeds v_s, α unchanged)."""
    data = copy.deepcopy(profile.data)
    for friction in data["plant"]["friction"].values():
        for key in FRICTION_TORQUE_KEYS:
            friction[key] = float(friction[key]) * scale
    return Profile(profile.name, profile.source, data)


def _claim_run(opts, record: RunRecord, variant: VariantRecord, scale: float, still: bool, progress, stop,
               run_session) -> Path:
    """One extra run, recorded in `claim_analysis.runs` and checkpointed; returns its CSV path."""
    how = "still" if still else "moving"
    slug = f"{variant.slug}-friction-{scale:g}-{how}"
    result = VariantRecord(label=f"{variant.label}, friction ×{scale:g}, other axes {how}", slug=slug,
                           controller=variant.controller, decoupling=variant.decoupling,
                           controller_model=controller_knowledge(opts.profile.data), counts=False,
                           data=f"data/claims/{slug}.csv")
    record.claim_analysis.runs.append(result)
    stop.running = slug
    stop.checkpoint()
    roll, pitch, azimuth = paper_sim_references()
    refs = (zero, pitch, zero) if still else (roll, pitch, azimuth)
    run_session(opts, Variant(variant.controller, variant.decoupling), result, progress, stop, refs)
    result.completed = True
    stop.checkpoint()
    return Path(opts.out_dir) / result.data


def _compare(moving: Path, still: Path, window, band_pct: float) -> tuple[dict, float, float]:
    """{rms_deg, peak_deg} of θ_pitch(moving) − θ_pitch(still) over the window (the pitch reference
    is the same in both); the step's overshoot (%) and the time it settled within ±band_pct % (s)
    in the still run."""
    a, b = read_cycles(moving), read_cycles(still)
    if not np.array_equal(a["t_s"], b["t_s"]):
        raise ValueError(f"{moving} and {still}: different cycles; a counterfactual needs the same run")
    t = a["t_s"]
    inside = (t >= window[0]) & (t <= window[1])
    error_deg = rad_to_deg(a["theta_pitch_rad"] - b["theta_pitch_rad"])[inside]
    pitch = b["theta_pitch_rad"]
    overshoot = metrics.overshoot_pct(t, pitch, PAPER_STEP_TIME_S, 0.0, PAPER_STEP_RAD)
    settled = PAPER_STEP_TIME_S + metrics.settling_time_s(t, pitch, PAPER_STEP_TIME_S, window[0], 0.0,
                                                          PAPER_STEP_RAD, band_pct)
    return {"rms_deg": metrics.rms(error_deg), "peak_deg": metrics.peak(error_deg)}, overshoot, settled


def reduction_pct(before: float, after: float) -> float:
    """100·(1 − after/before): 0 when both are 0, −∞ when only `after` is not."""
    if before > 0.0:
        return 100.0 * (1.0 - after / before)
    return 0.0 if after == 0.0 else -math.inf


def _judge(scale: float, binding: bool, errors: dict, overshoot: dict, limits: dict) -> list[Claim]:
    rms = {slug: e["rms_deg"] for slug, e in errors.items()}
    cut = reduction_pct(rms[OFF], rms[ON])
    best_other = min(rms[OFF], rms[ON])
    values = {
        "decoupling_coupling_reduction_pct": (cut, {OFF: rms[OFF], ON: rms[ON]}, "deg"),
        "smc_cmac_coupling_margin_pct": (reduction_pct(best_other, rms[SMC]), rms, "deg"),
        "smc_cmac_overshoot_margin_pct": (min(overshoot[OFF], overshoot[ON]) - overshoot[SMC], overshoot, "%"),
    }
    peaks = ", ".join(f"{_short(s)} {e['peak_deg']:.2e}°" for s, e in errors.items())
    claims = []
    for name, (value, compared, unit) in values.items():
        low, high = limits.get(name, (None, None))
        m = Measurement(measurement_name(name, scale), float(value), "%", low, high)
        shown = " / ".join(f"{_short(s)} {v:.3g}{'°' if unit == 'deg' else ' %'}" for s, v in compared.items())
        evidence = (f"friction ×{scale:g}: {'coupling-induced RMS pitch error' if unit == 'deg' else 'overshoot'} "
                    f"{shown}" + (f" (peaks {peaks})" if unit == "deg" else "") + f"; {m.name} = {value:.3g} %")
        claims.append(Claim(text=CLAIM_TEXT[name], holds=m.passed, evidence=evidence, friction_scale=scale,
                            binding=binding, measurement=m, values=dict(compared), values_unit=unit,
                            reduction_pct=cut))
    return claims


def _short(slug: str) -> str:
    return {OFF: "CMAC-PID off", ON: "CMAC-PID on", SMC: "SMC-CMAC on"}[slug]


def _pitch_torques(data: dict, window) -> tuple[float, float, float]:
    """The plant's pitch breakaway friction F_m (N·m; 0 with friction disabled), and RMS and peak of
    the torque the other axes' reference motion puts on pitch over the window: inverse dynamics with
    every axis on its reference minus with roll and azimuth still (N·m, the base still)."""
    params = PlantParams.from_profile(data)
    dynamics = params.dynamics()
    breakaway = params.friction[1].F_m_Nm if params.friction_enabled else 0.0
    moving = paper_sim_references()
    still = (zero, moving[1], zero)
    dt_s = data["sample_time_s"]
    base = np.zeros(3)
    torque = []
    for k in range(int(math.ceil(window[0] / dt_s)), int(math.floor(window[1] / dt_s)) + 1):
        a, b = evaluate(moving, k * dt_s), evaluate(still, k * dt_s)
        torque.append(dynamics.inverse(a[:, 0], a[:, 1], a[:, 2], base, base)[1]
                      - dynamics.inverse(b[:, 0], b[:, 1], b[:, 2], base, base)[1])
    torque = np.asarray(torque)
    return float(breakaway), metrics.rms(torque), metrics.peak(torque)
