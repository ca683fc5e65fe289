"""Run directories: unique per run, never shared, never silently overwritten."""

from __future__ import annotations

import json
import os

import pytest

from arssp_hil.cli import main
from arssp_hil.errors import UsageError
from arssp_hil.runtime.rundir import LOCK_NAME, RunDir, new_run_dir

BARE_RUN = ["run", "paper-sim", "--bare", "--quiet", "--controller", "pid", "--decoupling", "on"]


def test_default_directories_are_distinct_within_one_instant(tmp_path):
    dirs = {new_run_dir("paper-sim", tmp_path) for _ in range(50)}
    assert len(dirs) == 50
    assert all(d.is_dir() and d.name.endswith(tuple("0123456789abcdef")) for d in dirs)


@pytest.mark.slow
def test_default_run_dir_is_named_and_left_without_lock(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(BARE_RUN) in (0, 1)
    (run_dir,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    assert (tmp_path / "runs" / "index.sqlite").is_file()  # the results index beside it (docs/results.md)
    assert run_dir.name.split("-")[1] == "paper"  # <stamp>-paper-sim-<suffix>
    assert "." in run_dir.name.split("-")[0]  # sub-second time
    assert json.loads((run_dir / "record.json").read_text())["finished"] is not None
    assert not (run_dir / LOCK_NAME).exists()


def test_existing_non_empty_out_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "record.json").write_text("earlier run")
    assert main(BARE_RUN + ["--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (out / "record.json").read_text() == "earlier run"


@pytest.mark.slow
def test_force_clears_the_directory_first(tmp_path):
    out = tmp_path / "run"
    (out / "data").mkdir(parents=True)
    (out / "data" / "stale.csv").write_text("x")
    (out / "can-stale.log").write_text("x")
    (out / "record.json").write_text("{}")
    assert main(BARE_RUN + ["--out", str(out), "--force"]) in (0, 1)
    assert not (out / "data" / "stale.csv").exists() and not (out / "can-stale.log").exists()
    assert json.loads((out / "record.json").read_text())["protocol"] == "paper-sim"


@pytest.mark.parametrize("force", [False, True])
def test_a_second_run_into_a_held_directory_is_refused(tmp_path, capsys, force):
    out = tmp_path / "run"
    with RunDir.claim(str(out), "paper-sim") as held:
        (held / "data").mkdir()
        (held / "data" / "first.csv").write_text("first run's rows")
        args = BARE_RUN + ["--out", str(out)] + (["--force"] if force else [])
        assert main(args) == 2
        err = capsys.readouterr().err
        assert "in use by another run" in err and f"pid {os.getpid()}" in err
        assert (held / "data" / "first.csv").read_text() == "first run's rows"
    assert not (out / LOCK_NAME).exists()


@pytest.mark.parametrize("out, message", [("", "empty path"), ("  ", "empty path")])
def test_empty_out_is_refused(tmp_path, monkeypatch, capsys, out, message):
    monkeypatch.chdir(tmp_path)
    assert main(BARE_RUN + ["--out", out]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_out_a_file_or_under_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("keep")
    assert main(BARE_RUN + ["--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(BARE_RUN + ["--out", str(f / "run")]) == 2
    assert str(f / "run") in capsys.readouterr().err
    assert f.read_text() == "keep"


def test_claim_releases_the_lock_on_refusal(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "x").write_text("x")
    with pytest.raises(UsageError):
        RunDir.claim(str(out), "paper-sim")
    assert not (out / LOCK_NAME).exists()
    with pytest.raises(UsageError, match="not a run directory"):
        RunDir.claim(str(out), "paper-sim", force=True)  # x is not a run's: kept
    assert (out / "x").read_text() == "x" and not (out / LOCK_NAME).exists()
    (out / "record.json").write_text("{}")
    with RunDir.claim(str(out), "paper-sim", force=True) as path:
        assert [p.name for p in path.iterdir()] == [LOCK_NAME]


def test_force_never_clears_a_directory_that_is_not_a_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    assert main(BARE_RUN + ["--out", ".", "--force"]) == 2
    assert "not a run directory" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine"
