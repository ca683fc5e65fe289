"""`paper-sim`: the paper's simulation experiment (section 4.1, Figures 6–9; SPEC §6).

2 s at 1 ms. References: pitch 0, then a step to 1° at 0.25 s; roll a step to 2° at 0.5 s, then
2 sin(4πt) + 2 (deg) from 1 s; yaw 0 until 1.5 s, then 2 sin(6πt + π) (deg). With
`plant.other_axes: prescribed` (default) roll and yaw follow their references as prescribed motion and
only pitch is controlled, so their coupling into pitch is what is studied.

Measurements (pitch): overshoot of the 1° step; settling time of the step into ±band % of it, judged
before the coupling window opens (the roll step at 0.5 s would otherwise be counted as not settled);
RMS and peak pitch error in the coupling window (0.45–2 s by default). They are computed from the
recorded CSV, so `arssp-hil report` sees exactly what the verdict saw. After the paper's three
variants, `analyse` judges the paper's claims (`paper_claims.py`, docs/paper-sim.md).
"""

from __future__ import annotations

from pathlib import Path

from arssp_hil.profile.vocabulary import Num, Vec, join_path
from arssp_hil.protocols import metrics, paper_claims
from arssp_hil.protocols.measurement import measure
from arssp_hil.protocols.paper_sim_record import PaperSimRecord
from arssp_hil.protocols.plugin import LIMITS, MAX_DURATION_S, JudgedCase, Protocol
from arssp_hil.protocols.references import PAPER_STEP_RAD, PAPER_STEP_TIME_S, paper_sim_references
from arssp_hil.protocols.variants import Variant, check_controller
from arssp_hil.runtime.record import VariantRecord
from arssp_hil.runtime.recorder import read_cycles
from arssp_hil.runtime.session import VariantSession
from arssp_hil.units import rad_to_deg

PAPER_VARIANTS = (("cmac-pid", False), ("cmac-pid", True), ("smc-cmac", True))
MAX_FRICTION_SCALE = 10.0  # the claims: plant friction torques × at most this


def run_session(opts, variant, result: VariantRecord, progress, stop, refs) -> None:
    """One session of `variant` tracking `refs` (roll, pitch, azimuth) for the profile's duration,
    recorded to `result.data`; with `other_axes: prescribed` roll and azimuth follow their refs."""
    data = opts.profile.data
    cfg = data["protocols"]["paper-sim"]
    prescribed_mode = data["plant"]["other_axes"] == "prescribed"
    prescribed = {0: refs[0], 2: refs[2]} if prescribed_mode else None
    controlled = (not prescribed_mode, True, not prescribed_mode)
    n_cycles = int(round(cfg["duration_s"] / data["sample_time_s"]))
    with VariantSession(opts, variant, result, stop, controlled=controlled, prescribed=prescribed) as session:
        progress.start(result.label, n_cycles)
        session.loop.run(n_cycles, refs, on_cycle=_status(progress))
        progress.finish()


def _status(progress):
    def on_cycle(loop):
        if loop.cycle % 50 == 0:
            theta = loop.last_estimate.theta
            progress.update(loop.cycle, f"t {loop.t_s:5.2f} s  pitch {rad_to_deg(theta[1]):+.3f}°  "
                                        f"u {loop.last_u_V[1]:+6.2f} V")
    return on_cycle


def evaluate(csv_path: Path, cfg: dict):
    """The paper-sim measurements from a recorded cycle CSV."""
    c = read_cycles(csv_path)
    t, pitch, ref = c["t_s"], c["theta_pitch_rad"], c["ref_pitch_rad"]
    w0, w1 = cfg["coupling_window_s"]
    window = (t >= w0) & (t <= w1)
    err_deg = rad_to_deg(pitch - ref)
    limits = cfg.get("limits", {})
    return [
        measure("pitch_overshoot_pct", metrics.overshoot_pct(t, pitch, PAPER_STEP_TIME_S, 0.0, PAPER_STEP_RAD), "%",
                limits),
        measure("pitch_settling_time_s", metrics.settling_time_s(t, pitch, PAPER_STEP_TIME_S, w0, 0.0, PAPER_STEP_RAD,
                                                                  cfg["settling_band_pct"]), "s", limits),
        measure("pitch_coupling_rms_deg", metrics.rms(err_deg[window]), "deg", limits),
        measure("pitch_coupling_peak_deg", metrics.peak(err_deg[window]), "deg", limits),
    ]


class PaperSim(Protocol):
    name = "paper-sim"
    description = "the paper's simulation: three controllers on the pitch response"
    bench_time = "3 × 2 s"
    listed = 10
    uses_instruments = False
    measurements = (("pitch_overshoot_pct", "%"), ("pitch_settling_time_s", "s"),
                    ("pitch_coupling_rms_deg", "deg"), ("pitch_coupling_peak_deg", "deg"),
                    # the claims (paper_claims.py), recorded per friction scale as `<name>@friction_<scale>`
                    ("decoupling_coupling_reduction_pct", "%"), ("smc_cmac_coupling_margin_pct", "%"),
                    ("smc_cmac_overshoot_margin_pct", "%"))
    schema = {"duration_s": Num(positive=True, high=MAX_DURATION_S), "coupling_window_s": Vec(2, ordered=True),
              "settling_band_pct": Num(positive=True),
              "claims": {"friction_scales": Vec(0, Num(low=0, high=MAX_FRICTION_SCALE)),
                         "binding_friction_scales": Vec(0, Num(low=0, high=MAX_FRICTION_SCALE))},
              "limits": LIMITS}
    record_type = PaperSimRecord
    main_figures = ("claims_friction.png", "pitch_error_coupling.png")

    def check_section(self, paper, problems) -> None:
        """The coupling window inside the duration; the claims judged with friction off, which always
        binds; limits of declared names."""
        if paper["coupling_window_s"][1] > paper["duration_s"]:
            problems.append(f"protocols.paper-sim.duration_s: shorter than the coupling window "
                            f"{paper['coupling_window_s']} it measures, got {paper['duration_s']}")
        scales, binding = paper["claims"]["friction_scales"], paper["claims"]["binding_friction_scales"]
        where = "protocols.paper-sim.claims"
        if len(set(scales)) != len(scales):
            problems.append(f"{where}.friction_scales: each scale once, got {scales}")
        if 0 not in scales:
            problems.append(f"{where}.friction_scales: must include 0 (friction off, where a failing claim fails "
                            f"the run), got {scales}")
        if 0 not in binding:
            problems.append(f"{where}.binding_friction_scales: must include 0 (a claim failing with friction off "
                            f"always fails the run), got {binding}")
        if extra := [s for s in binding if s not in scales]:
            problems.append(f"{where}.binding_friction_scales: {extra} not among friction_scales {scales}")
        for key in paper["limits"]:
            if not self.declares(key):
                problems.append(f"{join_path('protocols.paper-sim.limits', key)}: paper-sim measures no such "
                                f"quantity; it measures {self.measurement_names()}")

    def plan(self, opts):
        """The paper's three variants, unless a controller or a decoupling is chosen."""
        check_controller(opts)
        if opts.controller is None and opts.decoupling is None:
            return "paper", [Variant(c, d) for c, d in PAPER_VARIANTS]
        return super().plan(opts)

    def record_facts(self, opts, record: PaperSimRecord) -> None:
        """Run-wide facts the report needs: the coupling window the measurements used."""
        w0, w1 = opts.profile.data["protocols"]["paper-sim"]["coupling_window_s"]
        record.coupling_window_s = (float(w0), float(w1))

    def run_variant(self, opts, variant, progress, stop, result: VariantRecord) -> None:
        run_session(opts, variant, result, progress, stop, paper_sim_references())
        result.measurements = evaluate(Path(opts.out_dir) / result.data, opts.profile.data["protocols"]["paper-sim"])

    def analyse(self, opts, record: PaperSimRecord, progress, stop) -> None:
        """The paper's claims, once its three variants have run (`paper_claims.py`)."""
        if record.decoupling == "paper":
            paper_claims.analyse(opts, record, progress, stop, run_session)

    def console_lines(self, record: PaperSimRecord) -> list[str]:
        lines = []
        for claim in record.claims or []:
            where = "" if claim.friction_scale is None else \
                f" at friction ×{claim.friction_scale:g} ({'counts' if claim.binding else 'reported'})"
            lines.append(f"claim{where}: {claim.text}: {'holds' if claim.holds else 'does NOT hold'} ({claim.evidence})")
        if record.claim_analysis is not None and record.claim_analysis.not_evaluated:
            lines.append(f"claims not evaluated: {record.claim_analysis.not_evaluated}")
        return lines

    def reported_apart(self, record: PaperSimRecord) -> set[str]:
        """The measurements the claims carry (reported as claims, not twice)."""
        return {c.measurement.name for c in record.claims or [] if c.measurement is not None}

    def judged_cases(self, record: PaperSimRecord) -> list[JudgedCase]:
        """Each claim with its measurement; a failing one fails the run where it is binding."""
        return [JudgedCase("claims", c.measurement, c.binding, f"{c.text}: does not hold"
                           + ("" if c.friction_scale is None else f" at friction ×{c.friction_scale:.6g}"),
                           c.evidence, "ClaimFails", "reported; not counted at this friction scale")
                for c in record.claims or [] if c.measurement is not None]

    def report_sections(self, run, blocks) -> list:
        from arssp_hil.protocols import paper_sim_report  # matplotlib: only when reporting

        return paper_sim_report.sections(run, blocks)

    def plots(self, run, with_data, out, figures) -> list:
        from arssp_hil.protocols import paper_sim_report  # matplotlib: only when reporting

        return paper_sim_report.plots(run, with_data, out, figures)


protocol = PaperSim()
