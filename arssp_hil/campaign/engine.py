"""Where a campaign's runs execute: local worker threads each driving one run process, or a Dask
distributed cluster (`dask.distributed.Client`). Both submit the same pure task (`task.run_one`) and
hand each finished entry to `on_done` in the caller's thread, in completion order."""

from __future__ import annotations

import os
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Callable

from arssp_hil.campaign.task import run_one, stop_running
from arssp_hil.errors import UsageError


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def run_local(tasks: list[dict], workers: int, on_done: Callable[[dict], None]) -> None:
    """At most `workers` runs at a time. On Ctrl-C the runs in flight are asked to stop (they
    quick-stop and keep their data), the queued ones are never started, and KeyboardInterrupt goes on."""
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="campaign")
    pending = {pool.submit(run_one, task) for task in tasks}
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                on_done(future.result())
    except KeyboardInterrupt:
        for future in pending:
            future.cancel()
        stop_running()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_dask(tasks: list[dict], scheduler: str, on_done: Callable[[dict], None]) -> None:
    """Every task submitted to the cluster at `scheduler` (tcp://host:port); results as they finish."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise UsageError(f"--scheduler needs dask.distributed ({exc})") from None
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc})") from None
    try:
        futures = [client.submit(run_one, task, key=f"arssp-hil-run-{task['index']}-{task['seed']}",
                                 pure=False) for task in tasks]
        try:
            for future in as_completed(futures):
                on_done(future.result())
        except KeyboardInterrupt:
            client.cancel(futures)
            raise
    finally:
        client.close()
