"""A non-editable install carries the wire definitions and the profiles inside `arssp_hil` (SPEC §1)."""

import pytest
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_holds_drivers_and_profiles_under_arssp_hil(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                    "-w", str(tmp_path), str(ROOT)], check=True, capture_output=True, timeout=300)
    (wheel,) = tmp_path.glob("arssp_hil-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in ("arssp_hil/drivers/amplifier.eds", "arssp_hil/drivers/sensor_boards.dbc",
                     "arssp_hil/drivers/turntable_commands.yaml", "arssp_hil/drivers/autocollimator_lines.yaml",
                     "arssp_hil/bench_profiles/sim.yaml", "arssp_hil/bench_profiles/paper-2023.yaml",
                     "arssp_hil/bench_profiles/vcan.yaml", "arssp_hil/bench_profiles/lab.yaml",
                     "arssp_hil/imaging/__init__.py", "arssp_hil/results/__init__.py", "arssp_hil/cli.py"):
        assert required in names
    top_level = {n.split("/")[0] for n in names if not n.startswith("arssp_hil-")}
    assert top_level == {"arssp_hil"}
