"""The results database: indexing run directories, `arssp-hil runs`, migrations
and a database that fails around `arssp-hil run`. Every database test runs on SQLite and on the
PostgreSQL server the session starts (`db_url`)."""

import json
import sqlite3
from datetime import datetime
from pathlib import Path

import pytest
from PIL import Image
from sqlalchemy import create_engine, insert, inspect

from arssp_hil.cli import main
from arssp_hil.results import schema
from arssp_hil.results.database import ResultsDB, ResultsDBError
from arssp_hil.results.source import read_run
from arssp_hil.results.url import parse_db

SHORT = ["--set", "protocols.paper-sim.duration_s=0.6", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.6]"]
RUN = ["run", "paper-sim", "--bare", "--quiet", "--controller", "smc", "--decoupling", "on", *SHORT]


def make_run(root: Path, name: str, started: str, value: float, *, dut=None, protocol="pointing-accuracy",
             high=10.0, finished=True, exit_code=None) -> Path:
    """A small run directory as `arssp-hil run` writes it: record.json with one variant, one measurement."""
    passed = value <= high
    measurement = {"name": "pitch_rms_error_arcsec", "value": value, "unit": "arcsec", "low": None,
                   "high": high, "passed": passed}
    record = {"protocol": protocol, "profile": "sim", "profile_source": "sim", "controller": "smc",
              "decoupling": "on", "pacing": "lockstep", "backend": "virtual", "seed": 0, "started": started,
              "finished": started if finished else None, "passed": passed,
              "exit_code": exit_code if exit_code is not None else (0 if passed else 1),
              "measurements": [{**measurement, "variant": "smc-decoupling-on"}] if finished else [],
              "faults": [], "notes": [],
              "variants": [{"label": "smc, decoupling on", "slug": "smc-decoupling-on", "controller": "smc",
                            "decoupling": True, "counts": True, "completed": finished,
                            "measurements": [measurement] if finished else [], "data": "data/x.csv",
                            "amplifier_modes": {"pitch": "cst", "roll": "voltage"},
                            "amplifier_end_states": {"pitch": "SWITCH ON DISABLED", "roll": "SWITCH ON DISABLED"},
                            "cycles_recorded": 1000}]}
    if dut is not None:
        record["dut"] = dut
    run_dir = root / name
    run_dir.mkdir(parents=True)
    (run_dir / "record.json").write_text(json.dumps(record))
    return run_dir


@pytest.fixture
def runs_root(tmp_path) -> Path:
    root = tmp_path / "runs"
    make_run(root, "a-unit1-jan", "2026-01-10T08:00:00Z", 4.0, dut="SN-1")
    make_run(root, "b-unit2-feb", "2026-02-10T08:00:00Z", 12.0, dut="SN-2")
    make_run(root, "c-unit1-mar", "2026-03-10T08:00:00Z", 6.0, dut="SN-1")
    make_run(root, "d-paper-mar", "2026-03-11T08:00:00Z", 1.0, protocol="paper-sim")
    make_run(root, "e-unit1-cut", "2026-04-01T08:00:00Z", 0.0, dut="SN-1", finished=False)
    return root


def names(out: str) -> list[str]:
    return [line.split()[-1] for line in out.splitlines()[1:]]


def test_index_then_list_filters_by_dut_protocol_date_and_verdict(db_url, runs_root, capsys):
    assert main(["runs", "index", str(runs_root), "--db", db_url]) == 0
    assert "indexed 5 runs (1 cut off)" in capsys.readouterr().out
    cases = {(): ["a-unit1-jan", "b-unit2-feb", "c-unit1-mar", "d-paper-mar", "e-unit1-cut"],
             ("--dut", "SN-1"): ["a-unit1-jan", "c-unit1-mar", "e-unit1-cut"],
             ("--protocol", "paper-sim"): ["d-paper-mar"],
             ("--since", "2026-03-01"): ["c-unit1-mar", "d-paper-mar", "e-unit1-cut"],
             ("--failed",): ["b-unit2-feb", "e-unit1-cut"],
             ("--dut", "SN-1", "--failed", "--since", "2026-02-01T00:00"): ["e-unit1-cut"]}
    for flags, expected in cases.items():
        assert main(["runs", "list", "--db", db_url, *flags]) == 0
        assert names(capsys.readouterr().out) == expected, flags
    assert main(["runs", "list", "--db", db_url, "--failed"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "FAIL (exit 1)" in lines[1] and "ABORTED (cut off)" in lines[2]


def test_reindexing_replaces_a_run_and_follows_its_directory(db_url, runs_root):
    url = parse_db(db_url)
    with ResultsDB.open(url) as db:
        db.index(read_run(runs_root / "a-unit1-jan"))
        record_path = runs_root / "a-unit1-jan" / "record.json"
        record = json.loads(record_path.read_text())
        record["variants"][0]["measurements"][0]["value"] = 99.0
        record["measurements"][0]["value"] = 99.0
        record_path.write_text(json.dumps(record))
        db.index(read_run(runs_root / "a-unit1-jan"))
        assert db.count_runs() == 1
        series = db.trend("pitch_rms_error_arcsec")
        assert [(r.run, r.value) for r in series] == [("a-unit1-jan", 99.0)]
        variants, measurements, devices = db.details(db.find_run("a-unit1-jan").id)
        assert len(variants) == 1 and len(measurements) == 1
        assert {(d.role, d.axis, d.mode) for d in devices} == {("amplifier", "pitch", "cst"),
                                                               ("amplifier", "roll", "voltage")}


def test_show_prints_the_runs_facts_measurements_and_devices(db_url, runs_root, capsys):
    main(["runs", "index", str(runs_root), "--db", db_url])
    capsys.readouterr()
    assert main(["runs", "show", "b-unit2", "--db", db_url]) == 0
    out = capsys.readouterr().out
    assert "dut:         SN-2" in out and "verdict:     FAIL (exit 1)" in out
    assert "pitch_rms_error_arcsec" in out and "[—, 10]" in out and "FAIL" in out
    assert "amplifier" in out and "cst" in out and "identity not recorded" in out
    assert main(["runs", "show", "e-unit1-cut", "--db", db_url]) == 0
    assert "cut off" in capsys.readouterr().out
    assert main(["runs", "show", "nosuchrun", "--db", db_url]) == 2
    assert "no indexed run 'nosuchrun'" in capsys.readouterr().err


def test_trend_prints_the_series_by_date_and_plots_it_with_limits(db_url, runs_root, tmp_path, capsys):
    main(["runs", "index", str(runs_root), "--db", db_url])
    capsys.readouterr()
    plot = tmp_path / "trend.png"
    assert main(["runs", "trend", "pitch_rms_error_arcsec", "--dut", "SN-1", "--db", db_url,
                 "--plot", str(plot)]) == 0
    rows = capsys.readouterr().out.splitlines()[1:-1]
    assert [r.split()[2] for r in rows] == ["a-unit1-jan", "c-unit1-mar"]  # the cut-off run has no value
    assert all("[—, 10]" in r for r in rows)
    assert [r.split()[-1] for r in rows] == ["PASS", "PASS"]  # the report's words, never "ok"
    with Image.open(plot) as image:
        assert image.size == (800, 450)
    assert main(["runs", "trend", "no_such", "--db", db_url]) == 2
    assert "indexed measurements: pitch_rms_error_arcsec" in capsys.readouterr().err


def test_a_version_1_database_is_migrated_in_order_and_keeps_its_rows(db_url):
    url = parse_db(db_url)
    engine = create_engine(url)
    with engine.begin() as conn:
        assert schema.migrate(conn, target=1) == (0, 1)
        conn.execute(insert(schema.Table("runs", schema.MetaData(), *schema._run_columns_v1())).values(
            run_dir="/old/run", name="run", protocol="tracking", verdict="PASS", cut_off=False, faults=0,
            indexed_at=datetime(2026, 1, 1)))
    names_v1 = set(inspect(engine).get_table_names())
    assert names_v1 == {"schema_version", "runs", "variants", "measurements"}
    engine.dispose()
    with ResultsDB.open(url) as db:
        with db.engine.connect() as conn:
            assert schema.version_of(conn) == schema.CURRENT
        old = db.find_run("/old/run")
        assert old.protocol == "tracking" and old.dut is None
        live = inspect(db.engine)
        for table in schema.metadata.sorted_tables:  # what the migrations built is what the code queries
            assert {c["name"] for c in live.get_columns(table.name)} == set(table.columns.keys()), table.name
        assert "ix_runs_dut" in {i["name"] for i in live.get_indexes("runs")}


def test_a_database_from_a_newer_version_is_refused_by_name(db_url, capsys):
    url = parse_db(db_url)
    with ResultsDB.open(url) as db, db.engine.begin() as conn:
        conn.execute(schema.schema_version.update().values(version=schema.CURRENT + 1))
    with pytest.raises(ResultsDBError, match=f"schema version {schema.CURRENT + 1}, newer"):
        ResultsDB.open(url)
    assert main(["runs", "list", "--db", db_url]) == 2


def test_run_indexes_itself_at_its_end(db_url, tmp_path, capsys):
    out = tmp_path / "runs" / "e2e"
    code = main([*RUN, "--out", str(out), "--db", db_url])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"] in (0, 1)
    assert "warning" not in capsys.readouterr().err
    assert main(["runs", "show", "e2e", "--db", db_url]) == 0
    shown = capsys.readouterr().out
    for m in record["measurements"]:
        assert m["name"] in shown
    assert "600 cycles" in shown


def test_default_index_is_beside_the_run_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("ARSSP_HIL_DB", raising=False)
    out = tmp_path / "runs" / "r1"
    main([*RUN, "--out", str(out)])
    with ResultsDB.open(parse_db(str(tmp_path / "runs" / "index.sqlite")), create=False) as db:
        assert [r.name for r in db.list_runs()] == ["r1"]
    # `runs list` here would read ./runs/index.sqlite: the run says where it went and how to list it
    index = tmp_path / "runs" / "index.sqlite"
    assert f"indexed in {index}: `arssp-hil runs list --db {index}`" in capsys.readouterr().err
    capsys.readouterr()
    assert main(["runs", "list", "--db", str(index)]) == 0
    assert "r1" in capsys.readouterr().out


def test_the_listing_command_a_run_names_works_with_a_space_in_its_path(tmp_path, monkeypatch, capsys):
    import re
    import shlex

    monkeypatch.delenv("ARSSP_HIL_DB", raising=False)
    main([*RUN, "--out", str(tmp_path / "my runs" / "r1")])
    (command,) = re.findall(r"`(arssp-hil runs list --db [^`]+)` lists it", capsys.readouterr().err)
    assert main(shlex.split(command)[1:]) == 0
    assert "r1" in capsys.readouterr().out


def test_a_run_in_the_default_folder_says_nothing_of_its_index(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("ARSSP_HIL_DB", raising=False)
    monkeypatch.chdir(tmp_path)
    main([*RUN])
    assert "indexed in" not in capsys.readouterr().err
    capsys.readouterr()
    assert main(["runs", "list"]) == 0
    assert "paper-sim" in capsys.readouterr().out


@pytest.mark.parametrize("setting, message", [
    ("mysql://host/db", "unknown database scheme 'mysql'"),
    ("postgresql://host:notaport/db", "not a database URL"),
    ("://db", "not a database URL"),
    ("postgresql://host:99999/db", "port 99999 is not 1 … 65535"),
    ("sqlite://", "names no file"),
    ("postgresql://host", "names no database"),
])
def test_a_bad_db_setting_is_refused_before_anything_moves(tmp_path, capsys, monkeypatch, setting, message):
    out = tmp_path / "runs" / "r"
    assert main([*RUN, "--out", str(out), "--db", setting]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
    monkeypatch.setenv("ARSSP_HIL_DB", setting)
    assert main([*RUN, "--out", str(out)]) == 2
    assert f"ARSSP_HIL_DB {setting!r}"[:20] in capsys.readouterr().err.replace('"', "'")
    assert not out.exists()


def _run_without_index(tmp_path, capsys, db: str, why: str, name="r"):
    """A run whose database fails: warned before and after, the run's own exit code, the directory
    whole; the next `runs index` adds it."""
    out = tmp_path / "runs" / name
    code = main([*RUN, "--out", str(out), "--db", db])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"] in (0, 1) and record["finished"]
    err = capsys.readouterr().err
    assert why in err and "the run goes on without the index" in err
    assert f"`arssp-hil runs index {out}` adds it" in err
    assert (out / "report.md").is_file()
    return out


def test_an_unreachable_postgresql_server_is_a_warning_and_the_run_goes_on(tmp_path, capsys):
    _run_without_index(tmp_path, capsys, f"postgresql://arssp@/x?host={tmp_path}&port=1", "cannot open")


def test_a_locked_sqlite_index_is_a_warning_and_the_next_index_adds_the_run(tmp_path, capsys, monkeypatch):
    db = tmp_path / "locked.sqlite"
    with ResultsDB.open(parse_db(str(db))):
        pass
    monkeypatch.setattr(ResultsDB, "LOCK_TIMEOUT_S", 0.2)
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    try:
        out = _run_without_index(tmp_path, capsys, str(db), "database is locked")
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert main(["runs", "index", str(out), "--db", str(db)]) == 0
    assert main(["runs", "list", "--db", str(db)]) == 0
    assert names(capsys.readouterr().out.split("\n", 1)[1]) == ["r"]


@pytest.mark.postgres
def test_refused_credentials_are_a_warning_and_the_run_goes_on(pg_server, tmp_path, capsys):
    pg_server.reset()
    out = _run_without_index(tmp_path, capsys, pg_server.url("guard", "wrong"), "password authentication failed")
    assert main(["runs", "index", str(out), "--db", pg_server.url("guard", "right")]) == 0


def test_listing_a_missing_index_is_an_error_and_creates_nothing(tmp_path, capsys):
    db = tmp_path / "none.sqlite"
    assert main(["runs", "list", "--db", str(db)]) == 2
    assert f"no results index at {db}" in capsys.readouterr().err
    assert not db.exists()
    (tmp_path / "junk.sqlite").write_text("not a database\n" * 100)
    assert main(["runs", "list", "--db", str(tmp_path / "junk.sqlite")]) == 2
    assert "not a database" in capsys.readouterr().err


def test_index_names_what_it_could_not_read_and_skips_a_running_run(tmp_path, capsys):
    import fcntl
    import os

    root = tmp_path / "runs"
    make_run(root, "good", "2026-01-01T00:00:00Z", 1.0)
    running = make_run(root, "running", "2026-01-02T00:00:00Z", 1.0, finished=False)
    (make_run(root, "broken", "2026-01-03T00:00:00Z", 1.0) / "record.json").write_text("{not json")
    fd = os.open(running / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        assert main(["runs", "index", str(root), str(tmp_path / "missing"), "--db", str(tmp_path / "i.sqlite")]) == 2
    finally:
        os.close(fd)
    captured = capsys.readouterr()
    assert "indexed 1 runs" in captured.out and "1 still running" in captured.out
    assert "broken/record.json: not JSON" in captured.err and "missing: no such directory" in captured.err
    assert "running: still running" in captured.err


def test_a_bad_since_date_is_a_usage_error(tmp_path, capsys):
    assert main(["runs", "list", "--since", "last week", "--db", str(tmp_path / "i.sqlite")]) == 2
    assert "--since 'last week': expected a date" in capsys.readouterr().err


def test_the_setting_comes_from_db_then_the_environment_then_the_profile(monkeypatch):
    from arssp_hil.results.url import chosen_setting

    monkeypatch.delenv("ARSSP_HIL_DB", raising=False)
    assert chosen_setting(None, None) is None
    assert chosen_setting(None, "lab.sqlite") == ("lab.sqlite", "profile results_db")
    monkeypatch.setenv("ARSSP_HIL_DB", "env.sqlite")
    assert chosen_setting(None, "lab.sqlite") == ("env.sqlite", "ARSSP_HIL_DB")
    assert chosen_setting("cli.sqlite", "lab.sqlite") == ("cli.sqlite", "--db")


def test_a_bad_results_db_in_the_profile_is_refused_naming_it(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("ARSSP_HIL_DB", raising=False)
    profile = tmp_path / "lab.yaml"
    profile.write_text("extends: sim\nname: lab\nresults_db: oracle://db.lab/results\n")
    out = tmp_path / "runs" / "r"
    assert main([*RUN, "--profile", str(profile), "--out", str(out)]) == 2
    assert "profile results_db 'oracle://db.lab/results': unknown database scheme" in capsys.readouterr().err
    assert not out.exists()


def test_a_database_of_other_tables_is_not_taken_for_an_index(db_url):
    url = parse_db(db_url)
    engine = create_engine(url)
    with engine.begin() as conn:
        schema.Table("runs", schema.MetaData(), schema.Column("x", schema.Integer)).create(conn)
    engine.dispose()
    with pytest.raises(ResultsDBError, match="no schema_version: not an arssp-hil index"):
        ResultsDB.open(url)


def test_each_variant_keeps_its_own_measurements(db_url, tmp_path):
    run_dir = make_run(tmp_path / "runs", "compare", "2026-05-01T00:00:00Z", 3.0)
    record = json.loads((run_dir / "record.json").read_text())
    base = json.loads(json.dumps(record["variants"][0]))
    base.update(label="smc, decoupling off", slug="smc-decoupling-off", decoupling=False, counts=False)
    base["measurements"][0]["value"] = 7.0
    record["variants"].insert(0, base)
    (run_dir / "record.json").write_text(json.dumps(record))
    with ResultsDB.open(parse_db(db_url)) as db:
        db.index(read_run(run_dir))
        series = db.trend("pitch_rms_error_arcsec")
        assert [(r.variant, r.value) for r in series] == [("smc-decoupling-off", 7.0), ("smc-decoupling-on", 3.0)]
        variants, measurements, devices = db.details(db.find_run("compare").id)
        assert [(v.slug, v.counts) for v in variants] == [("smc-decoupling-off", False), ("smc-decoupling-on", True)]
        assert sorted(m.slug for m in measurements) == ["smc-decoupling-off", "smc-decoupling-on"]
        assert len(devices) == 4


def test_runs_ending_together_all_reach_a_new_index(db_url, tmp_path):
    """Six runs open a fresh index and write into it at once: none is refused as locked."""
    import threading

    rows = [read_run(make_run(tmp_path / "runs", f"r{i}", "2026-01-01T00:00:00Z", 1.0)) for i in range(6)]
    errors = []

    def end_of_run(one):
        try:
            with ResultsDB.open(parse_db(db_url)) as db:
                db.index(one)
        except ResultsDBError as exc:
            errors.append(str(exc))

    threads = [threading.Thread(target=end_of_run, args=(one,)) for one in rows]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with ResultsDB.open(parse_db(db_url)) as db:
        assert db.count_runs() == 6


def test_a_run_stopped_by_a_device_fault_is_indexed_aborted_with_its_fault(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("ARSSP_HIL_DB", raising=False)
    out = tmp_path / "runs" / "faulted"
    args = [a for a in RUN if a != "--bare"]  # the fault needs the virtual amplifiers
    assert main([*args, "--out", str(out), "--fault", "amplifier-fault:at_s=0.2"]) == 3
    with ResultsDB.open(parse_db(str(tmp_path / "runs" / "index.sqlite")), create=False) as db:
        (run,) = db.list_runs(failed=True)
    assert (run.name, run.verdict, run.exit_code, run.cut_off, run.faults) == ("faulted", "ABORTED", 3, False, 1)
    assert "EMCY 0x2310" in run.first_fault
    assert "results index" not in capsys.readouterr().err


def test_each_device_s_recorded_identity_is_indexed(db_url, tmp_path):
    run_dir = make_run(tmp_path / "runs", "ids", "2026-06-01T00:00:00Z", 3.0, dut="SN-9")
    record = json.loads((run_dir / "record.json").read_text())
    record["variants"][0]["devices"] = {
        "amplifiers": {"pitch": {"node_id": 2, "axis": "pitch", "vendor_id": 0, "product_code": 1, "revision": 1,
                                 "serial": 2130706434, "device_name": "ARSSP axis amplifier",
                                 "software_version": "1.0"}},
        "sensor_boards": {"pitch": {"board_id": 2, "serial": 77, "product_code": 1, "hardware_revision": 3,
                                    "firmware": "0.1"}},
        "autocollimator": {"model": "NORMAT5000", "serial": "AC-42", "firmware": "2.1", "port": "/dev/ttyUSB1"}}
    (run_dir / "record.json").write_text(json.dumps(record))
    with ResultsDB.open(parse_db(db_url)) as db:
        db.index(read_run(run_dir))
        _, _, devices = db.details(db.find_run("ids").id)
    found = {(d.role, d.axis): (d.product, d.revision, d.serial, d.firmware) for d in devices}
    assert found[("amplifier", "pitch")] == ("1", "1", "2130706434", "1.0")
    assert found[("sensor-board", "pitch")] == ("1", "3", "77", "0.1")
    assert found[("autocollimator", None)] == ("NORMAT5000", None, "AC-42", "2.1")
