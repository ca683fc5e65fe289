"""Virtual gyro/encoder board: one `sensor_boards.dbc` frame per SYNC from a plant sample.

Noise model (profile `sensors`): gyro = true rate (`gyro_truth`: its mean over the period or its
value at the SYNC, `gyro_output`) + `gyro_bias_rad_s` + N(0, `gyro_noise_rad_s`),
encoder = true angle + N(0, `encoder_noise_rad`), then the DBC quantization (round to the signal's
scale) and clamping to the signal range with the saturation bit set. The noise stream is a numpy
generator seeded from (seed, board id), so a run is repeatable whatever the thread timing; its
normal draws are taken `NOISE_BLOCK` at a time (numpy gives the same numbers as one call each).

Fault hooks: `stuck-encoder` (the angle field repeats the last value sent), `extra_gyro_bias_rad_s`
(a bias step) and `burst_sigma_rad_s` (extra gyro noise, from its own generator so the regular noise
stream is the same with or without a burst).

Identity: the twin answers SensorBoardIdentityRequest with its own serial number
(`TWIN_SERIAL_BASE` + board id), product code 1, hardware revision 1 and the package's version as
firmware (major.minor).
"""

import can
import numpy as np

from arssp_hil import AXES, __version__
from arssp_hil.drivers.can_frame_codec import FrameCodec
from arssp_hil.drivers.can_sensor_boards import load_board_messages
from arssp_hil.model.gyro_output import gyro_output, mean_rates

FAULT_KINDS = ("mute", "counter-jump", "gyro-fault", "encoder-fault", "stuck-encoder")


class VirtualSensorBoard:
    """Board `board_id` for `axis`, encoding the cantools `message` of its frame ID (by its `FrameCodec`)."""

    TWIN_SERIAL_BASE = 0x7F000000
    NOISE_BLOCK = 1024  # normal draws of the noise stream taken at a time

    def __init__(self, board_id: int, axis: str, message, sensors: dict, seed: int = 0):
        self.board_id, self.axis, self.message = board_id, axis, message
        self._codec = FrameCodec(message)
        self._frame = can.Message(arbitration_id=message.frame_id, is_extended_id=False,
                                  data=bytes(message.length))  # DLC = the frame's length
        self._rng = np.random.default_rng([int(seed), int(board_id)])
        self._normals = iter(())  # the stream's draws not yet used
        self.gyro_noise_rad_s = float(sensors.get("gyro_noise_rad_s", 0.0))
        self.gyro_bias_rad_s = float(sensors.get("gyro_bias_rad_s", 0.0))
        self.encoder_noise_rad = float(sensors.get("encoder_noise_rad", 0.0))
        angle, rate = message.get_signal_by_name("EncoderAngle"), message.get_signal_by_name("GyroRate")
        self._angle, self._rate = self._raw_range(angle), self._raw_range(rate)
        self._conversions = (angle.conversion, rate.conversion)
        self.muted = False
        self.gyro_ok = self.encoder_ok = True
        self._skip_counter = False
        self.stuck = False
        self._last_angle_raw: int | None = None
        self.extra_gyro_bias_rad_s = 0.0
        self.burst_sigma_rad_s = 0.0
        self._burst_rng = np.random.default_rng([int(seed), int(board_id), 1])

    def identity_frame(self, message) -> can.Message | None:
        """The answer to an identity request: `message` is this board's identity frame (None when muted)."""
        if self.muted:
            return None
        major, minor = (int(part) for part in __version__.split(".")[:2])
        return can.Message(arbitration_id=message.frame_id, is_extended_id=False, data=message.encode({
            "SerialNumber": self.TWIN_SERIAL_BASE + self.board_id, "ProductCode": 1,
            "HardwareRevision": 1, "FirmwareMajor": major, "FirmwareMinor": minor}))

    def inject_fault(self, kind: str) -> None:
        """`mute` (no more frames), `counter-jump` (skips one counter value), `gyro-fault`,
        `encoder-fault` (status bit cleared from now on), `stuck-encoder` (the angle repeats the
        last value sent, status still good)."""
        if kind == "mute":
            self.muted = True
        elif kind == "stuck-encoder":
            self.stuck = True
        elif kind == "counter-jump":
            self._skip_counter = True
        elif kind == "gyro-fault":
            self.gyro_ok = False
        elif kind == "encoder-fault":
            self.encoder_ok = False
        else:
            raise ValueError(f"unknown sensor board fault kind {kind!r}; expected one of {FAULT_KINDS}")

    @staticmethod
    def _raw_range(signal) -> tuple[float, int, int]:
        """(scale, lowest raw, highest raw) of a DBC signal."""
        return signal.scale, round(signal.minimum / signal.scale), round(signal.maximum / signal.scale)

    @staticmethod
    def _quantize(value: float, raw_range) -> tuple[int, bool]:
        """The raw signal integer nearest to `value`, clamped to the signal's range; saturated?"""
        scale, low, high = raw_range
        raw = round(value / scale)
        return min(max(raw, low), high), not low <= raw <= high

    def frame(self, counter: int, angle_rad: float, rate_rad_s: float) -> can.Message | None:
        """The frame answering SYNC `counter` for this sample (None when muted)."""
        if self.muted:
            return None
        if self._skip_counter:
            self._skip_counter = False
            return None
        angle, rate, angle_sat, rate_sat = self.measure(angle_rad, rate_rad_s)
        self._frame.data = bytearray(self._codec.encode_raw({
            "EncoderAngle": angle, "GyroRate": rate, "Counter": counter,
            "GyroOk": int(self.gyro_ok), "EncoderOk": int(self.encoder_ok),
            "GyroSaturated": int(rate_sat), "EncoderSaturated": int(angle_sat)}))
        return self._frame

    def measure(self, angle_rad: float, rate_rad_s: float) -> tuple[int, int, bool, bool]:
        """What the board measures of a true sample, as the frame carries it: (encoder raw, gyro
        raw, encoder saturated, gyro saturated) — bias, noise (one draw each from the board's
        stream), the stuck-encoder fault, the DBC quantization and clamp. The bare model
        (`runtime/bare_io.py`) reads its sensors through this too."""
        rate = rate_rad_s + self.gyro_bias_rad_s + self.extra_gyro_bias_rad_s
        if self.gyro_noise_rad_s:
            rate += self.gyro_noise_rad_s * self._normal()
        if self.burst_sigma_rad_s:
            rate += self.burst_sigma_rad_s * self._burst_rng.standard_normal()
        angle = angle_rad
        if self.encoder_noise_rad:
            angle += self.encoder_noise_rad * self._normal()
        angle, angle_sat = self._quantize(angle, self._angle)
        if self.stuck and self._last_angle_raw is not None:
            angle = self._last_angle_raw
        self._last_angle_raw = angle
        rate, rate_sat = self._quantize(rate, self._rate)
        return angle, rate, angle_sat, rate_sat

    def _normal(self) -> float:
        """The noise stream's next standard normal draw."""
        draw = next(self._normals, None)
        if draw is None:
            self._normals = iter(self._rng.standard_normal(self.NOISE_BLOCK).tolist())
            draw = next(self._normals)
        return draw

    def to_si(self, angle_raw: int, rate_raw: int) -> tuple[float, float]:
        """Raw signal values → (rad, rad/s), by cantools' own conversion (what the driver decodes)."""
        angle, rate = self._conversions
        return float(angle.raw_to_scaled(angle_raw, False)), float(rate.raw_to_scaled(rate_raw, False))


def gyro_truth(sensors: dict) -> str:
    """The plant method whose rates the boards' gyros measure for profile `sensors`: the rates' mean
    over the last step (`gyro_output: mean`) or the rates at its end (`sample`); read once, called
    every cycle as `getattr(plant, name)()`."""
    return "gyro_mean_rates" if mean_rates(gyro_output(sensors), "sensors") else "gyro_rates"


def boards_for(data: dict, seed: int) -> dict[str, "VirtualSensorBoard"]:
    """The profile's three boards by axis (roll, pitch, azimuth), their noise streams from `seed`."""
    board_ids = data["devices"]["sensor_boards"]["board_ids"]
    boards = {axis: VirtualSensorBoard(int(board_ids[axis]), axis, message, data.get("sensors", {}), seed)
              for axis, message in load_board_messages(board_ids).values()}
    return {axis: boards[axis] for axis in AXES}
