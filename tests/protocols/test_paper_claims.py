"""paper-sim's claims: the coupling-induced error from counterfactual runs, judged
at friction scales, each claim a measurement with limits that can fail the run and a junit testcase."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from arssp_hil.cli import main
from arssp_hil.control.knowledge import controller_model
from arssp_hil.profile import load_profile
from arssp_hil.protocols import paper_claims, paper_sim
from arssp_hil.report import render
from arssp_hil.protocols.paper_sim_record import Claim, ClaimAnalysis
from arssp_hil.runtime.record import Measurement
from arssp_hil.runtime.record_json import from_json, to_json
from arssp_hil.runtime.recorder import CYCLE_COLUMNS, CycleRecorder, read_cycles
from conftest import run_cli as run

# the roll step (0.5–0.55 s) is the coupling; the pitch step at 0.25 s has settled by 0.45 s
SHORT = ["--bare", "--set", "protocols.paper-sim.duration_s=0.8",
         "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.8]"]
ONE_SCALE = ["--set", "protocols.paper-sim.claims.friction_scales=[0]"]
SLUGS = ("cmac-pid-decoupling-off", "cmac-pid-decoupling-on", "smc-cmac-decoupling-on")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """The default bare paper-sim (2 s: the roll step and the yaw sine) with its three variants,
    claims at friction ×0 and ×1. (The roll step alone moves pitch by less than the sensors' noise
    and quantization, which the bare model has as the boards do: too little to judge a claim by.)"""
    return run(tmp_path_factory.mktemp("claims"), "run", "paper-sim", "--bare",
               "--set", "protocols.paper-sim.claims.friction_scales=[0,1]")


def test_each_claim_is_judged_at_each_friction_scale_with_its_measurement(short_run):
    out, record = short_run
    claims = record["claims"]
    assert [(c["friction_scale"], c["measurement"]["name"]) for c in claims] == [
        (s, f"{name}@friction_{s:g}") for s in (0.0, 1.0) for name in paper_claims.CLAIM_TEXT]
    for c in claims:
        assert c["binding"] == (c["friction_scale"] == 0.0) and c["holds"] == c["measurement"]["passed"]
        assert c["measurement"]["low"] is not None  # the profile's limits, not unlimited
    cut = {c["friction_scale"]: c for c in claims if c["measurement"]["name"].startswith("decoupling_")}
    for scale, c in cut.items():
        off, on = c["values"]["cmac-pid-decoupling-off"], c["values"]["cmac-pid-decoupling-on"]
        assert c["reduction_pct"] == pytest.approx(100 * (1 - on / off)) == c["measurement"]["value"]
    # the paper's claim, with friction off: decoupling cuts CMAC-PID's coupling-induced error by > half
    assert cut[0.0]["holds"] and cut[0.0]["reduction_pct"] > 50
    counted = {m["name"] for m in record["measurements"] if m["variant"] is None}
    assert counted == {c["measurement"]["name"] for c in claims if c["binding"]}
    assert record["exit_code"] == (0 if all(m["passed"] for m in record["measurements"]) else 1)


def test_the_counterfactual_is_the_same_run_until_the_other_axes_move(short_run):
    out, record = short_run
    analysis = record["claim_analysis"]
    runs = {r["slug"]: r for r in analysis["runs"]}
    # friction ×1 in lockstep: the variants' own runs are the moving runs; only their still runs are extra
    assert sorted(runs) == sorted([f"{s}-friction-0-{how}" for s in SLUGS for how in ("moving", "still")]
                                  + [f"{s}-friction-1-still" for s in SLUGS])
    assert all(r["completed"] and r["cycles_recorded"] == 2000 and not r["counts"] for r in runs.values())
    for slug in SLUGS:
        moving = read_cycles(out / runs[f"{slug}-friction-0-moving"]["data"])
        still = read_cycles(out / runs[f"{slug}-friction-0-still"]["data"])
        before = moving["t_s"] < 0.5  # roll's step starts at 0.5 s
        assert np.array_equal(moving["theta_pitch_rad"][before], still["theta_pitch_rad"][before])
        assert not np.array_equal(moving["theta_pitch_rad"], still["theta_pitch_rad"])  # coupling after
        assert np.all(still["ref_roll_rad"] == 0) and np.all(still["ref_azimuth_rad"] == 0)
        assert np.array_equal(still["ref_pitch_rad"], moving["ref_pitch_rad"])
    assert analysis["breakaway_friction_Nm"] == 0.06  # sim's pitch F_m
    assert 0 < analysis["coupling_torque_rms_Nm"] < analysis["coupling_torque_peak_Nm"]


def test_the_report_tabulates_and_plots_the_claims_and_junit_has_a_testcase_each(short_run):
    out, record = short_run
    md = (out / "report.md").read_text()
    assert "| friction scale | pitch breakaway (N·m) |" in md and "| claim | friction scale | measurement |" in md
    assert ("| Decoupling cuts CMAC-PID's coupling-induced pitch error | 0 | "
            "decoupling_coupling_reduction_pct@friction_0 |") in md
    assert (out / "plots" / "claims_friction.png").stat().st_size > 0
    cases = ET.parse(out / "junit.xml").getroot().iter("testcase")
    claim_cases = [c.get("name") for c in cases if c.get("classname") == "paper-sim.claims"]
    assert claim_cases == [c["measurement"]["name"] for c in record["claims"]]


def test_a_claim_failing_with_friction_off_fails_the_run(tmp_path):
    out, record = run(tmp_path, "fail", "paper-sim", *SHORT, *ONE_SCALE,
                      "--set", "protocols.paper-sim.limits.decoupling_coupling_reduction_pct=[100,100]")
    assert record["exit_code"] == 1 and not record["passed"]
    (failed,) = [m for m in record["measurements"] if not m["passed"]]
    assert failed["name"] == "decoupling_coupling_reduction_pct@friction_0"
    (case,) = [c for c in ET.parse(out / "junit.xml").getroot().iter("testcase")
               if c.get("name") == failed["name"]]
    assert case.find("failure").get("type") == "ClaimFails"
    assert "does not hold at friction ×0" in case.find("failure").get("message")


def _claim(scale, holds_value, binding):
    m = Measurement(paper_claims.measurement_name("decoupling_coupling_reduction_pct", scale), holds_value, "%",
                    50.0, 100.0)
    return Claim("Decoupling cuts it", m.passed, "e", friction_scale=scale, binding=binding, measurement=m,
                 values={SLUGS[0]: 1e-3, SLUGS[1]: 1e-3 * (1 - holds_value / 100)}, values_unit="deg",
                 reduction_pct=holds_value)


def test_a_claim_failing_at_another_scale_is_reported_not_counted(tmp_path):
    """The report of a record whose claim holds with friction off and fails at ×1 (not binding)."""
    from test_report_render import make_run

    run_dir = make_run(tmp_path, "paper-sim", rows=800, failing=False)
    raw = json.loads((run_dir / "record.json").read_text())
    record = from_json(json.dumps(raw))
    record.schema_version = 2
    record.claims = [_claim(0.0, 90.0, True), _claim(1.0, 20.0, False)]
    record.claim_analysis = ClaimAnalysis([0.0, 1.0], [0.0], 0.06, 0.0046, 0.016)
    record.measurements.append(record.claims[0].measurement)
    record.passed, record.exit_code = True, 0
    (run_dir / "record.json").write_text(to_json(record))
    render(run_dir)
    suite = ET.parse(run_dir / "junit.xml").getroot().find("testsuite")
    assert (suite.get("failures"), suite.get("skipped")) == ("0", "1")
    (skipped,) = [c for c in suite.iter("testcase") if c.find("skipped") is not None]
    assert skipped.get("name") == "decoupling_coupling_reduction_pct@friction_1"
    assert "not counted at this friction scale" in skipped.find("skipped").get("message")
    md = (run_dir / "report.md").read_text()
    assert "| 20 | [50, 100] | NO | reported |" in md and "| 90 | [50, 100] | yes | fails the run |" in md
    assert "PASS" in md.split("\n## ")[0]


def test_a_failing_claim_of_no_friction_scale_is_reported(tmp_path):
    """A record's claim with its measurement but `friction_scale: null` renders (junit names no scale)."""
    from test_report_render import make_run

    run_dir = make_run(tmp_path, "paper-sim", rows=800, failing=False)
    record = from_json((run_dir / "record.json").read_text())
    m = Measurement("decoupling_coupling_reduction_pct", 20.0, "%", 50.0, 100.0)
    record.claims = [Claim("Decoupling cuts it", False, "e", binding=True, measurement=m)]
    record.measurements.append(record.claims[0].measurement)
    record.passed, record.exit_code = False, 1
    (run_dir / "record.json").write_text(to_json(record))
    render(run_dir)
    suite = ET.parse(run_dir / "junit.xml").getroot().find("testsuite")
    (failed,) = [c for c in suite.iter("testcase") if c.find("failure") is not None]
    assert failed.find("failure").get("message").startswith("Decoupling cuts it: does not hold: ")


def test_friction_scaling_scales_the_plant_and_a_model_that_copies_it_only():
    sim = load_profile("sim")
    half = paper_claims.friction_scaled(sim, 0.5).data
    f, f0 = half["plant"]["friction"]["pitch"], sim.data["plant"]["friction"]["pitch"]
    assert (f["F_c_Nm"], f["F_m_Nm"], f["k_v_Nms"]) == (0.5 * f0["F_c_Nm"], 0.5 * f0["F_m_Nm"], 0.5 * f0["k_v_Nms"])
    assert (f["v_s_rad_s"], f["alpha_rad_s"]) == (f0["v_s_rad_s"], f0["alpha_rad_s"])
    assert controller_model(half)["friction"]["pitch"]["F_m_Nm"] == 0.5 * f0["F_m_Nm"]  # no model: → the plant
    assert sim.data["plant"]["friction"]["pitch"]["F_m_Nm"] == f0["F_m_Nm"] == 0.06  # the profile untouched
    with_model = load_profile("lab")  # an explicit model: stays what the controllers were told
    scaled = paper_claims.friction_scaled(with_model, 0.0).data
    assert controller_model(scaled)["friction"] == controller_model(with_model.data)["friction"]
    assert scaled["plant"]["friction"]["pitch"]["F_m_Nm"] == 0.0


def test_reduction_of_a_zero_error():
    assert paper_claims.reduction_pct(2.0, 0.5) == 75.0
    assert paper_claims.reduction_pct(0.0, 0.0) == 0.0  # nothing to cut, nothing added
    assert paper_claims.reduction_pct(0.0, 1e-6) == -math.inf  # decoupling moved an axis friction held


def test_paper_sim_limits_are_profile_keys_and_apply(tmp_path):
    data = load_profile("sim", ["protocols.paper-sim.limits.pitch_overshoot_pct=[0,0.1]"]).data
    csv_path = tmp_path / "c.csv"
    col = {name: i for i, name in enumerate(CYCLE_COLUMNS)}
    with CycleRecorder(csv_path) as rec:
        for k in range(800):
            row = [0.0] * len(CYCLE_COLUMNS)
            t = k * 1e-3
            row[col["t_s"]], row[col["ref_pitch_rad"]] = t, 0.01745 * (t >= 0.25)
            row[col["theta_pitch_rad"]] = 0.01745 * 1.05 * (t >= 0.26)  # a 5 % overshoot
            rec.write(row)
    (overshoot,) = [m for m in paper_sim.evaluate(csv_path, data["protocols"]["paper-sim"])
                    if m.name == "pitch_overshoot_pct"]
    assert (overshoot.low, overshoot.high) == (0.0, 0.1) and not overshoot.passed


@pytest.mark.parametrize(("override", "message"), [
    ("protocols.paper-sim.limits.pitch_coupling_rms=[0,1]", "protocols.paper-sim.limits.pitch_coupling_rms: "
                                                            "paper-sim measures no such quantity"),
    ("protocols.paper-sim.claims.friction_scales=[0.5,1]", "protocols.paper-sim.claims.friction_scales: must "
                                                           "include 0"),
    ("protocols.paper-sim.claims.friction_scales=[0,0,1]", "friction_scales: each scale once"),
    ("protocols.paper-sim.claims.binding_friction_scales=[1]", "binding_friction_scales: must include 0"),
    ("protocols.paper-sim.claims.binding_friction_scales=[0,0.5]", "binding_friction_scales: [0.5] not among"),
    ("protocols.paper-sim.claims.friction_scales=[0,-1]", "friction_scales[1]: expected a number in [0"),
])
def test_a_bad_claims_setting_is_a_profile_error(capsys, override, message):
    assert main(["run", "paper-sim", "--bare", "--quiet", "--set", override, "--out", "/nonexistent/x"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_trip_in_a_claim_run_stops_the_run_naming_that_run(tmp_path, monkeypatch):
    from arssp_hil.errors import SafetyTrip

    real = paper_sim.run_session

    def trips_in_the_first_still_run(opts, variant, result, progress, stop, refs):
        if result.slug.endswith("-friction-0-still"):
            raise SafetyTrip("pitch angle outside limits (injected by the test)")
        real(opts, variant, result, progress, stop, refs)

    monkeypatch.setattr(paper_sim, "run_session", trips_in_the_first_still_run)
    out, record = run(tmp_path, "trip", "paper-sim", *SHORT, *ONE_SCALE)
    assert record["exit_code"] == 3 and record["finished"]
    (fault,) = record["faults"]
    assert (fault["kind"], fault["variant"]) == ("SafetyTrip", "cmac-pid-decoupling-off-friction-0-still")
    runs = record["claim_analysis"]["runs"]
    assert [r["completed"] for r in runs] == [True, False]  # the moving run is on disk, the still one stopped
    assert len(read_cycles(out / runs[0]["data"])["t_s"]) == 800 and "claims" not in record
