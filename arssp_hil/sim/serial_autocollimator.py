"""Virtual NORMAT5000 autocollimator on a pty, speaking drivers/autocollimator_lines.yaml (SPEC §4).

It looks at the turntable-fixed mirror: `residual_rad()` (the rig passes `plant.boresight_error_rad`)
gives the boresight's residual (x, y) against the mirror direction, sampled once per `advance(dt_s)`.
In continuous mode the twin writes one measurement line every 1/rate_hz (40 ms) of virtual time, from
inside `advance`, so the stream is deterministic whatever the host does; a single-shot command and
the info command are answered at once by the service thread, from the last sampled residual. What a
reading shows for a true tilt (noise, systematic error, resolution, ranges) is in
`serial_autocollimator_optics`. `set_signal(False)` models a lost beam (readings flagged 'no signal');
`send_garbage(count, n_bytes)` puts `count` lines of high-bit noise on the line (fault injection).
`bytes_written` counts every byte the twin put on the line: an in-process lockstep bench waits
until its driver has read that many, so each line is counted in the cycle that produced it.
Noise comes from a numpy Generator seeded by `seed`, with separate streams for the continuous and the
single-shot readings, so commands interleaved with the stream do not change the stream's numbers.
"""

import threading
from collections.abc import Callable

import numpy as np

from arssp_hil import __version__
from arssp_hil.drivers.serial_tables import LineFormat
from arssp_hil.units import rad_to_arcsec

from .serial_autocollimator_optics import Optics
from .serial_pty import PtyDevice
from .twins import AutocollimatorTwinBase


class AutocollimatorTwin(AutocollimatorTwinBase):
    """The autocollimator's virtual twin. `slave_path` is the port to open; `close()` ends it."""

    def __init__(self, residual_rad: Callable[[], tuple[float, float]], seed: int = 0, baudrate: int = 115200,
                 line_format: str = "elcomat", framing: tuple[int, str, int] | None = None):
        self.format = LineFormat.load(line_format)
        self._residual_rad = residual_rad
        systematic, stream, single = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
        self.optics = Optics(self.format.instrument, systematic)
        self._stream_noise, self._single_noise = stream, single
        self.period_s = 1.0 / float(self.format.instrument["rate_hz"])
        self._lock = threading.Lock()
        self.t_s = 0.0
        self._stream = None  # (start_t_s, lines written since): None when not streaming
        self._latest_rad = tuple(residual_rad())
        self.signal = True
        self.lines_written = 0
        self.unknown_commands = 0
        self.garbage_lines_sent = 0
        self._garbage_noise = np.random.default_rng([int(seed), 0x6A])
        self._by_text = {text: name for name, text in self.format.commands.items()}
        self._pty = PtyDevice("autocollimator", baudrate, framing or self.format.framing,
                              self.format.max_line_bytes, self._on_line)
        self.slave_path = self._pty.slave_path

    @property
    def bytes_written(self) -> int:
        """Bytes put on the line so far (lines, replies, garbage; what the port dropped excepted)."""
        return self._pty.bytes_out

    def wait_for_bytes_in(self, n_bytes: int, timeout_s: float) -> bool:
        """Until the twin has read and handled `n_bytes` command bytes in all (False: timed out)."""
        return self._pty.wait_for_bytes_in(n_bytes, timeout_s)

    @property
    def streaming(self) -> bool:
        return self._stream is not None

    def set_signal(self, present: bool) -> None:
        """False: the beam is lost (every reading flagged 'no signal') until set True again."""
        self.signal = bool(present)

    def send_garbage(self, count: int, n_bytes: int) -> None:
        """Write `count` lines of `n_bytes` random high-bit bytes, each ended by the terminator."""
        end = self.format.line_terminator.encode(self.format.encoding)
        with self._lock:
            for _ in range(int(count)):
                noise = bytes(self._garbage_noise.integers(0x80, 0x100, int(n_bytes), dtype=np.uint8))
                self._pty.write(noise + end)
                self.garbage_lines_sent += 1

    def advance(self, dt_s: float) -> None:
        """Sample the residual and write every continuous-mode line that falls due in dt_s."""
        residual = tuple(self._residual_rad())
        with self._lock:
            self.t_s += dt_s
            self._latest_rad = residual
            while self._stream is not None and self._due(*self._stream):
                self._stream = (self._stream[0], self._stream[1] + 1)
                self._write_measurement("continuous", self._stream_noise)

    def close(self) -> None:
        self._pty.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _on_line(self, raw: bytes) -> None:
        command = self._by_text.get(raw.decode(self.format.encoding, errors="replace").strip())
        with self._lock:
            if command == "single":
                self._write_measurement("single", self._single_noise)
            elif command == "continuous":
                if self._stream is None:
                    self._stream = (self.t_s, 0)
            elif command == "stop":
                self._stream = None
            elif command == "info":
                instrument = self.format.instrument
                line = self.format.info.format(model=instrument["model"], serial="SIM0001", firmware=__version__,
                                               focal_length_mm=instrument["focal_length_mm"],
                                               rate_hz=instrument["rate_hz"])
                self._pty.write((line + self.format.line_terminator).encode(self.format.encoding))
            else:
                self.unknown_commands += 1

    def _due(self, start_t_s: float, written: int) -> bool:
        return start_t_s + (written + 1) * self.period_s <= self.t_s + 1e-6

    def _write_measurement(self, kind: str, noise: np.random.Generator) -> None:
        x_rad, y_rad = self._latest_rad
        meaning, x, y = self.optics.read(rad_to_arcsec(x_rad), rad_to_arcsec(y_rad), self.signal, noise)
        line = self.format.measurement.format(type=self.format.types[kind], status=self.format.status_code(meaning),
                                              x_arcsec=x, y_arcsec=y)
        self._pty.write((line + self.format.line_terminator).encode(self.format.encoding))
        self.lines_written += 1
