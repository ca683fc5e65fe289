"""Writing the report's figures: matplotlib `Figure`s saved as PNG files in RUN_DIR/plots/, and the
thinning of long lines (a fixed stride to at most MAX_POINTS samples: the PNGs are for reading, the
CSVs keep every cycle). Protocols draw their figures with these (passed to `Protocol.plots`)."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from arssp_hil.safe_files import replace_bytes

PLOTS_DIR = "plots"
MAX_POINTS = 4000


@dataclass(frozen=True)
class Plot:
    """One written figure: its caption and its path relative to the run directory."""

    title: str
    rel_path: str


def thin(*columns: np.ndarray) -> list[np.ndarray]:
    stride = max(1, math.ceil(len(columns[0]) / MAX_POINTS))
    return [c[::stride] for c in columns]


def save(fig: Figure, out: Path, name: str, title: str) -> Plot:
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=100)
    replace_bytes(out / name, png.getvalue())  # a fresh file renamed over it: never written through a link
    return Plot(title, f"{PLOTS_DIR}/{name}")


def num(value, default=math.nan) -> float:
    """A recorded number as a float (None: `default`)."""
    return default if value is None else float(value)
