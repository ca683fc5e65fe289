"""A new protocol is one module and one registration: a module defining a `Protocol` and an entry
point in the group `arssp_hil.protocols` (a `.dist-info` on PYTHONPATH), nothing in arssp_hil edited.
The CLI in a subprocess then runs it, records and reports it, lists it in `run --help` and validates
its profile section."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PLUGIN = '''
"""`dwell`: every axis holds 0 for `duration_s`; the RMS angle error per axis."""

from dataclasses import dataclass, field
from pathlib import Path

from matplotlib.figure import Figure

from arssp_hil.profile.vocabulary import Num
from arssp_hil.protocols import metrics
from arssp_hil.protocols.measurement import measure
from arssp_hil.protocols.plugin import LIMITS, Protocol
from arssp_hil.protocols.references import zero
from arssp_hil.runtime.record import RunRecord, VariantRecord, when_set
from arssp_hil.runtime.recorder import read_cycles
from arssp_hil.runtime.session import VariantSession
from arssp_hil.units import rad_to_deg


@dataclass(slots=True)
class DwellRecord(RunRecord):
    dwell_s: float | None = field(default=None, metadata=when_set())


@dataclass(slots=True)
class DwellVariant(VariantRecord):
    dwell_cycles: int | None = field(default=None, metadata=when_set())


class Dwell(Protocol):
    name = "dwell"
    description = "every axis holds 0; RMS angle error per axis"
    bench_time = "0.5 s"
    uses_instruments = False
    schema = {"duration_s": Num(positive=True, high=10.0), "limits": LIMITS}
    defaults = {"duration_s": 0.5, "limits": {"pitch_dwell_rms_deg": [0.0, 1.0]}}
    measurements = (("{axis}_dwell_rms_deg", "deg"),)
    record_type = DwellRecord
    variant_type = DwellVariant

    def record_facts(self, opts, record):
        record.dwell_s = float(opts.profile.data["protocols"]["dwell"]["duration_s"])

    def run_variant(self, opts, variant, progress, stop, result):
        cfg = opts.profile.data["protocols"]["dwell"]
        n = int(round(cfg["duration_s"] / opts.profile.data["sample_time_s"]))
        with VariantSession(opts, variant, result, stop) as session:
            session.loop.run(n, (zero, zero, zero))
        result.dwell_cycles = n
        c = read_cycles(Path(opts.out_dir) / result.data)
        result.measurements = [measure(f"{axis}_dwell_rms_deg", metrics.rms(rad_to_deg(c[f"theta_{axis}_rad"])),
                                       "deg", cfg["limits"]) for axis in ("pitch", "roll")]

    def report_sections(self, run, blocks):
        return [blocks.Section(f"Dwell — {v.label}", [blocks.Table(["cycles held"], [[blocks.fmt(v.dwell_cycles)]])],
                               level=3) for v in run.variants]

    def plots(self, run, with_data, out, figures):
        found = []
        for variant, data in with_data:
            fig = Figure(figsize=(4, 3))
            fig.add_subplot().plot(*figures.thin(data["t_s"], rad_to_deg(data["theta_pitch_rad"])))
            found.append(figures.save(fig, out, f"dwell_{variant.slug}.png", "Dwell: pitch"))
        return found


protocol = Dwell()
'''

SECTION = "protocols:\n  dwell:\n    duration_s: 0.3\n    limits: {{{limits}: [0.0, 1.0]}}\n"


def _cli(args, plugins: Path | None, cwd: Path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(plugins or ""),
                                                                 os.environ.get("PYTHONPATH", "")) if p)}
    return subprocess.run([str(Path(sys.executable).parent / "arssp-hil"), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture
def plugins(tmp_path) -> Path:
    """A directory holding the protocol's module and its registration."""
    where = tmp_path / "plugins"
    dist = where / "arssp_hil_dwell-0.1.dist-info"
    dist.mkdir(parents=True)
    (where / "arssp_hil_dwell.py").write_text(PLUGIN)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: arssp-hil-dwell\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[arssp_hil.protocols]\ndwell = arssp_hil_dwell:protocol\n")
    return where


def test_a_protocol_added_by_one_module_and_one_registration_runs_and_is_reported(tmp_path, plugins):
    out = tmp_path / "run"
    done = _cli(["run", "dwell", "--bare", "--quiet", "--can-log", "none", "--out", str(out),
                 "--db", f"sqlite:///{tmp_path / 'index.sqlite'}", "--set", "protocols.dwell.duration_s=0.3"],
                plugins, tmp_path)
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "record.json").read_text())
    assert record["protocol"] == "dwell" and record["dwell_s"] == 0.3
    assert [(m["name"], m["high"]) for m in record["measurements"]] == [("pitch_dwell_rms_deg", 1.0),
                                                                         ("roll_dwell_rms_deg", None)]
    assert record["variants"][0]["dwell_cycles"] == 300
    for name in ("report.md", "report.html"):
        text = (out / name).read_text()
        assert "Dwell — " in text and "cycles held" in text and "plots/dwell_" in text, name
    assert (out / "plots" / f"dwell_{record['variants'][0]['slug']}.png").is_file()
    again = _cli(["report", str(out)], plugins, tmp_path)  # read back as the plug-in's record types
    assert again.returncode == 0, again.stderr


def test_run_help_lists_a_registered_protocol(tmp_path, plugins):
    shown = _cli(["run", "--help"], plugins, tmp_path).stdout
    assert "dwell" in shown.split("(below)")[0]  # among the protocol argument's choices
    assert any(row.split() == ["dwell", "0.5", "s", "every", "axis", "holds", "0;", "RMS", "angle", "error", "per",
                               "axis"] for row in shown.splitlines())
    assert "dwell" not in _cli(["run", "--help"], None, tmp_path).stdout


def test_profiles_validate_checks_a_registered_protocols_section(tmp_path, plugins):
    good = tmp_path / "good.yaml"
    good.write_text("extends: sim\nname: dwell-bench\n" + SECTION.format(limits="pitch_dwell_rms_deg"))
    done = _cli(["profiles", "validate", str(good)], plugins, tmp_path)
    assert done.returncode == 0 and "valid profile 'dwell-bench'" in done.stdout, done.stderr
    unregistered = _cli(["profiles", "validate", str(good)], None, tmp_path)
    assert unregistered.returncode == 2 and "protocols.dwell: unknown key" in unregistered.stderr
    misspelt = tmp_path / "misspelt.yaml"
    misspelt.write_text("extends: sim\nname: dwell-bench\n" + SECTION.format(limits="pich_dwell_rms_deg")
                        + "    duraton_s: 1.0\n")
    done = _cli(["profiles", "validate", str(misspelt)], plugins, tmp_path)
    assert done.returncode == 2 and "protocols.dwell.duraton_s: unknown key" in done.stderr
    limit = tmp_path / "limit.yaml"
    limit.write_text("extends: sim\nname: dwell-bench\n" + SECTION.format(limits="pich_dwell_rms_deg"))
    done = _cli(["profiles", "validate", str(limit)], plugins, tmp_path)
    assert done.returncode == 2, done.stdout
    assert "protocols.dwell.limits.pich_dwell_rms_deg: dwell measures no such quantity" in done.stderr


@pytest.mark.parametrize("target, said", [
    ("arssp_hil_no_such_module:protocol", "= arssp_hil_no_such_module:protocol of arssp_hil.protocols: cannot import "
                                          "arssp_hil_no_such_module"),
    ("arssp_hil_dwell:no_such_protocol", "= arssp_hil_dwell:no_such_protocol of arssp_hil.protocols: arssp_hil_dwell "
                                         "has no no_such_protocol"),
    ("arssp_hil_dwell:Dwell", "of arssp_hil.protocols is not a Protocol named 'dwell'")])
def test_a_broken_protocol_entry_point_is_one_line_and_exit_2(tmp_path, plugins, target, said):
    dist = plugins / "arssp_hil_dwell-0.1.dist-info"
    (dist / "entry_points.txt").write_text(f"[arssp_hil.protocols]\ndwell = {target}\n")
    done = _cli(["profiles", "list"], plugins, tmp_path)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.splitlines()  # one line, no traceback
    assert line.startswith(f"arssp-hil: error: entry point dwell {said}"), line


def test_a_protocol_whose_record_extension_is_no_run_record_is_refused(monkeypatch):
    from arssp_hil import plugins
    from arssp_hil.errors import UsageError
    from arssp_hil.protocols import registry
    from arssp_hil.protocols.plugin import Protocol

    class Odd(Protocol):
        name = "odd"
        record_type = dict

    monkeypatch.setattr(plugins, "registered", lambda group: {"odd": Odd()})
    with pytest.raises(UsageError, match="^entry point odd of arssp_hil.protocols: its record_type and variant_type"):
        registry.protocols()
