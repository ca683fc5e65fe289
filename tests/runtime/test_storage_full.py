"""A full disk or an unwritable output: exit 3 once the run has started (2 before), one
message naming the path, the motors stopped and the message saying so, no temp file left.

The disk fills for real in a subprocess: RLIMIT_FSIZE (EFBIG at the limit; works wherever Python
runs, root or not) and, where a private mount namespace is allowed, a 300 kB tmpfs (ENOSPC) and a
read-only tmpfs."""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from arssp_hil.cli import main

RUN = [sys.executable, "-m", "arssp_hil", "run", "paper-sim", "--quiet", "--controller", "pid",
       "--decoupling", "on"]
CAN_UNSHARE = shutil.which("unshare") is not None and subprocess.run(
    ["unshare", "-rm", "sh", "-c", "d=$(mktemp -d) && mount -t tmpfs -o size=64k tmpfs $d"],
    capture_output=True).returncode == 0


def _limited(max_bytes: int):
    def preexec():
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))
    return preexec


def _leftover_tmp(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if p.name.endswith(".tmp")]


@pytest.mark.slow
def test_file_size_limit_mid_run_is_exit_3_motors_stopped(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(RUN + ["--out", str(out)], preexec_fn=_limited(100_000), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    stopped = [line for line in r.stderr.splitlines() if line.startswith("arssp-hil: stopped:")]
    assert len(stopped) == 1 and "File too large" in stopped[0] and "motors stopped" in stopped[0]
    assert str(out) in stopped[0]
    record = json.loads((out / "record.json").read_text())
    assert record["exit_code"] == 3 and record["finished"] is not None
    assert [f["kind"] for f in record["faults"]] == ["StorageError"]
    (variant,) = record["variants"]
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}
    assert variant["cycles_recorded"] > 0
    assert not _leftover_tmp(tmp_path)


def test_write_record_removes_its_temp_file_when_the_disk_refuses(tmp_path):
    script = ("import sys; from pathlib import Path; from arssp_hil.runtime.record_json import write_record\n"
              "from arssp_hil.errors import StorageError\n"
              "d = Path(sys.argv[1]); write_record(d, {'protocol': 'x'})\n"
              "try:\n    write_record(d, {'protocol': 'x', 'big': 'y' * 50000})\n"
              "except StorageError as e:\n    print(e)\n")
    r = subprocess.run([sys.executable, "-c", script, str(tmp_path)], preexec_fn=_limited(10_000),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "record.json: cannot write the run record (File too large)" in r.stdout
    assert json.loads((tmp_path / "record.json").read_text()) == {"protocol": "x"}  # the last good one
    assert not _leftover_tmp(tmp_path)


@pytest.mark.slow
def test_record_unwritable_at_the_end_is_one_exit_3_message(tmp_path):
    """A limit below the record's own size: the record cannot be written at all."""
    out = tmp_path / "run"
    r = subprocess.run(RUN + ["--bare", "--out", str(out)], preexec_fn=_limited(600), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    assert f"{out / 'record.json'}: cannot write the run record (File too large)" in r.stderr
    assert not _leftover_tmp(tmp_path)


def _in_tmpfs(tmp_path: Path, mount_opts: str, args: list[str]) -> subprocess.CompletedProcess:
    """Run the CLI with a tmpfs mounted at tmp_path/m in a private mount namespace; copy the result
    to tmp_path/copy before the namespace (and its tmpfs) goes."""
    m, copy = tmp_path / "m", tmp_path / "copy"
    m.mkdir()
    cmd = " ".join(f"'{a}'" for a in args)
    script = (f"mount -t tmpfs -o {mount_opts} tmpfs {m} && {cmd}; rc=$?; "
              f"cp -a {m} {copy}; exit $rc")
    return subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, timeout=300)


@pytest.mark.slow
@pytest.mark.skipif(not CAN_UNSHARE, reason="no private mount namespace here (unshare -rm, mount)")
def test_disk_full_on_a_tiny_tmpfs_is_exit_3_motors_stopped(tmp_path):
    r = _in_tmpfs(tmp_path, "size=300k", RUN + ["--out", str(tmp_path / "m" / "run")])
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    stopped = [line for line in r.stderr.splitlines() if line.startswith("arssp-hil: stopped:")]
    assert len(stopped) == 1
    assert "No space left on device" in stopped[0] and "motors" in stopped[0]
    run = tmp_path / "copy" / "run"
    record = json.loads((run / "record.json").read_text())  # the last one that fitted: a real record
    assert record["variants"] and record["protocol"] == "paper-sim"
    assert not _leftover_tmp(tmp_path / "copy")


@pytest.mark.skipif(not CAN_UNSHARE, reason="no private mount namespace here (unshare -rm, mount)")
@pytest.mark.slow
def test_read_only_out_is_refused_before_the_run(tmp_path):
    r = _in_tmpfs(tmp_path, "ro", RUN + ["--bare", "--out", str(tmp_path / "m" / "run")])
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert f"{tmp_path / 'm' / 'run'}: cannot create the run directory there (Read-only file system)" in r.stderr


@pytest.mark.slow
def test_report_whose_plots_is_a_file_is_exit_2(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "paper-sim", "--bare", "--quiet", "--controller", "pid", "--decoupling", "on",
                 "--out", str(out)]) in (0, 1)
    shutil.rmtree(out / "plots")
    (out / "plots").write_text("not a directory")
    capsys.readouterr()
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err
    assert "plots" in err and "cannot write the plots" in err
