"""The still-base decision with a real table's hold jitter (docs/control.md "Pointing
drift"): the turntable twin's reported angle dithers at rest by ±1 count, as a real encoder's does;
the base counts as still when no axis reports moving at either end of a poll interval and the
reported angles changed by at most `devices.turntable.still_tolerance_arcsec`. Exact equality
(the rule before) never fires on such a table, and a gyro bias then drifts the boresight again."""

import numpy as np
import pytest

from arssp_hil.drivers.serial_turntable import TurntableDriver
from arssp_hil.errors import ProfileError
from arssp_hil.profile import load_profile
from arssp_hil.runtime import session, still_base
from arssp_hil.runtime.still_base import StillBase
from arssp_hil.sim.serial_turntable import TurntableTwin
from arssp_hil.units import arcsec_to_rad, deg_to_rad
from conftest import run_cli as run

POLL = still_base.INSTRUMENT_POLL_CYCLES
COUNT_RAD = arcsec_to_rad(0.15)  # sim.yaml's hold jitter: one count of a 23-bit encoder


@pytest.fixture
def table():
    twin = TurntableTwin(seed=5, dither_rad=COUNT_RAD)
    driver = TurntableDriver(twin.slave_path, timeout_s=0.5, retries=1)
    driver.interlock("close")
    yield twin, driver
    driver.close()
    twin.close()


def _poll(twin, driver, still, seconds):
    """Advance the twin in 1 ms periods, the session's poll every POLL periods: each poll's decision
    (the first of a fresh `still` is False) and each interval's largest angle change."""
    decisions, changes, last = [], [], None
    for k in range(round(seconds / 1e-3)):
        if k % POLL == 0:
            angles = (driver.read_position("roll"), driver.read_position("pitch"))
            moving = any(driver.read_status(axis)["moving"] for axis in ("roll", "pitch"))
            decisions.append(still.report(angles, moving))
            if last is not None:
                changes.append(max(abs(a - b) for a, b in zip(angles, last)))
            last = angles
        twin.advance(1e-3)
    return decisions, np.array(changes)


def test_a_table_at_rest_is_still_despite_its_hold_jitter_which_exact_equality_is_not(table):
    twin, driver = table
    decisions, changes = _poll(twin, driver, StillBase.from_profile(load_profile("sim").data), 2.0)
    assert decisions[0] is False and all(decisions[1:]) and len(decisions) == 40
    assert 0 < changes.max() <= 2 * COUNT_RAD + deg_to_rad(1e-6)  # ±1 count, to the reply's 1e-6°
    exact, _ = _poll(twin, driver, StillBase(0.0), 2.0)   # the rule before: equal readings
    assert sum(exact) < len(exact) / 4                    # (equal: 1/3 per axis, both axes 1/9)


def test_the_dither_is_the_seeds_not_the_readers():
    """Drawn once per period from the seed: two twins read at different moments report the same
    angle in every period both read; the table top itself does not jitter."""
    readings = []
    for every in (1, 7):
        with TurntableTwin(seed=9, dither_rad=COUNT_RAD) as twin:
            top = twin.motion()[0][1]
            angles = {}
            for k in range(700):
                twin.advance(1e-3)
                if k % every == 0:
                    angles[k] = twin.encoder_angles_rad()["pitch"]
                assert twin.motion()[0][1] == top
            readings.append(angles)
    common = readings[1].keys()
    assert [readings[0][k] for k in common] == [readings[1][k] for k in common]
    assert set(np.round(np.array(list(readings[0].values())) / COUNT_RAD).astype(int)) == {-1, 0, 1}


def test_the_slowest_rate_is_never_taken_for_rest_by_its_angles_or_its_moving_flag(table):
    twin, driver = table
    driver.set_mode("pitch", "RATE")
    driver.set_rate("pitch", deg_to_rad(0.01))       # 1.8″ per poll, the table's minimum rate
    twin.advance(0.1)                                # at that rate already
    for tolerance_arcsec in (1.0, 5.0):              # the profile's; one the angles alone cannot tell
        decisions, changes = _poll(twin, driver, StillBase(arcsec_to_rad(tolerance_arcsec)), 1.0)
        assert not any(decisions), tolerance_arcsec
    assert changes.min() < arcsec_to_rad(5.0)


def test_a_sine_turning_point_is_not_taken_for_rest(table):
    """At a sine's turning points the angle changes by less than the tolerance over a poll while the
    table moves (0.1 Hz, 0.2°: 23″ a poll at most, under 1″ near each peak): its status says so."""
    twin, driver = table
    driver.set_mode("pitch", "SINE")
    driver.set_sine("pitch", deg_to_rad(0.2), 0.1)
    still = StillBase.from_profile(load_profile("sim").data)
    decisions, changes = _poll(twin, driver, still, 10.0)
    assert (changes <= still.tolerance_rad).sum() >= 2   # the angles alone would call these still
    assert not any(decisions)


def test_a_move_between_two_polls_is_not_taken_for_rest(table):
    """Both ends at rest, the status says not moving; the angles say it moved."""
    twin, driver = table
    driver.set_mode("pitch", "POS")
    still = StillBase.from_profile(load_profile("sim").data)
    _poll(twin, driver, still, 0.1)
    driver.move_to("pitch", arcsec_to_rad(20.0))     # 20″: done in ~25 ms at 150°/s²
    decisions, _ = _poll(twin, driver, still, 0.2)
    assert decisions == [True, False, True, True]  # still before the command, then the 20″ move


@pytest.mark.parametrize("value, message", [
    ("-0.5", "devices.turntable.still_tolerance_arcsec: expected a number in [0, inf], got -0.5"),
    ("fine", "devices.turntable.still_tolerance_arcsec: expected a number, got 'fine'"),
    ("1.8", "devices.turntable.still_tolerance_arcsec: must be below 1.8″, the angle the turntable's slowest "
            "rate (0.01°/s) covers in one instrument poll (50 ms)")])
def test_a_tolerance_that_could_not_tell_motion_from_rest_is_refused(tmp_path, capsys, value, message):
    code = run_main(tmp_path, "--set", f"devices.turntable.still_tolerance_arcsec={value}")
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


def test_the_tolerance_is_held_to_the_poll_that_a_faster_loop_makes_shorter():
    """The poll is 50 periods: at 2 kHz 25 ms, in which the slowest rate covers 0.9″ — under 1″."""
    with pytest.raises(ProfileError, match=r"still_tolerance_arcsec: must be below 0\.9″.*\(25 ms\)"):
        load_profile("sim", ["sample_time_s=0.0005"])
    assert load_profile("sim", ["sample_time_s=0.0005", "devices.turntable.still_tolerance_arcsec=0.8"])


@pytest.mark.parametrize("value", ["-0.1", "16"])
def test_a_dither_beyond_the_tables_class_is_refused(tmp_path, capsys, value):
    assert run_main(tmp_path, "--set", f"sensors.turntable_dither_arcsec={value}") == 2
    assert "sensors.turntable_dither_arcsec: expected a number in [0" in capsys.readouterr().err


def run_main(tmp_path, *args):
    from arssp_hil.cli import main

    return main(["run", "pointing-accuracy", "--bare", "--quiet", "--out", str(tmp_path / "r"), *args])


DRIFT = ["pointing-accuracy", "--bare", "--decoupling", "on", "--set", "protocols.pointing-accuracy.axes=[pitch]",
         "--set", "protocols.pointing-accuracy.beta_deg=[-1,1]",
         "--fault", "gyro-bias-step:at_s=0.3,axis=pitch,bias_rad_s=1e-3"]


def test_a_gyro_bias_step_does_not_drift_the_boresight_on_a_jittering_table(tmp_path):
    """sim's twin dithers ±1 count at rest; with the tolerance the estimator still learns the bias
    (steps within 1″), with exact equality — the rule before — the boresight drifts ~200″/s again."""
    assert load_profile("sim").data["sensors"]["turntable_dither_arcsec"] > 0
    _, record = run(tmp_path, "tolerance", *DRIFT)
    errors = [s["error_arcsec"] for s in record["variants"][0]["steps"]]
    assert record["exit_code"] == 0 and len(errors) == 2 and all(abs(e) < 1.0 for e in errors), errors
    _, exact = run(tmp_path, "exact", *DRIFT, "--set", "devices.turntable.still_tolerance_arcsec=0")
    assert all(abs(s["error_arcsec"]) > 50.0 for s in exact["variants"][0]["steps"])


SLOW_MOVE = ["pointing-accuracy", "--bare", "--decoupling", "on", "--set", "protocols.pointing-accuracy.axes=[pitch]",
             "--set", "protocols.pointing-accuracy.beta_deg=[0.01]",
             "--set", "protocols.pointing-accuracy.move_rate_deg_s=0.01"]


@pytest.mark.parametrize("tolerance_arcsec", [1.0, 5.0])
def test_a_slow_base_move_is_not_taken_for_rest(tmp_path, monkeypatch, tolerance_arcsec):
    """The table creeps 36″ at its minimum rate, 1.8″ a poll. Taken for rest, the correction would make
    the camera follow the base (measured: 35.6″ off after the move); judged moving — by its angles
    (1″) or, with a tolerance the angles cannot beat (5″, past the profile's bound), by its moving
    flag — the platform holds the boresight in inertial space."""
    monkeypatch.setattr(session.StillBase, "from_profile",
                        classmethod(lambda cls, data: cls(arcsec_to_rad(tolerance_arcsec))))
    _, record = run(tmp_path, "slow", *SLOW_MOVE)
    (step,) = record["variants"][0]["steps"]
    assert record["exit_code"] == 0 and abs(step["error_arcsec"]) < 1.0 and step["dynamic_peak_arcsec"] < 3.0, step
