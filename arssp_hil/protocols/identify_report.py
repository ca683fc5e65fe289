"""identify's part of the report: identified parameters, problems, and per axis the measured vs
predicted torque on the validation segment (never fitted) and the fit residuals, all from the
record and data/identify-torque.csv."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from arssp_hil import AXES
from arssp_hil.protocols.identify_record import IdentifyVariant
from arssp_hil.runtime.record import RunRecord

PARAMS = (("J", "inertia M(0)_ii", "kg·m²"), ("n_k_t", "n·k_t", "N·m/A"), ("n_k_e", "n·k_e", "V·s/rad"),
          ("R_ohm", "R", "Ω"), ("D", "viscous b_m + k_v", "N·m·s/rad"), ("F_c", "Coulomb F_c", "N·m"),
          ("F_m", "breakaway F_m (lower bound)", "N·m"), ("torque_validation_rms_pct", "validation torque residual", "%"))


def _variant(record: RunRecord) -> IdentifyVariant:
    return record.variants[0] if record.variants else IdentifyVariant()


def read_torque(run_dir: Path, record: RunRecord) -> dict | None:
    """axis → {t, validation, measured, predicted} arrays from the torque CSV, or None."""
    name = _variant(record).torque_data
    path = Path(run_dir) / name if name else None
    if path is None or not path.is_file() or not path.resolve().is_relative_to(Path(run_dir).resolve()):
        return None
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for j, axis in enumerate(AXES):
        mine = [r for r in rows if int(r["axis"]) == j]
        if mine:
            out[axis] = {k: np.array([float(r[col]) for r in mine]) for k, col in
                         (("t", "t_s"), ("validation", "validation"), ("measured", "measured_Nm"),
                          ("predicted", "predicted_Nm"))}
    return out


def sections(run, b) -> list:
    """The report's identification section."""
    Section, Table, Paragraph, Bullets, fmt = b.Section, b.Table, b.Paragraph, b.Bullets, b.fmt
    v = _variant(run.record)
    blocks = []
    if run.record.backend == "external":
        blocks.append(Paragraph("Identified from the devices on the buses (external backend): the model is "
                                "whatever those devices are; there is no simulated plant to compare with."))
    problems = v.identification_problems or []
    if problems:
        blocks.append(Paragraph("Not identified — no model.yaml was written:"))
        blocks.append(Bullets(list(problems)))
    identified = v.identified or {}
    if identified:
        rows = [[axis, label, fmt(identified[axis].get(key)), unit]
                for axis in AXES if axis in identified for key, label, unit in PARAMS]
        blocks.append(Table(["axis", "parameter", "identified", "unit"], rows))
    regression = v.inertia_regression
    if regression:
        blocks.append(Paragraph(
            f"Moments of inertia by the Newton–Euler regression τ = Y π over every segment: "
            f"{regression['directions_identified']} of 9 directions identified (standard error < 2 % of the prior), "
            f"torque residual {fmt(regression['torque_rms_pct'])} %; the rest stays at the prior. Identified "
            "fraction: 1 = the moment alone, 0 = not at all, between = only in combination."
            + (f" Not used: {regression['rejected']}." if regression.get("rejected") else "")))
        rows = [[name, fmt(prior), fmt(value), fmt(frac)] for (name, frac), prior, value in
                zip(regression["identified_fraction"].items(), regression["prior_moments"], regression["moments"])]
        blocks.append(Table(["moment", "prior (kg·m²)", "identified (kg·m²)", "identified fraction"], rows))
    if v.model_yaml:
        plan = run.record.identify_plan
        blocks.append(Paragraph(f"Identified model: {v.model_yaml} (use it as --profile RUN_DIR/{v.model_yaml}); "
                                f"scale of J and n·k_t: torque_constant {plan.torque_constant if plan else '—'}."))
    return [Section("Identification", blocks)] if blocks else []


def plots(out: Path, run, figures) -> list:
    """Per identified axis: validation torque measured vs predicted, and the fit residuals."""
    torque = read_torque(run.run_dir, run.record) or {}
    made = []
    for axis, d in torque.items():
        val, fit = d["validation"] > 0.5, d["validation"] < 0.5
        title = f"Identification — {axis}: torque measured vs predicted (validation) and fit residual"
        fig = Figure(figsize=(7, 5))
        top, bottom = fig.subplots(2, 1)
        top.plot(d["t"][val], d["measured"][val], ".", markersize=2, label="measured n·k_t·i")
        top.plot(d["t"][val], d["predicted"][val], ".", markersize=2, label="predicted by the identified model")
        top.set(title=f"{axis}: validation segment (not fitted)", xlabel="time (s)", ylabel="torque (N·m)")
        top.legend(loc="best", fontsize=8)
        bottom.plot(d["t"][fit], d["measured"][fit] - d["predicted"][fit], ".", markersize=1)
        bottom.set(title="fit residual (measured − predicted)", xlabel="time (s)", ylabel="N·m")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
        made.append(figures.save(fig, out, f"identify_{axis}.png", title))
    return made
