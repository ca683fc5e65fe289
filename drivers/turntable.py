"""The `Turntable` interface: the calls the bench makes on a two-axis turntable's driver.

A turntable model's driver implements it (`drivers/serial_turntable.py` is the built-in one; a
model is chosen by `devices.turntable.model`, `drivers/device_models.py`). SI units at this
interface: angles in rad, rates in rad/s. Axes are named `roll` (outer) and `pitch` (inner).

The run talks to it split phase only, through `runtime/turntable_queue.py`: `send_query` or
`send_setting` writes one line and returns at once, `take_reply` takes its reply (None while it has
not come; with `wait=True` blocking for it). The blocking calls (`identify`, `interlock_state`,
`mode`, `stop`, `interlock`) are used outside the control loop: start-up, end state, the safe stop.
Every error is a `BenchError` naming the port; a reply the device sends as a refusal raises
`CommandRefused`, a demand beyond the table's limits `DemandOutOfRange` before anything is sent.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping

from arssp_hil.errors import DeviceFault, UsageError

SETTINGS = ("set_mode", "move_to", "set_rate", "set_sine", "interlock", "stop")  # what `setting_lines` takes


class CommandRefused(DeviceFault):
    """The turntable answered a command with an error reply: its `code` and `text`."""

    def __init__(self, message: str, code: int, text: str):
        super().__init__(message)
        self.code = code
        self.text = text


class DemandOutOfRange(UsageError):
    """A demand beyond the turntable's limits, refused before it was sent."""


class Turntable(ABC):
    """A two-axis turntable's driver, open on one port.

    `counters` (counter name → count) reaches the run record's `serial_counters`; the names in
    `HOST_TIMED` are those the host's clock decides (when a reply counts as late or lost), which a
    lockstep run does not promise to repeat (drivers/SERIAL.md "Counters").
    """

    HOST_TIMED: tuple[str, ...] = ()
    counters: dict[str, int]

    @classmethod
    @abstractmethod
    def from_config(cls, config: Mapping, port: str | None = None, table=None) -> "Turntable":
        """Open the driver from the profile section `devices.turntable`; `port` overrides its port
        (a twin's pty), `table` is the model's command table (None where the model has none)."""

    @abstractmethod
    def identify(self) -> dict:
        """The table's identity as it reports it: {maker, model, serial, firmware, port}."""

    @abstractmethod
    def interlock_state(self) -> str:
        """`"open"` or `"closed"`."""

    @abstractmethod
    def mode(self, axis: str) -> str:
        """The axis's mode word (`OFF`, `POS`, `RATE`, `SINE`)."""

    @abstractmethod
    def interlock(self, action: str) -> None:
        """`"open"` (no motion allowed; every axis brakes to OFF) or `"close"`."""

    @abstractmethod
    def stop(self) -> None:
        """Every axis to OFF: brake to rest and hold."""

    @abstractmethod
    def send_query(self, what: str, axis: str | None = None) -> None:
        """Write one query (`"interlock"`, or an axis's `"position"` or `"status"`) and return; `take_reply`
        gives its value: `"open"`/`"closed"`, the angle in rad, the status bits by name (`moving`, …)."""

    @abstractmethod
    def setting_lines(self, what: str, *args) -> list:
        """The lines the setting `what` (one of SETTINGS, with the arguments of the blocking method of
        that name: `move_to(axis, angle_rad, rate_rad_s)`, `set_sine(axis, amplitude_rad,
        frequency_hz)`, …) writes, its demands checked at once (`DemandOutOfRange`, `UsageError`)."""

    @abstractmethod
    def send_setting(self, line) -> None:
        """Write one line of `setting_lines` and return; `take_reply` gives {} once acknowledged."""

    @abstractmethod
    def take_reply(self, wait: bool = False):
        """The reply to the line in flight as its value, or None while it has not come (`wait=False`)."""

    @abstractmethod
    def close(self) -> None:
        """Close the port."""
