"""BenchCan + CanRig in lockstep: the virtual stack reproduces the bare plant step for step, is
repeatable, records a CAN log that can.LogReader reads back whole, and closes everything."""

import copy
import time

import can
import numpy as np
import pytest

from arssp_hil import AXES
from arssp_hil.control.nominal import axis_nominals
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.errors import ProfileError, SafetyTrip, UsageError
from arssp_hil.profile import load_profile
from arssp_hil.model.base_motion import Still
from arssp_hil.model.plant import Plant, PlantParams
from arssp_hil.sim.can_rig import CanRig

pytestmark = pytest.mark.usefixtures("no_can_threads_left")


def _voltages(k):
    return np.array([2.0 * np.sin(0.02 * k), -1.5 * np.cos(0.03 * k), 0.7])


def _stack_run(profile, cycles, log_path=None):
    plant = Plant(PlantParams.from_profile(profile), Still())
    with CanRig(profile, plant), BenchCan(profile, log_path=log_path) as bench:
        bench.start()
        samples = []
        t0 = time.perf_counter()
        for k in range(cycles):
            samples.append(bench.collect(bench.sync(), timeout_s=1.0))
            bench.send_voltages(_voltages(k))
        wall_s = time.perf_counter() - t0
        bench.safe_stop()
        counters = bench.counters
    return samples, counters, wall_s


@pytest.fixture
def quiet(can_profile):
    can_profile["sensors"] = {"gyro_noise_rad_s": 0.0, "gyro_bias_rad_s": 0.0, "encoder_noise_rad": 0.0}
    return can_profile


def test_the_virtual_stack_matches_the_bare_plant_step_for_step(quiet):
    cycles = 300
    samples, counters, wall_s = _stack_run(quiet, cycles)
    print(f"\n[{quiet['devices']['can']['actuators']['interface']}] BenchCan+CanRig lockstep: "
          f"{cycles / wall_s:.0f} cycles/s ({cycles / wall_s * quiet['sample_time_s']:.2f}x real time)")
    bare = Plant(PlantParams.from_profile(quiet), Still())
    u = np.zeros(3)                        # nothing commanded before the first SYNC
    for k, sample in enumerate(samples):
        bare.step(u)                       # SYNC k+1 applies the voltage sent after cycle k
        assert sample.missing == () and sample.flags == ()
        np.testing.assert_allclose(sample.encoder_rad, bare.encoder_angles(), atol=0.5e-8, rtol=0)
        np.testing.assert_allclose(sample.gyro_rad_s, bare.gyro_mean_rates(), atol=0.5e-6, rtol=0)
        np.testing.assert_allclose(sample.current_A, bare.current_A, atol=0.5e-3, rtol=0)
        u = np.round(_voltages(k) * 1000.0) / 1000.0    # RPDO carries millivolts
    assert counters["missed_cycles"] == counters["violations"] == counters["stale_frames"] == 0


@pytest.mark.slow
def test_two_runs_with_noise_are_identical(can_profile):
    first, _, _ = _stack_run(copy.deepcopy(can_profile), 100)
    second, _, _ = _stack_run(copy.deepcopy(can_profile), 100)
    assert all(np.array_equal(a.gyro_rad_s, b.gyro_rad_s) and np.array_equal(a.encoder_rad, b.encoder_rad)
               for a, b in zip(first, second))


def test_the_can_log_reads_back_with_every_frame_sent_and_received(quiet, tmp_path):
    path = tmp_path / "can.log"
    _, counters, _ = _stack_run(quiet, 120, log_path=path)
    frames = list(can.LogReader(path))
    assert len(frames) == counters["frames_rx"] + counters["frames_tx"]
    sent = [f for f in frames if not f.is_rx]
    syncs = [f for f in sent if f.arbitration_id == 0x80]
    assert len(syncs) == 2 * 120                               # both channels
    assert [f.data[0] for f in syncs[::2]][:3] == [1, 2, 3]    # SYNC counter
    # bench heartbeat: before NMT start, before each drive's enable, after the last, at cycle 100
    assert sum(f.arbitration_id == 0x77F for f in sent) == 6
    received_ids = {f.arbitration_id for f in frames if f.is_rx}
    assert {0x181, 0x182, 0x183, 0x101, 0x102, 0x103} <= received_ids


def test_one_shared_channel_works_where_the_load_allows_it(quiet):
    quiet["sample_time_s"] = 0.002
    quiet["devices"]["can"]["sensors"] = dict(quiet["devices"]["can"]["actuators"])
    samples, counters, _ = _stack_run(quiet, 50)
    assert all(s.missing == () for s in samples)
    assert counters["violations"] == 0


def test_a_profile_over_the_bus_load_is_refused_before_opening_anything(quiet):
    quiet["devices"]["can"]["sensors"] = dict(quiet["devices"]["can"]["actuators"])
    with pytest.raises(ProfileError, match="bus load"):
        BenchCan(quiet)


def test_bad_calls_are_typed_errors(quiet):
    plant = Plant(PlantParams.from_profile(quiet), Still())
    with CanRig(quiet, plant), BenchCan(quiet) as bench:
        bench.start()
        cycle = bench.sync()
        with pytest.raises(UsageError, match=f"collect\\({cycle + 1}\\): the current cycle is {cycle}"):
            bench.collect(cycle + 1)
        bench.collect(cycle, timeout_s=1.0)
        with pytest.raises(SafetyTrip, match="not three finite numbers"):
            bench.send_voltages([0.0, float("nan"), 0.0])


def test_bad_csp_calls_are_typed_errors(quiet):
    with pytest.raises(UsageError, match=r"csp_axes: unknown axes \['yaw'\]"):
        BenchCan(quiet, csp_axes=("roll", "yaw"))
    plant = Plant(PlantParams.from_profile(quiet), Still())
    with CanRig(quiet, plant), BenchCan(quiet, csp_axes=("roll", "azimuth")) as bench:
        bench.start()
        bench.collect(bench.sync(), timeout_s=1.0)
        with pytest.raises(UsageError, match="roll, azimuth run in CSP: pass targets"):
            bench.send_voltages([0.0, 1.0, 0.0])
        with pytest.raises(SafetyTrip, match="not finite for roll, azimuth"):
            bench.send_voltages([0.0, 1.0, 0.0], targets=([0.0, 0.0, float("nan")], [0.0] * 3))
        with pytest.raises(SafetyTrip, match=r"node 1 \(roll\): CSP target 3000.0 rad.*INTEGER32"):
            bench.send_voltages([0.0, 1.0, 0.0], targets=([3000.0, 0.0, 0.0], [0.0] * 3))
        bench.send_voltages([0.0, 1.0, 0.0], targets=([0.0, float("nan"), 0.0], [0.0] * 3))  # pitch: unused


def test_the_bus_load_counts_the_pdos_of_each_axis_s_mode(quiet):
    voltage = BenchCan(quiet).loads["actuators"]
    two_csp = BenchCan(quiet, csp_axes=("roll", "azimuth")).loads["actuators"]
    quiet["devices"]["amplifiers"]["mode"] = "cst"
    cst = BenchCan(quiet, motors=axis_nominals(quiet)).loads["actuators"]
    assert cst < voltage < two_csp < 0.8       # RPDO1 of 4, 6 and 8 bytes
    with pytest.raises(ProfileError, match=r"devices\.can\.actuators: bus load 82%.*lengthen sample_time_s"):
        BenchCan(quiet, csp_axes=AXES)


def test_cst_axes_refuse_a_bench_without_the_callers_motor_constants(quiet):
    quiet["devices"]["amplifiers"]["mode"] = "cst"
    with pytest.raises(TypeError, match=r"roll, pitch, azimuth run in CST: pass motors="):
        BenchCan(quiet)
    with pytest.raises(TypeError, match=r"BenchCan: pitch, azimuth run in CST"):
        BenchCan(quiet, csp_axes=("roll",))


def test_the_amplifier_mode_is_validated_with_one_message_naming_the_field():
    assert load_profile("sim").data["devices"]["amplifiers"]["mode"] == "voltage"
    assert load_profile("sim", ["devices.amplifiers.mode=cst"]).data["devices"]["amplifiers"]["mode"] == "cst"
    with pytest.raises(ProfileError) as err:
        load_profile("sim", ["devices.amplifiers.mode=csp"])
    assert err.value.problems == ["devices.amplifiers.mode: unknown value 'csp'; expected one of voltage, cst"]
