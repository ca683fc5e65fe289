"""Gyro/encoder boards on the sensors channel, frames from `sensor_boards.dbc` (decoded with cantools).

Board `b` answers every SYNC with frame 0x100 + b (8 bytes): encoder angle, gyro rate, the SYNC
counter it answers, status bits. Bad frames are counted, never raised where they are read: a wrong
length or an unknown ID becomes a `ProtocolViolation` kept in `violations`; a counter that is not the
previous one + 1 (1..240 wrapping) counts as a counter jump and flags the sample.
"""

import collections
import logging
from dataclasses import dataclass
from typing import Callable

import can
import cantools

from arssp_hil import AXES
from arssp_hil.errors import ProfileError, ProtocolViolation

from . import files
from .can_channel import CanChannel
from .can_load import BOARD_FRAME_BASE_ID

log = logging.getLogger(__name__)

SYNC_COB_ID = 0x80
SYNC_COUNTER_MAX = 240  # CiA 301 0x1019 in the EDS; the boards echo it


def next_counter(counter: int) -> int:
    """The SYNC counter after `counter` (1..240, wrapping)."""
    return counter % SYNC_COUNTER_MAX + 1


@dataclass(frozen=True)
class BoardSample:
    """One decoded board frame (SI units) and what the checks found."""

    axis: str
    counter: int
    angle_rad: float
    rate_rad_s: float
    gyro_ok: bool
    encoder_ok: bool
    gyro_saturated: bool
    encoder_saturated: bool
    counter_jump: bool


def load_board_messages(board_ids: dict[str, int]) -> dict[int, tuple[str, cantools.database.Message]]:
    """Frame ID → (axis, cantools message) for the profile's board ids; ProfileError if one is absent."""
    db = cantools.database.load_file(str(files.path("sensor_boards.dbc")))
    out = {}
    for axis in AXES:
        frame_id = BOARD_FRAME_BASE_ID + int(board_ids[axis])
        try:
            out[frame_id] = (axis, db.get_message_by_frame_id(frame_id))
        except KeyError:
            raise ProfileError([f"devices.sensor_boards.board_ids.{axis}: board {board_ids[axis]} "
                                f"has no frame 0x{frame_id:X} in sensor_boards.dbc"]) from None
    return out


class SensorBoardDriver:
    """Decodes the three boards' frames on `channel` and hands each `BoardSample` to `on_sample`.

    `on_sample(axis_index, sample)` runs in the thread that reads the channel (the loop's in the
    cyclic phase). `foreign(can_id)` says which other IDs belong on the channel (SYNC; on a shared
    channel the CANopen traffic too).
    Counters: `frames`, `violation_count`, `counter_jumps`; `violations` keeps the latest 100.
    """

    def __init__(self, channel: CanChannel, board_ids: dict[str, int],
                 on_sample: Callable[[int, BoardSample], None],
                 foreign: Callable[[int], bool] = lambda can_id: can_id == SYNC_COB_ID):
        self.channel = channel
        self.foreign = foreign
        self.on_sample = on_sample
        self._messages = load_board_messages(board_ids)
        self._axis_index = {axis: i for i, axis in enumerate(AXES)}
        self._last_counter: dict[str, int | None] = {axis: None for axis in AXES}
        self.frames = self.violation_count = self.counter_jumps = 0
        self.violations: collections.deque[ProtocolViolation] = collections.deque(maxlen=100)
        self.frame_ids = tuple(self._messages)
        for frame_id in self.frame_ids:
            channel.subscribe(frame_id, self._on_frame)
        channel.on_unrouted(self._on_unknown)

    def _violation(self, text: str) -> None:
        self.violation_count += 1
        self.violations.append(ProtocolViolation(f"CAN channel {self.channel.name}: {text}"))
        log.warning("CAN channel %s: %s", self.channel.name, text)

    def _on_unknown(self, msg: can.Message) -> None:
        if not self.foreign(msg.arbitration_id):
            self._violation(f"unknown frame ID 0x{msg.arbitration_id:X} ({msg.dlc} bytes)")

    def _on_frame(self, msg: can.Message) -> None:
        axis, message = self._messages[msg.arbitration_id]
        if len(msg.data) != message.length:
            self._violation(f"board frame 0x{msg.arbitration_id:X} ({axis}): {len(msg.data)} bytes, "
                            f"expected {message.length}")
            return
        values = message.decode(msg.data, decode_choices=False)
        counter = int(values["Counter"])
        last = self._last_counter[axis]
        jump = last is not None and counter != next_counter(last)
        self._last_counter[axis] = counter
        if jump:
            self.counter_jumps += 1
            log.warning("board %s: counter jumped %d -> %d", axis, last, counter)
        self.frames += 1
        self.on_sample(self._axis_index[axis], BoardSample(
            axis, counter, float(values["EncoderAngle"]), float(values["GyroRate"]),
            bool(values["GyroOk"]), bool(values["EncoderOk"]), bool(values["GyroSaturated"]),
            bool(values["EncoderSaturated"]), jump))
