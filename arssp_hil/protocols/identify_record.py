"""identify's record extension: its plan, and what the variant identified (protocols/identify.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from arssp_hil.protocols.segment_record import SegmentedVariant
from arssp_hil.runtime.record import RunRecord, when_set


@dataclass(slots=True)
class IdentifyPlan:
    """identify's plan: the axes it excites and how the J / n·k_t scale is fixed (`torque_constant`)."""

    axes: list[str]
    torque_constant: str


@dataclass(slots=True)
class IdentifyRecord(RunRecord):
    identify_plan: IdentifyPlan | None = field(default=None, metadata=when_set())


@dataclass(slots=True)
class IdentifyVariant(SegmentedVariant):
    """The excitation's segments and results: per axis the identified parameters, the axes abandoned
    (axis → t_s), what could not be identified, the torque CSV and model.yaml (paths in RUN_DIR) and
    the inertia regression."""

    identified: dict[str, dict[str, Any]] | None = field(default=None, metadata=when_set())
    aborted_axes: dict[str, float] | None = field(default=None, metadata=when_set())
    identification_problems: list[str] | None = field(default=None, metadata=when_set())
    torque_data: str | None = field(default=None, metadata=when_set())
    model_yaml: str | None = field(default=None, metadata=when_set())
    inertia_regression: dict[str, Any] | None = field(default=None, metadata=when_set())
