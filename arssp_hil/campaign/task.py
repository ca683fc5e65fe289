"""One campaign run as a pure task: the same task gives the same summary entry, on any engine.

`run_one(task)` writes the run's profile, runs `arssp-hil run` in a process of its own (no python-can
virtual channels, signal handlers or numba state shared between concurrent runs) into its own run
directory, and returns the run's summary entry read back from its record. The task is a plain dict
(picklable for Dask): `index`, `seed`, `params`, `profile_yaml` (the run's whole profile, its
results database password masked), `results_db` (the profile's setting, or None), `campaign_dir`,
`run_args` (protocol and run options). The campaign directory must be one the executing machine
sees at the same path (the local machine, or a file system shared with the cluster's workers); a
run does not start once that path leads elsewhere (the directory swapped for a link).
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import stat
import subprocess
import sys
import threading
from pathlib import Path

from arssp_hil.errors import StorageError, UsageError
from arssp_hil.report import answer
from arssp_hil.results.url import ENV_VAR
from arssp_hil.runtime.record_json import read_record
from arssp_hil.safe_files import create_new, make_dirs, read_regular_file, replace_text
from arssp_hil.text import excerpt, visible

MAX_LOG_BYTES = 16 << 20  # a run's console log read back for its last line
MAX_MESSAGE_CHARS = 500
_running: set[subprocess.Popen] = set()  # this process's runs in flight, for a campaign Ctrl-C
_stopping = False  # set by a campaign Ctrl-C: no further run process starts
_lock = threading.Lock()


class RunStopped(Exception):
    """The campaign was asked to stop before this run's process started."""


def run_paths(campaign_dir: Path, index: int) -> dict[str, Path]:
    name = f"{index:05d}"
    return {"run": campaign_dir / "runs" / name, "profile": campaign_dir / "profiles" / f"{name}.yaml",
            "log": campaign_dir / "logs" / f"{name}.txt"}


def run_one(task: dict) -> dict:
    """Run one campaign run; returns its summary entry (see `entry`). RunStopped, with nothing
    touched or started, once `stop_running` has been called in this process."""
    paths = run_paths(Path(task["campaign_dir"]), task["index"])
    _refuse_if_stopping(task)
    _refuse_if_replaced(task["campaign_dir"])
    for key in ("profile", "log"):
        make_dirs(paths[key].parent)
    replace_text(paths["profile"], task["profile_yaml"])
    _remove(paths["run"])  # an incomplete earlier attempt: this run starts again
    _remove(paths["log"])
    make_dirs(paths["run"].parent)
    cmd = [sys.executable, "-m", "arssp_hil", "run", *task["run_args"], "--profile", str(paths["profile"]),
           "--seed", str(task["seed"]), "--out", str(paths["run"]), "--quiet"]
    with create_new(paths["log"]) as log:
        # cwd: a process started in a checkout would import its source tree before the installed package
        with _lock:  # started and registered at once: a stop request reaches every run started
            _refuse_if_stopping(task)
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    cwd=task["campaign_dir"], env=_environment(task))
            _running.add(proc)
        try:
            code = proc.wait()
        finally:
            with _lock:
                _running.discard(proc)
    return entry(task, paths, code)


def _environment(task: dict) -> dict:
    """The run's environment: the profile's results database passed as ARSSP_HIL_DB (unless already
    set, which takes precedence over a profile anyway), since the written profile holds it masked."""
    env = dict(os.environ)
    if task.get("results_db") and ENV_VAR not in env:
        env[ENV_VAR] = task["results_db"]
    return env


def _remove(path: Path) -> None:
    """Remove the campaign's own `path` (this run's directory or log), a link as a link, never its target."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISDIR(st.st_mode):
        shutil.rmtree(path)
    else:
        os.unlink(path)


def _refuse_if_replaced(campaign_dir: str) -> None:
    """StorageError if the campaign directory's path (its real path when the campaign began) leads
    elsewhere now, e.g. through a link swapped in: no run of it is written there."""
    now = os.path.realpath(campaign_dir)
    if now != campaign_dir:
        raise StorageError(f"{visible(campaign_dir)}: the campaign directory was replaced (its path leads to "
                           f"{visible(now)} now); no further run starts, its files stay in the directory it was")


def _refuse_if_stopping(task: dict) -> None:
    if _stopping:
        raise RunStopped(f"run {task['index']}: the campaign is stopping")


def stop_running() -> None:
    """Ask every run in flight in this process to stop (SIGINT: it quick-stops and keeps its data);
    no further run starts until `start_running`."""
    global _stopping
    with _lock:
        _stopping = True
        for proc in _running:
            proc.send_signal(signal.SIGINT)


def start_running() -> None:
    """Let runs start in this process (a campaign beginning)."""
    global _stopping
    with _lock:
        _stopping = False


def entry(task: dict, paths: dict[str, Path], code: int) -> dict:
    """{index, seed, params, exit_code, message, failed, run_dir, variants: [{slug, label, controller,
    decoupling, counts, measurements}], run_measurements} from the run's record (a run that left no
    record: its log's last line). `failed`: each counted measurement that failed, with its variant's
    label and why (`report/answer.why_failed`); `message`: the first fault, else the first failure,
    else `passed`; a value that is not finite is null."""
    out = {"index": task["index"], "seed": task["seed"], "params": task["params"], "exit_code": code,
           "message": None, "failed": [], "run_dir": str(Path("runs") / paths["run"].name), "variants": [],
           "run_measurements": []}
    try:
        record = read_record(paths["run"])
    except UsageError:
        try:
            text = read_regular_file(paths["log"], MAX_LOG_BYTES).decode(errors="replace")
        except OSError:
            text = ""
        lines = [line for line in text.splitlines() if line.strip()]
        out["message"] = excerpt(lines[-1], MAX_MESSAGE_CHARS) if lines else f"exit {code}, no record"
        return out
    # a measurement's variant: its slug, or in a schema 0 record its label
    labels = {v.slug: v.label for v in record.variants} | {v.label: v.label for v in record.variants}
    failing = [m for m in record.measurements if not m.passed]
    out["failed"] = [{**_measurement(m), "variant": labels.get(m.variant), "why": answer.why_failed(m)}
                     for m in failing]
    if record.faults:
        out["message"] = visible(record.faults[0].message)
    elif failing:
        out["message"] = answer.why_failed(failing[0]) + (f" and {len(failing) - 1} more" if len(failing) > 1 else "")
    else:
        out["message"] = "passed" if code == 0 else f"exit {code}"
    out["variants"] = [{"slug": v.slug, "label": v.label, "controller": v.controller, "decoupling": v.decoupling,
                        "counts": v.counts, "measurements": [_measurement(m) for m in v.measurements]}
                       for v in record.variants]
    out["run_measurements"] = [_measurement(m) for m in record.measurements if m.variant not in labels]
    return out


def _measurement(m) -> dict:
    return {"name": m.name, "value": m.value if math.isfinite(m.value) else None, "unit": m.unit,
            "low": m.low, "high": m.high, "passed": m.passed}


def is_complete(campaign_dir: Path, index: int) -> bool:
    """A run is complete when its directory holds a finished record not cut short by a stop request."""
    try:
        record = read_record(run_paths(campaign_dir, index)["run"])
    except UsageError:
        return False
    stopped = any("(operator stop)" in f.message for f in record.faults)
    return record.finished is not None and not stopped
