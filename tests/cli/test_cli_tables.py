"""The CLI's tables into a pipe or a log: 132 columns unless $COLUMNS says otherwise, and every fault's
name whole, as `--fault NAME:…` takes it."""

from __future__ import annotations

import pytest

from arssp_hil.cli import main
from arssp_hil.runtime.faults import FAULTS


def _set_columns(monkeypatch, columns: str | None) -> None:
    if columns is None:
        monkeypatch.delenv("COLUMNS", raising=False)
    else:
        monkeypatch.setenv("COLUMNS", columns)


def _table_width(out: str) -> int:
    return max(len(line) for line in out.splitlines() if line.startswith("┏"))


@pytest.mark.parametrize("columns", [None, "80"])
def test_every_fault_name_is_printed_whole_on_one_line(capsys, monkeypatch, columns):
    _set_columns(monkeypatch, columns)
    assert main(["faults", "list"]) == 0
    out = capsys.readouterr().out
    cells = {cell.strip() for line in out.splitlines() for cell in line.split("│")}
    assert set(FAULTS) <= cells
    assert _table_width(out) == int(columns or 132)


@pytest.mark.parametrize("columns", [None, "100"])
def test_devices_check_table_is_as_wide_as_a_log_or_columns_allows(capsys, monkeypatch, columns):
    _set_columns(monkeypatch, columns)
    assert main(["devices", "check"]) == 0
    assert _table_width(capsys.readouterr().out) == int(columns or 132)
