"""The run directory (SPEC §7): a fresh one per run, held under a lock while the run writes into it.

A default directory is `runs/<UTC time to the µs>-<protocol>-<6 hex>`, created exclusively (a
clash, however unlikely, draws a new suffix). `--out DIR` must be empty or new; `force` clears it.
`force` clears only an earlier run (a directory with a `record.json`), never a directory of other
files (`--out . --force`). Whichever it is, `RUN_DIR/.lock` is flock'ed for the whole run and names its holder, so a second
run into the same directory is refused (exit 2) instead of truncating the first one's files.
Every problem found here is a UsageError: nothing has started yet.
"""

from __future__ import annotations

import errno
import fcntl
import os
import secrets
import shutil
import socket
from datetime import datetime, timezone
from pathlib import Path

from arssp_hil.errors import UsageError

LOCK_NAME = ".lock"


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
    return UsageError(f"{path}: cannot create the run directory there ({exc.strerror or exc})")


def _mkdir(path: Path, parents: bool) -> None:
    if path.exists() and not path.is_dir():
        raise UsageError(f"{path}: exists and is not a directory")
    try:
        path.mkdir(parents=parents, exist_ok=True)
    except OSError as exc:
        raise _unwritable(path, exc) from None


class RunDir:
    """A run directory held for one run: `with RunDir.claim(out, protocol, force) as path: ...`."""

    def __init__(self, path: Path, fd: int, created: bool = False):
        self.path = path
        self._fd = fd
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
        fd = _lock(path)
        held = cls(path, fd, created)
        try:
            others = [p for p in path.iterdir() if p.name != LOCK_NAME]
            if others and not force:
                raise UsageError(f"{path}: not empty ({len(others)} entries, e.g. {others[0].name}); "
                                 "choose another --out or pass --force to replace it")
            if others and not (path / "record.json").is_file():
                raise UsageError(f"{path}: not a run directory (no record.json): --force replaces only "
                                 "an earlier run, never other files")
            for p in others:
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                else:
                    p.unlink()
            _write_holder(fd)
        except OSError as exc:
            held.release()
            raise UsageError(f"{path}: cannot prepare the run directory ({exc.strerror or exc})") from None
        except BaseException:
            held.release()
            raise
        return held

    def release(self) -> None:
        """Remove the lock file and drop the lock (the directory stays)."""
        if self._fd is None:
            return
        try:
            (self.path / LOCK_NAME).unlink()
        except OSError:
            pass
        os.close(self._fd)
        self._fd = None

    def discard(self) -> None:
        """Release, and remove the directory if this claim made it and nothing was written into it
        (a run refused before it started)."""
        self.release()
        if self.created:
            try:
                self.path.rmdir()
            except OSError:
                pass

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, *exc):
        self.release()


def _lock(path: Path) -> int:
    """An fd holding an exclusive flock on path/.lock; UsageError naming the holder if taken."""
    lock_path = path / LOCK_NAME
    while True:
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise UsageError(f"{path}: cannot write into the run directory ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _read_holder(fd)
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise UsageError(f"{path}: in use by another run ({holder or 'holder unknown'})") from None
            raise UsageError(f"{path}: cannot lock the run directory ({exc.strerror or exc})") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock_path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the holder released and removed the file between our open and flock: retry


def _write_holder(fd: int) -> None:
    since = datetime.now(timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since {since}\n".encode(), 0)


def _read_holder(fd: int) -> str:
    try:
        return os.pread(fd, 200, 0).decode(errors="replace").strip()
    except OSError:
        return ""
