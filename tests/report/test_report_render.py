"""arssp_hil.report.render on synthetic run directories of each protocol (built by make_run below)."""

from __future__ import annotations

import base64
import json
import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from arssp_hil.errors import UsageError
from arssp_hil.report import render
from arssp_hil.runtime.recorder import CYCLE_COLUMNS, CycleRecorder
from arssp_hil.units import deg_to_rad

VARIANTS = {
    "paper-sim": [("cmac-pid", False), ("cmac-pid", True), ("smc-cmac", True)],
    "pointing-accuracy": [("cmac-pid", False), ("cmac-pid", True)],
    "tracking": [("smc-cmac", False), ("smc-cmac", True)],
}


def _cycles(protocol: str, rows: int, coupling: float) -> np.ndarray:
    """Plausible cycle rows: references per protocol, a first-order response plus a coupling error."""
    t = np.arange(rows) * 1e-3
    data = np.zeros((rows, len(CYCLE_COLUMNS)))
    col = {name: i for i, name in enumerate(CYCLE_COLUMNS)}
    data[:, col["t_s"]] = t
    if protocol == "paper-sim":
        refs = {"pitch": deg_to_rad(1.0) * (t >= 0.25),
                "roll": deg_to_rad(2.0) * (t >= 0.5) + deg_to_rad(2.0 * np.sin(4 * np.pi * t)) * (t >= 1.0),
                "azimuth": deg_to_rad(2.0 * np.sin(6 * np.pi * t + np.pi)) * (t >= 1.5)}
    else:
        refs = {"pitch": deg_to_rad(np.clip(t % 6.0 - 2.0, 0.0, 1.0)), "roll": deg_to_rad(1.0) * (t >= 1.0),
                "azimuth": np.zeros(rows)}
    for axis, ref in refs.items():
        lag = np.convolve(ref, np.full(20, 1 / 20))[:rows]
        data[:, col[f"ref_{axis}_rad"]] = ref
        data[:, col[f"theta_{axis}_rad"]] = lag + coupling * deg_to_rad(0.05) * np.sin(9 * t) * (t >= 0.5)
        data[:, col[f"u_{axis}_V"]] = 5.0 * (ref - lag) / deg_to_rad(1.0)
    data[:, col["base_pitch_rad"]] = deg_to_rad(2.0 * np.sin(np.pi * t))
    data[:, col["boresight_x_rad"]] = coupling * 1e-5 * np.sin(3 * t)
    return data


def _measurement(name, value, unit, low, high, variant):
    passed = math.isfinite(value) and (low is None or value >= low) and (high is None or value <= high)
    return {"name": name, "value": value, "unit": unit, "low": low, "high": high, "passed": passed,
            "variant": variant}


def make_run(root, protocol, *, rows=2000, aborted=False, pacing="realtime", failing=True):
    """Write a run directory like the bench's; returns its path. The first variant fails its first
    measurement when `failing`; an aborted run stops early, has a fault and its last CSV is missing."""
    run_dir = root / f"20240101T000000Z-{protocol}"
    (run_dir / "data").mkdir(parents=True)
    variants, all_measurements = [], []
    for k, (controller, decoupling) in enumerate(VARIANTS[protocol]):
        label = f"{controller}, decoupling {'on' if decoupling else 'off'}"
        slug = f"{controller}-decoupling-{'on' if decoupling else 'off'}"
        coupling = 0.2 if decoupling else 1.0
        n = rows // 3 if aborted else rows
        if not (aborted and k == len(VARIANTS[protocol]) - 1):
            with CycleRecorder(run_dir / "data" / f"{slug}.csv") as rec:
                for row in _cycles(protocol, n, coupling).tolist():
                    rec.write(row)
        rms_deg = 0.03 if failing and k == 0 else 0.01
        ms = [_measurement("pitch_rms_error_deg", rms_deg, "deg", 0.0, 0.02, label),
              _measurement("pitch_overshoot_pct", 4.0 * coupling, "%", None, 10.0, label),
              _measurement("pitch_settling_time_s", 0.12, "s", None, None, label)]
        jitter = None if pacing == "lockstep" else 1e-5 * (k + 1)
        loop = {"period_s": 0.001, "cycles": n, "deadline_misses": k, "jitter_p50_s": jitter,
                "jitter_p99_s": None if jitter is None else 3 * jitter,
                "jitter_max_s": None if jitter is None else 9 * jitter}
        variant = {"label": label, "slug": slug, "controller": controller, "decoupling": decoupling,
                   "measurements": [{**m, "variant": slug} for m in ms], "data": f"data/{slug}.csv",
                   "loop": loop}
        if protocol == "pointing-accuracy":
            variant["steps"] = [{"axis": axis, "beta_deg": float(b), "error_arcsec": coupling * (3 * b + 1),
                                 "holding_arcsec": 0.25, "estimate_drift_arcsec": coupling * (3 * b + 1) - 0.25,
                                 "spread_arcsec": 0.5, "samples": 10}
                                for axis in ("pitch", "roll") for b in range(-5, 6)]
        if protocol == "tracking":
            variant["segments"] = [{"axis": axis, "kind": kind, "t0_s": 2.0 * i, "t1_s": 2.0 * i + 2.0}
                                   for axis in ("pitch", "roll") for i, kind in enumerate(("step", "ramp", "sine"))]
        variants.append(variant)
        all_measurements += ms
    record = {
        "protocol": protocol, "profile": "sim", "controller": VARIANTS[protocol][0][0],
        "decoupling": "compare", "pacing": pacing, "backend": "virtual", "seed": 7,
        "started": "2024-01-01T00:00:00Z", "finished": None if aborted else "2024-01-01T00:00:09Z",
        "passed": not any(not m["passed"] for m in all_measurements) and not aborted,
        "exit_code": 3 if aborted else (1 if any(not m["passed"] for m in all_measurements) else 0),
        "measurements": all_measurements,
        "loop": {"period_s": 0.001, "cycles": rows * len(variants), "deadline_misses": 0,
                 "jitter_p50_s": None, "jitter_p99_s": None, "jitter_max_s": None},
        "faults": ([{"t_s": 0.61, "variant": variants[-1]["slug"], "kind": "SafetyTrip",
                     "message": "pitch angle 10.4 deg outside limits [-10, 10]"}] if aborted else []),
        "notes": ["decoupling cuts the coupling-induced error: holds (RMS 0.03 → 0.006 deg)"],
        "can_log": "can.log",
        "variants": variants,
    }
    if protocol == "paper-sim":
        record["claims"] = [{"text": "decoupling cuts the coupling-induced error", "holds": True,
                             "evidence": "RMS pitch error in the coupling window 0.03 → 0.006 deg"},
                            {"text": "SMC-CMAC with decoupling has the least overshoot", "holds": False,
                             "evidence": "overshoot 0.8 % vs 0.8 %"}]
    (run_dir / "record.json").write_text(json.dumps(record, indent=2))
    return run_dir


def _md(run_dir) -> str:
    return (run_dir / "report.md").read_text(encoding="utf-8")


EXPECTED_PLOTS = {
    "paper-sim": {"pitch_cmac-pid-decoupling-off.png", "pitch_cmac-pid-decoupling-on.png",
                  "pitch_smc-cmac-decoupling-on.png", "pitch_error_coupling.png", "loop_timing.png"},
    "pointing-accuracy": {"pointing_pitch.png", "pointing_roll.png", "loop_timing.png"},
    "tracking": {"tracking_pitch.png", "tracking_roll.png", "loop_timing.png"},
}


ROWS = {"paper-sim": 1200, "pointing-accuracy": 600, "tracking": 6000}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """protocol → (run_dir, written paths) of one rendered run, shared by tests that only read it."""
    cache = {}

    def get(protocol):
        if protocol not in cache:
            run_dir = make_run(tmp_path_factory.mktemp(protocol), protocol, rows=ROWS[protocol])
            cache[protocol] = (run_dir, render(run_dir))
        return cache[protocol]

    return get


@pytest.mark.parametrize("protocol", sorted(VARIANTS))
@pytest.mark.slow
def test_each_protocol_renders_its_figures_and_reports(rendered, protocol):
    run_dir, written = rendered(protocol)
    names = {p.name for p in written}
    assert names == EXPECTED_PLOTS[protocol] | {"report.md", "report.html", "junit.xml"}
    for path in written:
        assert path.is_file() and path.stat().st_size > 0
    for png in (run_dir / "plots").iterdir():
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = _md(run_dir)
    assert md.startswith(f"# arssp-hil {protocol} — {run_dir.name}\n")
    assert "**Verdict: FAIL**" in md and "FAIL (exit code 1)" in md
    for name in EXPECTED_PLOTS[protocol]:
        assert f"](plots/{name})" in md
    for key in ("| profile | sim |", "| pacing | realtime |", "| backend | virtual |", "| seed | 7 |",
                "| started | 2024-01-01T00:00:00Z |", "| CAN log | can.log |"):
        assert key in md
    for controller, decoupling in VARIANTS[protocol]:
        assert f"### {controller}, decoupling {'on' if decoupling else 'off'}" in md
    assert "| pitch_rms_error_deg | 0.03 | deg | [0, 0.02] | FAIL |" in md
    assert "| pitch_overshoot_pct | 4 | % | ≤ 10 | PASS |" in md
    assert "| pitch_settling_time_s | 0.12 | s | — | — |" in md
    assert "- decoupling cuts the coupling-induced error: holds" in md
    first_label = f"{VARIANTS[protocol][0][0]}, decoupling off"
    assert f"| {first_label} | 1 | {ROWS[protocol]} | 0 | 10.0 | 30.0 | 90.0 |" in md  # jitter in µs


def test_paper_sim_claims_table(rendered):
    run_dir, _ = rendered("paper-sim")
    md = _md(run_dir)
    assert "| decoupling cuts the coupling-induced error | yes | RMS pitch error" in md
    assert "| SMC-CMAC with decoupling has the least overshoot | no | overshoot" in md


def test_pointing_steps_are_tabulated_in_arcsec(rendered):
    run_dir, _ = rendered("pointing-accuracy")
    md = _md(run_dir)
    assert ("| axis | β (deg) | error (arcsec) | holding (arcsec) | estimate drift (arcsec) | spread (arcsec) "
            "| samples |") in md
    assert "| roll | -5 | -14 | 0.25 | -14.25 | 0.5 | 10 |" in md  # decoupling off: 3·(-5)+1


@pytest.mark.parametrize("protocol", sorted(VARIANTS))
@pytest.mark.slow
def test_html_is_self_contained(rendered, protocol):
    run_dir, written = rendered(protocol)
    page = (run_dir / "report.html").read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)
    assert "<link" not in page and "<script" not in page
    sources = re.findall(r"<img[^>]*\ssrc=\"([^\"]*)\"", page)
    pngs = sorted(p for p in written if p.suffix == ".png")
    assert len(sources) == len(pngs) == len(re.findall(r"<img", page))
    embedded = {base64.b64decode(s.removeprefix("data:image/png;base64,")) for s in sources}
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert embedded == {p.read_bytes() for p in pngs}
    assert "pitch_rms_error_deg" in page and 'class="verdict FAIL"' in page


@pytest.mark.parametrize("protocol", sorted(VARIANTS))
def test_junit_has_one_testcase_per_measurement_failing_exactly_the_failures(rendered, protocol):
    run_dir, _ = rendered(protocol)
    root = ET.parse(run_dir / "junit.xml").getroot()
    record = json.loads((run_dir / "record.json").read_text())
    slug_of = {v["label"]: v["slug"] for v in record["variants"]}
    cases = root.findall(".//testcase")
    assert sorted((c.get("classname"), c.get("name")) for c in cases) == sorted(
        (f"{protocol}.{slug_of[m['variant']]}", m["name"]) for m in record["measurements"])
    failed = {(c.get("classname"), c.get("name")) for c in cases if c.find("failure") is not None}
    assert failed == {(f"{protocol}.{slug_of[m['variant']]}", m["name"])
                      for m in record["measurements"] if not m["passed"]}
    assert failed  # the synthetic run has a failing measurement
    message = next(c.find("failure") for c in cases if c.find("failure") is not None).get("message")
    assert message == "pitch_rms_error_deg = 0.03 deg outside limits [0, 0.02]"
    suite = root.find("testsuite")
    assert suite.get("tests") == str(len(cases)) and suite.get("failures") == str(len(failed))
    assert suite.get("errors") == "0" and root.findall(".//error") == []


@pytest.mark.slow
def test_junit_all_pass_has_no_failures(tmp_path):
    run_dir = make_run(tmp_path, "tracking", rows=500, failing=False)
    render(run_dir)
    root = ET.parse(run_dir / "junit.xml").getroot()
    assert root.findall(".//failure") == [] and root.find("testsuite").get("failures") == "0"
    assert "**Verdict: PASS**" in _md(run_dir)


def _edit_record(run_dir, edit):
    path = run_dir / "record.json"
    record = json.loads(path.read_text())
    edit(record)
    path.write_text(json.dumps(record))


def _junit_cases(run_dir):
    return [(c.get("classname"), c.get("name")) for c in ET.parse(run_dir / "junit.xml").iter("testcase")]


def test_single_variant_run_lists_each_measurement_once(tmp_path):
    """Top-level measurements without a variant and the variant's own list are the same three."""
    run_dir = make_run(tmp_path, "tracking", rows=300)

    def one_variant(record):
        record["variants"] = record["variants"][:1]
        record["measurements"] = [{k: v for k, v in m.items() if k != "variant"}
                                  for m in record["measurements"][:3]]

    _edit_record(run_dir, one_variant)
    render(run_dir)
    slug = "smc-cmac-decoupling-off"
    assert sorted(_junit_cases(run_dir)) == sorted(
        ("tracking." + slug, n) for n in ("pitch_rms_error_deg", "pitch_overshoot_pct", "pitch_settling_time_s"))
    measurements = _md(run_dir).split("\n## Measurements\n")[1].split("\n## ")[0]
    assert measurements.count("| pitch_overshoot_pct |") == 1


def test_run_wide_measurement_of_a_compare_run(tmp_path):
    run_dir = make_run(tmp_path, "pointing-accuracy", rows=300)
    extra = {"name": "pitch_error_reduction_pct", "value": 80.0, "unit": "%", "low": 50.0, "high": None,
             "passed": True}
    _edit_record(run_dir, lambda record: record["measurements"].append(extra))
    render(run_dir)
    assert ("pointing-accuracy.run", "pitch_error_reduction_pct") in _junit_cases(run_dir)
    md = _md(run_dir)
    assert "### Across variants" in md and "| pitch_error_reduction_pct | 80 | % | ≥ 50 | PASS |" in md


@pytest.mark.slow
def test_rerender_from_recorded_files_reproduces_report_md(tmp_path):
    run_dir = make_run(tmp_path, "paper-sim", rows=800)
    first_paths = render(run_dir)
    first_md = _md(run_dir)
    for path in first_paths:
        path.unlink()
    (run_dir / "plots").rmdir()
    second_paths = render(run_dir)
    assert second_paths == first_paths
    assert _md(run_dir) == first_md


def test_render_overwrites_stale_reports(tmp_path):
    run_dir = make_run(tmp_path, "tracking", rows=500)
    (run_dir / "report.md").write_text("stale")
    (run_dir / "junit.xml").write_text("stale")
    render(run_dir)
    assert "stale" not in _md(run_dir)
    ET.parse(run_dir / "junit.xml")


def test_aborted_run_renders_with_aborted_verdict(tmp_path):
    run_dir = make_run(tmp_path, "paper-sim", rows=1200, aborted=True)
    written = render(run_dir)
    md = _md(run_dir)
    head = md.splitlines()[:4]
    assert any(line.startswith("> **ABORTED: this run did not finish (exit code 3)") for line in head)
    assert "pitch angle 10.4 deg outside limits" in head[2]
    assert "**Verdict: ABORTED**" in md and "| finished | — (did not finish) |" in md
    assert "Cycle data: data/smc-cmac-decoupling-on.csv is missing." in md
    assert "Cycle data: data/cmac-pid-decoupling-off.csv, 400 cycles, t = 0 … 0.399 s." in md
    assert "| 0.61 | smc-cmac, decoupling on | SafetyTrip | pitch angle 10.4 deg" in md  # the variant's label
    # figures only for the variants that left data
    assert "pitch_smc-cmac-decoupling-on.png" not in {p.name for p in written}
    assert "pitch_cmac-pid-decoupling-on.png" in {p.name for p in written}
    root = ET.parse(run_dir / "junit.xml").getroot()
    run_case = [c for c in root.iter("testcase") if c.get("name") == "run"]
    assert len(run_case) == 1 and run_case[0].get("classname") == "paper-sim"
    error = run_case[0].find("error")
    assert "exit code 3" in error.get("message") and "SafetyTrip" in error.text
    assert root.find("testsuite").get("errors") == "1"
    assert 'class="verdict ABORTED"' in (run_dir / "report.html").read_text(encoding="utf-8")


def test_lockstep_run_without_jitter_says_so_and_has_no_timing_plot(tmp_path):
    run_dir = make_run(tmp_path, "pointing-accuracy", rows=300, pacing="lockstep")
    written = render(run_dir)
    assert "loop_timing.png" not in {p.name for p in written}
    md = _md(run_dir)
    assert "No jitter figures recorded (lockstep pacing" in md
    assert "| run | 1 | 600 | 0 | — | — | — |" in md


def test_external_backend_run_says_it_has_no_simulated_truth(tmp_path):
    run_dir = make_run(tmp_path, "pointing-accuracy", rows=300)
    _edit_record(run_dir, lambda r: r.update(backend="external"))
    render(run_dir)
    assert ("| simulated truth | none: the devices are in another process or the rig, so the truth columns are "
            "empty and the boresight is known from the autocollimator alone |") in _md(run_dir)
    _edit_record(run_dir, lambda r: r.update(backend="virtual"))
    render(run_dir)
    assert "| simulated truth | the simulated plant in this process" in _md(run_dir)


def _corrupt_json(run_dir):
    (run_dir / "record.json").write_text("{not json")


def _no_protocol(run_dir):
    (run_dir / "record.json").write_text(json.dumps({"profile": "sim", "measurements": []}))


def _json_list(run_dir):
    (run_dir / "record.json").write_text("[]")


def _bad_measurement(run_dir):
    (run_dir / "record.json").write_text(json.dumps(
        {"protocol": "tracking", "measurements": [{"name": "x", "value": "high"}]}))


@pytest.mark.parametrize("breakage", [_corrupt_json, _no_protocol, _json_list, _bad_measurement])
def test_broken_record_is_a_usage_error_naming_it(tmp_path, breakage):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    breakage(run_dir)
    with pytest.raises(UsageError, match=re.escape(str(run_dir / "record.json"))):
        render(run_dir)


def test_missing_run_dir_or_record_is_a_usage_error_naming_it(tmp_path):
    with pytest.raises(UsageError, match=re.escape(str(tmp_path / "nope"))):
        render(tmp_path / "nope")
    with pytest.raises(UsageError, match=re.escape(str(tmp_path / "record.json"))):
        render(tmp_path)


@pytest.mark.parametrize("content", [",".join(CYCLE_COLUMNS) + "\n" + ",".join(["abc"] * len(CYCLE_COLUMNS)),
                                     "t_s,theta_pitch_rad\n0.0,0.1\n"])
def test_garbled_cycle_csv_is_a_usage_error_naming_it(tmp_path, content):
    run_dir = make_run(tmp_path, "tracking", rows=100)
    csv_path = run_dir / "data" / "smc-cmac-decoupling-on.csv"
    csv_path.write_text(content)
    with pytest.raises(UsageError, match=re.escape(str(csv_path))):
        render(run_dir)


HOSTILE = "<script>alert(1)</script>\n# injected *bold* [x](javascript:y) |"


def _hostile_run(tmp_path):
    run_dir = make_run(tmp_path, "pointing-accuracy", rows=300)

    def hostile(record):
        record.update(dut=HOSTILE, operator=HOSTILE, station={"id": HOSTILE, "location": HOSTILE})
        record["variants"][0]["devices"] = {"turntable": {"maker": HOSTILE, "model": "T\x1b[2J", "serial": "1"}}

    _edit_record(run_dir, hostile)
    moved = run_dir.with_name("run <script>\n# heading")
    run_dir.rename(moved)
    return moved


def test_user_and_device_text_is_inert_in_report_md(tmp_path):
    run_dir = _hostile_run(tmp_path)
    render(run_dir)
    md = _md(run_dir)
    assert "<script>" not in md and "&lt;script&gt;" in md
    assert not any(line.startswith("# injected") or line.startswith("# heading") for line in md.splitlines())
    assert "\x1b" not in md and "\\\\x1b" in md  # the escape shown, backslash escaped for Markdown
    assert "\\*bold\\*" in md and "[x\\](javascript" in md
    title = md.splitlines()[0]
    assert title == "# arssp-hil pointing-accuracy — run &lt;script&gt;\\\\n# heading"
    device_row = next(line for line in md.splitlines() if line.startswith("| turntable |"))
    assert device_row.count(" | ") == 2  # the `|` in the maker escaped: still three cells


def test_user_and_device_text_is_escaped_in_report_html(tmp_path):
    run_dir = _hostile_run(tmp_path)
    render(run_dir)
    page = (run_dir / "report.html").read_text(encoding="utf-8")
    assert "<script>" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "\x1b" not in page and "\n# injected" not in page


def test_measurement_without_limits_says_dash_and_unsettled_says_so(tmp_path):
    run_dir = make_run(tmp_path, "tracking", rows=300, failing=False)

    def unsettled(record):
        on = record["variants"][1]
        for m in record["measurements"] + [m for v in record["variants"] for m in v["measurements"]]:
            if m["name"] == "pitch_settling_time_s" and m["variant"] in (on["label"], on["slug"]):
                m.update(value=None, passed=False)
        record.update(passed=False, exit_code=1)

    _edit_record(run_dir, unsettled)
    render(run_dir)
    md = _md(run_dir)
    verdict = next(line for line in md.splitlines() if line.startswith("**Verdict"))
    assert verdict.startswith("**Verdict: FAIL** — pitch_settling_time_s did not settle")
    assert "outside limits" not in verdict
    result = md.split("\n## Result\n")[1].split("\n## ")[0]
    assert "| pitch_settling_time_s | 0.12 | — | s | — | — | did not settle |" in result  # off → on
    assert "| pitch_settling_time_s | 0.12 | s | — | — |" in md  # the settled variant: no limits, no verdict
    assert "| pitch_settling_time_s | — | s | — | did not settle |" in md  # the unsettled variant's table
    assert not re.search(r"\b(nan|inf|None)\b", md)
    assert "| ok |" not in md and "out of limits" not in md
    messages = [f.get("message") for f in ET.parse(run_dir / "junit.xml").iter("failure")]
    assert any(m.startswith("pitch_settling_time_s did not settle") for m in messages)
    assert not any("settling" in m and "outside limits" in m for m in messages)


def test_report_leads_with_the_verdict_and_deciding_measurements(tmp_path):
    run_dir = make_run(tmp_path, "paper-sim", rows=300)
    render(run_dir)
    md = _md(run_dir)
    lines = md.splitlines()
    assert lines[2].startswith("**Verdict: FAIL** — pitch_rms_error_deg = 0.03 deg outside limits [0, 0.02]")
    result = md.split("\n## Result\n")[1].split("\n## ")[0]
    rows = [line for line in result.splitlines() if line.startswith("| pitch")]
    assert rows[0].startswith("| pitch_rms_error_deg |") and rows[0].endswith("| FAIL |")  # failing first
    assert all("settling_time" not in r for r in rows)  # no limits, settled: not deciding
    assert "![" in result  # the main figure on the first screen
    assert md.index("## Result") < md.index("## Measurements") < md.index("## Run\n") < md.index("## Instruments")


def test_compare_run_leads_with_one_off_on_table_in_report_and_console(tmp_path, capsys, monkeypatch):
    from arssp_hil.cli import print_verdict
    from arssp_hil.runtime.record_json import read_record

    monkeypatch.delenv("COLUMNS", raising=False)  # a log's width (pytest-xdist's workers set COLUMNS)

    run_dir = make_run(tmp_path, "pointing-accuracy", rows=300)
    render(run_dir)
    result = _md(run_dir).split("\n## Result\n")[1].split("\n## ")[0]
    assert "| measurement | off | on | unit | change | limits | verdict |" in result
    assert "| pitch_overshoot_pct | 4 | 0.8 | % | -3.2 (-80 %) | ≤ 10 | PASS |" in result
    print_verdict(read_record(run_dir), run_dir)
    out = capsys.readouterr().out
    assert out.count("┏") == 1 and "cmac-pid, decoupling off → cmac-pid, decoupling on" in out
    assert "-3.2 (-80 %)" in out and " ok " not in out
    assert out.splitlines()[-1].startswith("pointing-accuracy: FAIL — pitch_rms_error_deg = 0.03 deg outside limits")


def test_report_html_opens_with_the_verdict_then_the_result_and_its_figures(tmp_path):
    run_dir = make_run(tmp_path, "pointing-accuracy", rows=300)
    render(run_dir)
    page = (run_dir / "report.html").read_text(encoding="utf-8")
    order = [page.index(s) for s in ('class="answer"', "<h2>Result</h2>", 'class="figures"',
                                     "<h2>Measurements</h2>", "<h2>Run</h2>", "<h2>Instruments</h2>")]
    assert order == sorted(order)
    lead = page[page.index('class="figures"'):page.index("<h2>Measurements</h2>")]
    assert lead.count("<img") == 2 and "plots/pointing_pitch.png" in lead and "plots/pointing_roll.png" in lead
    assert '<td class="bad">FAIL</td>' in page


def test_a_run_without_measurements_says_so_once_per_variant(tmp_path):
    run_dir = make_run(tmp_path, "tracking", rows=300, failing=False)

    def none_measured(record):
        record["measurements"] = []
        for variant in record["variants"]:
            variant["measurements"] = []

    _edit_record(run_dir, none_measured)
    render(run_dir)
    details = _md(run_dir).split("\n## Measurements\n")[1].split("\n## ")[0]
    assert details.count("No measurements recorded.") == 2  # one per variant, none for the section
    assert details.index("### smc-cmac, decoupling off") < details.index("No measurements recorded.")
