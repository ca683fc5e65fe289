"""paper-sim's part of the report: the paper's claims, the pitch responses, the pitch error in the
coupling window and the coupling-induced error against friction scale.

The coupling window is `record.json`'s `coupling_window_s` when the run wrote it; otherwise it runs
from the first movement of the roll or azimuth reference (the source of the coupling torque) to the
end of the data.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from arssp_hil.protocols.paper_sim_record import Claim
from arssp_hil.units import rad_to_deg


def coupling_errors(claims: list[Claim]) -> dict[float, dict[str, float]]:
    """friction scale → {variant slug: coupling-induced RMS pitch error (deg)}, from the claims' values."""
    out: dict[float, dict[str, float]] = {}
    for c in claims:
        if c.values_unit == "deg" and c.friction_scale is not None:
            out.setdefault(c.friction_scale, {}).update(c.values)
    return dict(sorted(out.items()))


def sections(run, b) -> list:
    """The claims: why they were not evaluated, or the coupling-induced error per friction scale and
    each claim with its measurement (schema 1 records: text, holds, evidence)."""
    record = run.record
    if record.claims is None and record.claim_analysis is None:
        return []
    title = "The paper's claims"
    analysis, claims = record.claim_analysis, record.claims or []
    if analysis is not None and analysis.not_evaluated:
        return [b.Section(title, [b.Paragraph(f"Not evaluated: {analysis.not_evaluated}.")])]
    if not claims:
        return [b.Section(title, [b.Paragraph("No claims evaluated.")])]
    if analysis is None or any(c.measurement is None for c in claims):
        return [b.Section(title, [b.Table(["claim", "holds", "evidence"],
                                          [[c.text, "yes" if c.holds else "no", c.evidence] for c in claims])])]
    fmt = b.fmt
    blocks = [b.Paragraph(_claims_intro(record, analysis, fmt))]
    errors = coupling_errors(claims)
    labels = {v.slug: v.label for v in run.variants}
    slugs = list(dict.fromkeys(slug for row in errors.values() for slug in row))
    rows = [[fmt(scale), fmt(scale * analysis.breakaway_friction_Nm if analysis.breakaway_friction_Nm is not None
                             else None)] + [_sci(errors[scale].get(slug)) for slug in slugs]
            + [fmt(next(c.reduction_pct for c in claims if c.friction_scale == scale))] for scale in errors]
    blocks.append(b.Table(["friction scale", "pitch breakaway (N·m)"]
                          + [f"{labels.get(slug, slug)} (deg RMS)" for slug in slugs] + ["decoupling cut (%)"], rows))
    blocks.append(b.Table(["claim", "friction scale", "measurement", "value (%)", "limits", "holds", "counts"],
                          [[c.text, fmt(c.friction_scale), c.measurement.name, fmt(c.measurement.value),
                            b.limits_text(c.measurement), "yes" if c.holds else "NO",
                            "fails the run" if c.binding else "reported"] for c in claims]))
    return [b.Section(title, blocks)]


def _claims_intro(record, analysis, fmt) -> str:
    w = record.coupling_window_s
    text = ("Coupling-induced pitch error: a variant's pitch error with roll and azimuth moving minus, sample by "
            "sample, the same run with them held still"
            + (f", over the coupling window {fmt(w[0])}–{fmt(w[1])} s" if w else "")
            + ". Friction scale: the plant's friction torques × scale (0: friction off).")
    f_m, rms, peak = (analysis.breakaway_friction_Nm, analysis.coupling_torque_rms_Nm,
                      analysis.coupling_torque_peak_Nm)
    if f_m is not None and rms is not None and peak is not None:
        text += (f" The torque roll and azimuth put on pitch: RMS {rms:.3g} N·m, peak {peak:.3g} N·m; pitch's "
                 f"breakaway friction {f_m:.3g} N·m at scale 1")
        text += (f", so pitch's breakaway equals the RMS coupling torque at scale {rms / f_m:.3g} and its peak at "
                 f"{peak / f_m:.3g} (above that, pitch can stick)." if f_m > 0 else " (friction disabled).")
    return text


def _sci(value) -> str:
    return "—" if value is None else f"{value:.3g}"


def plots(run, with_data, out: Path, figures) -> list:
    found = [_pitch_response(out, v, d, figures) for v, d in with_data]
    if with_data:
        found.append(_coupling_error(out, run, with_data, figures))
    if coupling_errors(run.record.claims or []):
        found.append(_claims_friction(out, run, figures))
    return found


def _pitch_response(out: Path, variant, data: dict, figures):
    title = f"Pitch response — {variant.label}"
    t, ref, theta = figures.thin(data["t_s"], data["ref_pitch_rad"], data["theta_pitch_rad"])
    fig = Figure(figsize=(7, 3.5))
    ax = fig.add_subplot()
    ax.plot(t, rad_to_deg(ref), "--", color="0.4", label="reference")
    ax.plot(t, rad_to_deg(theta), label="θ pitch")
    ax.set(title=title, xlabel="time (s)", ylabel="pitch angle (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return figures.save(fig, out, f"pitch_{variant.slug}.png", title)


def coupling_window_s(record, data: dict) -> tuple[float, float]:
    """The coupling window (see the module docstring)."""
    window = record.coupling_window_s
    if window is not None:
        return window
    t = data["t_s"]
    moved = np.zeros(len(t), dtype=bool)
    for axis in ("roll", "azimuth"):
        ref = data[f"ref_{axis}_rad"]
        moved |= ref != ref[0]
    start = t[np.argmax(moved)] if moved.any() else t[0]
    return float(start), float(t[-1])


def _coupling_error(out: Path, run, with_data, figures):
    t0, t1 = coupling_window_s(run.record, with_data[0][1])
    title = f"Pitch error in the coupling window ({t0:g}–{t1:g} s)"
    fig = Figure(figsize=(7, 3.5))
    ax = fig.add_subplot()
    for variant, data in with_data:
        inside = (data["t_s"] >= t0) & (data["t_s"] <= t1)
        error = data["theta_pitch_rad"][inside] - data["ref_pitch_rad"][inside]
        t, e = figures.thin(data["t_s"][inside], error)
        ax.plot(t, rad_to_deg(e), label=variant.label)
    ax.set(title=title, xlabel="time (s)", ylabel="pitch error θ − ref (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return figures.save(fig, out, "pitch_error_coupling.png", title)


def _claims_friction(out: Path, run, figures):
    """Coupling-induced RMS pitch error vs friction scale per variant (symlog: an axis held by stiction
    has exactly 0), the scales where pitch's breakaway friction equals the RMS and the peak coupling
    torque marked, and the breakaway in N·m on the top axis."""
    title = "Coupling-induced pitch error vs friction scale"
    errors = coupling_errors(run.record.claims)
    analysis = run.record.claim_analysis
    labels = {v.slug: v.label for v in run.variants}
    scales = list(errors)
    fig = Figure(figsize=(9, 4))
    ax = fig.add_subplot()
    positive = [v for row in errors.values() for v in row.values() if v > 0]
    ax.set_yscale("symlog", linthresh=min(positive) / 2 if positive else 1e-9)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0e}" if v else "0"))  # no mathtext
    for slug in dict.fromkeys(slug for row in errors.values() for slug in row):
        ax.plot(scales, [errors[s].get(slug, math.nan) for s in scales], marker="o", label=labels.get(slug, slug))
    f_m = analysis.breakaway_friction_Nm if analysis is not None else None
    if f_m:
        for torque, name, style in ((analysis.coupling_torque_rms_Nm, "RMS", ":"),
                                    (analysis.coupling_torque_peak_Nm, "peak", "--")):
            if torque is not None:
                ax.axvline(torque / f_m, color="0.3", linestyle=style,
                           label=f"breakaway = {name} coupling torque ({torque:.3g} N·m)")
        top = ax.secondary_xaxis("top", functions=(lambda x: x * f_m, lambda x: x / f_m))
        top.set_xlabel("pitch breakaway friction (N·m)")
    ax.set(title=title, xlabel="friction scale (plant friction torques × scale; 0: off)",
           ylabel="coupling-induced RMS pitch error (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)  # beside: lines cross anywhere
    return figures.save(fig, out, "claims_friction.png", title)
