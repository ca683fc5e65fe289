"""pointing-accuracy's record extension: its plan, and per variant the β steps it measured.

Schema 3 added a step's error decomposition (`holding_arcsec`, `estimate_drift_arcsec`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from arssp_hil.runtime.record import Rows, RunRecord, VariantRecord, when_set

STEP_ROWS = Rows(
    columns={"axis": str, "beta_deg": float, "error_arcsec": float, "spread_arcsec": float, "samples": int,
             "invalid_samples": int, "dynamic_rms_arcsec": float, "dynamic_peak_arcsec": float,
             "dynamic_samples": int, "holding_arcsec": float, "estimate_drift_arcsec": float},
    since={"holding_arcsec": 3, "estimate_drift_arcsec": 3},
    legacy=("axis", "beta_deg", "error_arcsec"))


@dataclass(slots=True)
class PointingPlan:
    """pointing-accuracy's plan, so `report` can judge the completed steps of a cut-off run."""

    axes: list[str]
    beta_deg: list[float]
    limits: dict[str, tuple[float | None, float | None]]


@dataclass(slots=True)
class PointingRecord(RunRecord):
    pointing_plan: PointingPlan | None = field(default=None, metadata=when_set())


@dataclass(slots=True)
class PointingVariant(VariantRecord):
    """A variant's β steps, each a JSON object with the keys of `STEP_ROWS` (protocols/pointing.py)."""

    ROWS: ClassVar[dict] = {"steps": STEP_ROWS}

    steps: list[dict[str, Any]] | None = field(default=None, metadata=when_set())
