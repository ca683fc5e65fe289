"""What the virtual bench calls on an instrument model's twin (`drivers/device_models.py`).

A twin serves its device's wire protocol on a pty (`slave_path`, the port the driver opens) and
moves only in `advance(dt_s)`, called once per control period by the bench (`sim/bench.py`), so it
keeps the bench's virtual time. The fault hooks of the built-in twins (`runtime/faults.py`:
`garble_replies`, `go_silent`, `open_interlock`; `send_garbage`, `set_signal`) are not part of these
interfaces: a fault whose hook a twin lacks is refused before the run.
"""

from __future__ import annotations

from abc import ABC, abstractmethod


class InstrumentTwin(ABC):
    """A twin on a pty: `slave_path` is the port to open."""

    slave_path: str

    @abstractmethod
    def advance(self, dt_s: float) -> None:
        """Move through `dt_s` of virtual time."""

    @abstractmethod
    def close(self) -> None:
        """End the service and close the pty."""


class TurntableTwinBase(InstrumentTwin):
    """A turntable twin: the plant stands on its table top. `advances` counts `advance` calls."""

    advances: int

    @abstractmethod
    def base_state(self):
        """The table top's motion after the last advance, as the plant's `BaseState` (base angles [roll, pitch, 0])."""

    @abstractmethod
    def base_state_within(self, fraction: float):
        """The table top's `BaseState` at `fraction` (0…1) of the last advance; 1 is `base_state()`."""

    @abstractmethod
    def moved(self) -> bool:
        """Whether the table moved at any moment of the last advance."""


class AutocollimatorTwinBase(InstrumentTwin):
    """An autocollimator twin: it looks at the boresight residual it was built with."""

    @property
    @abstractmethod
    def bytes_written(self) -> int:
        """Bytes put on the line so far (an in-process lockstep bench waits until its driver read them)."""

    @abstractmethod
    def wait_for_bytes_in(self, n_bytes: int, timeout_s: float) -> bool:
        """Until the twin has read and handled `n_bytes` command bytes in all (False: timed out)."""
