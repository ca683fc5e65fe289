"""Gyro/encoder boards for the independent drive peer, written from drivers/README.md "Sensor board"
(not from the twins): each board sits on one drive's shaft, and on every SYNC on its own bus sends
frame 0x100 + board id — EncoderAngle (bits 0–27, signed, 1e-8 rad), GyroRate (28–51, signed, 1e-6
rad/s), Counter (52–59, the SYNC's, or its own 1..240 when the SYNC has none), GyroOk and EncoderOk
set, GyroSaturated and EncoderSaturated where a value is beyond its range — from the shaft's angle
and rate (the base is still: the gyro's rate is the shaft's).

`BoardPeer.start()` answers in a thread of its own, so a board frame follows its SYNC at once.
"""

from __future__ import annotations

import threading

import can

SYNC = 0x080
ENCODER_LSB_RAD, GYRO_LSB_RAD_S = 1e-8, 1e-6


def board_frame(board_id: int, counter: int, angle_rad: float, rate_rad_s: float) -> can.Message:
    """The 8-byte frame of board `board_id` (the signals saturate at their ranges)."""
    raw_encoder, raw_gyro = round(angle_rad / ENCODER_LSB_RAD), round(rate_rad_s / GYRO_LSB_RAD_S)
    encoder = max(-(1 << 27), min((1 << 27) - 1, raw_encoder))
    gyro = max(-(1 << 23), min((1 << 23) - 1, raw_gyro))
    bits = ((encoder & 0xFFFFFFF) | (gyro & 0xFFFFFF) << 28 | (counter & 0xFF) << 52 | 1 << 60 | 1 << 61
            | (gyro != raw_gyro) << 62 | (encoder != raw_encoder) << 63)
    return can.Message(arbitration_id=0x100 + board_id, data=bits.to_bytes(8, "little"), is_extended_id=False)


class BoardPeer:
    """Boards `boards` (board id → the `Drive` whose motor it measures) on `bus`."""

    def __init__(self, bus: can.BusABC, boards: dict):
        self.bus, self.boards = bus, boards
        self._own_counter = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="board peer", daemon=True)

    def start(self) -> "BoardPeer":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.05)
            if msg is None or msg.arbitration_id != SYNC or msg.is_extended_id:
                continue
            self._own_counter = self._own_counter % 240 + 1
            counter = msg.data[0] if len(msg.data) == 1 else self._own_counter
            for board_id, drive in self.boards.items():
                if drive.powered:
                    motor = drive.motor
                    self.bus.send(board_frame(board_id, counter, motor.position_rad, motor.velocity_rad_s))
