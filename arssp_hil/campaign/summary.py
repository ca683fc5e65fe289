"""A campaign's results as runs finish: `DIR/runs.jsonl` and `DIR/summary.json`.

`runs.jsonl` is the log: each finished run's summary entry (campaign/task.py `entry`) as one JSON
line, appended (O_APPEND) as the run ends; a resumed campaign appends again, and a run's last line
is its entry. `summary.json` is written from the log, whole (temporary file + rename), every
SUMMARY_EVERY_S while runs finish and when the campaign ends: the campaign's command, the counts and
every run's entry in index order. The campaign keeps per run only where its line is and its exit
code (a few bytes), never the entries themselves: memory does not grow with the entries' size.
"""

from __future__ import annotations

import json
import os
import time
from array import array
from pathlib import Path

from arssp_hil.errors import storage_error
from arssp_hil.safe_files import open_append, read_regular_file, replacing

LOG_FILE = "runs.jsonl"
SUMMARY_FILE = "summary.json"
MAX_SUMMARY_BYTES = 256 << 20  # a summary.json of the campaign layout without a log, read on resume
MAX_LINE_BYTES = 1 << 20  # a longer line of the log is no entry
SUMMARY_EVERY_S = 10.0
NOT_ENDED = -(2**31)


def ended_runs(out: Path, total: int) -> array:
    """Each run's exit code as an earlier sweep into `out` saw it end (its log's last line for the
    run; without a log, summary.json's entries), NOT_ENDED for the others and for what cannot be read."""
    ended = array("i", [NOT_ENDED]) * total
    try:
        with open_append(out / LOG_FILE) as log:
            log.seek(0)
            while line := log.readline(MAX_LINE_BYTES + 1):
                _take(ended, line)
            if log.tell() > 0:
                return ended
    except OSError:
        return ended
    try:
        summary = json.loads(read_regular_file(out / SUMMARY_FILE, MAX_SUMMARY_BYTES))
        for run in summary["runs"]:
            _take(ended, json.dumps(run).encode() + b"\n")
    except (OSError, ValueError, RecursionError, LookupError, TypeError):
        pass
    return ended


def _take(ended: array, line: bytes) -> None:
    """Note the exit code of the entry on `line` (a whole line of the log), if it is one of this plan's."""
    if not line.endswith(b"\n"):
        return
    try:
        run = json.loads(line)
        index, code = run["index"], run["exit_code"]
    except (ValueError, RecursionError, LookupError, TypeError):
        return
    if type(index) is int and type(code) is int and 0 <= index < len(ended) and NOT_ENDED < code < 2**31:
        ended[index] = code


class RunLog:
    """The log of a campaign of `total` runs, open for appending: `add(entry)` as each run ends,
    `entries()` in index order, `write_summary(command)`; `completed`, `passed`, `failed` count the
    runs added."""

    def __init__(self, out: Path, total: int):
        self.out, self.total = Path(out), total
        path = self.out / LOG_FILE
        try:
            self._file = open_append(path)
            self._size = os.fstat(self._file.fileno()).st_size
            if self._size and os.pread(self._file.fileno(), 1, self._size - 1) != b"\n":
                self._write(b"\n")  # a line cut off by a crash ends before the next entry
        except OSError as exc:
            raise storage_error(path, exc) from None
        self._where = array("q", [-1]) * total  # each run's line: its offset and length, -1 none
        self._length = array("i", [0]) * total
        self._passed = array("b", [0]) * total
        self.completed = self.passed = 0
        self._summary_at = time.monotonic()

    @property
    def failed(self) -> int:
        return self.completed - self.passed

    def add(self, entry: dict) -> None:
        """Append `entry` (a run's summary entry) and count it."""
        i = entry["index"]
        line = (json.dumps(entry) + "\n").encode("utf-8")
        offset = self._size
        self._write(line)
        if self._where[i] < 0:
            self.completed += 1
        self.passed += (entry["exit_code"] == 0) - self._passed[i]
        self._where[i], self._length[i], self._passed[i] = offset, len(line), entry["exit_code"] == 0

    def _write(self, data: bytes) -> None:
        try:
            self._file.write(data)
            self._file.flush()
        except OSError as exc:
            raise storage_error(self.out / LOG_FILE, exc) from None
        self._size += len(data)

    def entries(self) -> "_Entries":
        """The entries added, in index order, read back from the log each time they are iterated."""
        return _Entries(self)

    def summary(self, command: dict) -> dict:
        """summary.json's content: the command, the counts and `runs` (an iterable of the entries)."""
        return {"campaign": command, "total": self.total, "completed": self.completed,
                "remaining": self.total - self.completed, "passed": self.passed, "runs": self.entries()}

    def write_summary(self, command: dict, due_only: bool = False) -> dict:
        """Write summary.json (with `due_only`, only once SUMMARY_EVERY_S have passed since the last
        write); its content."""
        summary = self.summary(command)
        if due_only and time.monotonic() - self._summary_at < SUMMARY_EVERY_S:
            return summary
        path = self.out / SUMMARY_FILE
        head = json.dumps({k: v for k, v in summary.items() if k != "runs"}, indent=2)[:-2]
        try:
            with replacing(path) as f:
                f.write(f'{head},\n  "runs": ['.encode())
                for k, entry in enumerate(self._lines()):
                    f.write((",\n    " if k else "\n    ").encode() + entry.rstrip(b"\n"))
                f.write(b"\n  ]\n}\n")
        except OSError as exc:
            raise storage_error(path, exc) from None
        self._summary_at = time.monotonic()
        return summary

    def _lines(self):
        fd = self._file.fileno()
        for offset, length in zip(self._where, self._length):
            if offset >= 0:
                yield os.pread(fd, length, offset)

    def close(self) -> None:
        self._file.close()


class _Entries:
    """The log's entries in index order, each iteration reading them again."""

    def __init__(self, log: RunLog):
        self._log = log

    def __iter__(self):
        return (json.loads(line) for line in self._log._lines())

    def __len__(self) -> int:
        return self._log.completed
