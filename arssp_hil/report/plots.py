"""The report's figures (matplotlib, Agg; PNG files in RUN_DIR/plots/), one function per figure kind.

Figures are drawn on `matplotlib.figure.Figure` objects (no pyplot, no global figure state). Lines with
more than MAX_POINTS samples are thinned by a fixed stride before plotting; the PNGs are for reading,
the CSVs keep every cycle. Angles are shown in degrees, pointing errors in arcseconds, converted by
`arssp_hil.units`.

paper-sim's coupling window is `record.json`'s `coupling_window_s` when the run wrote it; otherwise it
runs from the first movement of the roll or azimuth reference (the source of the coupling torque) to
the end of the data.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullFormatter

from arssp_hil.report.record import Run, coupling_errors
from arssp_hil.runtime.record import LoopStats, VariantRecord
from arssp_hil.safe_files import make_dirs, replace_bytes
from arssp_hil.units import rad_to_deg

PLOTS_DIR = "plots"
MAX_POINTS = 4000
TIMING_KEYS = (("jitter_p50_s", "p50"), ("jitter_p99_s", "p99"), ("jitter_max_s", "max"))


@dataclass(frozen=True)
class Plot:
    """One written figure: its caption and its path relative to the run directory."""

    title: str
    rel_path: str


def render_plots(run: Run, cycles: dict[str, dict | None]) -> list[Plot]:
    """Write every figure for `run` (cycles: variant slug → cycle data or None) and list them."""
    out = run.run_dir / PLOTS_DIR
    make_dirs(out)
    with_data = [(v, cycles[v.slug]) for v in run.variants if _has_rows(cycles.get(v.slug))]
    plots: list[Plot] = []
    if run.protocol == "paper-sim":
        plots += [_pitch_response(out, v, d) for v, d in with_data]
        if with_data:
            plots.append(_coupling_error(out, run, with_data))
        if coupling_errors(run.record.claims or []):
            plots.append(_claims_friction(out, run))
    elif run.protocol == "pointing-accuracy":
        plots += _pointing(out, run.variants)
    elif run.protocol == "tracking" and with_data:
        plots += _tracking(out, run.variants, with_data)
    elif run.protocol == "isolation":
        plots += _isolation(out, run.variants)
    elif run.protocol == "identify":
        from arssp_hil.report import identify

        plots += identify.plots(out, run, _save)
    timing = timing_rows(run)
    if timing:
        plots.append(_timing(out, timing))
    return plots


MAIN_FIGURES = ("claims_friction.png", "pitch_error_coupling.png")  # paper-sim's, in preference
MAIN_PER_AXIS = 2  # a per-axis protocol leads with its first two axes' figures, side by side


def main_plots(plots: list[Plot]) -> list[Plot]:
    """The figures a report leads with: paper-sim's claims (else its coupling error); any other
    protocol's first figure and the next of the same kind (its other axis); never the loop timing."""
    by_name = {p.rel_path.rsplit("/", 1)[-1]: p for p in plots}
    for name in MAIN_FIGURES:
        if name in by_name:
            return [by_name[name]]
    figures = [p for p in plots if not p.rel_path.endswith("/loop_timing.png")]
    if not figures:
        return []
    kind = figures[0].rel_path.rsplit("/", 1)[-1].split("_")[0]
    return [p for p in figures if p.rel_path.rsplit("/", 1)[-1].split("_")[0] == kind][:MAIN_PER_AXIS]


def timing_rows(run: Run) -> list[tuple[str, LoopStats]]:
    """(label, loop) pairs with jitter figures: per variant, else the run-wide loop."""
    rows = [(v.label, v.loop) for v in run.variants if v.loop is not None]
    if not rows and run.record.loop is not None:
        rows = [("run", run.record.loop)]
    return [(label, loop) for label, loop in rows
            if any(getattr(loop, key) is not None for key, _ in TIMING_KEYS)]


def _has_rows(data: dict | None) -> bool:
    return data is not None and len(data["t_s"]) > 0


def _thin(*columns: np.ndarray) -> list[np.ndarray]:
    stride = max(1, math.ceil(len(columns[0]) / MAX_POINTS))
    return [c[::stride] for c in columns]


def _save(fig: Figure, out: Path, name: str, title: str) -> Plot:
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=100)
    replace_bytes(out / name, png.getvalue())  # a fresh file renamed over it: never written through a link
    return Plot(title, f"{PLOTS_DIR}/{name}")


def _pitch_response(out: Path, variant: VariantRecord, data: dict) -> Plot:
    title = f"Pitch response — {variant.label}"
    t, ref, theta = _thin(data["t_s"], data["ref_pitch_rad"], data["theta_pitch_rad"])
    fig = Figure(figsize=(7, 3.5))
    ax = fig.add_subplot()
    ax.plot(t, rad_to_deg(ref), "--", color="0.4", label="reference")
    ax.plot(t, rad_to_deg(theta), label="θ pitch")
    ax.set(title=title, xlabel="time (s)", ylabel="pitch angle (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, out, f"pitch_{variant.slug}.png", title)


def coupling_window_s(run: Run, data: dict) -> tuple[float, float]:
    """paper-sim's coupling window (see the module docstring)."""
    window = run.record.coupling_window_s
    if window is not None:
        return window
    t = data["t_s"]
    moved = np.zeros(len(t), dtype=bool)
    for axis in ("roll", "azimuth"):
        ref = data[f"ref_{axis}_rad"]
        moved |= ref != ref[0]
    start = t[np.argmax(moved)] if moved.any() else t[0]
    return float(start), float(t[-1])


def _coupling_error(out: Path, run: Run, with_data: list[tuple[VariantRecord, dict]]) -> Plot:
    t0, t1 = coupling_window_s(run, with_data[0][1])
    title = f"Pitch error in the coupling window ({t0:g}–{t1:g} s)"
    fig = Figure(figsize=(7, 3.5))
    ax = fig.add_subplot()
    for variant, data in with_data:
        inside = (data["t_s"] >= t0) & (data["t_s"] <= t1)
        error = data["theta_pitch_rad"][inside] - data["ref_pitch_rad"][inside]
        t, e = _thin(data["t_s"][inside], error)
        ax.plot(t, rad_to_deg(e), label=variant.label)
    ax.set(title=title, xlabel="time (s)", ylabel="pitch error θ − ref (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, out, "pitch_error_coupling.png", title)


def _claims_friction(out: Path, run: Run) -> Plot:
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
    return _save(fig, out, "claims_friction.png", title)


def _pointing(out: Path, variants: list[VariantRecord]) -> list[Plot]:
    axes_seen = [a for a in ("pitch", "roll") if any(s["axis"] == a for v in variants for s in v.steps or [])]
    plots = []
    for axis in axes_seen:
        title = f"Boresight pointing error — {axis} axis"
        fig = Figure(figsize=(7, 3.5))
        ax = fig.add_subplot()
        for variant in variants:
            steps = sorted((s for s in variant.steps or [] if s["axis"] == axis), key=lambda s: s["beta_deg"])
            if not steps:
                continue
            beta = [s["beta_deg"] for s in steps]
            error = [_num(s.get("error_arcsec")) for s in steps]
            spread = [_num(s.get("spread_arcsec"), 0.0) for s in steps]
            ax.errorbar(beta, error, yerr=spread, marker="o", capsize=3, label=variant.label)
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        ax.set(title=title, xlabel="turntable angle β (deg)", ylabel="pointing error β′ − β (arcsec)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", title="bars: ± spread")
        plots.append(_save(fig, out, f"pointing_{axis}.png", title))
    return plots


def _isolation(out: Path, variants: list[VariantRecord]) -> list[Plot]:
    """Bode-style: attenuation 20·log10(base / residual) (dB) against frequency (log) per driven axis,
    a curve per variant (higher is better)."""
    axes_seen = [a for a in ("pitch", "roll") if any(p.axis == a for v in variants for p in v.isolation or [])]
    plots = []
    for axis in axes_seen:
        title = f"Disturbance isolation — {axis} axis"
        fig = Figure(figsize=(7, 3.8))
        ax = fig.add_subplot()
        frequencies = sorted({p.frequency_hz for v in variants for p in v.isolation or [] if p.axis == axis})
        for variant in variants:
            points = sorted((p for p in variant.isolation or [] if p.axis == axis), key=lambda p: p.frequency_hz)
            if points:
                ax.semilogx([p.frequency_hz for p in points], [p.attenuation_db for p in points], marker="o",
                            label=variant.label)
        ax.set_xticks(frequencies)  # a tick at each measured frequency, in plain numbers (no mathtext)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set(title=title, xlabel="base motion frequency (Hz)", ylabel="attenuation 20·log10(base / residual) (dB)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best")
        plots.append(_save(fig, out, f"isolation_{axis}.png", title))
    return plots


def _num(value, default=math.nan) -> float:
    return default if value is None else float(value)


def _tracking(out: Path, variants: list[VariantRecord], with_data: list[tuple[VariantRecord, dict]]) -> list[Plot]:
    segments = next((v.segments for v in variants if v.segments), [])
    axes_used = [a for a in ("pitch", "roll", "azimuth") if any(s.get("axis") == a for s in segments)]
    axes_used = axes_used or ["pitch", "roll"]
    plots = []
    for axis in axes_used:
        title = f"Tracking — {axis} axis"
        fig = Figure(figsize=(7, 5))
        top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
        for k, seg in enumerate(s for s in segments if s.get("axis") == axis):
            for ax in (top, bottom):
                ax.axvspan(seg["t0_s"], seg["t1_s"], color=("0.93" if k % 2 == 0 else "0.85"), zorder=0)
            top.annotate(seg.get("kind", ""), ((seg["t0_s"] + seg["t1_s"]) / 2, 1.0),
                         xycoords=("data", "axes fraction"), ha="center", va="bottom", fontsize=8)
        first = with_data[0][1]
        t, ref = _thin(first["t_s"], first[f"ref_{axis}_rad"])
        top.plot(t, rad_to_deg(ref), "--", color="0.3", label="reference")
        for variant, data in with_data:
            t, theta, ref = _thin(data["t_s"], data[f"theta_{axis}_rad"], data[f"ref_{axis}_rad"])
            top.plot(t, rad_to_deg(theta), label=variant.label)
            bottom.plot(t, rad_to_deg(theta - ref), label=variant.label)
        top.set(ylabel=f"{axis} angle (deg)")
        top.set_title(title, pad=14)
        bottom.set(xlabel="time (s)", ylabel="error (deg)")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
        top.legend(loc="best", fontsize=8)
        plots.append(_save(fig, out, f"tracking_{axis}.png", title))
    return plots


def _timing(out: Path, rows: list[tuple[str, LoopStats]]) -> Plot:
    title = "Loop timing jitter"
    fig = Figure(figsize=(7, 3.2))
    ax = fig.add_subplot()
    width = 0.8 / len(TIMING_KEYS)
    x = np.arange(len(rows))
    for k, (key, name) in enumerate(TIMING_KEYS):
        values_us = [1e6 * _num(getattr(loop, key), 0.0) for _, loop in rows]
        ax.bar(x + (k - 1) * width, values_us, width=width, label=name)
    ax.set_xticks(x)
    ax.set_xticklabels([label for label, _ in rows], fontsize=8)
    ax.set(title=title, ylabel="jitter (µs)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, out, "loop_timing.png", title)
