"""A DBC message's signals packed and unpacked by precomputed shifts and masks, for the cyclic path.

cantools stays the source of truth: `FrameCodec(message)` reads start bit, length, signedness,
scale and offset of every signal of a cantools `Message` once, then packs raw integers or unpacks
a frame's bytes with one integer conversion and a shift and mask per signal — several times cheaper
than `Message.encode`/`decode`, which check and look up every signal on every call. Only what the cyclic frames use is supported: little-endian (Intel) integer signals, not
multiplexed; any other message is refused when the codec is built, naming the signal. Values are the
same as cantools' (`decode(..., decode_choices=False)`, `encode(..., scaling=False)`); a test checks it.
"""

from __future__ import annotations


class FrameCodec:
    """Packer/unpacker of one cantools `message`."""

    def __init__(self, message):
        self.frame_id, self.length = message.frame_id, message.length
        fields, packing = [], []
        for signal in message.signals:
            if signal.byte_order != "little_endian" or signal.is_float or signal.multiplexer_ids:
                raise ValueError(f"FrameCodec: signal {message.name}.{signal.name} is not a plain "
                                 f"little-endian integer signal")
            mask = (1 << signal.length) - 1
            sign_bit = 1 << (signal.length - 1) if signal.is_signed else 0
            scale, offset = signal.scale, signal.offset
            scaled = not (scale == 1 and offset == 0 and isinstance(scale, int) and isinstance(offset, int))
            fields.append((signal.name, signal.start, mask, sign_bit, scale, offset, scaled))
            packing.append((signal.name, signal.start, mask, *((-sign_bit, sign_bit - 1) if sign_bit else (0, mask))))
        self._fields, self._packing = tuple(fields), tuple(packing)  # unpacking; packing, with raw ranges

    def encode_raw(self, raw) -> bytes:
        """The frame's bytes for `raw` (signal name → raw integer within its signal's bits), as
        cantools' `encode(raw, scaling=False)` gives them; a value its bits cannot hold is a
        ValueError naming the signal (never wrapped into another value)."""
        word = 0
        for name, start, mask, low, high in self._packing:
            value = raw[name]
            if not low <= value <= high:
                raise ValueError(f"FrameCodec: {name} = {value} does not fit its {mask.bit_length()} bits "
                                 f"[{low}, {high}]")
            word |= (value & mask) << start
        return word.to_bytes(self.length, "little")

    def decode(self, data) -> dict:
        """Signal name → scaled value (int for unscaled signals, else float) of a `length`-byte
        frame, as cantools' `decode(data, decode_choices=False)` gives them."""
        word = int.from_bytes(data, "little")
        out = {}
        for name, start, mask, sign_bit, scale, offset, scaled in self._fields:
            raw = (word >> start) & mask
            if raw & sign_bit:
                raw -= mask + 1
            out[name] = raw * scale + offset if scaled else raw
        return out
