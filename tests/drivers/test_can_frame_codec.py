"""The cyclic path's precomputed DBC packers give exactly what cantools gives for every message of
sensor_boards.dbc, over each signal's whole raw range; a message they cannot pack is refused."""

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arssp_hil.drivers import files
from arssp_hil.drivers.can_frame_codec import FrameCodec

DB = cantools.database.load_file(str(files.path("sensor_boards.dbc")))


def _raw_values(message):
    """A strategy of raw integers for every signal, each over its full bit range."""
    def one(signal):
        if signal.is_signed:
            return st.integers(-(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1)
        return st.integers(0, (1 << signal.length) - 1)
    return st.fixed_dictionaries({signal.name: one(signal) for signal in message.signals})


@pytest.mark.parametrize("message", DB.messages, ids=lambda m: m.name)
@settings(max_examples=300, deadline=None, derandomize=True)
@given(data=st.data())
def test_codec_packs_and_unpacks_as_cantools(message, data):
    raw = data.draw(_raw_values(message))
    codec = FrameCodec(message)
    frame = codec.encode_raw(raw)
    assert frame == message.encode(raw, scaling=False, strict=False)
    decoded = codec.decode(frame)
    expected = message.decode(frame, decode_choices=False)
    assert decoded == expected
    assert [type(v) for v in decoded.values()] == [type(expected[k]) for k in decoded]


def test_a_big_endian_signal_is_refused_naming_it():
    db = cantools.database.load_string(
        'VERSION ""\nBU_: A\nBO_ 1 M: 8 A\n SG_ Big : 7|16@0+ (1,0) [0|65535] "" A\n', "dbc")
    with pytest.raises(ValueError, match=r"M\.Big is not a plain little-endian integer signal"):
        FrameCodec(db.messages[0])


def test_a_raw_value_its_bits_cannot_hold_is_refused_naming_the_signal():
    codec = FrameCodec(DB.get_message_by_name("SensorBoard1"))
    ok = {signal.name: 0 for signal in DB.get_message_by_name("SensorBoard1").signals}
    codec.encode_raw({**ok, "Counter": 255, "EncoderAngle": -(1 << 27)})  # the extremes fit
    for name, value in (("Counter", 256), ("EncoderAngle", 1 << 27), ("GyroOk", -1)):
        with pytest.raises(ValueError, match=rf"{name} = {value} does not fit"):
            codec.encode_raw({**ok, name: value})
