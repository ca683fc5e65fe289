"""pointing-accuracy's part of the report: each variant's β steps, and per axis the boresight
pointing error against β (the paper's Figures 12–13)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure


def sections(run, b) -> list:
    fmt = b.fmt
    found = []
    for variant in run.variants:
        if not variant.steps:
            continue
        rows = [[fmt(s.get("axis")), fmt(s.get("beta_deg")), fmt(s.get("error_arcsec")),
                 fmt(s.get("holding_arcsec")), fmt(s.get("estimate_drift_arcsec")),
                 fmt(s.get("spread_arcsec")), fmt(s.get("samples"))] for s in variant.steps or []]
        found.append(b.Section(f"Pointing steps — {variant.label}",
                               [b.Table(["axis", "β (deg)", "error (arcsec)", "holding (arcsec)",
                                         "estimate drift (arcsec)", "spread (arcsec)", "samples"],
                                        rows)], level=3))
    return found


def plots(variants, out: Path, figures) -> list:
    axes_seen = [a for a in ("pitch", "roll") if any(s["axis"] == a for v in variants for s in v.steps or [])]
    found = []
    for axis in axes_seen:
        title = f"Boresight pointing error — {axis} axis"
        fig = Figure(figsize=(7, 3.5))
        ax = fig.add_subplot()
        for variant in variants:
            steps = sorted((s for s in variant.steps or [] if s["axis"] == axis), key=lambda s: s["beta_deg"])
            if not steps:
                continue
            beta = [s["beta_deg"] for s in steps]
            error = [figures.num(s.get("error_arcsec")) for s in steps]
            spread = [figures.num(s.get("spread_arcsec"), 0.0) for s in steps]
            ax.errorbar(beta, error, yerr=spread, marker="o", capsize=3, label=variant.label)
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        ax.set(title=title, xlabel="turntable angle β (deg)", ylabel="pointing error β′ − β (arcsec)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", title="bars: ± spread")
        found.append(figures.save(fig, out, f"pointing_{axis}.png", title))
    return found
