"""`arssp-hil runs show`: one column of values however long the names; no verdict without limits."""

from __future__ import annotations

import json

from arssp_hil.cli import main

MEASUREMENTS = [
    {"name": "pitch_pointing_rms_arcsec", "value": 0.36, "unit": "arcsec", "low": 0.0, "high": 20.0,
     "passed": True},
    {"name": "pitch_pointing_dynamic_peak_arcsec_of_a_long_name", "value": 95.0, "unit": "arcsec",
     "low": 0.0, "high": 90.0, "passed": False},
    {"name": "pitch_holding_rms_arcsec", "value": 0.02, "unit": "arcsec", "low": None, "high": None,
     "passed": True},
]


def test_values_line_up_and_a_measurement_without_limits_has_no_verdict(tmp_path, capsys):
    run_dir = tmp_path / "runs" / "r1"
    run_dir.mkdir(parents=True)
    variant = {"label": "smc, decoupling on", "slug": "smc-decoupling-on", "controller": "smc",
               "decoupling": True, "counts": True, "completed": True, "measurements": MEASUREMENTS,
               "data": "data/x.csv", "cycles_recorded": 1000}
    (run_dir / "record.json").write_text(json.dumps({
        "protocol": "pointing-accuracy", "profile": "sim", "profile_source": "sim", "controller": "smc",
        "decoupling": "on", "pacing": "lockstep", "backend": "virtual", "seed": 0,
        "started": "2026-01-10T08:00:00Z", "finished": "2026-01-10T08:01:00Z", "passed": False, "exit_code": 1,
        "measurements": [{**m, "variant": "smc-decoupling-on"} for m in MEASUREMENTS], "faults": [],
        "notes": [], "variants": [variant]}))
    db = f"sqlite:///{tmp_path / 'index.sqlite'}"
    assert main(["runs", "index", str(tmp_path / "runs"), "--db", db]) == 0
    capsys.readouterr()
    assert main(["runs", "show", "r1", "--db", db]) == 0
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if "arcsec" in line}
    ends = {name: line.index(" arcsec") for name, line in rows.items()}
    assert len(rows) == 3 and len(set(ends.values())) == 1, rows
    assert rows["pitch_pointing_rms_arcsec"].endswith(" PASS")
    assert rows["pitch_pointing_dynamic_peak_arcsec_of_a_long_name"].endswith(" FAIL")
    assert rows["pitch_holding_rms_arcsec"].endswith(" —")
