"""One campaign run as a pure task: the same task gives the same summary entry, on any engine.

`run_one(task)` writes the run's profile, runs `arssp-hil run` in a process of its own (no python-can
virtual channels, signal handlers or numba state shared between concurrent runs) into its own run
directory, and returns the run's summary entry read back from its record. The task is a plain dict
(picklable for Dask): `index`, `seed`, `params`, `profile_yaml` (the run's whole profile),
`campaign_dir`, `run_args` (protocol and run options). The campaign directory must be one the
executing machine sees at the same path (the local machine, or a file system shared with the
cluster's workers).
"""

from __future__ import annotations

import math
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

from arssp_hil.errors import UsageError
from arssp_hil.report import answer
from arssp_hil.runtime.record import read_record
from arssp_hil.text import visible

_running: set[subprocess.Popen] = set()  # this process's runs in flight, for a campaign Ctrl-C
_lock = threading.Lock()


def run_paths(campaign_dir: Path, index: int) -> dict[str, Path]:
    name = f"{index:05d}"
    return {"run": campaign_dir / "runs" / name, "profile": campaign_dir / "profiles" / f"{name}.yaml",
            "log": campaign_dir / "logs" / f"{name}.txt"}


def run_one(task: dict) -> dict:
    """Run one campaign run; returns its summary entry (see `entry`)."""
    paths = run_paths(Path(task["campaign_dir"]), task["index"])
    for key in ("profile", "log"):
        paths[key].parent.mkdir(parents=True, exist_ok=True)
    paths["profile"].write_text(task["profile_yaml"])
    if paths["run"].exists():
        shutil.rmtree(paths["run"])  # an incomplete earlier attempt: this run starts again
    paths["run"].parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "arssp_hil", "run", *task["run_args"], "--profile", str(paths["profile"]),
           "--seed", str(task["seed"]), "--out", str(paths["run"]), "--quiet"]
    with paths["log"].open("w") as log:
        # cwd: a process started in a checkout would import its source tree before the installed package
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                cwd=task["campaign_dir"])
        with _lock:
            _running.add(proc)
        try:
            code = proc.wait()
        finally:
            with _lock:
                _running.discard(proc)
    return entry(task, paths, code)


def stop_running() -> None:
    """Ask every run in flight in this process to stop (SIGINT: it quick-stops and keeps its data)."""
    with _lock:
        for proc in _running:
            proc.send_signal(signal.SIGINT)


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
        lines = [line for line in paths["log"].read_text(errors="replace").splitlines() if line.strip()]
        out["message"] = visible(lines[-1]) if lines else f"exit {code}, no record"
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
