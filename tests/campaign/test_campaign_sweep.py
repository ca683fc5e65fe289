"""`arssp-hil sweep` end to end: runs in processes of their own on local workers and on a Dask cluster
started by the test, identical results for the same seed, resumable, a trip recorded and the campaign
going on, Ctrl-C keeping what finished."""

import json
import signal
import subprocess
import sys
import time

import pytest

from arssp_hil.campaign import task as campaign_task
from arssp_hil.cli import main

SHORT = ["paper-sim", "--bare", "--controller", "smc-cmac", "--decoupling", "on",
         "--set", "protocols.paper-sim.duration_s=0.8", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.8]"]
VARY = ["--vary", "plant.motors.pitch.k_t=±20%", "--vary", "plant.inertia_kg_m2.pitch=±10%"]

pytestmark = pytest.mark.slow


def sweep(out, *extra):
    return main(["sweep", *SHORT, *VARY, "--runs", "3", "--seed", "5", "--quiet", "--out", str(out), *extra])


def summary(out):
    return json.loads((out / "summary.json").read_text())


def test_a_local_campaign_runs_records_reports_and_resumes(tmp_path):
    out = tmp_path / "c"
    assert sweep(out, "--workers", "2") == 0
    s = summary(out)
    assert (s["total"], s["completed"], s["remaining"], s["passed"]) == (3, 3, 0, 3)
    assert [r["index"] for r in s["runs"]] == [0, 1, 2]
    for run in s["runs"]:
        (variant,) = run["variants"]
        assert {m["name"] for m in variant["measurements"]} >= {"pitch_overshoot_pct", "pitch_coupling_rms_deg"}
        record = json.loads((out / run["run_dir"] / "record.json").read_text())
        assert record["seed"] == run["seed"] and record["exit_code"] == 0
        assert record["controller_model"] == "profile model:"  # fixed before the draw, not the drawn plant
    assert len({r["params"]["plant.motors.pitch.k_t"] for r in s["runs"]}) == 3
    report = (out / "report.md").read_text()
    assert "Pass rate per measurement" in report and "runs/00002/report.html" in report
    assert (out / "plots" / "scatter_plant_motors_pitch_k_t.png").exists()

    (out / "runs" / "00001" / "record.json").unlink()  # a broken run: only it is run again
    kept = (out / "runs" / "00000" / "record.json").stat().st_mtime_ns
    assert sweep(out, "--workers", "2") == 0
    assert (out / "runs" / "00000" / "record.json").stat().st_mtime_ns == kept
    assert summary(out)["runs"] == s["runs"]

    changed = main(["sweep", *SHORT, *VARY, "--runs", "4", "--seed", "5", "--quiet", "--out", str(out)])
    assert changed == 2


def test_dask_and_local_workers_give_identical_results(tmp_path):
    scheduler_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file", str(scheduler_file)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                       "--nthreads", "1", "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        assert sweep(tmp_path / "dask", "--scheduler", address) == 0
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(30)
    assert sweep(tmp_path / "local", "--workers", "2") == 0
    assert summary(tmp_path / "dask")["runs"] == summary(tmp_path / "local")["runs"]


def test_a_run_that_trips_is_recorded_and_the_campaign_goes_on(tmp_path):
    out = tmp_path / "c"
    code = main(["sweep", *SHORT, "--vary", "axes.pitch.limits_deg=[[-10, 10], [-0.01, 0.01]]",
                 "--quiet", "--out", str(out), "--workers", "2"])
    assert code == 1
    first, second = summary(out)["runs"]
    assert first["exit_code"] == 0 and second["exit_code"] == 3
    assert "pitch axis" in second["message"] and "outside its limits" in second["message"]


def test_ctrl_c_stops_the_campaign_keeps_what_finished_and_a_rerun_finishes_it(tmp_path):
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "arssp_hil", "sweep", *SHORT, "--vary", "plant.motors.pitch.k_t=±20%",
           "--runs", "6", "--workers", "1", "--quiet", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not ((out / "runs.jsonl").exists() and (out / "runs.jsonl").stat().st_size) \
            and time.monotonic() < deadline:
        time.sleep(0.1)  # the first run has finished
    proc.send_signal(signal.SIGINT)
    _, text = proc.communicate(timeout=300)
    assert proc.returncode == 3, text
    s = summary(out)
    assert 1 <= s["completed"] < 6 and s["remaining"] == 6 - s["completed"]
    assert f"{s['remaining']} of 6 runs remain" in text
    assert main(cmd[3:]) == 0
    assert summary(out)["completed"] == 6


def test_a_run_whose_end_the_campaign_never_saw_runs_again_on_resume(tmp_path):
    out = tmp_path / "c"
    cmd = ["sweep", *SHORT, "--vary", "plant.motors.pitch.k_t=±20%", "--runs", "2", "--workers", "1", "--quiet",
           "--out", str(out)]
    assert main(cmd) == 0
    # run 1 as a Ctrl-C can leave it: its process stopped after the record's last write, before its
    # report, and the campaign stopped before it took the run's end into its log
    log = out / "runs.jsonl"
    log.write_text("".join(line for line in log.read_text().splitlines(keepends=True)
                           if json.loads(line)["index"] != 1))
    record_path = out / "runs" / "00001" / "record.json"
    record = json.loads(record_path.read_text())
    record["exit_code"] = 3
    record_path.write_text(json.dumps(record))
    (out / "runs" / "00001" / "report.html").unlink()
    kept = (out / "runs" / "00000" / "record.json").stat().st_mtime_ns
    assert main(cmd) == 0
    assert (out / "runs" / "00000" / "record.json").stat().st_mtime_ns == kept
    assert json.loads(record_path.read_text())["exit_code"] == 0
    assert (out / "runs" / "00001" / "report.html").exists()
    assert [r["exit_code"] for r in summary(out)["runs"]] == [0, 0]


def test_once_a_campaign_is_stopping_no_run_process_starts(tmp_path):
    task = {"index": 0, "seed": 1, "params": {}, "campaign_dir": str(tmp_path), "profile_yaml": "",
            "results_db": None, "run_args": ["paper-sim"]}
    campaign_task.stop_running()
    try:
        with pytest.raises(campaign_task.RunStopped):
            campaign_task.run_one(task)
    finally:
        campaign_task.start_running()
    assert list(tmp_path.iterdir()) == []
