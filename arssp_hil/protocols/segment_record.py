"""The record extension of a protocol run in segments of bench time (tracking, identify): per variant
the segments completed, each `{axis, kind, t0_s, t1_s}` (s)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from arssp_hil.runtime.record import Rows, VariantRecord, when_set

SEGMENT_ROWS = Rows(columns={"axis": str, "kind": str, "t0_s": float, "t1_s": float},
                    legacy=("axis", "kind", "t0_s", "t1_s"))


@dataclass(slots=True)
class SegmentedVariant(VariantRecord):
    ROWS: ClassVar[dict] = {"segments": SEGMENT_ROWS}

    segments: list[dict[str, Any]] | None = field(default=None, metadata=when_set())
