"""The typed run record: one serializer for the runtime and the report — round trip,
malformed records named by field (exit 2), records from before `schema_version`, and cut-off runs."""

from __future__ import annotations

import json

import pytest

from arssp_hil.cli import main
from arssp_hil.errors import UsageError
from arssp_hil.report.record import load_run
from arssp_hil.protocols.paper_sim_record import Claim, ClaimAnalysis, PaperSimRecord
from arssp_hil.protocols.pointing_record import PointingPlan, PointingRecord, PointingVariant
from arssp_hil.protocols.segment_record import SegmentedVariant
from arssp_hil.runtime import record as rec
from arssp_hil.runtime import record_json
from arssp_hil.runtime.record import SCHEMA_VERSION, Fault, LoopStats, Measurement, RecordError, RunRecord, VariantRecord
from arssp_hil.runtime.record_json import from_json, read_record, to_json, write_record
from arssp_hil.runtime.recorder import CYCLE_COLUMNS, CycleRecorder

STEP = {"axis": "pitch", "beta_deg": -1.0, "error_arcsec": 0.4, "spread_arcsec": 0.1, "samples": 10,
        "invalid_samples": 0, "dynamic_rms_arcsec": 1.5, "dynamic_peak_arcsec": 3.0, "dynamic_samples": 40,
        "holding_arcsec": 0.05, "estimate_drift_arcsec": 0.35}


def _full_record() -> PointingRecord:
    """A pointing-accuracy record with every kind of field filled (finite numbers, so equality is exact)."""
    m = Measurement("pitch_pointing_rms_arcsec", 0.4, "arcsec", None, 5.0)
    variant = PointingVariant(
        label="smc-cmac, decoupling on", slug="smc-cmac-decoupling-on", controller="smc-cmac", decoupling=True,
        controller_model="plant (perfect knowledge)", counts=True, completed=True, measurements=[m],
        data="data/smc-cmac-decoupling-on.csv",
        loop=LoopStats(period_s=0.001, cycles=2000, deadline_misses=1, jitter_p50_s=1e-5, jitter_p99_s=2e-5,
                       jitter_max_s=9e-5, syncs_sent=2000, syncs_paced=2000, period_mean_s=0.001,
                       sched="fifo", cpu=1),
        can_log="can-smc-cmac-decoupling-on.log", backend="virtual", cycles_recorded=2000,
        amplifier_modes={"pitch": "voltage"}, amplifier_end_states={"pitch": "QUICK STOP ACTIVE"},
        can_counters={"missed_frames": 0}, stop_errors=["node 3: no answer"],
        faults_injected=[{"t_s": 0.5, "name": "counter-jump", "at_s": 0.5, "reaction": "ride-through"}],
        autocollimator_data="data/a.csv", autocollimator_samples_recorded=50,
        turntable_end_state={"interlock": "open", "modes": {"roll": "POS", "pitch": "POS"}},
        serial_counters={"turntable": {"commands": 12}}, steps=[dict(STEP)])
    return PointingRecord(
        protocol="pointing-accuracy", profile="sim", profile_source="sim", controller="smc-cmac",
        decoupling="on", pacing="realtime", backend="virtual", controller_model="plant (perfect knowledge)",
        seed=7, started="2026-01-01T00:00:00Z", finished="2026-01-01T00:01:00Z", passed=True, exit_code=0,
        measurements=[Measurement(m.name, m.value, m.unit, m.low, m.high, variant=variant.slug)],
        loop=LoopStats(period_s=0.001, cycles=2000, deadline_misses=1), faults=[Fault(0.5, "x", "SafetyTrip", "m")],
        notes=["a note"], variants=[variant], can_log="can.log",
        pointing_plan=PointingPlan(["pitch"], [-1.0], {"pitch_pointing_rms_arcsec": (None, 5.0)}))


def _paper_record() -> PaperSimRecord:
    """A paper-sim record with its claims and their analysis."""
    variant = VariantRecord(label="cmac-pid, decoupling on", slug="cmac-pid-decoupling-on", controller="cmac-pid",
                            decoupling=True, completed=True)
    return PaperSimRecord(
        protocol="paper-sim", profile="sim", controller="cmac-pid, smc-cmac", decoupling="paper", pacing="lockstep",
        backend="virtual", seed=0, started="2026-01-01T00:00:00Z", finished="2026-01-01T00:01:00Z", passed=True,
        exit_code=0, variants=[variant],
        claims=[Claim("decoupling cuts the error", True, "0.03 → 0.006", friction_scale=0.0, binding=True,
                      measurement=Measurement("decoupling_coupling_reduction_pct@friction_0", 80.0, "%", 50.0, 100.0),
                      values={"cmac-pid-decoupling-off": 0.03, "cmac-pid-decoupling-on": 0.006}, values_unit="deg",
                      reduction_pct=80.0)],
        claim_analysis=ClaimAnalysis([0.0, 1.0], [0.0], 0.06, 0.0046, 0.016, runs=[VariantRecord(slug="c")]),
        coupling_window_s=(0.45, 2.0))


def _tracking_record() -> RunRecord:
    variant = SegmentedVariant(label="pid, decoupling on", slug="pid-decoupling-on", controller="pid", decoupling=True,
                               segments=[{"axis": "pitch", "kind": "step", "t0_s": 0.0, "t1_s": 2.0}])
    return RunRecord(protocol="tracking", started="2026-01-01T00:00:00Z", exit_code=0, variants=[variant])


@pytest.mark.parametrize("make", [_full_record, _paper_record, _tracking_record])
def test_round_trip_write_read_is_equal(tmp_path, make):
    record = make()
    assert from_json(to_json(record)) == record
    write_record(tmp_path, record)
    back = read_record(tmp_path)
    assert back == record and back.schema_version == SCHEMA_VERSION and type(back) is type(record)
    assert type(back.variants[0]) is type(record.variants[0])
    assert not (tmp_path / "record.json.tmp").exists()


def test_a_field_of_another_protocols_record_is_refused():
    raw = json.loads(to_json(_paper_record()))
    raw["variants"][0]["steps"] = []
    with pytest.raises(RecordError, match=r"^variants\[0\]\.steps: not a field of a schema 4 record"):
        from_json(json.dumps(raw))
    raw = json.loads(to_json(_full_record()))
    raw["claims"] = []
    with pytest.raises(RecordError, match="^claims: not a field of a schema 4 record"):
        from_json(json.dumps(raw))


def test_a_record_of_a_protocol_not_installed_reads_as_the_generic_record():
    raw = json.loads(to_json(_tracking_record()))
    raw["protocol"] = "not-installed"
    del raw["variants"][0]["segments"]
    back = from_json(json.dumps(raw))
    assert type(back) is RunRecord and type(back.variants[0]) is VariantRecord


def test_a_field_of_a_protocol_not_installed_is_refused_saying_so():
    raw = json.loads(to_json(_tracking_record()))
    raw["protocol"] = "not-installed"
    with pytest.raises(RecordError, match=r"^variants\[0\]\.segments: not a field of a schema 4 record \(protocol "
                                          r"'not-installed' is not installed here: its own fields are unknown\)$"):
        from_json(json.dumps(raw))
    raw["protocol"] = "tracking"
    raw["variants"][0]["steps"] = []  # an installed protocol's record: the field is simply not its
    with pytest.raises(RecordError, match=r"^variants\[0\]\.steps: not a field of a schema 4 record$"):
        from_json(json.dumps(raw))


def test_non_finite_values_are_written_as_null_and_read_back_as_nan(tmp_path):
    record = RunRecord(protocol="paper-sim", measurements=[Measurement("pitch_settling_time_s", float("nan"), "s")])
    raw = json.loads(to_json(record))
    assert raw["measurements"][0]["value"] is None and raw["measurements"][0]["passed"] is False
    (m,) = from_json(to_json(record)).measurements
    assert m.value != m.value and not m.passed  # NaN


def test_a_protocols_own_fields_are_absent_until_it_gives_them_a_value():
    assert not {"claims", "claim_analysis", "coupling_window_s"} & json.loads(to_json(PaperSimRecord())).keys()
    raw = json.loads(to_json(PointingRecord(protocol="pointing-accuracy", variants=[PointingVariant(slug="v")])))
    assert "pointing_plan" not in raw and "steps" not in raw["variants"][0]
    assert raw["variants"][0]["loop"] is None and raw["finished"] is None  # the others: null until known
    assert from_json(json.dumps(raw)).variants[0].steps is None


def _raw(make=_full_record) -> dict:
    return json.loads(to_json(make()))


def _set(path, value):
    def edit(raw):
        *parents, last = path
        node = raw
        for key in parents:
            node = node[key]
        node[last] = value
    return edit


def _delete(path):
    def edit(raw):
        *parents, last = path
        node = raw
        for key in parents:
            node = node[key]
        del node[last]
    return edit


MALFORMED = [
    (_set(("variants", 0, "completed"), "yes"), 'variants[0].completed: expected true or false, got "yes"'),
    (_set(("exit_code",), 1.5), "exit_code: expected a whole number, got 1.5"),
    (_set(("seed",), True), "seed: expected a whole number, got true"),
    (_delete(("exit_code",)), "exit_code: missing (a required field)"),
    (_delete(("variants", 0, "slug")), "variants[0].slug: missing (a required field)"),
    (_set(("measurements", 0, "value"), "high"), 'measurements[0].value: expected a number or null, got "high"'),
    (_set(("variants", 0, "loop", "cycles"), "many"), 'variants[0].loop.cycles: expected a whole number'),
    (_set(("variants",), {}), "variants: expected a list, got {}"),
    (_set(("faults", 0), "boom"), 'faults[0]: expected an object, got "boom"'),
    (_delete(("variants", 0, "steps", 0, "beta_deg")), "variants[0].steps[0].beta_deg: missing"),
    (_delete(("variants", 0, "steps", 0, "dynamic_samples")), "variants[0].steps[0].dynamic_samples: missing"),
    (_set(("variants", 0, "steps", 0, "samples"), 9.5), "variants[0].steps[0].samples: expected a whole number"),
    (_set(("exit_cod",), 0), "exit_cod: not a field of a schema 4 record"),
    (_set(("measurements", 0, "passed"), False), "measurements[0].passed: recorded false, but the value and "
                                                 "limits give true"),
    (_set(("schema_version",), 99), "schema_version: 99 is newer than this arssp-hil reads"),
    (_set(("schema_version",), "1"), 'schema_version: expected a whole number, got "1"'),
]
PAPER_MALFORMED = [
    (_set(("coupling_window_s",), [0.45]), "coupling_window_s: expected a list of 2, got 1 items"),
    (_delete(("claims", 0, "friction_scale")), "claims[0].friction_scale: missing (a required field)"),
    (_set(("claims", 0, "holds"), False), "claims[0].holds: recorded false, but its measurement passed its limits"),
    (_set(("claims", 0, "values", "cmac-pid-decoupling-on"), "small"), 'claims[0].values.cmac-pid-decoupling-on: '
                                                                      'expected a number or null, got "small"'),
    (_delete(("claim_analysis", "friction_scales")), "claim_analysis.friction_scales: missing (a required field)"),
    (_set(("claim_analysis", "runs", 0, "completed"), 1), "claim_analysis.runs[0].completed: expected true or false"),
]
TRACKING_MALFORMED = [
    (_set(("variants", 0, "segments", 0, "t1_s"), "end"), "variants[0].segments[0].t1_s: expected a number"),
]


@pytest.mark.parametrize(("make", "edit", "message"), [(_full_record, *m) for m in MALFORMED]
                         + [(_paper_record, *m) for m in PAPER_MALFORMED]
                         + [(_tracking_record, *m) for m in TRACKING_MALFORMED])
def test_a_malformed_record_is_an_error_naming_the_field(make, edit, message):
    raw = _raw(make)
    edit(raw)
    with pytest.raises(RecordError) as info:
        from_json(json.dumps(raw))
    assert str(info.value).startswith(message)


def test_a_schema_1_record_with_the_claims_of_its_time_still_reads():
    raw = _raw(_paper_record)
    raw["schema_version"] = 1
    raw["claims"] = [{"text": "Decoupling cuts the coupling-induced pitch error", "holds": False,
                      "evidence": "coupling-window RMS 0.0019° → 0.0023°"}]
    del raw["claim_analysis"]
    (claim,) = from_json(json.dumps(raw)).claims
    assert (claim.holds, claim.friction_scale, claim.measurement) == (False, None, None)
    raw["schema_version"] = 2
    with pytest.raises(RecordError, match=r"^claims\[0\]\.friction_scale: missing"):
        from_json(json.dumps(raw))


def test_a_schema_2_pointing_step_without_its_error_decomposition_still_reads():
    raw = _raw()
    raw["schema_version"] = 2
    for key in ("holding_arcsec", "estimate_drift_arcsec"):
        del raw["variants"][0]["steps"][0][key]
    assert "holding_arcsec" not in from_json(json.dumps(raw)).variants[0].steps[0]
    raw["schema_version"] = 3
    with pytest.raises(RecordError, match=r"^variants\[0\]\.steps\[0\]\.holding_arcsec: missing"):
        from_json(json.dumps(raw))


def test_report_of_a_malformed_record_exits_2_naming_file_and_field(tmp_path, capsys):
    raw = _raw()
    raw["variants"][0]["completed"] = "yes"
    (tmp_path / "record.json").write_text(json.dumps(raw))
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'record.json'}: variants[0].completed: expected true or false" in err
    assert "Traceback" not in err and "KeyError" not in err


# What the runner wrote before the typed record (schema 0): no schema_version, `loop: {}` before a
# variant closed, the session's facts only once known, no `completed` on older records, measurements
# of the run-wide list naming their variant by label.
OLD_RECORD = {
    "protocol": "pointing-accuracy", "profile": "sim", "controller": "cmac-pid", "decoupling": "on",
    "pacing": "lockstep", "backend": "virtual", "seed": 0, "started": "2025-06-01T10:00:00Z",
    "finished": "2025-06-01T10:05:00Z", "passed": True, "exit_code": 0,
    "measurements": [{"name": "pitch_pointing_rms_arcsec", "value": 0.4, "unit": "arcsec", "low": None,
                      "high": 5.0, "passed": True, "variant": "cmac-pid, decoupling on"}],
    "loop": {}, "faults": [], "notes": [], "can_log": None, "some_key_of_its_time": 1,
    "variants": [{"label": "cmac-pid, decoupling on", "slug": "cmac-pid-decoupling-on", "controller": "cmac-pid",
                  "decoupling": True, "data": "data/cmac-pid-decoupling-on.csv", "loop": {},
                  "measurements": [{"name": "pitch_pointing_rms_arcsec", "value": 0.4, "unit": "arcsec",
                                    "low": None, "high": 5.0, "passed": True}],
                  "steps": [{"axis": "pitch", "beta_deg": -1.0, "error_arcsec": 0.4, "spread_arcsec": 0.1,
                             "samples": 10}]}],
}


def test_a_record_without_schema_version_is_read_as_schema_0(tmp_path):
    (tmp_path / "record.json").write_text(json.dumps(OLD_RECORD))
    record = read_record(tmp_path)
    assert record.schema_version == 0
    assert record.loop is None and record.controller_model is None and record.profile_source is None
    (variant,) = record.variants
    assert variant.loop is None and variant.completed is False and variant.cycles_recorded is None
    run = load_run(tmp_path)
    assert [(m.name, m.variant) for m in run.measurements] == [("pitch_pointing_rms_arcsec",
                                                                 "cmac-pid-decoupling-on")]
    assert run.verdict == "PASS"
    assert main(["report", str(tmp_path)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "| pitch_pointing_rms_arcsec | 0.4 | arcsec | ≤ 5 | PASS |" in md
    assert "| controller model | — |" in md  # not recorded then, and the report says nothing false


def test_a_schema_0_record_still_needs_a_protocol_and_right_types(tmp_path):
    with pytest.raises(RecordError, match="^protocol: missing"):
        from_json(json.dumps({k: v for k, v in OLD_RECORD.items() if k != "protocol"}))
    with pytest.raises(RecordError, match=r"^variants\[0\]\.decoupling: expected true or false"):
        from_json(json.dumps({**OLD_RECORD, "variants": [{**OLD_RECORD["variants"][0], "decoupling": "on"}]}))


def _cut_off_pointing(run_dir) -> RunRecord:
    """The record as the runner checkpoints it mid-variant: pitch's two β steps done, roll's first."""
    steps = [dict(STEP, beta_deg=b) for b in (-1.0, 1.0)] + [dict(STEP, axis="roll")]
    variant = PointingVariant(label="cmac-pid, decoupling on", slug="cmac-pid-decoupling-on", controller="cmac-pid",
                              decoupling=True, controller_model="plant (perfect knowledge)",
                              data="data/cmac-pid-decoupling-on.csv", can_log="can.log", steps=steps)
    record = PointingRecord(protocol="pointing-accuracy", profile="sim", profile_source="sim", controller="cmac-pid",
                            decoupling="on", pacing="lockstep", backend="virtual",
                            controller_model="plant (perfect knowledge)", seed=0, started="2026-01-01T00:00:00Z",
                            exit_code=3, variants=[variant],
                            pointing_plan=PointingPlan(["pitch", "roll"], [-1.0, 1.0],
                                                       {"pitch_pointing_rms_arcsec": (None, 5.0)}))
    with CycleRecorder(run_dir / variant.data) as cycles:
        for k in range(1, 101):
            cycles.write([k * 1e-3] + [0.0] * (len(CYCLE_COLUMNS) - 1))
    write_record(run_dir, record)
    return record


def test_a_cut_off_record_is_read_and_reported_as_cut_off(tmp_path, capsys):
    written = _cut_off_pointing(tmp_path)
    raw = json.loads((tmp_path / "record.json").read_text())
    assert raw["finished"] is None and raw["variants"][0]["completed"] is False
    assert raw["variants"][0]["loop"] is None and raw["variants"][0]["cycles_recorded"] is None
    assert read_record(tmp_path) == written
    run = load_run(tmp_path)
    assert run.cut_off and run.verdict == "ABORTED"
    assert [m.name for m in run.rebuilt] == ["pitch_pointing_rms_arcsec", "pitch_pointing_peak_arcsec",
                                            "pitch_pointing_dynamic_rms_arcsec", "pitch_pointing_dynamic_peak_arcsec",
                                            "pitch_holding_rms_arcsec", "pitch_estimate_drift_rms_arcsec"]
    assert run.rebuilt[0].high == 5.0 and run.rebuilt[0].variant == "cmac-pid-decoupling-on"
    assert main(["report", str(tmp_path)]) == 3
    assert "cut off" in capsys.readouterr().err
    banner = next(line for line in (tmp_path / "report.md").read_text().splitlines() if line.startswith("> **"))
    assert "100 cycles recorded" in banner and "3 of 4 β steps completed" in banner


@pytest.mark.slow
def test_every_record_a_run_writes_is_a_valid_record(tmp_path, monkeypatch):
    """Each checkpoint (run start, variant start, each β step, variant end, final) parses back."""
    from arssp_hil.protocols import runner

    seen = []

    def checked_write(run_dir, record):
        path = write_record(run_dir, record)
        back = read_record(run_dir)
        seen.append((back.finished, back.variants[-1].completed if back.variants else None,
                     len(back.variants[-1].steps or []) if back.variants else 0))
        return path

    monkeypatch.setattr(runner, "write_record", checked_write)
    out = tmp_path / "run"
    code = main(["run", "pointing-accuracy", "--bare", "--quiet", "--decoupling", "on", "--out", str(out),
                 "--set", "protocols.pointing-accuracy.axes=[pitch]",
                 "--set", "protocols.pointing-accuracy.beta_deg=[-1.0, 1.0]"])
    assert code in (0, 1)
    assert seen[0] == (None, None, 0) and seen[1] == (None, False, 0)
    assert (None, False, 1) in seen and (None, False, 2) in seen  # checkpointed after each β step
    assert seen[-1][0] is not None and seen[-1][1:] == (True, 2)
    final = read_record(out)
    assert final.controller_model == "plant (perfect knowledge)"
    assert [(m.name, m.variant) for m in final.measurements] == [
        (f"pitch_{kind}_arcsec", final.variants[0].slug)
        for kind in ("pointing_rms", "pointing_peak", "pointing_dynamic_rms", "pointing_dynamic_peak", "holding_rms",
                     "estimate_drift_rms")]


def test_a_field_added_in_a_later_schema_reads_as_its_default_from_older_records():
    """How #14 adds fields: `metadata=since(N)` — required from N on, the default before."""
    from dataclasses import dataclass, field

    @dataclass(slots=True)
    class Later:
        name: str
        station: str | None = field(default=None, metadata=rec.since(2))

    assert record_json._object(Later, {"name": "x"}, "", 1) == Later("x")
    with pytest.raises(RecordError, match="^station: missing"):
        record_json._object(Later, {"name": "x"}, "", 2)


def test_read_record_names_the_file(tmp_path):
    (tmp_path / "record.json").write_text("{not json")
    with pytest.raises(UsageError, match=f"^{tmp_path / 'record.json'}: not JSON"):
        read_record(tmp_path)
