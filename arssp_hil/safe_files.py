"""Files the bench creates, replaces and reads, without following links or trusting what is there.

`create_new(path)` opens a file that must not exist yet (O_CREAT|O_EXCL|O_NOFOLLOW: a planted file
or symbolic link is refused, never truncated or followed); `create_fresh(path)` removes what is at
one of the bench's own names first. `replace_text(path, text)` writes a file
whole through a fresh temporary beside it and renames it over `path` (a rename replaces a symbolic
link, never writes through it). `read_regular_file(path, limit_bytes)` reads a regular file of at
most `limit_bytes` (a FIFO, a device, a symbolic link or a larger file is refused with a
`BadFile` saying why, before anything is read).
"""

from __future__ import annotations

import errno
import os
import secrets
import stat
from pathlib import Path

NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
CLOEXEC = getattr(os, "O_CLOEXEC", 0)
CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW | CLOEXEC


class BadFile(OSError):
    """A file the bench will not read: not a regular file, or larger than allowed."""


class TooLarge(BadFile):
    """A regular file larger than the reader allows."""


def create_new(path: Path, mode: str = "w", **open_kwargs):
    """`open(path, mode)` of a file created here and now (FileExistsError if anything is there)."""
    fd = os.open(path, CREATE_FLAGS, 0o644)
    try:
        return os.fdopen(fd, mode, **open_kwargs)
    except BaseException:
        os.close(fd)
        raise


def create_fresh(path: Path, mode: str = "w", **open_kwargs):
    """`create_new` of one of the bench's own file names: whatever is at `path` (an earlier attempt's
    file, or a planted file or link) is removed first, a link as the link, never its target."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    return create_new(path, mode, **open_kwargs)


def replace_bytes(path: Path, data: bytes) -> None:
    """Write `data` as the whole of `path`: a new temporary file beside it, renamed over it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with create_new(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def replace_text(path: Path, text: str) -> None:
    """`replace_bytes` of `text` in UTF-8."""
    replace_bytes(path, text.encode("utf-8"))


def read_regular_file(path: Path, limit_bytes: int, follow_links: bool = False) -> bytes:
    """The bytes of `path` if it is a regular file of at most `limit_bytes`, not a symbolic link
    unless `follow_links` (then the file it names); else BadFile. O_NONBLOCK: opening a FIFO returns
    at once instead of waiting for a writer."""
    try:
        fd = os.open(path, os.O_RDONLY | (0 if follow_links else NOFOLLOW) | os.O_NONBLOCK | CLOEXEC)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise BadFile("a symbolic link, not a regular file") from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise BadFile("not a regular file")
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
