"""A bad record never blocks the rest: each of the probe's hostile records is one `bad record` line
naming its directory and the field, `runs index` indexes the others (exit 1, on SQLite and on
PostgreSQL), `report` refuses it in one line (exit 2), never a traceback; text with control
characters is indexed and shown escaped, junit.xml stays valid XML, `station` is one printable line."""

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from arssp_hil.cli import main
from arssp_hil.report.record import load_run
from arssp_hil.protocols.pointing_record import PointingPlan, PointingRecord, PointingVariant
from arssp_hil.runtime import record as rec
from arssp_hil.runtime import record_json
from test_results_db import make_run

ESCAPES = "ERR 5,\x1b]0;owned\x07\x1b[2J\x01"  # a turntable reply with terminal escapes


def _field(path: str, value):
    """An edit of the record: `path` like "variants.0.cycles_recorded" set to `value`."""
    def edit(record):
        *parents, last = path.split(".")
        node = record
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node[key]
        node[int(last) if isinstance(node, list) else last] = value
        return json.dumps(record)
    return edit


def _text(old: str, new: str):
    """An edit of the record's text: `old` replaced by `new` (a JSON value Python's json cannot write)."""
    return lambda record: json.dumps(record).replace(old, new, 1)


PROBES = {  # name: (edit of the good record, what the bad-record line says)
    "seed beyond int64": (_field("seed", 2**70), "seed: a whole number beyond int64 (1180591620717411303424)"),
    "cycles beyond int64": (_field("variants.0.cycles_recorded", 2**63),
                            "variants[0].cycles_recorded: a whole number beyond int64"),
    "cycles beyond the INTEGER column": (_field("variants.0.cycles_recorded", 2**40),
                                         "variants[0].cycles_recorded: 1099511627776 does not fit the index"),
    "5000-digit seed": (_text('"seed": 0', '"seed": ' + "9" * 5000),
                        "seed: a whole number beyond int64 (99999"),
    "100 000 nested [": (_text('"notes": []', '"notes": ' + "[" * 100_000 + "]" * 100_000),
                         "line 1: nested deeper than 32 levels"),
    "NUL in the DUT": (_field("dut", "SN\x00-1"), "dut: a string with \\x00 in it"),
    "DUT over 200 characters": (_field("dut", "D" * 250), "dut: 250 characters, the index holds at most 200"),
    "unpaired surrogate": (_text('"sim"', '"\\ud800"'), "profile: a string with \\ud800 in it"),
    "Infinity": (_text('"value": 1.0', '"value": Infinity'),
                 "measurements[0].value: not a finite number (Infinity)"),
    "1e400": (_text('"high": 10.0', '"high": 1e400'), "measurements[0].high: not a finite number (1e400)"),
    "slug over 128 characters": (_field("variants.0.slug", "s" * 129),
                                 "variants[0].slug: 129 characters, the index holds at most 128"),
    "exit code beyond 255": (_field("exit_code", 256), "exit_code: expected a process exit code 0 … 255, got 256"),
}


def bad_run(root: Path, name: str, edit) -> Path:
    run_dir = make_run(root, name, "2026-01-05T00:00:00Z", 1.0, dut="SN-1")
    path = run_dir / "record.json"
    path.write_text(edit(json.loads(path.read_text())))
    return run_dir


@pytest.mark.parametrize("probe", PROBES)
def test_index_names_the_bad_record_and_its_field_and_indexes_the_others(db_url, tmp_path, capsys, probe):
    edit, says = PROBES[probe]
    root = tmp_path / "runs"
    make_run(root, "a-good", "2026-01-01T00:00:00Z", 1.0)
    bad_run(root, "b-bad", edit)
    make_run(root, "c-good", "2026-01-09T00:00:00Z", 2.0)
    assert main(["runs", "index", str(root), "--db", db_url]) == 1
    captured = capsys.readouterr()
    assert "indexed 2 runs (0 cut off)" in captured.out and "1 not indexed" in captured.out
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"arssp-hil: bad record: {root / 'b-bad' / 'record.json'}: ")
    assert says in lines[0] and "Traceback" not in captured.err
    assert main(["runs", "list", "--db", db_url]) == 0
    assert [line.split()[-1] for line in capsys.readouterr().out.splitlines()[1:]] == ["a-good", "c-good"]


@pytest.mark.parametrize("probe", PROBES)
def test_report_refuses_the_bad_record_in_one_line(tmp_path, capsys, probe):
    edit, says = PROBES[probe]
    run_dir = bad_run(tmp_path, "bad", edit)
    if "index" in says or "does not fit" in says:  # fits the record, not the index's column: reported
        assert main(["report", str(run_dir)]) == 0
        return
    assert main(["report", str(run_dir)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"arssp-hil: error: {run_dir / 'record.json'}: ") and says in err


def test_every_probe_at_once_is_one_line_each_and_the_good_runs_are_indexed(tmp_path, capsys):
    root = tmp_path / "runs"
    make_run(root, "good-1", "2026-01-01T00:00:00Z", 1.0)
    for i, (edit, _) in enumerate(PROBES.values()):
        bad_run(root, f"bad-{i:02d}", edit)
    make_run(root, "good-2", "2026-01-02T00:00:00Z", 1.0)
    assert main(["runs", "index", str(root), "--db", str(tmp_path / "i.sqlite")]) == 1
    captured = capsys.readouterr()
    assert f"indexed 2 runs (0 cut off)" in captured.out and f"{len(PROBES)} not indexed" in captured.out
    lines = captured.err.splitlines()
    assert len(lines) == len(PROBES) and all(line.startswith("arssp-hil: bad record: ") for line in lines)
    assert [says in line for line, (_, says) in zip(lines, PROBES.values())] == [True] * len(PROBES)


def test_a_record_that_is_no_regular_file_or_too_large_is_refused_without_reading_it(tmp_path, capsys, monkeypatch):
    fifo = make_run(tmp_path, "fifo", "2026-01-01T00:00:00Z", 1.0)
    (fifo / "record.json").unlink()
    os.mkfifo(fifo / "record.json")  # a reader opening it blocks until a writer comes: never one here
    zero = make_run(tmp_path, "zero", "2026-01-01T00:00:00Z", 1.0)
    (zero / "record.json").unlink()
    (zero / "record.json").symlink_to("/dev/zero")
    for run_dir in (fifo, zero):
        assert main(["report", str(run_dir)]) == 2
        assert f"{run_dir / 'record.json'}: not a regular file" in capsys.readouterr().err
    big = make_run(tmp_path, "big", "2026-01-01T00:00:00Z", 1.0)
    monkeypatch.setattr(record_json, "MAX_RECORD_BYTES", (big / "record.json").stat().st_size - 1)
    assert main(["report", str(big)]) == 2
    assert "record.json: larger than a record may be" in capsys.readouterr().err


@pytest.mark.postgres
def test_a_run_the_database_refuses_is_named_and_the_others_are_indexed(pg_server, tmp_path, capsys, monkeypatch):
    """Past the rows' own checks (switched off here), PostgreSQL refusing one run's rows (a DUT longer
    than its column) costs that run only, named."""
    from arssp_hil.results import source

    pg_server.reset()
    monkeypatch.setattr(source._Fitter, "_value", lambda self, column, value, field: value)
    root = tmp_path / "runs"
    make_run(root, "a-good", "2026-01-01T00:00:00Z", 1.0)
    bad_run(root, "b-long-dut", _field("dut", "D" * 250))
    make_run(root, "c-good", "2026-01-03T00:00:00Z", 1.0)
    assert main(["runs", "index", str(root), "--db", pg_server.url()]) == 1
    captured = capsys.readouterr()
    assert "indexed 2 runs" in captured.out
    assert f"bad record: {root / 'b-long-dut' / 'record.json'}: the database refuses its rows" in captured.err


def test_control_characters_are_indexed_and_shown_escaped_one_line_per_run(db_url, tmp_path, capsys):
    root = tmp_path / "runs"
    run_dir = make_run(root, "x\nfake-run\x1b[2J", "2026-01-01T00:00:00Z", 1.0, dut="SN\x1b[31m-1", exit_code=3)
    record = json.loads((run_dir / "record.json").read_text())
    record["faults"] = [{"t_s": 0.5, "variant": None, "kind": "CommandRefused", "message": ESCAPES}]
    (run_dir / "record.json").write_text(json.dumps(record))
    make_run(root, "y-good", "2026-01-02T00:00:00Z", 1.0)
    assert main(["runs", "index", str(root), "--db", db_url]) == 0
    capsys.readouterr()
    assert main(["runs", "list", "--db", db_url]) == 0
    out = capsys.readouterr().out
    assert len(out.splitlines()) == 3 and "\x1b" not in out  # a header and one line per run
    assert out.splitlines()[1].endswith("x\\nfake-run\\x1b[2J") and "SN\\x1b[31m-1" in out
    assert main(["runs", "show", "x\\nfake", "--db", db_url]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x01" not in out and "\x07" not in out
    assert "first fault: ERR 5,\\x1b]0;owned\\x07\\x1b[2J\\x01" in out and "run:         x\\nfake-run\\x1b[2J" in out


def test_junit_stays_valid_xml_with_control_characters_in_a_fault(tmp_path):
    run_dir = make_run(tmp_path, "faulted", "2026-01-01T00:00:00Z", 1.0, exit_code=3)
    record = json.loads((run_dir / "record.json").read_text())
    record["faults"] = [{"t_s": 0.5, "variant": "smc-decoupling-on", "kind": "CommandRefused",
                         "message": ESCAPES + "\nsecond line"}]
    record["variants"][0]["measurements"][0]["name"] = "pitch\x1b_rms"
    (run_dir / "record.json").write_text(json.dumps(record))
    assert main(["report", str(run_dir)]) == 3
    suite = ET.parse(run_dir / "junit.xml").getroot()
    error = suite.find(".//error")
    assert error.get("message").endswith("CommandRefused: ERR 5,\\x1b]0;owned\\x07\\x1b[2J\\x01\\nsecond line")
    assert error.text.splitlines()[-2:] == ["t=0.5 s smc-decoupling-on: CommandRefused: ERR 5,\\x1b]0;owned\\x07"
                                            "\\x1b[2J\\x01", "second line"]
    assert {case.get("name") for case in suite.iter("testcase")} >= {"pitch\\x1b_rms"}


def test_a_record_holds_device_text_escaped():
    record = rec.RunRecord(protocol="paper-sim", faults=[rec.Fault(1.0, None, "CommandRefused", ESCAPES)],
                           notes=["warning: \x1b[2J"])
    text = record_json.to_json(record)
    assert "\\u001b" not in text and "\x1b" not in text
    back = record_json.from_json(text)
    assert back.faults[0].message == "ERR 5,\\x1b]0;owned\\x07\\x1b[2J\\x01" and back.notes == ["warning: \\x1b[2J"]


@pytest.mark.parametrize("station", ["bench\n# injected heading", "bench\x1b[2J", "", "b" * 65])
def test_station_id_is_one_printable_line(tmp_path, capsys, station):
    profile = tmp_path / "p.yaml"
    profile.write_text(f"extends: sim\nname: p\nstation: {{id: {json.dumps(station)}}}\n")
    assert main(["profiles", "validate", str(profile)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "station.id: expected one printable line of 1 to 64 characters" in err
    assert "\x1b" not in err


def test_a_cut_off_pointing_record_with_a_null_figure_is_rebuilt(tmp_path):
    """A step's non-finite figure is written null; rebuilding a cut-off run's measurements reads it as NaN."""
    def step(beta_deg, peak):
        return {"axis": "pitch", "beta_deg": beta_deg, "error_arcsec": 1.0, "spread_arcsec": 0.1, "samples": 10,
                "invalid_samples": 0, "dynamic_rms_arcsec": 1.0, "dynamic_peak_arcsec": peak,
                "dynamic_samples": 5, "holding_arcsec": 0.5, "estimate_drift_arcsec": 0.1}
    record = PointingRecord(protocol="pointing-accuracy", pointing_plan=PointingPlan(["pitch"], [0.0, 10.0], {}),
                            variants=[PointingVariant(label="v", slug="v", steps=[step(0.0, float("nan")),
                                                                                  step(10.0, 2.0)])])
    record_json.write_record(tmp_path, record)
    assert "null" in (tmp_path / "record.json").read_text()
    run = load_run(tmp_path)
    rebuilt = {m.name: m.value for m in run.rebuilt}
    assert rebuilt["pitch_pointing_rms_arcsec"] == 1.0 and "pitch_pointing_dynamic_peak_arcsec" in rebuilt


def test_a_run_out_with_a_newline_is_one_escaped_line_in_runs_list(tmp_path, capsys):
    """`run --out` a directory whose name injects a line: the run's own index update and `runs list`
    keep it one line, escaped."""
    from test_results_db import RUN

    db = str(tmp_path / "i.sqlite")
    out = tmp_path / "x\n    2  2026-01-01 00:00:00  paper-sim  SN-9  PASS (exit 0)  forged"
    assert main([*RUN, "--out", str(out), "--db", db]) in (0, 1)
    capsys.readouterr()
    assert main(["runs", "list", "--db", db]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[1].endswith("x\\n    2  2026-01-01 00:00:00  paper-sim  SN-9  PASS (exit 0)  forged")
