"""The boresight traces of a run directory (docs/interfaces.md "Run directory").

`RUN_DIR/record.json`, read by the one bounded record reader (runtime/record.py `read_record`), lists
`variants`, each `{label, controller, decoupling, data, ...}` with `data` a cycle CSV relative to
RUN_DIR; of it we read `t_s`, `boresight_x_rad`, `boresight_y_rad`.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arssp_hil.errors import UsageError
from arssp_hil.runtime.record_json import RECORD_NAME, read_record
from arssp_hil.runtime.recorder import MAX_CSV_BYTES
from arssp_hil.safe_files import read_regular_file
from arssp_hil.text import excerpt

COLUMNS = ("t_s", "boresight_x_rad", "boresight_y_rad")


@dataclass(frozen=True)
class BoresightTrace:
    """One variant's boresight deviation about the camera x and y axes (rad) against time (s)."""

    label: str
    controller: str
    decoupling: object
    t_s: np.ndarray
    x_rad: np.ndarray
    y_rad: np.ndarray


def load_traces(run_dir) -> list[BoresightTrace]:
    """Every variant of the run at `run_dir`, in the order of record.json."""
    run_dir = Path(run_dir)
    record_path = run_dir / RECORD_NAME
    variants = read_record(run_dir).variants
    if not variants:
        raise UsageError(f"{record_path}: 'variants' must be a non-empty list")
    traces = []
    for i, v in enumerate(variants):
        where = f"{record_path}: variants[{i}]"
        if not v.data:
            raise UsageError(f"{where}.data: expected the path of the cycle CSV")
        if not (run_dir / v.data).resolve().is_relative_to(run_dir.resolve()):
            raise UsageError(f"{where}.data: {excerpt(v.data, 200)!r} lies outside the run directory (refused)")
        t, x, y = _read_columns(run_dir / v.data)
        traces.append(BoresightTrace(label=v.label or f"variant {i}", controller=v.controller,
                                     decoupling=v.decoupling, t_s=t, x_rad=x, y_rad=y))
    return traces


def _read_columns(csv_path: Path):
    try:
        text = read_regular_file(csv_path, MAX_CSV_BYTES).decode("utf-8", errors="replace")
    except OSError as exc:
        raise UsageError(f"{csv_path}: cannot read the run data ({exc})") from exc
    reader = csv.reader(text.splitlines())
    header = [h.strip() for h in next(reader, [])]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise UsageError(f"{csv_path}: missing column(s) {excerpt(', '.join(missing), 200)}")
    idx = [header.index(c) for c in COLUMNS]
    rows = []
    for line_no, row in enumerate(reader, start=2):
        try:
            rows.append([float(row[i]) for i in idx])
        except (IndexError, ValueError) as exc:
            raise UsageError(f"{csv_path}:{line_no}: bad row ({excerpt(exc)})") from None
    data = np.array(rows, dtype=np.float64).reshape(-1, 3)
    if len(data) < 2 or np.any(np.diff(data[:, 0]) <= 0):
        raise UsageError(f"{csv_path}: t_s must hold at least two increasing times")
    return data[:, 0], data[:, 1], data[:, 2]
