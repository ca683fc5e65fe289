"""The trend plot of `arssp-hil runs trend`: a measurement's value vs the run's start, limits drawn."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_trend(rows, name: str, path: Path, title_extra: str = "") -> Path:
    """Write the PNG at `path`: each variant's values as points, failing ones circled red, the low
    and high limits as steps (a limit may change between runs); returns `path`."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for variant in dict.fromkeys(r.variant for r in rows):
        mine = [r for r in rows if r.variant == variant and r.value is not None]
        ax.plot([r.started for r in mine], [r.value for r in mine], "o-", ms=4, lw=0.8,
                label=variant or "run-wide")
    failed = [r for r in rows if not r.passed and r.value is not None]
    if failed:
        ax.plot([r.started for r in failed], [r.value for r in failed], "o", ms=9, mfc="none", mec="red",
                label="outside limits")
    for key, style in (("low", "--"), ("high", ":")):
        limited = [r for r in rows if getattr(r, key) is not None]
        if limited:
            ax.step([r.started for r in limited], [getattr(r, key) for r in limited], where="post",
                    color="black", ls=style, lw=1, label=f"{key} limit")
    unit = next((r.unit for r in rows if r.unit), "")
    ax.set_title(f"{name}{title_extra}")
    ax.set_xlabel("run started (UTC)")
    ax.set_ylabel(f"{name} ({unit})" if unit else name)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.autofmt_xdate()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
