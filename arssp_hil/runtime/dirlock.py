"""The lock that holds a directory for one run or one campaign: `DIR/.lock`, flock'ed and naming its holder.

The directory is opened with O_DIRECTORY|O_NOFOLLOW (a symbolic link named as the directory is
refused) and everything below happens relative to that descriptor. The lock file is created with
O_CREAT|O_EXCL|O_NOFOLLOW. A `.lock` already there is taken over only when it is a bench lock left
by a process that ended (a regular file with one link, holding `pid … on … since …`, not flock'ed);
a symbolic link, a hard link, a FIFO or a file of other content is refused, never truncated, followed
or removed. `release` removes the lock file only while it is still the one this lock holds.
While held, the bench's files below the directory are reached through its descriptor
(safe_files.hold), and `moved()` says whether the path still names the directory.
Every refusal is a UsageError: nothing has started yet.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import socket
import stat
from datetime import datetime, timezone
from pathlib import Path

from arssp_hil.errors import UsageError
from arssp_hil import safe_files
from arssp_hil.safe_files import CLOEXEC as _CLOEXEC, NOFOLLOW as _NOFOLLOW
from arssp_hil.text import excerpt, visible

LOCK_NAME = ".lock"
_HOLDER = re.compile(r"pid \d+ on .{0,255} since \S{1,40}\n?")


class DirLock:
    """An exclusive hold on a directory: `dir_fd` (the directory opened without following links)
    and the flock'ed `DIR/.lock`. `what` names the directory in messages ("run directory")."""

    def __init__(self, path: Path, dir_fd: int, fd: int):
        self.path = path
        self.dir_fd = dir_fd
        self._fd = fd

    @classmethod
    def acquire(cls, path: Path, what: str) -> "DirLock":
        dir_fd = open_dir(path, what)
        try:
            fd = _lock(path, dir_fd, what)
        except BaseException:
            os.close(dir_fd)
            raise
        safe_files.hold(path, dir_fd)
        return cls(path, dir_fd, fd)

    def moved(self) -> str | None:
        """None while `path` names the held directory; else what happened to it, and where the held
        directory (with everything the bench wrote) is now, where the system can tell."""
        if self._fd is None:
            return None
        try:
            here = os.stat(self.path, follow_symlinks=False)
        except OSError:
            here = None
        if here is not None and _same_file(here, os.fstat(self.dir_fd)):
            return None
        what = ("gone" if here is None else "a symbolic link" if stat.S_ISLNK(here.st_mode)
                else "another directory" if stat.S_ISDIR(here.st_mode) else "another file")
        try:
            now = os.readlink(f"/proc/self/fd/{self.dir_fd}")
        except OSError:
            now = ""
        where = f", now at {visible(now)}" if now.startswith("/") and not now.endswith(" (deleted)") else ""
        return f"{visible(self.path)} was replaced while held ({what} there now); nothing was written " \
               f"through it: every file is in the directory it was{where}"

    def release(self) -> None:
        """Remove the lock file (if it is still ours) and drop the lock; the directory stays."""
        if self._fd is None:
            return
        safe_files.let_go(self.path)
        try:
            if _same_file(os.fstat(self._fd), os.stat(LOCK_NAME, dir_fd=self.dir_fd, follow_symlinks=False)):
                os.unlink(LOCK_NAME, dir_fd=self.dir_fd)
        except OSError:
            pass
        os.close(self._fd)
        os.close(self.dir_fd)
        self._fd = None


def open_dir(path: Path, what: str) -> int:
    """`path` opened as a directory, not through a symbolic link; UsageError if it is not one."""
    try:
        return os.open(path, os.O_RDONLY | os.O_DIRECTORY | _NOFOLLOW | _CLOEXEC)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR) and os.path.islink(path):
            raise UsageError(f"{visible(path)}: a symbolic link; name the {what} itself") from None
        raise UsageError(f"{visible(path)}: cannot open the {what} ({exc.strerror or exc})") from None


def _lock(path: Path, dir_fd: int, what: str) -> int:
    """An fd holding an exclusive flock on path/.lock with this process named as holder."""
    lock = f"{visible(path)}/{LOCK_NAME}"
    while True:
        created = True
        try:
            fd = os.open(LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o644,
                         dir_fd=dir_fd)
        except FileExistsError:
            created = False
            fd = _open_existing(lock, dir_fd, what)
            if fd is None:
                continue  # removed between our two opens: create it again
        except OSError as exc:
            raise UsageError(f"{visible(path)}: cannot write into the {what} ({exc.strerror or exc})") from None
        try:
            _hold(fd, lock, path, created, what)
            here = os.stat(LOCK_NAME, dir_fd=dir_fd, follow_symlinks=False)
        except FileNotFoundError:
            os.close(fd)  # the holder released and removed it between our open and flock: again
            continue
        except BaseException:
            os.close(fd)
            raise
        if _same_file(os.fstat(fd), here):
            _write_holder(fd)
            return fd
        os.close(fd)


def _open_existing(lock: str, dir_fd: int, what: str) -> int | None:
    """The existing lock file opened for writing if it is a regular, singly linked file; None if gone."""
    try:
        fd = os.open(LOCK_NAME, os.O_RDWR | _NOFOLLOW | os.O_NONBLOCK | _CLOEXEC, dir_fd=dir_fd)
    except FileNotFoundError:
        return None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise UsageError(f"{lock}: a symbolic link, not a bench lock: this is not a {what} of the bench's "
                             "(remove the link or choose another --out)") from None
        raise UsageError(f"{lock}: cannot open it ({exc.strerror or exc})") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
        os.close(fd)
        kind = "a file with other links" if stat.S_ISREG(st.st_mode) else "not a regular file"
        raise UsageError(f"{lock}: {kind}, not a bench lock: this is not a {what} of the bench's "
                         "(remove it or choose another --out)")
    return fd


def _hold(fd: int, lock: str, path: Path, created: bool, what: str) -> None:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            holder = excerpt(_read_holder(fd)) or "holder unknown"
            raise UsageError(f"{visible(path)}: in use by another {what.split()[0]} ({holder})") from None
        raise UsageError(f"{visible(path)}: cannot lock the {what} ({exc.strerror or exc})") from None
    if not created and not _HOLDER.fullmatch(_read_holder(fd, strip=False)):
        raise UsageError(f"{lock}: exists and is not a bench lock: this is not a {what} of the bench's "
                         "(remove it or choose another --out)")


def _same_file(a: os.stat_result, b: os.stat_result) -> bool:
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _write_holder(fd: int) -> None:
    since = datetime.now(timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since {since}\n".encode(), 0)


def _read_holder(fd: int, strip: bool = True) -> str:
    try:
        text = os.pread(fd, 400, 0).decode(errors="replace")
    except OSError:
        return ""
    return text.strip() if strip else text
