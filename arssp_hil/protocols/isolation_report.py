"""isolation's part of the report: every frequency point per variant, and per driven axis the
attenuation against frequency (Bode style)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullFormatter

from arssp_hil.units import rad_to_arcsec, rad_to_deg


def sections(run, b) -> list:
    """Per variant every frequency point: base and residual amplitude, attenuation."""
    fmt = b.fmt
    found = []
    for variant in run.variants:
        if not variant.isolation:
            continue
        rows = [[p.axis, fmt(p.frequency_hz), fmt(rad_to_deg(p.base_amplitude_rad)),
                 fmt(rad_to_arcsec(p.residual_amplitude_rad)), fmt(p.attenuation_db)] for p in variant.isolation]
        found.append(b.Section(f"Isolation — {variant.label}", [b.Table(
            ["axis", "frequency (Hz)", "base amplitude (deg)", "residual amplitude (arcsec)", "attenuation (dB)"],
            rows)], level=3))
    return found


def plots(variants, out: Path, figures) -> list:
    """Attenuation 20·log10(base / residual) (dB) against frequency (log) per driven axis, a curve per
    variant (higher is better)."""
    axes_seen = [a for a in ("pitch", "roll") if any(p.axis == a for v in variants for p in v.isolation or [])]
    found = []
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
        found.append(figures.save(fig, out, f"isolation_{axis}.png", title))
    return found
