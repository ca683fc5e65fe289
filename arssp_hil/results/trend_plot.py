"""The trend plot of `arssp-hil runs trend`: a measurement's value vs the run's start, limits drawn.

Both axes are scaled to the data: the time axis spans the runs' start times (a few minutes of padding;
one day of runs reads in hours), the value axis the values. A limit within two data spans of the
values is drawn as a line (the view widened to hold it); one farther off would squash the data, so it
is written at the plot's edge with an arrow pointing where it lies.
"""

from __future__ import annotations

import math
from datetime import timedelta
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.dates as mdates  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

NEAR_SPANS = 2.0  # a limit within this many data spans of the values is drawn in the view
MIN_PAD = timedelta(minutes=5)


def plot_trend(rows, name: str, path: Path, title_extra: str = "") -> Path:
    """Write the PNG at `path`: each variant's values as points, failing ones circled red, the low
    and high limits as steps (a limit may change between runs) or, far off, an arrow at the edge;
    returns `path`."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for variant in dict.fromkeys(r.variant for r in rows):
        mine = [r for r in rows if r.variant == variant and _finite(r.value)]
        ax.plot([r.started for r in mine], [r.value for r in mine], "o-", ms=4, lw=0.8,
                label=variant or "run-wide")
    failed = [r for r in rows if not r.passed and _finite(r.value)]
    if failed:
        ax.plot([r.started for r in failed], [r.value for r in failed], "o", ms=9, mfc="none", mec="red",
                label="outside limits")
    values = [r.value for r in rows if _finite(r.value)]
    x_view = time_view([r.started for r in rows])
    low_view, high_view = value_view(values, [getattr(r, k) for r in rows for k in ("low", "high")
                                              if getattr(r, k) is not None])
    for key, style in (("low", "--"), ("high", ":")):
        limited = [r for r in rows if getattr(r, key) is not None]
        if not limited:
            continue
        if any(low_view <= getattr(r, key) <= high_view for r in limited):  # else only the edge note
            ax.step(*limit_steps([(r.started, getattr(r, key)) for r in limited], x_view), where="post",
                    color="black", ls=style, lw=1, label=f"{key} limit")
        for above in (False, True):  # the limits off scale below, above: one note at the edge, low left, high right
            off = sorted({v for v in (getattr(r, key) for r in limited) if (v > high_view if above else v < low_view)})
            if off:
                ax.annotate(f"{key} limit {', '.join(f'{v:g}' for v in off)} {'↑' if above else '↓'} (off scale)",
                            xy=(0.99 if key == "high" else 0.01, 0.98 if above else 0.02), xycoords="axes fraction",
                            ha="right" if key == "high" else "left", va="top" if above else "bottom", fontsize=8,
                            bbox={"boxstyle": "round", "fc": "white", "ec": "0.5"})
    ax.set_ylim(low_view, high_view)
    ax.set_xlim(*x_view)
    locator = mdates.AutoDateLocator(maxticks=8)
    ax.xaxis.set_major_locator(locator)
    ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator))
    unit = next((r.unit for r in rows if r.unit), "")
    ax.set_title(f"{name}{title_extra}")
    ax.set_xlabel("run started (UTC)")
    ax.set_ylabel(f"{name} ({unit})" if unit else name)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def time_view(started: list) -> tuple:
    """The time axis' range: the first to the last start, padded by 5 % (at least MIN_PAD)."""
    span = max(started) - min(started)
    pad = max(span * 0.05, MIN_PAD)
    return min(started) - pad, max(started) + pad


def limit_steps(points: list[tuple], x_view: tuple) -> tuple[list, list]:
    """A limit's (start, value) points as a step line across the whole time axis: the first value
    from its left edge, each value until the next start, the last to its right edge (so a limit of
    runs that all started at once is still a line)."""
    xs = [x_view[0]] + [t for t, _ in points] + [x_view[1]]
    ys = [points[0][1]] + [v for _, v in points] + [points[-1][1]]
    return xs, ys


def value_view(values: list[float], limits: list[float]) -> tuple[float, float]:
    """The value axis' range: the values with 15 % margins, widened to each limit within NEAR_SPANS
    data spans of them."""
    if not values:
        values = limits or [0.0]
    lo, hi = min(values), max(values)
    span = hi - lo or max(abs(hi) * 0.1, 1e-9)
    lo_view, hi_view = lo - 0.15 * span, hi + 0.15 * span
    for limit in limits:
        if lo - NEAR_SPANS * span <= limit <= hi + NEAR_SPANS * span:
            lo_view, hi_view = min(lo_view, limit - 0.05 * span), max(hi_view, limit + 0.05 * span)
    return lo_view, hi_view


def _finite(value) -> bool:
    return value is not None and math.isfinite(value)
