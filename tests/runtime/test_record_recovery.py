"""Reading a run back: only files inside RUN_DIR, torn last rows, CSV errors by line; the
cycle CSV is the csv module's own bytes."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from arssp_hil.cli import main
from arssp_hil.runtime.recorder import CYCLE_COLUMNS, CycleRecorder, read_cycles

BARE_RUN = ["run", "paper-sim", "--bare", "--quiet", "--controller", "pid", "--decoupling", "on"]


@pytest.fixture(scope="module")
def bare_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bare") / "run"
    assert main(BARE_RUN + ["--out", str(out)]) in (0, 1)
    return out


def _with_data(run_dir, data: str):
    record = json.loads((run_dir / "record.json").read_text())
    record["variants"][0]["data"] = data
    (run_dir / "record.json").write_text(json.dumps(record))


@pytest.mark.parametrize("data", ["../../../../etc/passwd", "/etc/passwd", "data/../../outside.csv"])
@pytest.mark.slow
def test_report_refuses_data_outside_the_run_directory(bare_run, tmp_path, capsys, data):
    import shutil

    run_dir = tmp_path / "copy"
    shutil.copytree(bare_run, run_dir)
    (tmp_path / "outside.csv").write_text(",".join(CYCLE_COLUMNS) + "\n")
    _with_data(run_dir, data)
    capsys.readouterr()
    assert main(["report", str(run_dir)]) == 2
    err = capsys.readouterr().err
    assert "lies outside the run directory" in err and repr(data) in err


def test_torn_last_row_is_left_out(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("t_s,x\n0.001,1\n0.002,2\n0.003,3.")  # killed mid-row: no line break at the end
    assert list(read_cycles(path)["t_s"]) == [0.001, 0.002]
    path.write_text("t_s,x\n0.001,1\n0.002,2\n0.00")
    assert list(read_cycles(path)["t_s"]) == [0.001, 0.002]
    path.write_text("t_s,x\n0.001,1\n0.002,2\n0.003,3\r\n")
    assert list(read_cycles(path)["t_s"]) == [0.001, 0.002, 0.003]
    path.write_text("t_s,x\n0.001,1\nabc,2")  # not the start of a row: garbage, named
    with pytest.raises(ValueError, match="line 3"):
        read_cycles(path)


def test_bad_row_names_its_line(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("t_s,x\n0.001,1\n0.002,zz\n0.003,3\n")
    with pytest.raises(ValueError, match="line 3: could not convert"):
        read_cycles(path)
    path.write_text("t_s,x\n0.001,1\n0.002\n")
    with pytest.raises(ValueError, match="line 3: 1 fields, the header has 2"):
        read_cycles(path)


@pytest.mark.slow
def test_report_names_the_line_of_a_bad_cycle_row(bare_run, tmp_path, capsys):
    import shutil

    run_dir = tmp_path / "copy"
    shutil.copytree(bare_run, run_dir)
    csv_path = run_dir / "data" / "pid-decoupling-on.csv"
    lines = csv_path.read_text().splitlines(keepends=True)
    lines[10] = "garbage\n"
    csv_path.write_text("".join(lines))
    capsys.readouterr()
    assert main(["report", str(run_dir)]) == 2
    assert "line 11:" in capsys.readouterr().err


def test_the_cycle_csv_is_byte_for_byte_what_csv_writer_writes(tmp_path):
    """The recorder joins each row of numbers itself, reusing the text of a field equal to the one
    above; the file is the csv module's own bytes, across flushes, for every kind of number a row
    holds (signed zeros, nan, ±inf, extremes, ints, numpy scalars, a value repeated as another type
    or sign), and reads back."""
    values = [0.0, -0.0, float("nan"), float("inf"), -float("inf"), 1e22, 5e-324, -1.7976931348623157e308,
              0.1 + 0.2, 1 / 3, 7, -3, np.float64(2.5e-7), np.int64(4)]
    rows = [[values[(k + j) % len(values)] for j in range(len(CYCLE_COLUMNS))] for k in range(7)]
    rows += [rows[-1], list(rows[-1]), [-x if type(x) is float else x for x in rows[-1]],  # the row above again,
             [int(x) if type(x) is float and x.is_integer() else x for x in rows[-1]]]     # signs, types
    rows += [[float(x) if type(x) is int else x for x in rows[-1]], [k * 1e-3 for k in range(len(CYCLE_COLUMNS))]]
    with CycleRecorder(tmp_path / "ours.csv", flush_every=3) as recorder:
        for row in rows:
            recorder.write(row)
    with (tmp_path / "csv.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CYCLE_COLUMNS)
        writer.writerows(rows)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "csv.csv").read_bytes()
    assert recorder.rows == len(rows) and read_cycles(tmp_path / "ours.csv")["t_s"].shape == (len(rows),)
