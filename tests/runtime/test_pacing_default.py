"""The default pacing follows the devices' clock (`devices.clock`), and the pacer's record keeps
the measured period's mean, standard deviation and max."""

import pytest

from arssp_hil.errors import ProfileError
from arssp_hil.profile import load_profile
from arssp_hil.runtime.pacing import JitterStats, default_pacing, devices_clock


@pytest.mark.parametrize("profile, sets, bare, pacing", [
    ("sim", [], False, "lockstep"),
    ("sim", [], True, "lockstep"),
    ("vcan", [], False, "realtime"),
    ("lab", [], False, "realtime"),
    ("vcan", ["devices.clock=sync"], False, "lockstep"),
    ("vcan", [], True, "lockstep"),
])
def test_default_pacing(profile, sets, bare, pacing):
    assert default_pacing(load_profile(profile, sets).data, bare) == pacing


def test_devices_clock_is_wall_unless_declared_and_checked():
    assert devices_clock(load_profile("lab").data) == "wall"
    with pytest.raises(ProfileError, match="devices.clock: unknown value 'lockstep'"):
        load_profile("vcan", ["devices.clock=lockstep"])


def test_period_statistics():
    stats = JitterStats(0.001)
    for t in (0.0, 0.001, 0.003, 0.004):
        stats.stamp(t)
    d = stats.as_dict(0)
    assert d["period_mean_s"] == pytest.approx(0.004 / 3)
    assert d["period_max_s"] == pytest.approx(0.002)
    assert d["period_std_s"] == pytest.approx((((0.001 - 0.004 / 3) ** 2 * 2 + (0.002 - 0.004 / 3) ** 2) / 3) ** 0.5)
    assert JitterStats(None).as_dict(0)["period_std_s"] is None
