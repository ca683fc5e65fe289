"""A campaign directory under attack: held by one campaign at a time, its files never through links."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from arssp_hil.campaign import task as campaign_task
from arssp_hil.cli import main
from arssp_hil.runtime.dirlock import LOCK_NAME, DirLock

SWEEP = ["sweep", "paper-sim", "--bare", "--controller", "pid", "--decoupling", "on", "--quiet",
         "--vary", "controllers.pid.kp=[1, 2]"]


def test_a_second_campaign_into_a_held_directory_is_refused_and_the_firsts_runs_kept(tmp_path, capsys):
    out = tmp_path / "c"
    out.mkdir()
    first = DirLock.acquire(out, "campaign directory")  # the first campaign, running
    try:
        (out / "runs" / "00000").mkdir(parents=True)
        (out / "runs" / "00000" / "record.json").write_text("the first campaign's live run")
        assert main(SWEEP + ["--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "in use by another campaign" in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
        assert (out / "runs" / "00000" / "record.json").read_text() == "the first campaign's live run"
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME, "runs"]
    finally:
        first.release()
    assert not (out / LOCK_NAME).exists()


def test_a_campaign_lock_symlink_is_refused_and_its_target_untouched(tmp_path, capsys):
    victim = tmp_path / "victim"
    victim.write_text("precious")
    out = tmp_path / "c"
    out.mkdir()
    (out / LOCK_NAME).symlink_to(victim)
    assert main(SWEEP + ["--out", str(out)]) == 2
    assert "symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "precious" and (out / LOCK_NAME).is_symlink()


def test_a_refused_campaign_releases_its_lock_and_keeps_the_directory(tmp_path, capsys):
    out = tmp_path / "c"
    out.mkdir()
    (out / "campaign.json").write_text(json.dumps({"protocol": "tracking"}))
    assert main(SWEEP + ["--out", str(out)]) == 2
    assert "holds another campaign" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["campaign.json"]


def test_a_run_task_writes_through_no_planted_link(tmp_path, monkeypatch):
    """The run's profile and log replace a link planted at their names; an earlier run directory that
    is a link is removed as a link, its target kept."""
    victim = tmp_path / "victim"
    (victim / "keep").mkdir(parents=True)
    (victim / "keep" / "file").write_text("precious")
    out = tmp_path / "c"
    paths = campaign_task.run_paths(out, 0)
    for key in paths:
        paths[key].parent.mkdir(parents=True, exist_ok=True)
    paths["profile"].symlink_to(victim / "keep" / "file")
    paths["log"].symlink_to(victim / "keep" / "file")
    paths["run"].symlink_to(victim)
    monkeypatch.setattr(campaign_task, "sys", type("S", (), {"executable": sys.executable}))
    task = {"index": 0, "seed": 1, "params": {}, "campaign_dir": str(out), "profile_yaml": "name: x\n",
            "run_args": ["no-such-protocol"]}
    result = campaign_task.run_one(task)
    assert result["exit_code"] == 2
    assert (victim / "keep" / "file").read_text() == "precious"
    assert not paths["profile"].is_symlink() and paths["profile"].read_text() == "name: x\n"
    assert not paths["log"].is_symlink() and "no-such-protocol" in paths["log"].read_text()


@pytest.mark.slow
def test_two_campaigns_at_once_one_is_refused_the_other_completes(tmp_path):
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "arssp_hil", "sweep", "paper-sim", "--bare", "--controller", "smc-cmac",
           "--decoupling", "on", "--quiet", "--vary", "plant.motors.pitch.k_t=±20%", "--runs", "2",
           "--set", "protocols.paper-sim.duration_s=0.8", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.8]",
           "--workers", "1", "--out", str(out)]
    first = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / LOCK_NAME).exists() and first.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        second = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    finally:
        first_out, first_err = first.communicate(timeout=300)
    assert second.returncode == 2 and "in use by another campaign" in second.stderr, second.stderr
    assert first.returncode in (0, 1), first_err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] == 2


class _Progress:
    def __init__(self):
        self.calls = []

    def start(self, label, total, unit="cycles"):
        self.calls.append(("start", label, total))

    def update(self, done, status=""):
        self.calls.append(("update", done))

    def finish(self):
        self.calls.append(("finish",))


def test_a_large_plan_says_how_far_its_validation_is_and_builds_each_run_when_asked():
    from arssp_hil.campaign.plan import Plan, plan
    from arssp_hil.profile import load_profile

    sim = load_profile("sim").data
    progress = _Progress()
    base, runs = plan(sim, ["controllers.smc.c=[5, 10]", "plant.motors.pitch.k_e=±10%"], 150, seed=2,
                      progress=progress)
    assert isinstance(runs, Plan) and len(runs) == 300
    assert progress.calls[0] == ("start", "validating the campaign's profiles", 300)
    assert ("update", 200) in progress.calls and progress.calls[-1] == ("finish",)
    assert runs[299].params["controllers.smc.c"] == 10 and runs[0].params["controllers.smc.c"] == 5
    assert [r.index for r in runs[-2:]] == [298, 299]
    huge = Plan(base, runs._grids, runs._randoms, 50_000, seed=2)  # nothing built until asked for
    assert len(huge) == 100_000 and huge[99_999].params == huge[99_999].params


def test_local_workers_take_tasks_as_runs_finish_not_all_at_once(monkeypatch):
    from arssp_hil.campaign import engine

    pulled = []

    def tasks():
        for i in range(1000):
            pulled.append(i)
            yield {"index": i}

    monkeypatch.setattr(engine, "run_one", lambda task: task)
    built_ahead = []  # tasks built and not yet handed back, at each hand-back
    engine.run_local(tasks(), 2, lambda result: built_ahead.append(len(pulled) - len(built_ahead)))
    assert len(pulled) == 1000 and max(built_ahead) <= 2 * engine.QUEUED_PER_WORKER * 2


@pytest.mark.parametrize("spec, words", [
    ("plant.motors.*.k_t=0..1e400", "must be finite"),
    ("plant.motors.*.k_t=-1e308..1e308", "its width below"),
])
def test_a_vary_range_beyond_the_floats_is_one_clear_line(tmp_path, capsys, spec, words):
    assert main(["sweep", "paper-sim", "--bare", "--vary", spec, "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()


def test_a_grid_takes_exponents_without_a_dot():
    from arssp_hil.campaign.plan import plan
    from arssp_hil.profile import load_profile

    _, runs = plan(load_profile("sim").data, ["controllers.smc.eta=[1e-1,2.0e-1]"], 1, seed=0)
    assert [r.params["controllers.smc.eta"] for r in runs] == [0.1, 0.2]


def test_a_campaign_report_plots_a_measurement_no_run_could_compute(tmp_path):
    from arssp_hil.campaign.report import render_campaign

    measurement = {"name": "pitch_settling_time_s", "unit": "s", "low": None, "high": 1.0}
    runs = [{"index": i, "seed": i, "params": {"controllers.pid.kp": float(i + 1)}, "exit_code": 1, "message": None,
             "run_dir": f"runs/{i:05d}", "variants": [{"slug": "v", "label": "pid", "controller": "pid",
                                                        "decoupling": "on", "measurements": [
                                                            {**measurement, "value": value, "passed": False}]}]}
            for i, value in enumerate([float("nan")] * 3)]
    summary = {"campaign": {"protocol": "paper-sim", "profile": "sim", "seed": 0, "vary": ["controllers.pid.kp=[1,2,3]"]},
               "total": 3, "completed": 3, "remaining": 0, "passed": 0, "runs": runs}
    render_campaign(tmp_path, summary, "pitch_settling_time_s")
    assert (tmp_path / "plots" / "hist_pitch_settling_time_s.png").stat().st_size > 0
    assert (tmp_path / "report.md").is_file()


def _entry(index: int, code: int = 0) -> dict:
    return {"index": index, "seed": index, "params": {"k": index}, "exit_code": code, "message": "m",
            "failed": [], "run_dir": f"runs/{index:05d}", "variants": [], "run_measurements": []}


def test_the_run_log_is_appended_to_and_the_summary_written_from_it_in_index_order(tmp_path):
    from arssp_hil.campaign import summary as s

    log = s.RunLog(tmp_path, 5)
    sizes = []
    for index, code in ((3, 0), (0, 1), (4, 0)):
        log.add(_entry(index, code))
        log.write_summary({"c": 1}, due_only=True)  # not due yet: not written
        sizes.append((tmp_path / s.LOG_FILE).stat().st_size)
    assert not (tmp_path / s.SUMMARY_FILE).exists()
    lines = (tmp_path / s.LOG_FILE).read_bytes().splitlines(keepends=True)
    assert sizes == [sum(map(len, lines[:k])) for k in (1, 2, 3)]  # each run adds its one line
    log.add(_entry(0, 0))  # run 0 again: its last line is its entry
    log.write_summary({"c": 1})
    log.close()
    summary = json.loads((tmp_path / s.SUMMARY_FILE).read_text())
    assert (summary["total"], summary["completed"], summary["remaining"], summary["passed"]) == (5, 3, 2, 3)
    assert summary["campaign"] == {"c": 1} and summary["runs"] == [_entry(0), _entry(3), _entry(4)]
    ended = s.ended_runs(tmp_path, 5)
    assert [ended[i] for i in range(5)] == [0, s.NOT_ENDED, s.NOT_ENDED, 0, 0]


def test_a_log_line_cut_off_or_garbled_is_no_entry_and_the_next_entry_stays_whole(tmp_path):
    from arssp_hil.campaign import summary as s

    path = tmp_path / s.LOG_FILE
    path.write_bytes(json.dumps(_entry(1, 3)).encode() + b"\n[[[[\n" + b'{"index": 99, "exit_code": 0}\n'
                     + json.dumps(_entry(2)).encode()[:20])
    ended = s.ended_runs(tmp_path, 3)
    assert [ended[i] for i in range(3)] == [s.NOT_ENDED, 3, s.NOT_ENDED]
    log = s.RunLog(tmp_path, 3)
    log.add(_entry(2))
    log.close()
    assert json.loads(path.read_bytes().splitlines()[-1]) == _entry(2)
    assert s.ended_runs(tmp_path, 3)[2] == 0


def test_a_planted_log_link_is_refused_and_its_target_untouched(tmp_path, capsys):
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    out = tmp_path / "c"
    assert main(SWEEP + ["--out", str(out)]) in (0, 1)
    capsys.readouterr()
    (out / "runs.jsonl").unlink()
    (out / "runs.jsonl").symlink_to(victim)
    assert main(SWEEP + ["--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "runs.jsonl" in err and "symbolic link" in err and "Traceback" not in err
    assert victim.read_text() == "precious\n"


def test_no_run_starts_once_the_campaign_directory_is_swapped_for_a_link(tmp_path):
    from arssp_hil.errors import StorageError

    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "theirs").write_text("precious")
    real = tmp_path / "c"
    real.mkdir()
    task = {"index": 0, "seed": 1, "params": {}, "campaign_dir": str(real.resolve()), "profile_yaml": "x: 1\n",
            "results_db": None, "run_args": ["paper-sim"]}
    real.rename(tmp_path / "c.moved")
    real.symlink_to(victim)
    with pytest.raises(StorageError, match="the campaign directory was replaced"):
        campaign_task.run_one(task)
    assert sorted(p.name for p in victim.iterdir()) == ["theirs"] and (victim / "theirs").read_text() == "precious"
