"""`pointing-accuracy`: the paper's boresight pointing-accuracy test (section 4.2, Figures 10–13).

The turntable turns the base by β (default −5° … +5° in 1° steps) about its pitch axis, then its roll
axis; the platform holds the camera still in inertial space (the controlled variable of every axis is
its frame's inertial angle, reference 0), compensating β' ≈ −β. After the turntable reports in position
and `settle_s` has passed, the autocollimator's residual (β' − β, in arcsec) is averaged over
`window_s`; invalid readings (no signal, out of range) are never averaged in. Pitch turns the nadir
boresight about X, so its residual is the autocollimator's X reading; roll's is the Y reading.

Per step: `axis`, `beta_deg`, `error_arcsec` (mean residual), `spread_arcsec` (standard deviation of
the window's samples), `samples`, and the dynamic residual over the whole step (move, settling and
window: `dynamic_rms_arcsec`, `dynamic_peak_arcsec`). Per axis: RMS and peak of the settled step
errors (the paper's Figures 12–13), and RMS and peak of the dynamic residual — while the base turns,
the coupling acts, so that is where decoupling shows; after settling only noise and the controller's
static error remain. Limits from the profile.

The settled error decomposed, as a rig can (the controller's estimate is in the loop's process on
every backend): `holding_arcsec`, the controller's own error — the mean over the window's valid
readings of its estimate (the frame's inertial angle) less the reference 0, taken in the cycle each
reading counted in (on an external backend: the cycle the driver had read it in) — and
`estimate_drift_arcsec` = error − holding, what the estimate has lost of the truth (mostly the gyro's
random walk over the moves, seen by nothing finer than the turntable's ±15″: docs/control.md).
Per axis the RMS of each over the steps (`<axis>_holding_rms_arcsec`,
`<axis>_estimate_drift_rms_arcsec`); the error's RMS is not their sum — they may cancel.

Which readings a window holds is chosen by the autocollimator's line counter read between cycles,
never by host time. In lockstep in process every line counts in the cycle whose plant step wrote it
(the session has the driver catch up with its twin each cycle), so the windows — and the results —
are the same whatever the host load. On an external backend a line belongs to the cycle in which
the driver had read it; a window then runs up to `SAMPLE_WAIT_CYCLES` more cycles for lines still
on their way.
"""

from __future__ import annotations

import numpy as np

from dataclasses import replace

from arssp_hil.protocols.boresight_hold import REFS, RESIDUAL_COMPONENT, move_axis
from arssp_hil.protocols.measurement import measure
from arssp_hil.profile.vocabulary import ListOf, Num, Str, Vec
from arssp_hil.protocols.plugin import LIMITS, Protocol
from arssp_hil.protocols.pointing_record import STEP_ROWS, PointingPlan, PointingRecord, PointingVariant
from arssp_hil.runtime.session import VariantSession
from arssp_hil.runtime.turntable_queue import remote_arming
from arssp_hil.units import deg_to_rad, rad_to_arcsec

ESTIMATE_AXIS = {"pitch": 1, "roll": 0}  # the frame (AXES index) turning about that component's axis:
# the pitch frame about X, the roll frame about Y
DECOMPOSITION = ("holding", "estimate_drift")  # error = holding + estimate drift, per step (module doc)
SAMPLE_WAIT_CYCLES = 200  # at most this many extra cycles for the last window samples to arrive


def _run_steps(session, cfg, dt_s, progress, variant, steps):
    """Run every β step, appending each to `steps` (the variant's record) and checkpointing it."""
    loop, tt, ac = session.loop, session.turntable, session.instruments.autocollimator
    tt.arm_interlock(remote_arming(session.opts.profile.data))
    rate = deg_to_rad(cfg["move_rate_deg_s"])
    for axis in ("roll", "pitch"):
        tt.setting("set_mode", axis, "POS")
    ac.start_continuous()
    total = len(cfg["axes"]) * len(cfg["beta_deg"])
    progress.start(f"{variant.label}: pointing-accuracy", total, unit="β steps")
    for axis in cfg["axes"]:
        for beta_deg in cfg["beta_deg"]:
            move_counter = ac.counter
            move_axis(loop, tt, axis, deg_to_rad(beta_deg), rate, dt_s)
            step = _measure_step(loop, ac, axis, beta_deg, cfg, dt_s)
            step.update(_dynamic(ac.samples_since(move_counter), axis))
            steps.append(step)
            session.checkpoint()
            progress.update(len(steps), f"{axis} β {beta_deg:+5.1f}°  error "
                                        f"{step['error_arcsec']:+8.2f}″  t {loop.t_s:6.1f} s")
        move_axis(loop, tt, axis, 0.0, rate, dt_s)
    progress.finish()


def _measure_step(loop, ac, axis, beta_deg, cfg, dt_s):
    loop.run(int(round(cfg["settle_s"] / dt_s)), REFS)
    start_counter = ac.counter
    window = int(round(cfg["window_s"] / dt_s))
    seen = []  # per cycle: (the autocollimator's counter, the controller's estimate of the axis, rad)
    k = ESTIMATE_AXIS[axis]

    def track(loop):
        seen.append((ac.counter, loop.last_estimate.inertial_angle_rad[k]))
    loop.run(window, REFS, track)
    expected = max(1, int(cfg["window_s"] * float(ac.rate_hz)))
    samples = ac.samples_since(start_counter)
    extra = 0
    while len(samples) < expected and extra < SAMPLE_WAIT_CYCLES:
        loop.run(1, REFS, track)  # external: lines read after the window's last cycle
        extra += 1
        samples = ac.samples_since(start_counter)
    samples = samples[:expected]
    values = _residuals_rad(samples, axis)
    held = _estimate_at(seen, [s.counter for s in samples if s.valid])
    error = rad_to_arcsec(values.mean()) if values.size else float("nan")
    spread = rad_to_arcsec(values.std()) if values.size else float("nan")
    holding = rad_to_arcsec(held.mean()) if values.size else float("nan")
    return {"axis": axis, "beta_deg": float(beta_deg), "error_arcsec": float(error),
            "spread_arcsec": float(spread), "samples": int(values.size),
            "invalid_samples": int(len(samples) - values.size),
            "holding_arcsec": float(holding), "estimate_drift_arcsec": float(error - holding)}


def _estimate_at(seen, counters) -> np.ndarray:
    """The estimate (rad) in the cycle each autocollimator line counted in: the first cycle whose
    counter had reached the line's (the last cycle's, should the line have come later still)."""
    marks = np.array([c for c, _ in seen])
    estimates = np.array([e for _, e in seen])
    at = np.minimum(np.searchsorted(marks, counters, side="left"), len(seen) - 1)
    return estimates[at] if len(counters) else np.array([])


def _residuals_rad(samples, axis) -> np.ndarray:
    """The valid readings' residual about the axis's component (X for pitch, Y for roll), rad."""
    k = RESIDUAL_COMPONENT[axis]
    return np.array([(s.x_rad, s.y_rad)[k] for s in samples if s.valid])


def _dynamic(samples, axis):
    """The residual over the whole step — the move, the settling and the window — from every valid
    reading: while the base turns, the coupling (back-EMF drag, base-rate terms) shows here."""
    values = rad_to_arcsec(_residuals_rad(samples, axis))
    if not values.size:
        return {"dynamic_rms_arcsec": float("nan"), "dynamic_peak_arcsec": float("nan"), "dynamic_samples": 0}
    return {"dynamic_rms_arcsec": float(np.sqrt(np.mean(values**2))),
            "dynamic_peak_arcsec": float(np.max(np.abs(values))), "dynamic_samples": int(values.size)}


def evaluate(steps, cfg):
    """Per-axis RMS and peak pointing error over the β steps, with the profile's limits; and the RMS
    of the error's two parts, where every step has them (a schema 3 record's)."""
    limits = cfg["limits"]
    out = []
    for axis in cfg["axes"]:
        mine = [s for s in steps if s["axis"] == axis]
        rms, peak = _rms_peak([s["error_arcsec"] for s in mine])
        dyn = np.array([s["dynamic_rms_arcsec"] for s in mine])
        weights = np.array([s["dynamic_samples"] for s in mine])
        dyn_rms = float(np.sqrt(np.sum(weights * dyn**2) / weights.sum())) if weights.sum() else float("nan")
        dyn_peak = max((s["dynamic_peak_arcsec"] for s in mine), default=float("nan"))
        out += [measure(f"{axis}_pointing_rms_arcsec", rms, "arcsec", limits),
                measure(f"{axis}_pointing_peak_arcsec", peak, "arcsec", limits),
                measure(f"{axis}_pointing_dynamic_rms_arcsec", dyn_rms, "arcsec", limits),
                measure(f"{axis}_pointing_dynamic_peak_arcsec", float(dyn_peak), "arcsec", limits)]
        if all("holding_arcsec" in s for s in mine):
            out += [measure(f"{axis}_{part}_rms_arcsec", _rms_peak([s[f"{part}_arcsec"] for s in mine])[0],
                            "arcsec", limits) for part in DECOMPOSITION]
    return out


def _rms_peak(values) -> tuple[float, float]:
    v = np.array(values, dtype=float)
    if not v.size:
        return float("nan"), float("nan")
    return float(np.sqrt(np.mean(v**2))), float(np.max(np.abs(v)))


class PointingAccuracy(Protocol):
    name = "pointing-accuracy"
    description = "base steps -5° … +5° about pitch, then roll; residual per step"
    bench_time = "27 s"
    listed = 20
    measurements = (("{axis}_pointing_rms_arcsec", "arcsec"), ("{axis}_pointing_peak_arcsec", "arcsec"),
                    ("{axis}_pointing_dynamic_rms_arcsec", "arcsec"),
                    ("{axis}_pointing_dynamic_peak_arcsec", "arcsec"),
                    ("{axis}_holding_rms_arcsec", "arcsec"), ("{axis}_estimate_drift_rms_arcsec", "arcsec"))
    schema = {"axes": ListOf(Str(("pitch", "roll")), nonempty=True), "beta_deg": Vec(0, Num(low=-45, high=45)),
              "move_rate_deg_s": Num(positive=True), "settle_s": Num(positive=True),
              "window_s": Num(positive=True), "limits": LIMITS}
    record_type = PointingRecord
    variant_type = PointingVariant

    def record_facts(self, opts, record: PointingRecord) -> None:
        """What `report` needs to judge the completed steps of a run cut off before its record closed."""
        cfg = opts.profile.data["protocols"]["pointing-accuracy"]
        record.pointing_plan = PointingPlan(axes=list(cfg["axes"]), beta_deg=[float(b) for b in cfg["beta_deg"]],
                                            limits={k: tuple(v) for k, v in cfg["limits"].items()})

    def run_variant(self, opts, variant, progress, stop, result: PointingVariant) -> None:
        data = opts.profile.data
        cfg = data["protocols"]["pointing-accuracy"]
        dt_s = data["sample_time_s"]
        steps = result.steps = []
        with VariantSession(opts, variant, result, stop, measure="inertial", instruments=True) as session:
            _run_steps(session, cfg, dt_s, progress, variant, steps)
        result.measurements = evaluate(steps, cfg)

    def rebuild(self, record: PointingRecord) -> list:
        """A cut-off run's measurements for each axis whose β steps all completed."""
        plan = record.pointing_plan
        if plan is None:
            return []
        out = []
        for v in record.variants:
            if v.measurements or v.completed:
                continue
            steps = v.steps or []
            if not all(set(STEP_ROWS.required(2)) <= s.keys() for s in steps):
                continue  # a schema 0 record's steps without the dynamic figures: nothing to rebuild from
            done = [a for a in plan.axes if sum(1 for s in steps if s["axis"] == a) == len(plan.beta_deg)]
            if done:
                out += [replace(m, variant=v.slug) for m in evaluate(steps, {"axes": done, "limits": plan.limits})]
        return out

    def completed_text(self, record: PointingRecord, variant: PointingVariant) -> str:
        plan = record.pointing_plan
        total = len(plan.axes) * len(plan.beta_deg) if plan is not None else 0
        return f", {len(variant.steps or [])}{f' of {total}' if total else ''} β steps completed"

    def report_sections(self, run, blocks) -> list:
        from arssp_hil.protocols import pointing_report  # matplotlib: only when reporting

        return pointing_report.sections(run, blocks)

    def plots(self, run, with_data, out, figures) -> list:
        from arssp_hil.protocols import pointing_report  # matplotlib: only when reporting

        return pointing_report.plots(run.variants, out, figures)


protocol = PointingAccuracy()
