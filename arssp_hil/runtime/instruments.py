"""The bench's serial instruments for one run: the two-axis turntable and the autocollimator.

`Instruments` opens the two drivers of the run's models (`drivers/device_models.py`: a `Turntable`
and an `Autocollimator`) on the ports the backend names (`runtime/backend.py`): the twins' ptys on an
in-process bench, the profile's ports (or a running `arssp-hil sim serve`'s, `port: auto`) on an
external one. The protocol talks only to the drivers.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from arssp_hil.drivers.device_models import DeviceModels
from arssp_hil.errors import DeviceError, UsageError, storage_error
from arssp_hil.safe_files import create_fresh, make_dirs


SERIAL_DEVICES = ("turntable", "autocollimator")


def resolve_serial_port(data: dict, name: str) -> str:
    """The port of serial device `name` on an external backend: the profile's (a path or a pyserial
    URL) or, for `auto`, the one a running `arssp-hil sim serve` published."""
    port = data["devices"][name]["port"]
    if port == "virtual":
        raise UsageError(f"devices.{name}.port is 'virtual' (a twin in this process) but the profile's "
                         "backend is external: name the port, or 'auto' for `arssp-hil sim serve`'s")
    if port == "auto":
        from arssp_hil.sim.serve import serve_state_path

        path = serve_state_path()
        if not path.exists():
            raise DeviceError(f"{name}: devices.{name}.port is 'auto' but no `arssp-hil sim serve` is "
                              f"running ({path} not found)")
        port = json.loads(path.read_text())[name]
    return port


class AutocollimatorRecorder:
    """Streams the autocollimator's readings to a CSV as they arrive (polled between cycles); a write
    the disk refuses is a StorageError naming the file, after which nothing more is written."""

    COLUMNS = ("t_bench_s", "counter", "t_host_s", "x_rad", "y_rad", "valid", "status", "kind")

    def __init__(self, driver, path: Path):
        self.driver = driver
        self.path = Path(path)
        self.error = None
        try:
            make_dirs(self.path.parent)
            self._file = create_fresh(self.path, "w", newline="")  # never written through a planted link
            self._writer = csv.writer(self._file)
            self._writer.writerow(self.COLUMNS)
        except OSError as exc:
            raise storage_error(self.path, exc) from None
        self.last_counter = driver.counter
        self.rows = 0

    def poll(self, t_bench_s: float) -> None:
        samples = self.driver.samples_since(self.last_counter)
        if self.error is not None or not samples:
            return
        try:
            for s in samples:
                self._writer.writerow((t_bench_s, s.counter, s.t_host_s, s.x_rad, s.y_rad, int(s.valid),
                                       s.status, s.kind))
            self._file.flush()
        except OSError as exc:
            self.error = storage_error(self.path, exc)
            raise self.error from None
        self.last_counter = samples[-1].counter
        self.rows += len(samples)

    def close(self, t_bench_s: float) -> None:
        """Write what is left and close the file (closed even when the last poll raises)."""
        if not self._file.closed:
            try:
                self.poll(t_bench_s)
            finally:
                try:
                    self._file.close()
                except OSError:  # bytes the disk refused: already a StorageError
                    pass


class Instruments:
    """The `models`' turntable and autocollimator drivers on `ports` (`{"turntable": port,
    "autocollimator": port}`)."""

    def __init__(self, data: dict, ports: dict, models: DeviceModels):
        dev = data["devices"]
        self.turntable = None
        self.autocollimator = None
        try:
            self.turntable = models.turntable.open(dev["turntable"], ports["turntable"])
            self.autocollimator = models.autocollimator.open(dev["autocollimator"], ports["autocollimator"])
        except BaseException:
            self.close()
            raise

    def identities(self) -> dict:
        """The turntable's `*IDN?` and the autocollimator's `INFO` line, as each reports itself."""
        return {"turntable": self.turntable.identify(), "autocollimator": self.autocollimator.identify()}

    def end_state(self) -> dict:
        """The turntable's interlock and axis modes after `safe()` (what the bench left it in)."""
        try:
            return {"interlock": self.turntable.interlock_state(),
                    "modes": {axis: self.turntable.mode(axis) for axis in ("roll", "pitch")}}
        except Exception as exc:  # noqa: BLE001 - a dead turntable is reported, not raised, on the way out
            return {"error": str(exc)}

    def counters(self) -> dict:
        """The serial drivers' counters: commands, resends, timeouts, garbage, invalid readings."""
        out = {}
        for name, driver in (("turntable", self.turntable), ("autocollimator", self.autocollimator)):
            if driver is not None:
                out[name] = dict(driver.counters)
        return out

    def safe(self) -> None:
        """Stop the turntable and the autocollimator stream (best effort: called on every exit)."""
        for action in (lambda: self.turntable.stop(), lambda: self.turntable.interlock("open"),
                       lambda: self.autocollimator.stop()):
            try:
                action()
            except Exception:  # noqa: BLE001 - on the way out, a dead device must not mask the cause
                pass

    def close(self) -> None:
        for driver in (self.turntable, self.autocollimator):
            if driver is not None:
                driver.close()
