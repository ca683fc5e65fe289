"""Resource exhaustion and a closed pipe end cleanly: a message and exit 2 or 3, never a traceback."""

from __future__ import annotations

import os
import resource
import subprocess
import sys

import pytest

from arssp_hil.cli import main
from arssp_hil.errors import resource_problem


def _bench(args, cwd, limit=None, stdout=subprocess.PIPE):
    def limited():
        if limit is not None:
            resource.setrlimit(*limit)

    return subprocess.run([sys.executable, "-m", "arssp_hil", *args], cwd=cwd, stdout=stdout,
                          stderr=subprocess.PIPE, text=True, preexec_fn=limited, timeout=300)


@pytest.mark.parametrize("args", [["profiles", "show", "sim"], ["faults", "list"]])
def test_a_closed_output_pipe_ends_quietly(tmp_path, args):
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader (`| head`) has gone
    try:
        proc = _bench(args, tmp_path, stdout=write_end)
    finally:
        os.close(write_end)
    assert proc.returncode == 1 and proc.stderr == ""


def test_too_few_file_descriptors_is_a_message_and_exit_3_with_the_data_kept(tmp_path):
    out = tmp_path / "r"
    proc = _bench(["run", "pointing-accuracy", "--quiet", "--out", str(out),
                   "--set", "protocols.pointing-accuracy.beta_deg=[0]"], tmp_path,
                  limit=(resource.RLIMIT_NOFILE, (12, 12)))
    assert "Traceback" not in proc.stderr
    assert proc.returncode in (2, 3), proc.stderr
    assert "too many open files" in proc.stderr
    if proc.returncode == 3:  # the run had started: its record says why it stopped
        assert "ResourceExhausted" in (out / "record.json").read_text()


def test_too_little_memory_to_load_the_kernel_leaves_no_run_directory(tmp_path):
    out = tmp_path / "r"
    proc = _bench(["run", "paper-sim", "--bare", "--quiet", "--out", str(out)], tmp_path,
                  limit=(resource.RLIMIT_AS, (300_000 * 1024, 300_000 * 1024)))
    assert "Traceback" not in proc.stderr and proc.returncode in (2, 3), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_what_ran_out_is_named():
    import errno

    assert "ulimit -n" in resource_problem(OSError(errno.EMFILE, "Too many open files"))
    assert "out of memory" in resource_problem(MemoryError())
    assert "out of memory" in resource_problem(ImportError("libx.so: failed to map segment from shared object"))
    assert resource_problem(OSError(errno.ENOENT, "No such file")) is None
    assert resource_problem(ImportError("No module named x")) is None


def test_a_memory_error_inside_a_command_is_a_message_not_a_traceback(monkeypatch, capsys):
    import arssp_hil.cli as cli

    def no_memory(args):
        raise MemoryError

    monkeypatch.setitem(cli.COMMANDS, "faults", no_memory)
    assert main(["faults", "list"]) == 3
    err = capsys.readouterr().err
    assert err == "arssp-hil: stopped: out of memory (ulimit -v, or the machine's)\n"
