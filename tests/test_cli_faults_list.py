"""`arssp-hil faults list` into a pipe or a log: every fault's name whole, as `--fault NAME:…` takes it."""

from __future__ import annotations

from arssp_hil.cli import main
from arssp_hil.runtime.faults import FAULTS


def test_every_fault_name_is_printed_whole_on_one_line(capsys):
    assert main(["faults", "list"]) == 0
    cells = {cell.strip() for line in capsys.readouterr().out.splitlines() for cell in line.split("│")}
    assert set(FAULTS) <= cells
