"""The run directory (SPEC §7): a fresh one per run, held under a lock while the run writes into it.

A default directory is `runs/<UTC time to the µs>-<protocol>-<6 hex>`, created exclusively (a
clash, however unlikely, draws a new suffix). `--out DIR` must be empty or new; `force` clears it.
`force` clears only an earlier run (a directory with a `record.json`), never a directory of other
files (`--out . --force`). Whichever it is, `RUN_DIR/.lock` (runtime/dirlock.py) is held for the whole
run and names its holder, so a second run into the same directory is refused (exit 2) instead of
truncating the first one's files; a planted `.lock` link or file is refused, never followed or removed.
The run's files are written relative to the held directory's descriptor: a run directory renamed or
swapped for a link during the run receives every file still, nothing is written where the link
points, and the run ends with a StorageError (exit 3) saying where its files are.
Every problem found in a claim is a UsageError: nothing has started yet.
"""

from __future__ import annotations

import os
import secrets
import shutil
import stat
from datetime import datetime, timezone
from pathlib import Path

from arssp_hil.errors import StorageError, UsageError
from arssp_hil.runtime.dirlock import LOCK_NAME, DirLock
from arssp_hil.text import excerpt, visible

__all__ = ["LOCK_NAME", "RunDir", "new_run_dir"]


def new_run_dir(protocol: str, root: Path = Path("runs")) -> Path:
    """Create and return a directory under `root` no other run can have."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
    _mkdir(root, parents=True)
    while True:
        path = root / f"{stamp}-{protocol}-{secrets.token_hex(3)}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
        except OSError as exc:
            raise _unwritable(path, exc) from None


def _unwritable(path: Path, exc: OSError) -> UsageError:
    return UsageError(f"{visible(path)}: cannot create the run directory there ({exc.strerror or exc})")


def _mkdir(path: Path, parents: bool) -> None:
    if path.exists() and not path.is_dir():
        raise UsageError(f"{visible(path)}: exists and is not a directory")
    try:
        path.mkdir(parents=parents, exist_ok=True)
    except OSError as exc:
        raise _unwritable(path, exc) from None


class RunDir:
    """A run directory held for one run: `with RunDir.claim(out, protocol, force) as path: ...`."""

    def __init__(self, path: Path, lock: DirLock, created: bool = False):
        self.path = path
        self._lock = lock
        self.created = created   # this claim made the directory (default, or a new --out)

    @classmethod
    def claim(cls, out: str | None, protocol: str, force: bool = False) -> "RunDir":
        """Lock `out` (a new default directory when None), refusing one in use or not empty."""
        if out is None:
            path, created = new_run_dir(protocol), True
        elif not out.strip():
            raise UsageError("--out: empty path (name a run directory)")
        else:
            path = Path(out)
            created = not path.exists()
            _mkdir(path, parents=True)
        held = cls(path, DirLock.acquire(path, "run directory"), created)
        try:
            _clear(path, held._lock.dir_fd, force)
        except OSError as exc:
            held.release()
            raise UsageError(f"{visible(path)}: cannot prepare the run directory ({exc.strerror or exc})") from None
        except BaseException:
            held.release()
            raise
        return held

    def holds(self, name: str) -> bool:
        """Whether the claimed directory holds a regular file `name` (looked up in it, not by its path)."""
        try:
            return stat.S_ISREG(os.stat(name, dir_fd=self._lock.dir_fd, follow_symlinks=False).st_mode)
        except OSError:
            return False

    def release(self) -> None:
        """Remove the lock file and drop the lock (the directory stays)."""
        self._lock.release()

    def discard(self) -> None:
        """Release, and remove the directory if this claim made it, it is still where it was claimed
        and nothing was written into it (a run refused before it started)."""
        moved = self._lock.moved()
        self.release()
        if self.created and moved is None:
            try:
                self.path.rmdir()
            except OSError:
                pass

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, kind, exc, tb):
        moved = self._lock.moved()
        self.release()
        if moved is not None and kind is None:
            raise StorageError(f"the run directory {moved}")


def _clear(path: Path, dir_fd: int, force: bool) -> None:
    """Refuse a directory with entries besides the lock, or (`force`) empty an earlier run's, every
    entry removed relative to `dir_fd` without following a link."""
    others = sorted(name for name in os.listdir(dir_fd) if name != LOCK_NAME)
    if not others:
        return
    if not force:
        raise UsageError(f"{visible(path)}: not empty ({len(others)} entries, e.g. {excerpt(others[0])}); "
                         "choose another --out or pass --force to replace it")
    try:
        record = stat.S_ISREG(os.stat("record.json", dir_fd=dir_fd, follow_symlinks=False).st_mode)
    except FileNotFoundError:
        record = False
    if not record:
        raise UsageError(f"{visible(path)}: not a run directory (no record.json): --force replaces only "
                         "an earlier run, never other files")
    for name in others:
        if stat.S_ISDIR(os.stat(name, dir_fd=dir_fd, follow_symlinks=False).st_mode):
            shutil.rmtree(name, dir_fd=dir_fd)
        else:
            os.unlink(name, dir_fd=dir_fd)
