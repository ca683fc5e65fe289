"""The bench's files under attack: a planted lock, a refused --out, files that are not what they seem."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from arssp_hil.cli import main
from arssp_hil.errors import UsageError
from arssp_hil.runtime.rundir import LOCK_NAME, RunDir
from arssp_hil.safe_files import BadFile, create_new, read_regular_file, replace_text

BARE_RUN = ["run", "paper-sim", "--bare", "--quiet", "--controller", "pid", "--decoupling", "on"]


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_a_planted_lock_symlink_is_refused_and_its_target_untouched(tmp_path, capsys):
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    out = tmp_path / "L"
    out.mkdir()
    (out / LOCK_NAME).symlink_to(victim)
    assert main(BARE_RUN + ["--out", str(out)]) == 2
    assert "symbolic link" in _one_error_line(capsys)
    assert victim.read_text() == "precious\n"
    assert (out / LOCK_NAME).is_symlink() and sorted(p.name for p in out.iterdir()) == [LOCK_NAME]


def test_a_planted_lock_hard_link_is_refused_and_its_target_untouched(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("pid 1 on host since 2026-01-01T00:00:00Z\n")  # even one that looks like a lock
    out = tmp_path / "L"
    out.mkdir()
    os.link(victim, out / LOCK_NAME)
    with pytest.raises(UsageError, match="other links"):
        RunDir.claim(str(out), "paper-sim")
    assert victim.read_text() == "pid 1 on host since 2026-01-01T00:00:00Z\n"


def test_a_fifo_lock_is_refused_without_blocking(tmp_path):
    out = tmp_path / "L"
    out.mkdir()
    os.mkfifo(out / LOCK_NAME)
    with pytest.raises(UsageError, match="not a regular file"):
        RunDir.claim(str(out), "paper-sim")
    assert (out / LOCK_NAME).exists()


def test_out_itself_a_symlink_is_refused(tmp_path, capsys):
    target = tmp_path / "elsewhere"
    target.mkdir()
    (tmp_path / "L").symlink_to(target)
    assert main(BARE_RUN + ["--out", str(tmp_path / "L")]) == 2
    assert "symbolic link" in _one_error_line(capsys)
    assert list(target.iterdir()) == []


def test_a_refused_out_keeps_the_users_lock_file(tmp_path, capsys):
    out = tmp_path / "L"
    out.mkdir()
    (out / LOCK_NAME).write_text("the user's own notes\n")
    (out / "other").write_text("x")
    assert main(BARE_RUN + ["--out", str(out)]) == 2
    assert "not a bench lock" in _one_error_line(capsys)
    assert (out / LOCK_NAME).read_text() == "the user's own notes\n"
    assert (out / "other").read_text() == "x"


def test_a_stale_bench_lock_is_taken_over_and_a_refusal_keeps_the_rest(tmp_path, capsys):
    out = tmp_path / "L"
    out.mkdir()
    (out / LOCK_NAME).write_text("pid 999999 on elsewhere since 2026-01-01T00:00:00Z\n")  # a run that died
    (out / "other").write_text("x")
    assert main(BARE_RUN + ["--out", str(out)]) == 2
    assert "not empty" in _one_error_line(capsys)
    assert (out / "other").read_text() == "x"
    (out / "other").unlink()
    with RunDir.claim(str(out), "paper-sim") as path:
        assert f"pid {os.getpid()} " in (path / LOCK_NAME).read_text()
    assert list(out.iterdir()) == []


def test_force_removes_links_in_an_earlier_run_without_following_them(tmp_path):
    keep = tmp_path / "keep"
    (keep / "inner").mkdir(parents=True)
    (keep / "inner" / "file").write_text("mine")
    out = tmp_path / "run"
    out.mkdir()
    (out / "record.json").write_text("{}")
    (out / "data").symlink_to(keep)
    (out / "log").symlink_to(keep / "inner" / "file")
    with RunDir.claim(str(out), "paper-sim", force=True) as path:
        assert [p.name for p in path.iterdir()] == [LOCK_NAME]
    assert (keep / "inner" / "file").read_text() == "mine"


def test_create_new_never_follows_or_truncates(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious")
    (tmp_path / "link").symlink_to(victim)
    for name in ("link", "victim"):
        with pytest.raises(FileExistsError):
            create_new(tmp_path / name)
    replace_text(tmp_path / "link", "new")  # replaces the link itself
    assert victim.read_text() == "precious" and not (tmp_path / "link").is_symlink()
    assert (tmp_path / "link").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "victim"]  # no temporary left


def test_read_regular_file_refuses_fifo_device_link_and_oversize(tmp_path):
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "zero").symlink_to("/dev/zero")
    (tmp_path / "big").write_bytes(b"x" * 101)
    (tmp_path / "ok").write_bytes(b"x" * 100)
    for name, why in (("fifo", "not a regular file"), ("zero", "symbolic link"), ("big", "101 bytes")):
        with pytest.raises(BadFile, match=why):
            read_regular_file(tmp_path / name, 100)
    with pytest.raises(BadFile, match="not a regular file"):
        read_regular_file(Path("/dev/zero"), 100)
    assert read_regular_file(tmp_path / "ok", 100) == b"x" * 100


def test_run_readers_refuse_a_fifo_or_dev_zero_instead_of_hanging_or_filling_memory(tmp_path):
    from arssp_hil.imaging.run_trace import load_traces
    from arssp_hil.results.cli import in_progress
    from arssp_hil.runtime.recorder import read_cycles

    run = tmp_path / "run"
    run.mkdir()
    os.mkfifo(run / "record.json")
    with pytest.raises(UsageError, match="not a regular file"):
        load_traces(run)
    os.mkfifo(run / LOCK_NAME)
    assert in_progress(run) is False  # a FIFO there is no run's lock, and opening it does not wait
    (run / "cycles.csv").symlink_to("/dev/zero")
    with pytest.raises(BadFile, match="symbolic link"):
        read_cycles(run / "cycles.csv")


def test_the_run_record_is_never_written_through_a_planted_temporary_link(tmp_path):
    from arssp_hil.runtime.record import RunRecord
    from arssp_hil.runtime.record_json import write_record

    victim = tmp_path / "victim"
    victim.write_text("precious")
    run = tmp_path / "run"
    run.mkdir()
    (run / "record.json.tmp").symlink_to(victim)
    (run / "record.json").symlink_to(victim)
    write_record(run, RunRecord(protocol="paper-sim"))
    assert victim.read_text() == "precious"
    assert not (run / "record.json").is_symlink()
    assert '"protocol": "paper-sim"' in (run / "record.json").read_text()
    assert sorted(p.name for p in run.iterdir()) == ["record.json", "record.json.tmp"]
