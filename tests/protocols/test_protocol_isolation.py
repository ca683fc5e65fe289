"""`run isolation`: turntable sines over frequency, the boresight residual against the base motion in dB
on the bare model and the in-process bench, with short configurations."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from arssp_hil.cli import main
from arssp_hil.protocols import isolation, metrics
from arssp_hil.protocols.isolation import check_frequencies, max_frequency_hz
from arssp_hil.drivers.serial_tables import TurntableTable
from arssp_hil.protocols.isolation_record import IsolationPoint
from arssp_hil.runtime.record_json import from_json, read_record, to_json
from arssp_hil.units import deg_to_rad
from conftest import run_cli as run

SHORT = ["--set", "protocols.isolation.frequencies_hz=[0.5, 2.0]", "--set", "protocols.isolation.cycles_per_point=2"]
AMPLITUDE_RAD = deg_to_rad(0.2)


def _points(variant, axis):
    return sorted((p for p in variant["isolation"] if p["axis"] == axis), key=lambda p: p["frequency_hz"])


def test_sine_amplitude_fits_the_known_frequency_beside_offset_drift_and_noise():
    t = np.arange(0.0, 2.0, 0.04)  # the autocollimator's 25 Hz, two periods at 1 Hz
    rng = np.random.default_rng(1)
    y = 3e-5 * np.sin(2 * np.pi * t + 0.7) + 1e-4 + 2e-5 * t + 1e-7 * rng.standard_normal(t.size)
    assert metrics.sine_amplitude(t, y, 1.0) == pytest.approx(3e-5, rel=0.01)
    assert metrics.sine_amplitude(t, y, 3.0) < 3e-6  # not the 1 Hz sine (a little leaks through the drift term)
    assert math.isnan(metrics.sine_amplitude(t[:4], y[:4], 1.0))


def test_the_turntable_limits_set_the_highest_frequency():
    limits = TurntableTable().limits  # 150°/s²: ~4 Hz at 0.2°, ~2 Hz at 1°
    assert max_frequency_hz(deg_to_rad(0.2), limits)[0] == pytest.approx(4.36, abs=0.01)
    assert max_frequency_hz(deg_to_rad(1.0), limits)[0] == pytest.approx(1.95, abs=0.01)
    assert "acceleration" in max_frequency_hz(deg_to_rad(1.0), limits)[1]
    slow = {**limits, "max_rate_deg_s": 1.0}  # a table whose rate binds first: 1°/s at 1° is 0.16 Hz
    assert max_frequency_hz(deg_to_rad(1.0), slow) == (pytest.approx(1 / (2 * math.pi)), "max rate 1°/s")
    check_frequencies({"amplitude_deg": 1.0, "frequencies_hz": [0.1, 1.9]}, limits)


@pytest.fixture(scope="module")
def bare_run(tmp_path_factory):
    return run(tmp_path_factory.mktemp("isolation"), "bare", "isolation", "--bare", "--decoupling", "on", *SHORT)


def test_isolation_on_the_bare_model(bare_run):
    out, record = bare_run
    assert record["exit_code"] == 0 and record["backend"] == "bare"
    (variant,) = record["variants"]
    for axis in ("pitch", "roll"):
        low, high = _points(variant, axis)
        assert [low["frequency_hz"], high["frequency_hz"]] == [0.5, 2.0]
        for p in (low, high):  # the table drives the amplitude asked for; the platform holds the boresight
            assert p["base_amplitude_rad"] == pytest.approx(AMPLITUDE_RAD, rel=0.02)
            assert p["attenuation_db"] == pytest.approx(20 * math.log10(p["base_amplitude_rad"]
                                                                        / p["residual_amplitude_rad"]))
            assert p["attenuation_db"] > 30.0  # the residual over 30 dB below the base motion
        # (not "isolation falls with frequency" here: decoupled, both residuals are the sensors' noise,
        # 0.06–0.09″ — measured pitch 0.5 Hz 4.4e-7 rad, 2 Hz 3.0e-7 rad; the compare test checks it off)
    names = {m["name"] for m in variant["measurements"]}
    assert names == {f"{a}_attenuation_{f}hz_db" for a in ("pitch", "roll") for f in ("0.5", "2")} | {
        "pitch_attenuation_worst_db", "roll_attenuation_worst_db"}
    worst = {m["name"]: m["value"] for m in variant["measurements"]}["pitch_attenuation_worst_db"]
    assert worst == min(p["attenuation_db"] for p in _points(variant, "pitch"))
    assert all(isolation.protocol.declares(n) for n in names)
    assert (out / "plots" / "isolation_pitch.png").is_file() and (out / "plots" / "isolation_roll.png").is_file()
    assert "Isolation — smc-cmac, decoupling on" in (out / "report.md").read_text()


@pytest.mark.slow
def test_isolation_compare_in_process_and_the_record_round_trips(tmp_path):
    out, record = run(tmp_path, "cmp", "isolation", "--decoupling", "compare", *SHORT,
                      "--set", "protocols.isolation.axes=[roll]")
    assert record["backend"] == "virtual" and record["exit_code"] == 0
    off, on = record["variants"]
    assert [off["decoupling"], on["decoupling"]] == [False, True]
    for variant in (off, on):
        assert [p["axis"] for p in variant["isolation"]] == ["roll", "roll"]
        assert all(p["attenuation_db"] > 30.0 for p in variant["isolation"])
    low, high = off["isolation"]                  # undecoupled, attenuation falls with frequency
    assert high["residual_amplitude_rad"] > low["residual_amplitude_rad"]
    assert on["isolation"][1]["attenuation_db"] > off["isolation"][1]["attenuation_db"] + 10.0  # 2 Hz: decoupling gains
    typed = read_record(out)
    point = typed.variants[1].isolation[0]
    assert isinstance(point, IsolationPoint) and point.frequency_hz == 0.5
    assert from_json(to_json(typed)) == typed
    assert (out / "plots" / "isolation_roll.png").is_file() and not (out / "plots" / "isolation_pitch.png").exists()
    # the off→on comparison is the report's side-by-side table, said once, not again as notes
    assert not any("decoupling off" in n for n in record["notes"])
    result = (out / "report.md").read_text().split("## Result", 1)[1].split("\n## ", 1)[0]
    assert "| measurement | off | on | unit | change |" in result and "| roll_attenuation_2hz_db |" in result
    # the bare model is the same bench: the same run on it measures the same (within 1e-6, as
    # tests/protocols/test_bare_vs_stack.py states; measured identical). Not against the module's bare run of
    # both axes: there roll's sines follow pitch's, and at -58…-82 dB the residual (0.06–0.9″) is at
    # the gyro noise's level, so the later noise stream moves it by ±4 dB (measured 0.5 Hz: −77.8 dB
    # after pitch, −82.0 dB alone, on the continuous turntable twin)
    _, bare = run(tmp_path, "bare-roll", "isolation", "--bare", "--decoupling", "on", *SHORT,
                  "--set", "protocols.isolation.axes=[roll]")
    for full, alone in zip(on["isolation"], bare["variants"][0]["isolation"], strict=True):
        assert full["attenuation_db"] == pytest.approx(alone["attenuation_db"], rel=1e-6)
        assert full["residual_amplitude_rad"] == pytest.approx(alone["residual_amplitude_rad"], rel=1e-6)


def test_band_limits_fail_the_run(tmp_path):
    bands = ("protocols.isolation.limits=[{band_hz: [0.0, 1.0], limits: {pitch_attenuation_db: [30, 200]}},"
             " {band_hz: [1.0, 5.0], limits: {pitch_attenuation_db: [80, 200]}}]")
    out, record = run(tmp_path, "lim", "isolation", "--bare", "--decoupling", "on", *SHORT,
                      "--set", "protocols.isolation.axes=[pitch]", "--set", bands)
    assert record["exit_code"] == 1 and not record["passed"]
    by_name = {m["name"]: m for m in record["measurements"]}
    assert by_name["pitch_attenuation_0.5hz_db"]["passed"] and by_name["pitch_attenuation_0.5hz_db"]["low"] == 30
    assert not by_name["pitch_attenuation_2hz_db"]["passed"] and by_name["pitch_attenuation_2hz_db"]["low"] == 80
    failures = [c.get("name") for c in ET.parse(out / "junit.xml").iter("testcase") if c.find("failure") is not None]
    assert failures == ["pitch_attenuation_2hz_db"]


@pytest.mark.parametrize("setting, message", [
    ("protocols.isolation.frequencies_hz=[1.0, 5.0]",
     "protocols.isolation.frequencies_hz: 5 Hz beyond the turntable's max acceleration 150°/s² at amplitude 0.2°"),
    ("protocols.isolation.amplitude_deg=1.0",
     "protocols.isolation.frequencies_hz: 2 Hz, 4 Hz beyond the turntable's max acceleration 150°/s² at amplitude 1°"),
    ("protocols.isolation.cycles=3", "protocols.isolation.cycles: unknown key"),
    ("protocols.isolation.amplitude_deg=12", "12° is beyond what the platform's pitch axis can compensate"),
    ("protocols.isolation.frequencies_hz=[1.0, 1.0]", "protocols.isolation.frequencies_hz: each frequency once"),
    ("protocols.isolation.frequencies_hz=[2.0, 1.0]", "protocols.isolation.frequencies_hz: expected increasing"),
    ("protocols.isolation.frequencies_hz=[0.001]", "protocols.isolation: 6000 s of sines"),
    ("protocols.isolation.limits=[{band_hz: [0, 1], limits: {pich_attenuation_db: [30, 200]}}]",
     "protocols.isolation.limits[0].limits.pich_attenuation_db: isolation takes no band limit of that name"),
    ("protocols.isolation.limits=[{band_hz: [0, 1], limits: {pitch_isolation_db: [-200, -30]}}]",
     "protocols.isolation.limits[0].limits.pitch_isolation_db: isolation takes no band limit of that name"),
    ("protocols.isolation.limits=[{band_hz: [0, 2], limits: {}}, {band_hz: [1, 3], limits: {}}]",
     "protocols.isolation.limits: frequency bands overlap"),
])
def test_bad_isolation_settings_are_refused(tmp_path, capsys, setting, message):
    code = main(["run", "isolation", "--bare", "--quiet", "--out", str(tmp_path / "r"), "--set", setting])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert message in err
    assert not (tmp_path / "r").exists()  # refused before the run directory is made


def test_a_cut_off_run_is_judged_on_the_axes_whose_points_all_completed(tmp_path, capsys):
    from arssp_hil.report.record import load_run
    from arssp_hil.protocols.isolation_record import IsolationBand, IsolationPlan, IsolationRecord, IsolationVariant
    from arssp_hil.runtime.record_json import write_record

    def point(axis, f, db):
        return IsolationPoint(axis, f, AMPLITUDE_RAD, AMPLITUDE_RAD * 10 ** (-db / 20), db)
    variant = IsolationVariant(label="smc-cmac, decoupling on", slug="smc-cmac-decoupling-on", controller="smc-cmac",
                               decoupling=True, isolation=[point("pitch", 0.5, 55.0), point("pitch", 2.0, 35.0),
                                                           point("roll", 0.5, 54.0)])  # roll's 2 Hz never ran
    plan = IsolationPlan(["pitch", "roll"], [0.5, 2.0], [IsolationBand((0.0, 1.0), {"pitch_attenuation_db": (50.0, 100.0)}),
                                                         IsolationBand((1.0, 5.0), {"pitch_attenuation_db": (40.0, 100.0)})])
    record = IsolationRecord(protocol="isolation", started="2026-01-01T00:00:00Z", exit_code=3, variants=[variant],
                             isolation_plan=plan)
    write_record(tmp_path, record)
    assert read_record(tmp_path) == record
    run = load_run(tmp_path)
    assert [(m.name, m.passed) for m in run.rebuilt] == [
        ("pitch_attenuation_0.5hz_db", True), ("pitch_attenuation_2hz_db", False), ("pitch_attenuation_worst_db", True)]
    assert main(["report", str(tmp_path)]) == 3
    capsys.readouterr()
    banner = next(line for line in (tmp_path / "report.md").read_text().splitlines() if line.startswith("> **"))
    assert "3 frequency points completed" in banner and "pitch_attenuation_2hz_db" in banner


def test_a_schema_3_record_reads_its_isolation_as_attenuation(tmp_path):
    """An older record's `isolation_db` (residual / base, negative) and its band limits read converted."""
    import json

    from arssp_hil.protocols.isolation_record import IsolationBand, IsolationPlan, IsolationRecord, IsolationVariant

    variant = IsolationVariant(label="v", slug="v", controller="smc-cmac", decoupling=True,
                               isolation=[IsolationPoint("pitch", 0.5, AMPLITUDE_RAD, AMPLITUDE_RAD * 1e-4, 80.0)])
    plan = IsolationPlan(["pitch"], [0.5], [IsolationBand((0.0, 1.0), {"pitch_attenuation_db": (50.0, 140.0)})])
    raw = json.loads(to_json(IsolationRecord(protocol="isolation", variants=[variant], isolation_plan=plan)))
    raw["schema_version"] = 3
    point = raw["variants"][0]["isolation"][0]
    point["isolation_db"] = -point.pop("attenuation_db")
    raw["isolation_plan"]["bands"][0]["limits"] = {"pitch_isolation_db": [-140.0, -50.0]}
    (tmp_path / "record.json").write_text(json.dumps(raw))
    old = read_record(tmp_path)
    assert old.variants[0].isolation[0].attenuation_db == 80.0
    assert old.isolation_plan.bands[0].limits == {"pitch_attenuation_db": (50.0, 140.0)}
