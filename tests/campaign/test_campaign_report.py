"""The campaign report from a summary: failed runs named with what failed, pass rates that count
failures, failed runs first among the worst, histograms with whole-number counts."""

from __future__ import annotations

import math

from arssp_hil.campaign.report import render_campaign


def _m(name, value, low=None, high=None):
    passed = value is not None and math.isfinite(value) and (low is None or value >= low) and (high is None or value <= high)
    return {"name": name, "value": value, "unit": "%", "low": low, "high": high, "passed": passed}


def _run(index, reduction, overshoot, exit_code):
    failed = [] if exit_code == 0 else [{**_m("decoupling_coupling_reduction_pct", reduction, 50.0, 100.0),
                                         "variant": None,
                                         "why": f"decoupling_coupling_reduction_pct = {reduction:g} % outside limits [50, 100]"}]
    return {"index": index, "seed": index, "params": {"plant.motors.pitch.k_t": 0.1 * (index + 1)},
            "exit_code": exit_code, "message": failed[0]["why"] if failed else "passed", "failed": failed,
            "run_dir": f"runs/{index:05d}",
            "variants": [{"slug": "pid", "label": "pid, decoupling on", "controller": "pid", "decoupling": True,
                          "counts": True, "measurements": [_m("pitch_overshoot_pct", overshoot)]}],
            "run_measurements": [_m("decoupling_coupling_reduction_pct", reduction, 50.0, 100.0)]}


def _summary():
    runs = [_run(0, 80.0, 9.0, 0), _run(1, 20.0, 1.0, 1), _run(2, 70.0, 5.0, 0), _run(3, 30.0, None, 1)]
    return {"campaign": {"protocol": "paper-sim", "profile": "sim", "seed": 1, "vary": ["plant.motors.pitch.k_t=0.1..0.4"]},
            "total": 4, "completed": 4, "remaining": 0, "passed": 2, "runs": runs}


def test_campaign_report_names_failures_and_counts_them(tmp_path):
    render_campaign(tmp_path, _summary(), "pitch_overshoot_pct")
    md = (tmp_path / "report.md").read_text()
    lines = md.splitlines()
    assert lines[2].startswith("**Verdict: FAIL** — 2 of 4 completed runs passed; run 1: "
                               "decoupling_coupling_reduction_pct = 20 % outside limits [50, 100]")
    assert "None" not in md
    failed = md.split("## Failed runs")[1].split("\n## ")[0]
    assert "| 1 | 1 | decoupling_coupling_reduction_pct = 20 % outside limits [50, 100] |" in failed
    assert "| 3 | 1 | decoupling_coupling_reduction_pct = 30 % outside limits [50, 100] |" in failed
    assert "| decoupling_coupling_reduction_pct | run-wide | 50.0 % (2 of 4) | 0 |" in md
    assert "| pitch_overshoot_pct | pid, decoupling on | 75.0 % (3 of 4) | 1 |" in md  # no value: a failure
    assert "| whole run (exit code 0) | 50.0 % (2 of 4) |" in md
    worst = md.split("## Worst runs")[1].split("\n## ")[0]
    order = [line.split(" | ")[0] for line in worst.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert order == ["| 3", "| 1", "| 0", "| 2"]  # failed first (no value worst), then by the metric


def test_campaign_histograms_count_whole_runs(tmp_path, monkeypatch):
    import matplotlib.figure

    seen = []
    save = matplotlib.figure.Figure.savefig

    def spy(fig, *args, **kwargs):
        seen.append([ax.get_yticks() for ax in fig.axes])
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    render_campaign(tmp_path, _summary(), "pitch_overshoot_pct")
    assert seen and all(float(t).is_integer() for fig in seen[:2] for ticks in fig for t in ticks)
    assert (tmp_path / "plots" / "hist_pitch_overshoot_pct.png").exists()


def test_a_summary_entry_names_the_failing_measurement_and_never_says_none(tmp_path):
    import json

    from arssp_hil.campaign.task import entry
    from test_report_render import _edit_record, make_run

    run_dir = make_run(tmp_path, "tracking", rows=300)  # its first variant fails pitch_rms_error_deg

    def unsettled(record):
        for m in record["measurements"]:
            if m["name"] == "pitch_settling_time_s":
                m.update(value=None, passed=False)

    _edit_record(run_dir, unsettled)
    task = {"index": 0, "seed": 1, "params": {}}
    out = entry(task, {"run": run_dir, "log": tmp_path / "log.txt"}, 1)
    json.dumps(out, allow_nan=False)  # a value that is not finite is null, never NaN
    assert out["message"] == "pitch_rms_error_deg = 0.03 deg outside limits [0, 0.02] and 2 more"
    failed = {(f["name"], f["variant"]) for f in out["failed"]}
    assert failed == {("pitch_rms_error_deg", "smc-cmac, decoupling off"),
                      ("pitch_settling_time_s", "smc-cmac, decoupling off"),
                      ("pitch_settling_time_s", "smc-cmac, decoupling on")}
    assert all(f["why"] for f in out["failed"])
    (tmp_path / "log.txt").write_text("arssp-hil: error: something\n")
    out = entry(task, {"run": tmp_path / "none", "log": tmp_path / "log.txt"}, 2)
    assert out["message"] == "arssp-hil: error: something" and out["failed"] == []


def test_campaign_report_leads_with_the_main_measurements_figures_and_failing_rates(tmp_path):
    summary = _summary()
    for run in summary["runs"]:
        run["variants"][0]["measurements"].append(_m("a_always_passing_pct", 1.0, 0.0, 2.0))
    render_campaign(tmp_path, summary, "pitch_overshoot_pct")
    md = (tmp_path / "report.md").read_text()
    lead = md.split("## pitch_overshoot_pct over the runs")[1].split("\n## ")[0]
    assert "(plots/hist_pitch_overshoot_pct.png)" in lead and "(plots/scatter_plant_motors_pitch_k_t.png)" in lead
    assert md.index("## Pass rate per variant") < md.index("## pitch_overshoot_pct over the runs") \
        < md.index("## Pass rate per measurement")
    figures = md.split("\n## Figures")[1]
    assert "hist_pitch_overshoot_pct.png" not in figures and "hist_decoupling_coupling_reduction_pct.png" in figures
    rates = [line.split(" | ")[0] for line in md.split("## Pass rate per measurement")[1].split("\n## ")[0].splitlines()
             if line.startswith("| ") and "%" in line]
    assert rates == ["| decoupling_coupling_reduction_pct", "| pitch_overshoot_pct", "| a_always_passing_pct"]
    page = (tmp_path / "report.html").read_text()
    assert page.index('class="figures"') < page.index("<h2>Pass rate per measurement</h2>")


def test_campaign_histogram_draws_a_near_limit_and_leaves_a_far_one_out(tmp_path, monkeypatch):
    import matplotlib.figure

    lines = {}
    save = matplotlib.figure.Figure.savefig

    def spy(fig, *args, **kwargs):
        title = fig.axes[0].get_xlabel()
        lines[title] = sorted(float(line.get_xdata()[0]) for ax in fig.axes for line in ax.get_lines())
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    summary = _summary()
    for run in summary["runs"]:
        run["variants"][0]["measurements"][0].update(low=None, high=1000.0)  # far from 1..9 %
    render_campaign(tmp_path, summary, "pitch_overshoot_pct")
    assert lines["decoupling_coupling_reduction_pct"] == [50.0, 100.0]  # values 20..80: both near
    assert lines["pitch_overshoot_pct"] == []


def test_an_all_passing_campaign_says_no_failed_runs_never_none(tmp_path):
    summary = _summary()
    summary["runs"] = [r for r in summary["runs"] if r["exit_code"] == 0]
    summary.update(total=2, completed=2, passed=2)
    render_campaign(tmp_path, summary, "pitch_overshoot_pct")
    md = (tmp_path / "report.md").read_text()
    assert md.splitlines()[2] == "**Verdict: PASS** — 2 of 2 completed runs passed"
    assert "No failed runs: every completed run passed." in md and "None" not in md
