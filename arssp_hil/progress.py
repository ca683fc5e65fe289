"""Progress for long work: a rich progress bar with a live status line on a terminal, plain lines
otherwise (`--quiet`, or stdout not a terminal)."""

from __future__ import annotations

import sys


class PlainProgress:
    """One line when a phase starts and one when it ends; `quiet` prints nothing at all."""

    def __init__(self, stream=None, quiet: bool = False):
        self.stream = stream or sys.stdout
        self.quiet = quiet
        self._label = ""
        self._last_status = ""

    def start(self, label: str, total: int, unit: str = "cycles") -> None:
        self._label = label
        self._last_status = ""
        self.line(f"{label}: {total} {unit}")

    def update(self, done: int, status: str = "") -> None:
        self._last_status = status

    def finish(self) -> None:
        self.line(f"{self._label}: done  {self._last_status}".rstrip())

    def line(self, text: str) -> None:
        if not self.quiet:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        pass


class RichProgress(PlainProgress):
    """A rich progress bar per phase, its description the live status (axis errors, loop timing)."""

    def __init__(self):
        super().__init__()
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        self._progress = Progress(TextColumn("{task.fields[label]}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                                  TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                  TextColumn("{task.fields[status]}"), transient=False)
        self._progress.start()
        self._task = None

    def start(self, label: str, total: int, unit: str = "cycles") -> None:
        self._label = label
        self._task = self._progress.add_task("", total=total, label=label, status="")

    def update(self, done: int, status: str = "") -> None:
        self._last_status = status
        self._progress.update(self._task, completed=done, status=status)

    def finish(self) -> None:
        task = self._progress.tasks[-1]
        self._progress.update(self._task, completed=task.total)

    def line(self, text: str) -> None:
        self._progress.console.print(text, highlight=False)

    def close(self) -> None:
        self._progress.stop()


def make_progress(quiet: bool) -> PlainProgress:
    if quiet or not sys.stdout.isatty():
        return PlainProgress(quiet=quiet)
    return RichProgress()
