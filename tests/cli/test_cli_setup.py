"""The command line a new user meets first: --version, bare help, `run --help`, and runs refused
before they start (no run directory, no index entry, one line, exit 2)."""

import sqlite3
from importlib.metadata import version

import pytest

from arssp_hil import cli
from arssp_hil.errors import UsageError
from arssp_hil.protocols import registry
from arssp_hil.runtime.rundir import RunDir


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out == f"arssp-hil {version('arssp-hil')}\n"


def test_bare_command_prints_help_and_exits_0(capsys):
    assert cli.main([]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("usage: arssp-hil") and err == ""
    for command in ("run", "report", "devices", "profiles", "sweep", "runs"):
        assert command in out


def test_a_usage_mistake_is_one_line_without_a_doubled_prefix(capsys):
    assert cli.main(["run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.count("arssp-hil:") == 1
    assert err.startswith("arssp-hil: error: run: the following arguments are required: protocol")


def _run_help(capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        cli.main(["run", "--help"])
    assert stop.value.code == 0
    return capsys.readouterr().out


def test_run_help_lists_each_protocol_with_its_bench_time(capsys):
    out = _run_help(capsys)
    rows = out[out.index("protocols, their bench time"):].splitlines()
    for name, protocol in registry.protocols().items():
        row = next(r for r in rows if r.split()[:1] == [name])
        assert f" {protocol.bench_time}  {protocol.description}" in row and row[0] == " " and " s" in protocol.bench_time


def test_run_help_states_every_options_default(capsys):
    """Every option taking a value says its default (flags are off unless given)."""
    run = cli.build_parser()._subparsers._group_actions[0].choices["run"]
    formatter = cli._HelpFormatter("arssp-hil run")
    for action in run._actions:
        if action.option_strings and action.nargs != 0:
            assert "default" in formatter._get_help_string(action), action.option_strings
    out = " ".join(_run_help(capsys).split())
    assert "(default: lockstep for virtual devices" in out and "(default: 0)" in out and "(default: candump)" in out


def _refused(capsys, tmp_path, monkeypatch, *argv, exit_code=2):
    monkeypatch.chdir(tmp_path)
    code = cli.main(["run", *argv, "--can-log", "none"])
    err = capsys.readouterr().err
    assert code == exit_code, err
    prefix = "arssp-hil: error: " if exit_code == 2 else "arssp-hil: stopped: "
    assert err.count("\n") == 1 and err.startswith(prefix), err
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "a refused run left files behind"
    return err


def test_an_unknown_controller_leaves_no_run_directory(capsys, tmp_path, monkeypatch):
    err = _refused(capsys, tmp_path, monkeypatch, "tracking", "--controller", "nope")
    assert "unknown controller 'nope'" in err


def test_an_unknown_controller_with_out_leaves_no_run_directory(capsys, tmp_path, monkeypatch):
    _refused(capsys, tmp_path, monkeypatch, "pointing-accuracy", "--controller", "nope", "--out", "mine")


def test_a_bad_option_leaves_no_run_directory(capsys, tmp_path, monkeypatch):
    _refused(capsys, tmp_path, monkeypatch, "tracking", "--cpu", "0")   # --cpu with lockstep pacing


def test_devices_not_found_leave_no_run_directory(capsys, tmp_path, monkeypatch):
    """An external profile whose CAN channels and serial ports are not there: refused at once."""
    absent = tmp_path.parent / f"{tmp_path.name}-no-such-tty"
    err = _refused(capsys, tmp_path, monkeypatch, "tracking", "--profile", "vcan",
                   "--set", "devices.can.actuators.channel=arsspnone0",
                   "--set", "devices.can.sensors.channel=arsspnone1",
                   "--set", f"devices.turntable.port={absent}",
                   "--set", f"devices.autocollimator.port={absent}", exit_code=3)
    assert "devices not found, nothing was started" in err
    assert "arsspnone0" in err and "arsspnone1" in err and "turntable" in err and "autocollimator" in err
    assert "arssp-hil devices check --profile vcan" in err


def _indexed_runs(db_path) -> int:
    with sqlite3.connect(db_path) as db:
        return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]


def test_a_refusal_inside_the_runner_removes_its_fresh_directory(capsys, tmp_path, monkeypatch):
    """A UsageError the runner raises before it writes the record: the directory the claim made is
    removed and nothing is indexed; an --out directory that existed before stays."""
    from arssp_hil.protocols import runner

    def refuse(opts, progress):
        assert opts.out_dir.is_dir()
        raise UsageError("refused by the runner")

    monkeypatch.setattr(runner, "run", refuse)
    monkeypatch.setenv("ARSSP_HIL_JIT", "0")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "tracking", "--can-log", "none"]) == 2
    assert capsys.readouterr().err == "arssp-hil: error: refused by the runner\n"
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["index.sqlite"]
    assert _indexed_runs(tmp_path / "runs" / "index.sqlite") == 0
    (tmp_path / "kept").mkdir()
    assert cli.main(["run", "tracking", "--out", "kept", "--can-log", "none"]) == 2
    assert (tmp_path / "kept").is_dir() and list((tmp_path / "kept").iterdir()) == []


def test_a_stop_before_the_record_leaves_no_directory_and_no_false_advice(capsys, tmp_path, monkeypatch):
    """Ctrl-C while the run starts up, before its first record: no run directory, no index entry, and
    no advice to index a directory that holds no run."""
    from arssp_hil.protocols import runner

    def interrupted(opts, progress):
        assert opts.out_dir.is_dir()
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run", interrupted)
    monkeypatch.setenv("ARSSP_HIL_JIT", "0")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "tracking", "--out", "early", "--can-log", "none"]) == 3
    err = capsys.readouterr().err
    assert err == "arssp-hil: stopped: interrupted\n", err
    assert not (tmp_path / "early").exists()
    assert _indexed_runs(tmp_path / "index.sqlite") == 0


def test_discard_removes_only_an_empty_directory_the_claim_made(tmp_path):
    fresh = RunDir.claim(str(tmp_path / "fresh"), "tracking")
    fresh.discard()
    assert not (tmp_path / "fresh").exists()
    used = RunDir.claim(str(tmp_path / "used"), "tracking")
    (tmp_path / "used" / "record.json").write_text("{}")
    used.discard()
    assert (tmp_path / "used" / "record.json").is_file()
    (tmp_path / "before").mkdir()
    RunDir.claim(str(tmp_path / "before"), "tracking").discard()
    assert (tmp_path / "before").is_dir()
