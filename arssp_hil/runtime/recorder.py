"""Streaming cycle recorder: one CSV row per control cycle, flushed to disk as the run goes.

A row is a sequence of numbers, written as the csv module writes it (`str` of each field, commas,
CRLF) but joined as one string: a number never needs quoting, so the csv module's per-character
checks are wasted work, 24 fields a cycle; and a field equal to the one above it reuses its text
(a float's text is the dearest part of a row, and 40 % of a paper-sim CSV's digits repeat the row
above). A test checks the bytes against `csv.writer`. Rows are buffered for at most `flush_every`
cycles (100 ms at 1 kHz) and written with an explicit flush, so a run that dies leaves everything
but the last partial buffer on disk, and a run stopped by the supervisor or a signal leaves every
cycle (`close()` is always called on the way out). A write the disk refuses is a StorageError
naming the file (exit 3); after it the recorder writes nothing more and closes quietly, so the
session's quick stop and tear-down still run.
"""

from __future__ import annotations

import csv
from pathlib import Path

from arssp_hil import AXES
from arssp_hil.errors import storage_error
from arssp_hil.safe_files import create_new, make_dirs, read_regular_file

MAX_CSV_BYTES = 16 << 30  # a cycle CSV read back: an hour at 10 kHz is a few GB

CYCLE_COLUMNS = (
    ["t_s"]
    + [f"ref_{a}_rad" for a in AXES]
    + [f"theta_{a}_rad" for a in AXES]
    + [f"rate_{a}_rad_s" for a in AXES]
    + [f"gyro_{a}_rad_s" for a in AXES]
    + [f"u_{a}_V" for a in AXES]
    + [f"current_{a}_A" for a in AXES]
    + ["base_roll_rad", "base_pitch_rad", "boresight_x_rad", "boresight_y_rad", "missing_frames"]
)


class CycleRecorder:
    """Writes the cycle rows of one run variant to `path` (CSV with the CYCLE_COLUMNS header)."""

    def __init__(self, path: Path, flush_every: int = 100):
        self.path = Path(path)
        self.error = None
        try:
            make_dirs(self.path.parent)
            self._file = create_new(self.path, "w", newline="")  # never through a planted file or link
            csv.writer(self._file).writerow(CYCLE_COLUMNS)
        except OSError as exc:
            raise storage_error(self.path, exc) from None
        self._buffer: list[str] = []  # the rows' lines, without their line ends
        self._last: list = [None] * len(CYCLE_COLUMNS)  # the row above: its fields and their text
        self._text: list[str] = [""] * len(CYCLE_COLUMNS)
        self.flush_every = flush_every
        self.rows = 0

    def write(self, row) -> None:
        """Buffer one row: a number for each of CYCLE_COLUMNS, in that order."""
        last, text = self._last, self._text
        if len(row) != len(text):
            raise ValueError(f"cycle row of {len(row)} fields, expected {len(text)}")
        for k, x in enumerate(row):
            if x != last[k] or not x or type(x) is not type(last[k]):  # ±0.0 are equal, print apart
                last[k], text[k] = x, str(x)
        self._buffer.append(",".join(text))
        if len(self._buffer) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        if self._file.closed or self.error is not None:
            return
        try:
            if self._buffer:
                self._file.write("\r\n".join(self._buffer) + "\r\n")  # csv.writer's line end
            self._file.flush()
        except OSError as exc:
            self.error = storage_error(self.path, exc)
            raise self.error from None
        self.rows += len(self._buffer)
        self._buffer.clear()

    def close(self) -> None:
        """Flush and close; a StorageError if that last write fails (the file is closed either way)."""
        if self._file.closed:
            return
        try:
            self.flush()
        finally:
            try:
                self._file.close()
            except OSError:  # the bytes the disk refused: already a StorageError
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_cycles(path: Path) -> dict:
    """Read a cycle CSV back into {column: numpy array}.

    The recorder ends every row with a line break, so a last row without one was cut short (the run
    was killed or the disk filled mid-write; its last value may be cut too) and is left out, provided
    what is there looks like the start of a row (no more fields than the header, numbers before the
    cut). Any other malformed row is a ValueError naming its line; a file that is not a regular file
    of at most MAX_CSV_BYTES is a safe_files.BadFile (an OSError)."""
    import numpy as np

    text = read_regular_file(Path(path), MAX_CSV_BYTES).decode("utf-8", errors="replace")
    lines = list(csv.reader(text.splitlines()))
    if not lines:
        raise ValueError("empty file, no header")
    header, rows = lines[0], []
    for n, r in enumerate(lines[1:], start=2):
        if not r:
            continue
        if n == len(lines) and not text.endswith("\n") and _row_start(r, len(header)):
            break
        try:
            if len(r) != len(header):
                raise ValueError(f"{len(r)} fields, the header has {len(header)}")
            rows.append([float(x) for x in r])
        except ValueError as exc:
            raise ValueError(f"line {n}: {exc}") from None
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def _row_start(fields: list[str], width: int) -> bool:
    """Whether `fields` can be the beginning of a cycle row cut in its last field."""
    try:
        [float(x) for x in fields[:-1]]
    except ValueError:
        return False
    return len(fields) <= width
