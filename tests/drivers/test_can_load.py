"""Bus load from the profile: the two default channels pass, one shared channel is refused."""

import copy

import pytest

from arssp_hil.drivers.can_load import check_bus_load, frame_bits
from arssp_hil.errors import ProfileError
from arssp_hil.profile import load_profile


@pytest.fixture
def sim():
    return copy.deepcopy(load_profile("sim").data)


def test_worst_case_frame_lengths_match_the_textbook_values():
    assert frame_bits(8) == 135 and frame_bits(0) == 55


def test_default_profile_loads_both_channels_below_80_percent(sim):
    loads = check_bus_load(sim)
    print(f"bus load: {loads}")
    assert set(loads) == {"actuators", "sensors"}
    assert 0.5 < loads["actuators"] < 0.8 and 0.3 < loads["sensors"] < 0.8


def test_one_shared_channel_at_1_khz_is_refused_with_the_computed_load(sim):
    sim["devices"]["can"]["sensors"] = dict(sim["devices"]["can"]["actuators"])
    with pytest.raises(ProfileError, match=r"devices\.can\.actuators\+sensors: bus load 1[0-9]{2}%"):
        check_bus_load(sim)


def test_a_shared_channel_passes_at_a_slower_control_period(sim):
    sim["devices"]["can"]["sensors"] = dict(sim["devices"]["can"]["actuators"])
    sim["sample_time_s"] = 0.002
    loads = check_bus_load(sim)
    assert loads["actuators"] == loads["sensors"] < 0.8


def test_a_board_id_without_a_dbc_frame_is_a_profile_error(sim):
    sim["devices"]["sensor_boards"]["board_ids"]["pitch"] = 9
    with pytest.raises(ProfileError, match="board_ids: board 9 has no frame 0x109"):
        check_bus_load(sim)
