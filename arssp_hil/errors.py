"""Typed errors and the exit code each one ends a CLI run with (SPEC §7).

2 — bad usage, bad profile or bad input: the message names what is wrong.
3 — a device fault or a safety stop: motors stopped, data on disk, message printed.
"""

import errno


class BenchError(Exception):
    """Base of every error the bench turns into a clean message and an exit code."""

    exit_code = 3


class UsageError(BenchError):
    """Bad command line, bad input file or bad value supplied by the user (exit 2)."""

    exit_code = 2


class ProfileError(UsageError):
    """One or more mistakes in a bench profile; `problems` holds one 'path: message' each."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class DeviceError(BenchError):
    """A device misbehaved: no answer, garbage, a fault it reported (exit 3)."""


class DeviceTimeout(DeviceError):
    """A device did not answer within its timeout; the message names the device."""


class DeviceFault(DeviceError):
    """A device reported a fault (EMCY, error reply, fault state)."""


class ProtocolViolation(DeviceError):
    """Bytes or frames that break the wire protocol (wrong length, unknown ID, bad line)."""


class SafetyTrip(BenchError):
    """The safety supervisor stopped the run (limit, voltage, deadline, interlock, signal)."""


class OperatorStop(SafetyTrip):
    """The operator stopped the run: a stop signal (SIGINT, SIGTERM, SIGHUP). Safe stop, exit 3."""


class StorageError(BenchError):
    """The run's output could not be written once the run had started (disk full, output gone
    unwritable): the message names the path; motors stopped, what was written stays (exit 3)."""


def storage_error(path, exc: OSError, what: str = "cannot write") -> StorageError:
    """A StorageError naming `path` and the OS's reason."""
    return StorageError(f"{path}: {what} ({exc.strerror or exc})")


RESOURCE_ERRNOS = {errno.EMFILE: "too many open files for this process (ulimit -n)",
                   errno.ENFILE: "too many open files on this system",
                   errno.ENOMEM: "out of memory (ulimit -v, or the machine's)",
                   errno.ENOSPC: "no space left on the device"}

_NO_MEMORY_TO_LOAD = ("failed to map segment", "cannot allocate memory", "Cannot allocate memory")  # dlopen's


def resource_problem(exc: BaseException) -> str | None:
    """What ran out, when `exc` is the system refusing resources (memory, file descriptors); else None."""
    if isinstance(exc, MemoryError) or (isinstance(exc, ImportError) and any(
            words in str(exc) for words in _NO_MEMORY_TO_LOAD)):
        return RESOURCE_ERRNOS[errno.ENOMEM]
    if isinstance(exc, OSError) and exc.errno in RESOURCE_ERRNOS:
        return RESOURCE_ERRNOS[exc.errno]
    return None
