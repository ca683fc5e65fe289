"""tracking's part of the report: per axis the response against the reference over the segments, and
its error."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from arssp_hil.units import rad_to_deg


def plots(variants, with_data, out: Path, figures) -> list:
    segments = next((v.segments for v in variants if v.segments), [])
    axes_used = [a for a in ("pitch", "roll", "azimuth") if any(s.get("axis") == a for s in segments)]
    axes_used = axes_used or ["pitch", "roll"]
    found = []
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
        t, ref = figures.thin(first["t_s"], first[f"ref_{axis}_rad"])
        top.plot(t, rad_to_deg(ref), "--", color="0.3", label="reference")
        for variant, data in with_data:
            t, theta, ref = figures.thin(data["t_s"], data[f"theta_{axis}_rad"], data[f"ref_{axis}_rad"])
            top.plot(t, rad_to_deg(theta), label=variant.label)
            bottom.plot(t, rad_to_deg(theta - ref), label=variant.label)
        top.set(ylabel=f"{axis} angle (deg)")
        top.set_title(title, pad=14)
        bottom.set(xlabel="time (s)", ylabel="error (deg)")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
        top.legend(loc="best", fontsize=8)
        found.append(figures.save(fig, out, f"tracking_{axis}.png", title))
    return found
