"""Links planted where the bench keeps its files: the results index (SQLite) opened through a link,
and a run directory swapped for a link after it was claimed. Each victim stays untouched."""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

import pytest

from arssp_hil.cli import main
from arssp_hil.errors import StorageError
from test_files_safety import _one_error_line
from test_results_db import RUN, make_run

VICTIM_BYTES = b"precious, not a database\n"


def _victim_db(path: Path) -> bytes:
    """An SQLite file of someone else's, with one table; its bytes."""
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE theirs (x INTEGER)")
        conn.execute("INSERT INTO theirs VALUES (42)")
    conn.close()
    return path.read_bytes()


@pytest.mark.parametrize("victim_kind", ["file", "database"])
def test_an_index_file_that_is_a_link_is_refused_and_its_target_untouched(tmp_path, capsys, monkeypatch, victim_kind):
    victim = tmp_path / "victim"
    if victim_kind == "file":
        victim.write_bytes(VICTIM_BYTES)
        before = VICTIM_BYTES
    else:
        before = _victim_db(victim)
    monkeypatch.chdir(tmp_path)
    root = Path("runs")
    make_run(root, "a", "2026-01-10T08:00:00Z", 4.0)
    (root / "index.sqlite").symlink_to(victim)
    for argv in (["runs", "index", "runs"], ["runs", "list"]):  # the default index, runs/index.sqlite
        assert main(argv) == 2
        line = _one_error_line(capsys)
        assert "symbolic link" in line and "index.sqlite" in line
    assert victim.read_bytes() == before
    assert sorted(p.name for p in root.iterdir()) == ["a", "index.sqlite"]


def test_an_index_folder_that_is_a_link_is_refused_and_its_target_untouched(tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "runs").symlink_to(elsewhere)
    make_run(tmp_path / "real", "a", "2026-01-10T08:00:00Z", 4.0)
    assert main(["runs", "index", str(tmp_path / "real"), "--db", str(tmp_path / "runs" / "index.sqlite")]) == 2
    assert "its folder is a symbolic link" in _one_error_line(capsys)
    assert list(elsewhere.iterdir()) == []


@pytest.mark.parametrize("side", ["-journal", "-wal"])
def test_a_link_planted_as_the_index_s_journal_is_refused_and_its_target_untouched(tmp_path, capsys, side):
    victim = tmp_path / "victim"
    victim.write_bytes(VICTIM_BYTES)
    root = tmp_path / "runs"
    make_run(root, "a", "2026-01-10T08:00:00Z", 4.0)
    db = root / "index.sqlite"
    assert main(["runs", "index", str(root), "--db", str(db)]) == 0
    capsys.readouterr()
    (root / f"index.sqlite{side}").symlink_to(victim)
    assert main(["runs", "index", str(root), "--db", str(db)]) == 2
    assert f"its {side[1:]} file is a symbolic link" in _one_error_line(capsys)
    assert victim.read_bytes() == VICTIM_BYTES


def test_a_run_beside_a_linked_index_warns_runs_and_leaves_the_target_untouched(tmp_path, capsys):
    victim = tmp_path / "victim"
    before = _victim_db(victim)
    root = tmp_path / "runs"
    root.mkdir()
    (root / "index.sqlite").symlink_to(victim)
    assert main(RUN + ["--out", str(root / "r")]) == 0
    err = capsys.readouterr().err
    assert "symbolic link" in err and "the run goes on without the index" in err and "Traceback" not in err
    assert (root / "r" / "record.json").is_file()
    assert victim.read_bytes() == before


def _tree(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): None if p.is_dir() else p.read_bytes() for p in folder.rglob("*")}


@pytest.fixture
def victim_dir(tmp_path) -> Path:
    victim = tmp_path / "victim"
    (victim / "data").mkdir(parents=True)
    (victim / "theirs").write_text("precious")
    return victim


@pytest.mark.parametrize("can_log", [False, True], ids=["bare", "virtual-with-can-log"])
def test_a_run_directory_swapped_for_a_link_mid_run_writes_nothing_through_it(tmp_path, capsys, monkeypatch,
                                                                               victim_dir, can_log):
    """Between the claim and the first record: the run keeps writing into the directory it claimed
    (renamed away), nothing lands in the link's target, and the run ends with exit 3 saying where."""
    from arssp_hil.results.indexer import RunIndexer

    before = _tree(victim_dir)
    out, moved = tmp_path / "runs" / "r", tmp_path / "runs" / "r.moved"
    try_open = RunIndexer.try_open

    def swap_then_open(self, root):
        out.rename(moved)
        out.symlink_to(victim_dir)
        try_open(self, root)

    monkeypatch.setattr(RunIndexer, "try_open", swap_then_open)
    argv = [a for a in RUN if a != "--bare"] + ["--can-log", "blf"] if can_log else RUN
    assert main(argv + ["--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "was replaced while held (a symbolic link there now)" in err and f"now at {moved}" in err
    assert _tree(victim_dir) == before
    written = _tree(moved)
    assert {"record.json", "profile.yaml", "report.md", "junit.xml"} <= set(written)
    assert any(name.startswith("data/") for name in written) and "plots" in written
    assert ".lock" not in written
    assert can_log == any(name.startswith("can-") and name.endswith(".blf") for name in written)


def test_files_below_a_held_directory_go_into_it_after_a_swap(tmp_path, victim_dir):
    from arssp_hil.runtime.rundir import RunDir
    from arssp_hil.safe_files import create_fresh, create_new, make_dirs, read_regular_file, replace_text

    before = _tree(victim_dir)
    out, moved = tmp_path / "r", tmp_path / "r.moved"
    with pytest.raises(StorageError, match="replaced while held"), RunDir.claim(str(out), "paper-sim") as path:
        path.rename(moved)
        path.symlink_to(victim_dir)
        make_dirs(path / "data" / "deep")
        with create_new(path / "data" / "deep" / "a.csv") as f:
            f.write("a")
        with create_fresh(path / "theirs") as f:
            f.write("b")
        replace_text(path / "data" / "c.txt", "c", fsync=True)
        assert read_regular_file(path / "theirs", 10) == b"b"
        with pytest.raises(FileExistsError):
            create_new(path / "theirs")
    assert _tree(victim_dir) == before
    assert _tree(moved) == {"data": None, "data/deep": None, "data/deep/a.csv": b"a", "theirs": b"b",
                            "data/c.txt": b"c"}
