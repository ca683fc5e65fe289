"""Every Python tool under tools/ starts: its imports resolve against the package as it is (a module
moved or renamed breaks a tool no other test runs) and `--help` exits 0."""

import subprocess
import sys
from pathlib import Path

import pytest

TOOLS = sorted(p for p in (Path(__file__).resolve().parents[1] / "tools").iterdir()
               if p.is_file() and p.read_text(errors="replace").startswith("#!/usr/bin/env python"))


def test_the_python_tools_are_found():
    assert {"benchmark", "mutation", "soak"} <= {p.name for p in TOOLS}


@pytest.mark.parametrize("tool", TOOLS, ids=lambda p: p.name)
def test_a_tool_starts_and_prints_its_help(tool):
    done = subprocess.run([sys.executable, str(tool), "--help"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "usage" in done.stdout.lower()
