"""Sensor boards: cantools (from our DBC) decodes the virtual boards' frames; bad frames are counted
violations, not crashes; counter jumps and missing frames are reported per cycle; noise is seeded."""


import can
import cantools
import numpy as np
import pytest

from arssp_hil.drivers import files
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.model.base_motion import Still
from arssp_hil.model.plant import Plant, PlantParams
from arssp_hil.sim.can_rig import CanRig
from arssp_hil.sim.can_sensor_board import VirtualSensorBoard, boards_for

pytestmark = pytest.mark.usefixtures("no_can_threads_left")


def _quiet(profile):
    profile["sensors"] = {"gyro_noise_rad_s": 0.0, "gyro_bias_rad_s": 0.0, "encoder_noise_rad": 0.0}
    return profile


@pytest.fixture
def plant(can_profile):
    return Plant(PlantParams.from_profile(can_profile), Still(), theta0_rad=[0.1, -0.05, 0.3])


@pytest.fixture
def rig_bench(can_profile, plant):
    _quiet(can_profile)
    with CanRig(can_profile, plant) as rig, BenchCan(can_profile) as bench:
        bench.start()
        yield rig, bench


def run(bench, cycles, u_V=(0.0, 0.0, 0.0)):
    samples = []
    for _ in range(cycles):
        samples.append(bench.collect(bench.sync(), timeout_s=1.0))
        bench.send_voltages(u_V)
    return samples


def _raw_bus(profile):
    cfg = profile["devices"]["can"]["sensors"]
    return can.Bus(interface=cfg["interface"], channel=cfg["channel"])


def test_cantools_decodes_the_board_frames_to_the_plant_state_within_resolution(can_profile, rig_bench,
                                                                              plant):
    rig, bench = rig_bench
    db = cantools.database.load_file(str(files.path("sensor_boards.dbc")))
    with _raw_bus(can_profile) as spy:
        sample = run(bench, 1, u_V=(3.0, -3.0, 1.0))[0]
        sample = run(bench, 1)[0]
        frames = {}
        while len(frames) < 3:
            msg = spy.recv(timeout=1.0)
            assert msg is not None, "board frames did not reach an outside listener"
            if msg.arbitration_id in (0x101, 0x102, 0x103):
                frames[msg.arbitration_id] = db.decode_message(msg.arbitration_id, msg.data)
    assert [frames[0x101 + i]["Counter"] for i in range(3)] == [1, 1, 1]  # the first SYNC's frames
    truth_angle, truth_rate = plant.encoder_angles(), plant.gyro_mean_rates()   # gyro_output: mean
    np.testing.assert_allclose(sample.encoder_rad, truth_angle, atol=0.5e-8)
    np.testing.assert_allclose(sample.gyro_rad_s, truth_rate, atol=0.5e-6)
    assert sample.flags == () and sample.missing == ()


@pytest.mark.parametrize("output", ["mean", "sample"])
def test_the_board_reports_the_periods_mean_rate_or_the_rate_at_the_sync(can_profile, plant, output):
    """`sensors.gyro_output`: the mean over the period since the last SYNC, or the rate at the SYNC
    (drivers/README.md "Sensor board"); the frames accelerate, so the two differ."""
    _quiet(can_profile)["sensors"]["gyro_output"] = output
    with CanRig(can_profile, plant), BenchCan(can_profile) as bench:
        bench.start()
        samples = run(bench, 5, u_V=(3.0, -3.0, 1.0))
    mean, at_sync = plant.gyro_mean_rates(), plant.gyro_rates()
    assert np.abs(mean - at_sync).min() > 1e-4
    np.testing.assert_allclose(samples[-1].gyro_rad_s, mean if output == "mean" else at_sync, atol=0.5e-6)


def test_wrong_length_and_unknown_ids_are_counted_violations_and_the_cycle_still_completes(
        can_profile, rig_bench):
    rig, bench = rig_bench
    run(bench, 2)
    with _raw_bus(can_profile) as intruder:
        intruder.send(can.Message(arbitration_id=0x102, data=b"\x00" * 5, is_extended_id=False))
        intruder.send(can.Message(arbitration_id=0x333, data=b"\x01", is_extended_id=False))
        sample = run(bench, 1)[0]
    assert sample.missing == ()
    texts = [str(v) for v in bench.boards.violations]
    assert any("0x102 (pitch): 5 bytes, expected 8" in t for t in texts)
    assert any("unknown frame ID 0x333" in t for t in texts)
    assert bench.counters["violations"] == 2


def test_a_counter_jump_is_counted_and_flagged_after_the_missing_frame(rig_bench):
    rig, bench = rig_bench
    run(bench, 3)
    rig.inject_fault("roll", "counter-jump")
    missed = bench.collect(bench.sync(), timeout_s=0.3)
    bench.send_voltages((0.0, 0.0, 0.0))
    after = run(bench, 2)
    assert missed.missing == ("board:roll",)
    assert after[0].flags == ("board:roll:counter-jump",) and after[1].flags == ()
    assert bench.counters["counter_jumps"] == 1


def test_a_board_that_goes_silent_is_missing_within_the_cycle_deadline(rig_bench):
    rig, bench = rig_bench
    run(bench, 2)
    rig.inject_fault("azimuth", "board-mute")
    sample = bench.collect(bench.sync(), timeout_s=0.3)
    assert sample.missing == ("board:azimuth",)
    assert np.isnan(sample.encoder_rad[2]) and np.isfinite(sample.encoder_rad[:2]).all()
    assert bench.counters["missed_frames"] == 1


def test_status_bits_reach_the_bench_as_flags(rig_bench):
    rig, bench = rig_bench
    rig.inject_fault("pitch", "gyro-fault")
    assert run(bench, 1)[0].flags == ("board:pitch:gyro-fault",)


def _noisy_run(profile, seed, cycles=50):
    profile["sensors"] = {"gyro_noise_rad_s": 2e-5, "gyro_bias_rad_s": 1e-5, "encoder_noise_rad": 1e-6}
    plant = Plant(PlantParams.from_profile(profile), Still())
    with CanRig(profile, plant, seed=seed), BenchCan(profile) as bench:
        bench.start()
        samples = run(bench, cycles, u_V=(0.2, -0.1, 0.05))
    return np.array([s.gyro_rad_s for s in samples]), np.array([s.encoder_rad for s in samples]), plant


@pytest.mark.slow
def test_board_noise_is_repeatable_with_a_seed_and_has_the_profile_sigma(can_profile):
    gyro_a, enc_a, plant = _noisy_run(can_profile, seed=7)
    gyro_b, enc_b, _ = _noisy_run(can_profile, seed=7)
    gyro_c, _, _ = _noisy_run(can_profile, seed=8)
    assert np.array_equal(gyro_a, gyro_b) and np.array_equal(enc_a, enc_b)
    assert not np.array_equal(gyro_a, gyro_c)
    residual = gyro_a - gyro_c
    assert 1e-5 < residual.std() / np.sqrt(2) < 4e-5


def test_a_boards_noise_is_its_seeded_streams_draws_one_by_one_across_its_blocks(can_profile):
    """The board draws its noise a block at a time; what it measures is what one draw each (gyro,
    then encoder) from the stream seeded (seed, board id) gives, across block boundaries."""
    can_profile["sensors"] = {"gyro_noise_rad_s": 2e-5, "gyro_bias_rad_s": 1e-5, "encoder_noise_rad": 3e-6}
    board = boards_for(can_profile, seed=7)["pitch"]
    stream = np.random.default_rng([7, board.board_id])
    for k in range(2 * VirtualSensorBoard.NOISE_BLOCK + 3):
        angle_rad, rate_rad_s = 1e-3 * k, -2e-4 * k
        rate = rate_rad_s + 1e-5 + 2e-5 * stream.standard_normal()
        angle = angle_rad + 3e-6 * stream.standard_normal()
        (angle_raw, angle_sat), (rate_raw, rate_sat) = (board._quantize(angle, board._angle),
                                                       board._quantize(rate, board._rate))
        assert board.measure(angle_rad, rate_rad_s) == (angle_raw, rate_raw, angle_sat, rate_sat)


def test_each_board_answers_the_identity_request_from_the_dbc(rig_bench):
    rig, bench = rig_bench
    ids = bench.identities()["sensor_boards"]
    for axis, board_id in (("roll", 1), ("pitch", 2), ("azimuth", 3)):
        assert ids[axis] == {"board_id": board_id, "serial": rig.boards[axis].TWIN_SERIAL_BASE + board_id,
                             "product_code": 1, "hardware_revision": 1, "firmware": "0.1"}


def test_a_board_that_does_not_answer_its_identity_is_reported_not_raised(rig_bench):
    rig, bench = rig_bench
    bench.boards.IDENTITY_TIMEOUT_S = 0.2
    rig.inject_fault("pitch", "board-mute")
    ids = bench.boards.identities()
    assert ids["pitch"] == {"board_id": 2, "error": "no identity answer within 0.2 s"}
    assert ids["roll"]["serial"] == rig.boards["roll"].TWIN_SERIAL_BASE + 1
