"""Gyro/encoder boards on the sensors channel, frames from `sensor_boards.dbc` (the cyclic frames
decoded by their `FrameCodec`, built from the cantools message).

Board `b` answers every SYNC with frame 0x100 + b (8 bytes): encoder angle, gyro rate, the SYNC
counter it answers, status bits. Bad frames are counted, never raised where they are read: a wrong
length or an unknown ID becomes a `ProtocolViolation` kept in `violations`; a counter that is not the
previous one + 1 (1..240 wrapping) counts as a counter jump and flags the sample.

Identity (acyclic, start-up only): `identities()` sends SensorBoardIdentityRequest (0x110, every
board) and collects each board's SensorBoardNIdentity frame (0x110 + board id) within
`IDENTITY_TIMEOUT_S`; a board that does not answer is reported as such, not raised (older board
firmware may not know the request).
"""

import collections
import functools
import logging
import threading
from typing import Callable, NamedTuple

import can
import cantools

from arssp_hil import AXES
from arssp_hil.errors import ProfileError, ProtocolViolation

from . import files
from .can_channel import CanChannel
from .can_frame_codec import FrameCodec
from .can_load import BOARD_FRAME_BASE_ID

log = logging.getLogger(__name__)

SYNC_COB_ID = 0x80
SYNC_COUNTER_MAX = 240  # CiA 301 0x1019 in the EDS; the boards echo it


def next_counter(counter: int) -> int:
    """The SYNC counter after `counter` (1..240, wrapping)."""
    return counter % SYNC_COUNTER_MAX + 1


class BoardSample(NamedTuple):  # a NamedTuple: built every cycle, 3x cheaper than a dataclass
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


IDENTITY_REQUEST = "SensorBoardIdentityRequest"
IDENTITY_ALL_BOARDS = 0


def sensor_board_db() -> cantools.database.Database:
    return cantools.database.load_file(str(files.path("sensor_boards.dbc")))


def identity_message(db, board_id: int):
    """The identity frame of board `board_id` (`SensorBoard<id>Identity`), or None if the DBC has none."""
    try:
        return db.get_message_by_name(f"SensorBoard{int(board_id)}Identity")
    except KeyError:
        return None


def identity_fields(values: dict) -> dict:
    """A decoded identity frame as the record's fields."""
    return {"serial": int(values["SerialNumber"]), "product_code": int(values["ProductCode"]),
            "hardware_revision": int(values["HardwareRevision"]),
            "firmware": f"{int(values['FirmwareMajor'])}.{int(values['FirmwareMinor'])}"}


def load_board_messages(board_ids: dict[str, int]) -> dict[int, tuple[str, cantools.database.Message]]:
    """Frame ID → (axis, cantools message) for the profile's board ids; ProfileError if one is absent."""
    db = sensor_board_db()
    out = {}
    for axis in AXES:
        frame_id = BOARD_FRAME_BASE_ID + int(board_ids[axis])
        try:
            out[frame_id] = (axis, db.get_message_by_frame_id(frame_id))
        except KeyError:
            raise ProfileError([f"devices.sensor_boards.board_ids.{axis}: board {board_ids[axis]} "
                                f"has no frame 0x{frame_id:X} in sensor_boards.dbc"]) from None
    return out


def reading_signs(boards: dict) -> dict[str, tuple[int, int]]:
    """Axis → (encoder sign, gyro sign) from the profile's `devices.sensor_boards` section (`boards`):
    its `encoder_sign` and `gyro_sign` per axis, +1 where not given."""
    return {axis: (int((boards.get("encoder_sign") or {}).get(axis, 1)),
                   int((boards.get("gyro_sign") or {}).get(axis, 1))) for axis in AXES}


class SensorBoardDriver:
    """Decodes the three boards' frames on `channel` and hands each `BoardSample` to `on_sample`.

    `on_sample(axis_index, sample)` runs in the thread that reads the channel (the loop's in the
    cyclic phase). `foreign(can_id)` says which other IDs belong on the channel (SYNC; on a shared
    channel the CANopen traffic too).
    `signs`: axis → (encoder, gyro) sign, ±1 (default +1), applied to each reading as it is decoded
    (`reading_signs`: the profile's `devices.sensor_boards.encoder_sign` / `gyro_sign`).
    Counters: `frames`, `violation_count`, `counter_jumps`; `violations` keeps the latest 100.
    """

    IDENTITY_TIMEOUT_S = 1.0

    def __init__(self, channel: CanChannel, board_ids: dict[str, int],
                 on_sample: Callable[[int, BoardSample], None],
                 foreign: Callable[[int], bool] = lambda can_id: can_id == SYNC_COB_ID,
                 signs: dict[str, tuple[int, int]] | None = None):
        self.channel = channel
        self._signs = [(signs or {}).get(axis, (1, 1)) for axis in AXES]  # (encoder, gyro) by axis index
        self.foreign = foreign
        self.on_sample = on_sample
        self._messages = load_board_messages(board_ids)
        self._codecs = {frame_id: FrameCodec(message) for frame_id, (_, message) in self._messages.items()}
        self._frames = {frame_id: (axis, AXES.index(axis), message.length, self._codecs[frame_id])
                        for frame_id, (axis, message) in self._messages.items()}  # looked up once a frame
        self._last_counter: dict[str, int | None] = {axis: None for axis in AXES}
        self.frames = self.violation_count = self.counter_jumps = 0
        self.violations: collections.deque[ProtocolViolation] = collections.deque(maxlen=100)
        self.frame_ids = tuple(self._messages)
        for frame_id in self.frame_ids:
            channel.subscribe(frame_id, self._on_frame)
        db = sensor_board_db()
        self._request = db.get_message_by_name(IDENTITY_REQUEST)
        self._identity = {}  # axis -> decoded identity fields, filled by the identity frames
        self._identity_done = threading.Condition()
        self._board_ids = {axis: int(board_ids[axis]) for axis in AXES}
        for axis, board_id in self._board_ids.items():
            message = identity_message(db, board_id)
            if message is not None:
                channel.subscribe(message.frame_id, functools.partial(self._on_identity, axis, message))
        channel.on_unrouted(self._on_unknown)

    def identities(self) -> dict:
        """Each board's identity (`identity_fields`, plus `board_id`), asked for once; a board that did
        not answer within `IDENTITY_TIMEOUT_S` has `{"board_id": id, "error": "no identity answer…"}`."""
        with self._identity_done:
            self._identity.clear()
        self.channel.send(can.Message(arbitration_id=self._request.frame_id, is_extended_id=False,
                                      data=self._request.encode({"Board": IDENTITY_ALL_BOARDS})))
        with self._identity_done:
            self._identity_done.wait_for(lambda: len(self._identity) == len(AXES), self.IDENTITY_TIMEOUT_S)
            found = dict(self._identity)
        return {axis: {"board_id": board_id, **found[axis]} if axis in found else
                {"board_id": board_id, "error": f"no identity answer within {self.IDENTITY_TIMEOUT_S} s"}
                for axis, board_id in self._board_ids.items()}

    def _on_identity(self, axis: str, message, msg: can.Message) -> None:
        if len(msg.data) != message.length:
            self._violation(f"identity frame 0x{msg.arbitration_id:X} ({axis}): {len(msg.data)} bytes, "
                            f"expected {message.length}")
            return
        with self._identity_done:
            self._identity[axis] = identity_fields(message.decode(msg.data, decode_choices=False))
            self._identity_done.notify_all()

    def _violation(self, text: str) -> None:
        self.violation_count += 1
        self.violations.append(ProtocolViolation(f"CAN channel {self.channel.name}: {text}"))
        log.warning("CAN channel %s: %s", self.channel.name, text)

    def _on_unknown(self, msg: can.Message) -> None:
        if not self.foreign(msg.arbitration_id):
            self._violation(f"unknown frame ID 0x{msg.arbitration_id:X} ({msg.dlc} bytes)")

    def _on_frame(self, msg: can.Message) -> None:
        axis, index, length, codec = self._frames[msg.arbitration_id]
        if len(msg.data) != length:
            self._violation(f"board frame 0x{msg.arbitration_id:X} ({axis}): {len(msg.data)} bytes, "
                            f"expected {length}")
            return
        values = codec.decode(msg.data)
        counter = int(values["Counter"])
        last = self._last_counter[axis]
        jump = last is not None and counter != next_counter(last)
        self._last_counter[axis] = counter
        if jump:
            self.counter_jumps += 1
            log.warning("board %s: counter jumped %d -> %d", axis, last, counter)
        self.frames += 1
        encoder_sign, gyro_sign = self._signs[index]
        self.on_sample(index, BoardSample(
            axis, counter, encoder_sign * float(values["EncoderAngle"]), gyro_sign * float(values["GyroRate"]),
            bool(values["GyroOk"]), bool(values["EncoderOk"]), bool(values["GyroSaturated"]),
            bool(values["EncoderSaturated"]), jump))
