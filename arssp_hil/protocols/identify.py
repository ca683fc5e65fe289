"""`identify`: system identification of each axis on the bench.

The axes are excited one at a time (`identify_excitation`) by the protocol's own law — PD around the
excitation reference with the prior model's feedforward, clipped to `voltage_fraction` of each
limit (below the supervisor's stuck-axis threshold), the axis abandoned (0 V) if its tracking error
passes `abort_error_deg` — the other axes held at 0 and the turntable still. The fits
(`identify_fit`) read only the recorded cycle CSV; the prior is the profile's `model:` through
`knowledge.controller_model` (never `plant:`). A clean fit writes RUN_DIR/model.yaml
(`identify_model`) and data/identify-torque.csv (measured and predicted torque, fit and validation
rows, for the report); bad data is `IdentificationFailed` (exit 1) naming each axis and what could
not be identified, and no model.yaml. On an external backend it identifies whatever the devices are.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from arssp_hil import AXES
from arssp_hil.errors import BenchError, UsageError
from arssp_hil.protocols.identify_excitation import build_plan
from arssp_hil.protocols.identify_fit import fit_axis
from arssp_hil.protocols.identify_model import identified_model, prior_axes, prior_moments, write_model_yaml
from arssp_hil.protocols.identify_regressor import fit_moments
from arssp_hil.protocols.identify_record import IdentifyPlan, IdentifyRecord, IdentifyVariant
from arssp_hil.protocols.measurement import measure
from arssp_hil.profile.vocabulary import ListOf, Num, Str, Vec
from arssp_hil.protocols.plugin import LIMITS, MAX_DURATION_S, Protocol
from arssp_hil.protocols.variants import Variant
from arssp_hil.runtime.recorder import read_cycles
from arssp_hil.runtime.session import VariantSession
from arssp_hil.runtime.turntable_queue import remote_arming
from arssp_hil.safe_files import create_fresh, make_dirs
from arssp_hil.units import deg_to_rad, rad_to_deg

TORQUE_CSV = "data/identify-torque.csv"
MODEL_YAML = "model.yaml"
DAMPING = 0.8  # of the excitation loop's PD


class IdentificationFailed(BenchError):
    """The data could not identify an axis (never moved, saturated, frozen encoder...): exit 1."""

    exit_code = 1


class Excitation(Variant):
    """identify's one variant: the excitation, no controller."""

    @property
    def label(self) -> str:
        return "identification excitation"

    @property
    def slug(self) -> str:
        return "identify"


class ExcitationLaw:
    """u_j = R/(n k_t)·(J (θr'' + kp e + kd e') + D θr' + F_c tanh(θr'/0.01)) + n k_e θ' with the prior
    model, clipped to ±clip_V; an axis whose |e| passes `abort_rad` is abandoned (0 V from then on)."""

    SMOOTH_RATE_RAD_S = 0.01

    def __init__(self, prior: dict, clip_V, bandwidth_hz: float, abort_rad: float, dt_s: float):
        self.p = [prior[a] for a in AXES]
        self.clip_V = np.asarray(clip_V, dtype=float)
        w = 2 * math.pi * bandwidth_hz
        self.kp, self.kd = w * w, 2 * DAMPING * w
        self.abort_rad = abort_rad
        self.dt_s = dt_s
        self.cycle = 0
        self.aborted = {}  # axis → t_s

    def step(self, refs, est) -> np.ndarray:
        self.cycle += 1
        u = np.zeros(3)
        for j, p in enumerate(self.p):
            r0, r1, r2 = refs[j]
            e, ed = r0 - est.theta[j], r1 - est.theta_dot[j]
            if AXES[j] not in self.aborted and abs(e) > self.abort_rad:
                self.aborted[AXES[j]] = self.cycle * self.dt_s
            if AXES[j] in self.aborted:
                continue
            tau = p["J"] * (r2 + self.kp * e + self.kd * ed) + p["D"] * r1 \
                + p["F_c"] * math.tanh(r1 / self.SMOOTH_RATE_RAD_S)
            u[j] = p["R_ohm"] / p["n_k_t"] * tau + p["n_k_e"] * est.theta_dot[j]
        return np.clip(u, -self.clip_V, self.clip_V)


def _hold_turntable(tt, remote: bool) -> None:
    """The turntable holds its position (interlock closed, position mode, no move commanded), asked
    through the session's `TurntableQueue` (None: no instruments)."""
    if tt is None:
        return
    tt.arm_interlock(remote)
    for axis in ("roll", "pitch"):
        tt.setting("set_mode", axis, "POS")


def _status(progress):
    def on_cycle(loop):
        if loop.cycle % 100 == 0:
            theta = loop.last_estimate.theta
            text = "  ".join(f"{a} {rad_to_deg(theta[i]):+6.2f}°" for i, a in enumerate(AXES))
            progress.update(loop.cycle, f"t {loop.t_s:5.1f} s  {text}")
    return on_cycle


def _identify(opts, result, cfg, dt_s, prior, clip, aborted) -> None:
    """Fit every excited axis from the CSV; write the torque CSV, the measurements and model.yaml."""
    out = Path(opts.out_dir)
    cycles = read_cycles(out / result.data)
    limits = cfg["limits"]
    params, problems, torque_rows, measurements = {}, [], [], []
    for j, axis in enumerate(AXES):
        if axis not in cfg["axes"]:
            continue
        p, axis_problems, rows = fit_axis(cycles, axis, result.segments, dt_s, prior[axis], cfg, clip[j],
                                          aborted.get(axis))
        problems += axis_problems
        if p is None:
            continue
        result.identified = {**(result.identified or {}), axis: p}
        measurements += _measurements(axis, p, limits)
        if not axis_problems:
            params[axis] = p
        torque_rows += [(t, j, seg, m, pr) for t, seg, m, pr in rows]
    _write_torque_csv(out / TORQUE_CSV, torque_rows)
    result.torque_data = TORQUE_CSV
    result.measurements = measurements
    if problems:
        result.identification_problems = problems
        raise IdentificationFailed("identification failed, no model.yaml written:\n  " + "\n  ".join(problems))
    regression = _regression(cycles, result, params, opts.profile.data, dt_s)
    model = identified_model(opts.profile.data, params, regression and regression["moments"])
    write_model_yaml(out / MODEL_YAML, opts, model, list(params), cfg["torque_constant"], regression)
    result.model_yaml = MODEL_YAML


def _regression(cycles, result, params, data, dt_s):
    """Every moment by the Newton–Euler regression when all axes and the coupled segment ran; None
    (M(0)_ii scaling) otherwise, or when it gives a moment ≤ 0 (noted)."""
    if len(params) < len(AXES) or not any(s["kind"] == "coupled" for s in result.segments):
        return None
    prior = prior_moments(data)
    regression = fit_moments(cycles, result.segments, params, prior, dt_s)
    regression["prior_moments"] = prior
    result.inertia_regression = regression
    if min(regression["moments"]) <= 0:
        regression["rejected"] = "a moment came out ≤ 0: M(0)_ii scaling used instead"
        return None
    return regression


def _measurements(axis, p, limits):
    return [measure(f"{axis}_inertia_kg_m2", p["J"], "kg·m²", limits),
            measure(f"{axis}_n_k_t_Nm_A", p["n_k_t"], "N·m/A", limits),
            measure(f"{axis}_n_k_e_V_s_rad", p["n_k_e"], "V·s/rad", limits),
            measure(f"{axis}_R_ohm", p["R_ohm"], "Ω", limits),
            measure(f"{axis}_viscous_Nm_s_rad", p["D"], "N·m·s/rad", limits),
            measure(f"{axis}_coulomb_Nm", p["F_c"], "N·m", limits),
            measure(f"{axis}_breakaway_Nm", p["F_m"], "N·m", limits),
            measure(f"{axis}_torque_fit_rms_pct", p["torque_fit_rms_pct"], "%", limits),
            measure(f"{axis}_torque_validation_rms_pct", p["torque_validation_rms_pct"], "%", limits),
            measure(f"{axis}_voltage_validation_rms_pct", p["voltage_validation_rms_pct"], "%", limits)]


def _write_torque_csv(path: Path, rows) -> None:
    make_dirs(path.parent)
    with create_fresh(path, "w", newline="") as f:  # never written through a planted link
        w = csv.writer(f)
        w.writerow(["t_s", "axis", "validation", "measured_Nm", "predicted_Nm"])
        w.writerows([f"{t:.3f}", j, seg, f"{m:.6g}", f"{pr:.6g}"] for t, j, seg, m, pr in rows)


class Identify(Protocol):
    name = "identify"
    description = "excites each axis, fits the model; writes RUN_DIR/model.yaml"
    bench_time = "34 s"
    listed = 40
    measurements = (("{axis}_inertia_kg_m2", "kg·m²"), ("{axis}_n_k_t_Nm_A", "N·m/A"),
                    ("{axis}_n_k_e_V_s_rad", "V·s/rad"), ("{axis}_R_ohm", "Ω"),
                    ("{axis}_viscous_Nm_s_rad", "N·m·s/rad"), ("{axis}_coulomb_Nm", "N·m"),
                    ("{axis}_breakaway_Nm", "N·m"), ("{axis}_torque_fit_rms_pct", "%"),
                    ("{axis}_torque_validation_rms_pct", "%"), ("{axis}_voltage_validation_rms_pct", "%"))
    axes = AXES
    schema = {"axes": ListOf(Str(AXES), nonempty=True), "amplitude_fraction": Num(positive=True, high=0.9),
              "voltage_fraction": Num(positive=True, high=0.49), "multisine_s": Num(low=0.5, high=MAX_DURATION_S / 10),
              "validation_s": Num(low=0.5, high=MAX_DURATION_S / 10),
              "multisine_hz": Vec(2, Num(positive=True), ordered=True),
              "pass_rates_deg_s": Vec(0, Num(positive=True)), "pass_amplitude_deg": Num(positive=True),
              "coupled_s": Num(low=0, high=MAX_DURATION_S / 10),
              "bandwidth_hz": Num(positive=True, high=100.0), "abort_error_deg": Num(positive=True),
              "torque_constant": Str(("k_e", "prior")), "limits": LIMITS}
    record_type = IdentifyRecord
    variant_type = IdentifyVariant

    def plan(self, opts):
        """Refused before the run directory exists: a controller or decoupling option, and drives
        not in voltage mode (the fit is the armature voltage law; `--bare` applies voltages)."""
        if opts.controller is not None or opts.decoupling is not None:
            raise UsageError("identify excites the axes with its own law: --controller and --decoupling do not apply")
        mode = opts.profile.data["devices"]["amplifiers"].get("mode", "voltage")
        if mode != "voltage" and not opts.bare:
            raise UsageError("identify fits the armature voltage law: it needs devices.amplifiers.mode: voltage "
                             f"(this profile says {mode})")
        return "off", [Excitation("identify", False)]

    def record_facts(self, opts, record: IdentifyRecord) -> None:
        cfg = opts.profile.data["protocols"]["identify"]
        record.identify_plan = IdentifyPlan(axes=list(cfg["axes"]), torque_constant=cfg["torque_constant"])

    def run_variant(self, opts, variant, progress, stop, result: IdentifyVariant) -> None:
        data = opts.profile.data
        cfg = data["protocols"]["identify"]
        dt_s = data["sample_time_s"]
        prior = prior_axes(data)
        plan = build_plan(cfg, data["axes"], prior, dt_s)
        clip = [cfg["voltage_fraction"] * data["axes"][a]["voltage_limit_V"] for a in AXES]
        law = ExcitationLaw(prior, clip, cfg["bandwidth_hz"], deg_to_rad(cfg["abort_error_deg"]), dt_s)
        refs = tuple(plan.reference(j) for j in range(3))
        result.segments = [s.as_dict() for s in plan.segments]
        with VariantSession(opts, variant, result, stop, instruments=True, law=law) as session:
            _hold_turntable(session.turntable, remote_arming(opts.profile.data))
            progress.start(f"{variant.label}: identify", plan.n_cycles)
            for seg in plan.segments:  # each segment on disk (CSV and record) as it completes
                session.loop.run(int(round(seg.t1_s / dt_s)) - session.loop.cycle, refs, on_cycle=_status(progress))
                session.checkpoint()
            session.loop.run(plan.n_cycles - session.loop.cycle, refs, on_cycle=_status(progress))
            progress.finish()
        result.aborted_axes = dict(law.aborted)
        _identify(opts, result, cfg, dt_s, prior, clip, law.aborted)

    def summarize(self, record: IdentifyRecord) -> None:
        """Say what the model was identified from."""
        if record.backend == "external":
            record.notes.append("identified from the devices on the buses (external backend): model.yaml "
                                "describes whatever those devices are; there is no simulated plant to compare")
        record.notes.append(f"J and n·k_t share one scale; fixed by torque_constant: {record.identify_plan.torque_constant} "
                            "(k_e: k_t = k_e in SI, a BLDC torque motor; prior: the prior model's n·k_t)")

    def report_sections(self, run, blocks) -> list:
        from arssp_hil.protocols import identify_report  # matplotlib: only when reporting

        return identify_report.sections(run, blocks)

    def plots(self, run, with_data, out, figures) -> list:
        from arssp_hil.protocols import identify_report  # matplotlib: only when reporting

        return identify_report.plots(out, run, figures)


protocol = Identify()
