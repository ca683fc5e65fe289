"""The CAN wire definitions themselves: the EDS parses with canopen and has the objects the bench and
firmware rely on; the DBC round-trips through cantools with the documented ranges and resolutions."""

import math

import canopen
import cantools
import pytest
from canopen.objectdictionary import INTEGER8, INTEGER16, INTEGER32, UNSIGNED16, UNSIGNED32

from arssp_hil import AXES
from arssp_hil.drivers import files
from arssp_hil.drivers.can_amplifier import POSITION_UNIT, VELOCITY_UNIT
from arssp_hil.profile import builtin_names, load_profile
from arssp_hil.units import deg_to_rad


@pytest.fixture(scope="module")
def od():
    return canopen.import_od(str(files.path("amplifier.eds")), 2)


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(str(files.path("sensor_boards.dbc")))


def test_eds_has_the_cia301_communication_objects_with_node_id_cob_ids(od):
    assert od[0x1000].default & 0xFFFF == 402
    assert od[0x1014].default == 0x82                     # EMCY = 0x80 + node 2
    assert od[0x1017].data_type == UNSIGNED16             # heartbeat producer, ms
    assert od[0x1016][1].data_type == UNSIGNED32          # consumer: node << 16 | ms
    assert od[0x1400][1].default == 0x202 and od[0x1400][2].default == 1
    assert od[0x1800][1].default == 0x182 and od[0x1800][2].default == 1   # TPDO1 on every SYNC
    assert od[0x1019].default == 240


def test_eds_pdo_mappings_carry_controlword_voltage_statusword_current(od):
    rpdo = [od[0x1600][s].default for s in (1, 2)]
    tpdo = [od[0x1A00][s].default for s in (1, 2)]
    assert rpdo == [0x60400010, 0x20000020]
    assert tpdo == [0x60410010, 0x20010020]
    assert od[0x2000].data_type == INTEGER32 and od[0x2001].data_type == INTEGER32


def test_eds_has_cia402_modes_limits_and_timeout_objects(od):
    assert od[0x6060].data_type == INTEGER8 and od[0x6061].data_type == INTEGER8
    assert od[0x6502].default & (1 << 9)                  # cyclic synchronous torque
    assert od[0x6502].default & (1 << 16)                 # manufacturer voltage mode (-1)
    assert od[0x6071].data_type == INTEGER16
    assert od[0x603F].data_type == UNSIGNED16
    assert od[0x2002].default == 24000 and od[0x2003].default == 12000   # mV, mA
    assert od[0x2010].data_type == UNSIGNED16 and od[0x2010].default == 0
    assert od[0x6007].default == 3                        # abort connection: quick stop


def test_eds_has_the_csp_objects_in_microradians_and_int32_covers_every_axis(od, db):
    assert od[0x6502].default & (1 << 7)                  # cyclic synchronous position
    for index in (0x607A, 0x60B1):                        # target position, velocity offset
        assert od[index].data_type == INTEGER32 and od[index].pdo_mappable
    assert (od[0x60A8].default, od[0x60A9].default) == (POSITION_UNIT, VELOCITY_UNIT)
    assert POSITION_UNIT >> 24 == VELOCITY_UNIT >> 24 == 0xFA             # 10^-6
    assert (POSITION_UNIT >> 16) & 0xFF == (VELOCITY_UNIT >> 16) & 0xFF == 0x10   # radian
    assert (VELOCITY_UNIT >> 8) & 0xFF == 0x03                             # per second
    int32_max = 2**31 - 1                                 # ±2147 rad, ±2147 rad/s
    widest_rad = max(deg_to_rad(abs(x)) for name in builtin_names()
                     for axis in AXES for x in load_profile(name).data["axes"][axis]["limits_deg"])
    fastest_rad_s = db.get_message_by_frame_id(0x101).get_signal_by_name("GyroRate").maximum
    assert widest_rad * 1e6 < int32_max / 1000 and fastest_rad_s * 1e6 < int32_max / 100


@pytest.mark.parametrize("board_id", [1, 2, 3])
def test_dbc_board_frame_fits_one_classic_frame_and_covers_the_ranges(db, board_id):
    msg = db.get_message_by_frame_id(0x100 + board_id)
    assert msg.length <= 8
    angle, rate = msg.get_signal_by_name("EncoderAngle"), msg.get_signal_by_name("GyroRate")
    assert angle.scale <= 1e-6 and rate.scale <= 1e-6
    assert angle.minimum <= -deg_to_rad(30.0) and angle.maximum >= deg_to_rad(30.0)
    assert rate.minimum <= -2.0 and rate.maximum >= 2.0
    assert {s.name for s in msg.signals} >= {"Counter", "GyroOk", "EncoderOk"}


@pytest.mark.parametrize("angle_rad,rate_rad_s", [
    (0.0, 0.0), (deg_to_rad(30.0), -2.0), (-deg_to_rad(10.0), 2.0), (1.23456789e-3, -3.21e-4),
    (-1.34217728, 8.388607), (1.34217727, -8.388608)])
def test_dbc_round_trip_keeps_values_to_half_a_resolution_step(db, angle_rad, rate_rad_s):
    msg = db.get_message_by_frame_id(0x102)
    values = {"EncoderAngle": angle_rad, "GyroRate": rate_rad_s, "Counter": 240, "GyroOk": 1,
              "EncoderOk": 0, "GyroSaturated": 0, "EncoderSaturated": 1}
    back = msg.decode(msg.encode(values))
    assert math.isclose(back["EncoderAngle"], angle_rad, abs_tol=0.5e-8 + 1e-15)
    assert math.isclose(back["GyroRate"], rate_rad_s, abs_tol=0.5e-6 + 1e-15)
    assert (back["Counter"], back["GyroOk"], back["EncoderOk"], back["EncoderSaturated"]) == (240, 1, 0, 1)


def test_dbc_refuses_values_outside_the_documented_range(db):
    msg = db.get_message_by_frame_id(0x101)
    with pytest.raises(cantools.database.EncodeError):
        msg.encode({"EncoderAngle": 2.0, "GyroRate": 0.0, "Counter": 1, "GyroOk": 1, "EncoderOk": 1,
                    "GyroSaturated": 0, "EncoderSaturated": 0})
