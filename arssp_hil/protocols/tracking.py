"""`tracking`: angular-position tracking 0 → 1° (Figures 14–15; SPEC §6).

Pitch and roll follow the same reference — a step, a ramp and a sine within 0…1° (three segments,
`references.tracking_reference`) — while the turntable excites coupling with a sine on both of its
axes. The controlled variable is the axis angle θ.

Measurements per axis: from the step segment, overshoot, settling time into ±band % of the step and
the steady-state error (mean |error| over the last 20 % of the segment); over the ramp and sine
segments, RMS and peak tracking error (the step's own jump is judged by overshoot and settling, not
counted as a 1° tracking error); and the coupling-induced error `<axis>_coupling_rms_deg`, the RMS
error over the hold after the step (from `COUPLING_HOLD_S` after it to the segment's end), where the
reference is constant and only the turntable's excitation, through the coupling, and noise move the
axis. All from the recorded CSV.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from arssp_hil import AXES
from arssp_hil.protocols import metrics
from arssp_hil.protocols.measurement import measure
from arssp_hil.profile.vocabulary import ListOf, Num, Str
from arssp_hil.protocols.plugin import LIMITS, MAX_DURATION_S, Protocol
from arssp_hil.protocols.references import tracking_reference, zero
from arssp_hil.protocols.segment_record import SegmentedVariant
from arssp_hil.runtime.recorder import read_cycles
from arssp_hil.runtime.session import VariantSession
from arssp_hil.runtime.turntable_queue import remote_arming
from arssp_hil.units import deg_to_rad, rad_to_deg

STEP_AT_S = 0.2
COUPLING_HOLD_S = 0.5  # the hold window starts this long after the step (the step has settled)


def _excite(tt, excitation, remote: bool):
    """Queued on the session's `TurntableQueue`: written in the first cycles, one a cycle."""
    tt.arm_interlock(remote)
    amplitude = deg_to_rad(excitation["amplitude_deg"])
    for axis in ("roll", "pitch"):
        tt.setting("set_mode", axis, "SINE")
        if amplitude > 0:
            tt.setting("set_sine", axis, amplitude, excitation["frequency_hz"])


def _status(progress, axes):
    index = [AXES.index(a) for a in axes]

    def on_cycle(loop):
        if loop.cycle % 100 == 0:
            theta = loop.last_estimate.theta
            text = "  ".join(f"{AXES[i]} {rad_to_deg(theta[i]):+.3f}°" for i in index)
            progress.update(loop.cycle, f"t {loop.t_s:5.2f} s  {text}")
    return on_cycle


def evaluate(csv_path: Path, cfg: dict):
    c = read_cycles(csv_path)
    t = c["t_s"]
    s = cfg["segment_s"]
    a = deg_to_rad(cfg["amplitude_deg"])
    limits = cfg["limits"]
    out = []
    for axis in cfg["axes"]:
        y, r = c[f"theta_{axis}_rad"], c[f"ref_{axis}_rad"]
        err_deg = rad_to_deg(y - r)
        follow = (t >= s) & (t < 3 * s)
        tail = (t >= s - 0.2 * (s - STEP_AT_S)) & (t < s)
        hold = (t >= STEP_AT_S + COUPLING_HOLD_S) & (t < s)
        out += [
            measure(f"{axis}_tracking_rms_deg", metrics.rms(err_deg[follow]), "deg", limits),
            measure(f"{axis}_tracking_peak_deg", metrics.peak(err_deg[follow]), "deg", limits),
            measure(f"{axis}_overshoot_pct", metrics.overshoot_pct(t[t < s], y[t < s], STEP_AT_S, 0.0, a), "%", limits),
            measure(f"{axis}_settling_time_s", metrics.settling_time_s(t, y, STEP_AT_S, s, 0.0, a,
                                                                       cfg["settling_band_pct"]), "s", limits),
            measure(f"{axis}_steady_state_error_deg", float(np.mean(np.abs(err_deg[tail]))), "deg", limits),
            measure(f"{axis}_coupling_rms_deg", metrics.rms(err_deg[hold]), "deg", limits),
        ]
    return out


class Tracking(Protocol):
    name = "tracking"
    description = "pitch and roll follow 0 → 1° (step, ramp, sine); tracking error"
    bench_time = "6 s"
    listed = 30
    measurements = (("{axis}_tracking_rms_deg", "deg"), ("{axis}_tracking_peak_deg", "deg"),
                    ("{axis}_overshoot_pct", "%"), ("{axis}_settling_time_s", "s"),
                    ("{axis}_steady_state_error_deg", "deg"), ("{axis}_coupling_rms_deg", "deg"))
    schema = {"axes": ListOf(Str(("pitch", "roll")), nonempty=True), "amplitude_deg": Num(positive=True),
              "segment_s": Num(low=1.0, high=MAX_DURATION_S / 3), "sine_hz": Num(positive=True),
              "turntable_excitation": {"amplitude_deg": Num(low=0), "frequency_hz": Num(positive=True)},
              "settling_band_pct": Num(positive=True), "limits": LIMITS}
    variant_type = SegmentedVariant

    def run_variant(self, opts, variant, progress, stop, result: SegmentedVariant) -> None:
        data = opts.profile.data
        cfg = data["protocols"]["tracking"]
        dt_s = data["sample_time_s"]
        ref, segments = tracking_reference(deg_to_rad(cfg["amplitude_deg"]), cfg["segment_s"], cfg["sine_hz"])
        refs = tuple(ref if axis in cfg["axes"] else zero for axis in AXES)
        n_cycles = int(round(3 * cfg["segment_s"] / dt_s))
        done = result.segments = []
        with VariantSession(opts, variant, result, stop, instruments=True) as session:
            _excite(session.turntable, cfg["turntable_excitation"], remote_arming(opts.profile.data))
            progress.start(f"{variant.label}: tracking", n_cycles)
            for kind, t0, t1 in segments:  # each segment on disk (CSV and record) as it completes
                session.loop.run(int(round(t1 / dt_s)) - session.loop.cycle, refs,
                                 on_cycle=_status(progress, cfg["axes"]))
                done += [{"axis": axis, "kind": kind, "t0_s": t0, "t1_s": t1} for axis in cfg["axes"]]
                session.checkpoint()
            progress.finish()
        result.measurements = evaluate(Path(opts.out_dir) / result.data, cfg)

    def completed_text(self, record, variant: SegmentedVariant) -> str:
        return f", {len(variant.segments or [])} axis segments completed"

    def plots(self, run, with_data, out, figures) -> list:
        from arssp_hil.protocols import tracking_report  # matplotlib: only when reporting

        return tracking_report.plots(run.variants, with_data, out, figures) if with_data else []


protocol = Tracking()
