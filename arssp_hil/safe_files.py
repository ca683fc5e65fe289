"""Files the bench creates, replaces and reads, without following links or trusting what is there.

`create_new(path)` opens a file that must not exist yet (O_CREAT|O_EXCL|O_NOFOLLOW: a planted file
or symbolic link is refused, never truncated or followed); `create_fresh(path)` removes what is at
one of the bench's own names first. `replace_bytes(path, data)` writes a file whole through a fresh
temporary beside it and renames it over `path` (a rename replaces a symbolic link, never writes
through it; `fsync=True`: on the disk before the rename). `read_regular_file(path, limit_bytes)`
reads a regular file of at most `limit_bytes` (a FIFO, a device, a symbolic link or a larger file is
refused with a `BadFile` saying why, before anything is read). `replacing(path)` is `replace_bytes`
for a file written piece by piece; `open_append(path)` opens a log the bench appends to (O_APPEND,
created if missing, a regular file not reached through a link). `make_dirs(path)` creates folders.

A directory the bench holds (`hold(path, dir_fd)`, a run's or a campaign's, runtime/dirlock.py) is
reached through its descriptor: every path below it is opened relative to `dir_fd`, each folder on
the way opened with O_NOFOLLOW, so a held directory renamed or swapped for a symbolic link while the
bench writes into it still receives every file, and nothing is written where the link points.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from pathlib import Path

NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
CLOEXEC = getattr(os, "O_CLOEXEC", 0)
CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW | CLOEXEC
DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | NOFOLLOW | CLOEXEC

_held: dict[str, int] = {}  # a held directory's absolute path (links not resolved) → its descriptor


class BadFile(OSError):
    """A file the bench will not read: not a regular file, or larger than allowed."""


class TooLarge(BadFile):
    """A regular file larger than the reader allows."""


def create_new(path: Path, mode: str = "w", **open_kwargs):
    """`open(path, mode)` of a file created here and now (FileExistsError if anything is there)."""
    with _located(path) as (dir_fd, name):
        fd = os.open(name, CREATE_FLAGS, 0o644, dir_fd=dir_fd)
    try:
        return os.fdopen(fd, mode, **open_kwargs)
    except BaseException:
        os.close(fd)
        raise


def create_fresh(path: Path, mode: str = "w", **open_kwargs):
    """`create_new` of one of the bench's own file names: whatever is at `path` (an earlier attempt's
    file, or a planted file or link) is removed first, a link as the link, never its target."""
    with _located(path) as (dir_fd, name):
        try:
            os.unlink(name, dir_fd=dir_fd)
        except FileNotFoundError:
            pass
    return create_new(path, mode, **open_kwargs)


def replace_bytes(path: Path, data: bytes, fsync: bool = False) -> None:
    """Write `data` as the whole of `path`: a new temporary file beside it (on the disk first with
    `fsync`), renamed over it; the temporary is removed if that fails."""
    with replacing(path, fsync) as f:
        f.write(data)


@contextlib.contextmanager
def replacing(path: Path, fsync: bool = False):
    """A binary file to write the whole of `path` into: a new temporary beside it, renamed over `path`
    when the `with` block ends (on the disk first with `fsync`), removed if the block raises."""
    with _located(path) as (dir_fd, name):
        tmp = Path(name).with_name(f".{Path(name).name}.{secrets.token_hex(4)}.tmp")
        try:
            with os.fdopen(os.open(tmp, CREATE_FLAGS, 0o644, dir_fd=dir_fd), "wb") as f:
                yield f
                if fsync:
                    f.flush()
                    os.fsync(f.fileno())
            os.replace(tmp, name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
        except BaseException:
            try:
                os.unlink(tmp, dir_fd=dir_fd)
            except OSError:
                pass
            raise


def open_append(path: Path):
    """`path` opened to read and to append to ("a+b", O_APPEND: every write lands at its end), created
    if missing; BadFile if it is a symbolic link or not a regular file."""
    fd = _open_regular(path, os.O_RDWR | os.O_APPEND | os.O_CREAT | NOFOLLOW)
    try:
        return os.fdopen(fd, "a+b")
    except BaseException:
        os.close(fd)
        raise


def replace_text(path: Path, text: str, fsync: bool = False) -> None:
    """`replace_bytes` of `text` in UTF-8."""
    replace_bytes(path, text.encode("utf-8"), fsync)


def _open_regular(path: Path, flags: int) -> int:
    """A descriptor of `path` opened with `flags` (and O_NONBLOCK: a FIFO does not wait for a writer);
    BadFile if it is a symbolic link (flags with O_NOFOLLOW) or not a regular file."""
    try:
        with _located(path) as (dir_fd, name):
            fd = os.open(name, flags | os.O_NONBLOCK | CLOEXEC, 0o644, dir_fd=dir_fd)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise BadFile("a symbolic link, not a regular file") from None
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise BadFile("not a regular file")
    return fd


def make_dirs(path: Path) -> None:
    """Create the folder `path` and the folders above it that are missing (below a held directory:
    relative to it, never through a link)."""
    if _holder(path) is None:
        Path(path).mkdir(parents=True, exist_ok=True)
        return
    with _located(Path(path) / "_", make=True):
        pass


def hold(path: Path, dir_fd: int) -> None:
    """Reach everything below `path` through `dir_fd` (the directory opened, not through a link)
    until `let_go(path)`."""
    _held[os.path.abspath(path)] = dir_fd


def let_go(path: Path) -> None:
    _held.pop(os.path.abspath(path), None)


def _holder(path) -> tuple[int, list[str]] | None:
    """(the descriptor of the held directory `path` is below, the names from it to `path`), or None."""
    head, names = os.path.abspath(path), []
    while head not in _held:
        head, tail = os.path.split(head)
        if not tail:
            return None
        names.append(tail)
    return (_held[head], names[::-1]) if names else None


@contextlib.contextmanager
def _located(path, make: bool = False):
    """(dir_fd, name) to reach `path` by: below a held directory, its last folder opened from the held
    descriptor one name at a time without following links (`make`: a missing folder is created);
    elsewhere (None, path)."""
    found = _holder(path)
    if found is None:
        yield None, path
        return
    dir_fd, names = found
    opened = []
    try:
        for name in names[:-1]:
            if make:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(name, 0o755, dir_fd=dir_fd)
            dir_fd = os.open(name, DIR_FLAGS, dir_fd=dir_fd)
            opened.append(dir_fd)
        yield dir_fd, names[-1]
    finally:
        for fd in opened:
            os.close(fd)


def read_regular_file(path: Path, limit_bytes: int, follow_links: bool = False) -> bytes:
    """The bytes of `path` if it is a regular file of at most `limit_bytes`, not a symbolic link
    unless `follow_links` (then the file it names); else BadFile. O_NONBLOCK: opening a FIFO returns
    at once instead of waiting for a writer."""
    fd = _open_regular(path, os.O_RDONLY | (0 if follow_links else NOFOLLOW))
    try:
        st = os.fstat(fd)
        if st.st_size > limit_bytes:
            raise TooLarge(f"{st.st_size} bytes, more than the {limit_bytes} allowed")
        chunks, left = [], limit_bytes + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
        if left <= 0:
            raise TooLarge(f"more than the {limit_bytes} bytes allowed")
        return b"".join(chunks)
    finally:
        os.close(fd)
