"""The `Autocollimator` interface: the calls the bench makes on an autocollimator's driver.

An autocollimator model's driver implements it (`drivers/serial_autocollimator.py` is the
built-in one; a model is chosen by `devices.autocollimator.model`, `drivers/device_models.py`).
Readings are `Sample`s in rad, numbered by a running counter: the bench picks its windows by the
counter, never by the host clock. `bytes_sent` and `wait_for_bytes` let an in-process lockstep bench
keep the driver in step with its twin (`runtime/session.py`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import NamedTuple


class Sample(NamedTuple):
    t_host_s: float   # time.monotonic() when the line's terminator was read
    counter: int      # 1, 2, 3, … per measurement line received
    x_rad: float
    y_rad: float
    valid: bool
    status: int
    kind: str         # "single" or "continuous"


class Autocollimator(ABC):
    """An autocollimator's driver, open on one port; `counters` (name → count) reaches the run
    record's `serial_counters`, `bytes_sent` counts the command bytes written."""

    counters: dict[str, int]
    bytes_sent: int

    @classmethod
    @abstractmethod
    def from_config(cls, config: Mapping, port: str | None = None) -> "Autocollimator":
        """Open the driver from the profile section `devices.autocollimator`; `port` overrides its
        port (a twin's pty)."""

    @property
    @abstractmethod
    def rate_hz(self) -> float:
        """The measuring rate of the continuous stream, Hz."""

    @abstractmethod
    def identify(self) -> dict:
        """The instrument's identity as it reports it: {model, serial, firmware, …, port}."""

    @abstractmethod
    def start_continuous(self) -> None:
        """Start the stream (one reading per measuring period); returns at once."""

    @abstractmethod
    def stop(self) -> None:
        """End the stream."""

    @property
    @abstractmethod
    def counter(self) -> int:
        """The last reading's counter (0 before the first)."""

    @abstractmethod
    def samples_since(self, counter: int) -> list[Sample]:
        """Every kept reading with a counter above `counter`, oldest first."""

    @abstractmethod
    def wait_for_bytes(self, n_bytes: int, timeout_s: float) -> None:
        """Block until `n_bytes` bytes from the port have been read and handled in all
        (`DeviceTimeout` otherwise)."""

    @abstractmethod
    def close(self) -> None:
        """Stop reading and close the port."""
