"""The report's figures (matplotlib, Agg; PNG files in RUN_DIR/plots/): the protocol's own
(`Protocol.plots`, drawn with figure_files.py) and the loop timing.

Figures are drawn on `matplotlib.figure.Figure` objects (no pyplot, no global figure state).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from arssp_hil.protocols.registry import for_record
from arssp_hil.report import figure_files
from arssp_hil.report.figure_files import PLOTS_DIR, Plot, num, save
from arssp_hil.report.record import Run
from arssp_hil.runtime.record import LoopStats
from arssp_hil.safe_files import make_dirs

TIMING_KEYS = (("jitter_p50_s", "p50"), ("jitter_p99_s", "p99"), ("jitter_max_s", "max"))


def render_plots(run: Run, cycles: dict[str, dict | None]) -> list[Plot]:
    """Write every figure for `run` (cycles: variant slug → cycle data or None) and list them."""
    out = run.run_dir / PLOTS_DIR
    make_dirs(out)
    with_data = [(v, cycles[v.slug]) for v in run.variants if _has_rows(cycles.get(v.slug))]
    plots: list[Plot] = list(for_record(run.protocol).plots(run, with_data, out, figure_files))
    timing = timing_rows(run)
    if timing:
        plots.append(_timing(out, timing))
    return plots


MAIN_PER_AXIS = 2  # a per-axis protocol leads with its first two axes' figures, side by side


def main_plots(plots: list[Plot], preferred: tuple = ()) -> list[Plot]:
    """The figures a report leads with: the first of the protocol's `preferred` file names written;
    else the first figure and the next of the same kind (its other axis); never the loop timing."""
    by_name = {p.rel_path.rsplit("/", 1)[-1]: p for p in plots}
    for name in preferred:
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


def _timing(out, rows: list[tuple[str, LoopStats]]) -> Plot:
    title = "Loop timing jitter"
    fig = Figure(figsize=(7, 3.2))
    ax = fig.add_subplot()
    width = 0.8 / len(TIMING_KEYS)
    x = np.arange(len(rows))
    for k, (key, name) in enumerate(TIMING_KEYS):
        values_us = [1e6 * num(getattr(loop, key), 0.0) for _, loop in rows]
        ax.bar(x + (k - 1) * width, values_us, width=width, label=name)
    ax.set_xticks(x)
    ax.set_xticklabels([label for label, _ in rows], fontsize=8)
    ax.set(title=title, ylabel="jitter (µs)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best")
    return save(fig, out, "loop_timing.png", title)
