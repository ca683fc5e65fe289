"""`arssp-hil sweep`: a campaign of runs over drawn parameters, resumable, on local workers or Dask.

DIR holds `.lock` (held while the campaign runs: a second campaign into DIR is refused),
`campaign.json` (the command that defines the campaign: rerunning another command into DIR is refused), `base-profile.yaml` (the unvaried profile, the controllers' model fixed),
`profiles/`, `runs/` (one run directory per run), `logs/`, `runs.jsonl` and `summary.json` (each
run's entry appended as it finishes, the summary written from them now and then: campaign/summary.py)
and `report.md` / `report.html` with `plots/`. A rerun skips the runs already complete (in the log
with the exit code their finished record states) and runs the rest: a run the campaign
never saw end as its record says (stopped by Ctrl-C, its process stopped part way through its
record, report or index) runs again. Exit 0 when every run passed, 1 when some run failed its
limits, tripped or crashed (each is in the summary with its exit code and message), 3 when the
campaign was interrupted.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from arssp_hil.campaign import engine
from arssp_hil.campaign.plan import plan
from arssp_hil.campaign.report import metric_name, render_campaign
from arssp_hil.campaign.summary import NOT_ENDED, RunLog, ended_runs
from arssp_hil.campaign.task import entry, is_complete, run_paths
from arssp_hil.campaign.vary import apply_values
from arssp_hil.errors import UsageError, storage_error
from arssp_hil.password_mask import masked, masked_tree
from arssp_hil.profile import load_profile
from arssp_hil.runtime.dirlock import LOCK_NAME, DirLock
from arssp_hil.runtime.record_json import read_record
from arssp_hil.safe_files import read_regular_file, replace_text
from arssp_hil.text import excerpt, visible

CAMPAIGN_FILE = "campaign.json"
MAX_CAMPAIGN_FILE_BYTES = 1 << 20


@dataclass
class SweepOptions:
    protocol: str
    out: Path
    runs: int
    vary: list[str]
    seed: int = 0
    profile: str | None = None
    overrides: list[str] = field(default_factory=list)
    controller: str | None = None
    decoupling: str | None = None
    bare: bool = False
    faults: list[str] = field(default_factory=list)
    workers: int | None = None
    scheduler: str | None = None
    metric: str | None = None

    def command(self) -> dict:
        """What defines the campaign's results (not where or how fast they are computed)."""
        return {"protocol": self.protocol, "profile": self.profile or "sim", "set": [masked(o) for o in self.overrides],
                "controller": self.controller, "decoupling": self.decoupling, "bare": self.bare, "faults": list(self.faults),
                "vary": list(self.vary), "runs": self.runs, "seed": self.seed}

    def run_args(self) -> list[str]:
        args = [self.protocol]
        for flag, value in (("--controller", self.controller), ("--decoupling", self.decoupling)):
            if value is not None:
                args += [flag, value]
        for fault in self.faults:
            args += ["--fault", fault]
        return args + (["--bare"] if self.bare else [])


def sweep(opts: SweepOptions, progress) -> int:
    profile = load_profile(opts.profile, opts.overrides)
    if not opts.bare and profile.data["backend"] == "external":
        _check_external(opts, profile.name)
    base, runs = plan(profile.data, opts.vary, opts.runs, opts.seed, progress)
    metric = metric_name(opts.protocol, opts.metric)
    out = Path(opts.out)
    lock = _claim(out, opts.command())
    try:
        return _run_campaign(opts, progress, out, base, runs, metric)
    finally:
        lock.release()


def _run_campaign(opts: SweepOptions, progress, out: Path, base: dict, runs, metric: str) -> int:
    _write(out / "base-profile.yaml", yaml.safe_dump(masked_tree(base), sort_keys=False))
    total, command = len(runs), opts.command()
    ended = ended_runs(out, total)
    log = RunLog(out, total)
    try:
        done = bytearray(total)  # 1: complete from an earlier sweep, not run again
        for i, code in enumerate(ended):
            if code != NOT_ENDED and is_complete(out, i) and code == _exit_code(out, i):
                log.add(entry(_task(opts, base, runs[i], out), run_paths(out, i), code))
                done[i] = 1
        todo = (_task(opts, base, run, out) for run in runs if not done[run.index])
        if log.completed:
            progress.line(f"sweep: {log.completed} of {total} runs already complete in {out}; "
                          f"running {total - log.completed}")
        progress.start(f"sweep {opts.protocol}", total, unit="runs")

        def on_done(result: dict) -> None:
            log.add(result)
            log.write_summary(command, due_only=True)
            progress.update(log.completed, f"{log.completed}/{total} done, {log.failed} failed")

        interrupted = False
        try:
            if opts.scheduler:
                engine.run_dask(todo, opts.scheduler, on_done)
            else:
                engine.run_local(todo, opts.workers or engine.default_workers(), on_done)
        except KeyboardInterrupt:
            interrupted = True
        progress.finish()
        summary = log.write_summary(command)
        render_campaign(out, summary, metric)
    finally:
        log.close()
    if interrupted:
        print(f"arssp-hil: stopped: sweep interrupted: {summary['remaining']} of {total} runs remain "
              f"(rerun the same command to finish them); report: {out / 'report.html'}", file=sys.stderr)
        return 3
    failed = summary["completed"] - summary["passed"]
    print(f"sweep {opts.protocol}: {'PASS' if failed == 0 else 'FAIL'} — {total} runs, {failed} failed "
          f"— report: {out / 'report.html'}")
    return 0 if failed == 0 else 1


def _check_external(opts: SweepOptions, name: str) -> None:
    """Devices in another process or a rig are one set of devices: its runs go one at a time, here."""
    if any(v.strip().startswith("plant.") for v in opts.vary):
        raise UsageError("--vary plant.…: the plant is simulated only on a virtual backend (or --bare); "
                         f"profile {name} drives external devices")
    if opts.scheduler or (opts.workers or 1) > 1:
        raise UsageError(f"profile {name} drives one set of external devices: its runs go one at a time on "
                         "this machine (--workers 1, no --scheduler)")
    opts.workers = 1


def _task(opts: SweepOptions, base: dict, run, out: Path) -> dict:
    return {"index": run.index, "seed": run.seed, "params": run.params, "campaign_dir": str(out.resolve()),
            "profile_yaml": yaml.safe_dump(masked_tree(apply_values(base, run.values)), sort_keys=False),
            "results_db": base.get("results_db"), "run_args": opts.run_args()}


def _exit_code(out: Path, index: int) -> int:
    return int(read_record(run_paths(out, index)["run"]).exit_code)


def _claim(out: Path, command: dict) -> DirLock:
    """Lock DIR for this campaign (created if new), accepting it empty or holding the same campaign;
    else exit 2. The lock is held until the campaign ends: a second campaign into DIR is refused."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {visible(out)}: exists and is not a campaign directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {visible(out)}: cannot create it ({exc.strerror})") from None
    lock = DirLock.acquire(out, "campaign directory")
    try:
        _check_campaign(out, lock.dir_fd, command)
    except BaseException:
        lock.release()
        raise
    return lock


def _check_campaign(out: Path, dir_fd: int, command: dict) -> None:
    path = out / CAMPAIGN_FILE
    if CAMPAIGN_FILE in os.listdir(dir_fd):
        try:
            existing = json.loads(read_regular_file(path, MAX_CAMPAIGN_FILE_BYTES))
        except (OSError, ValueError, RecursionError) as exc:
            raise UsageError(f"{visible(path)}: not a campaign file ({excerpt(exc)})") from None
        if not isinstance(existing, dict):
            raise UsageError(f"{visible(path)}: not a campaign file (not a JSON object)")
        if existing != command:
            changed = sorted(k for k in set(existing) | set(command) if existing.get(k) != command.get(k))
            raise UsageError(f"{visible(out)} holds another campaign (it differs in {excerpt(', '.join(changed))}): "
                             "use a new --out, or the same command to resume it")
        return
    if any(name != LOCK_NAME for name in os.listdir(dir_fd)):
        raise UsageError(f"--out {visible(out)}: exists and is not a campaign directory")
    _write(path, json.dumps(command, indent=2) + "\n")


def _write(path: Path, text: str) -> None:
    try:
        replace_text(path, text)
    except OSError as exc:
        raise storage_error(path, exc) from None
