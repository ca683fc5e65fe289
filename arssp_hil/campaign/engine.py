"""Where a campaign's runs execute: local worker threads each driving one run process, or a Dask
distributed cluster (`dask.distributed.Client`). Both submit the same pure task (`task.run_one`) and
hand each finished entry to `on_done` in the caller's thread, in completion order."""

from __future__ import annotations

import itertools
import os
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Callable, Iterable

from arssp_hil.campaign.task import run_one, start_running, stop_running
from arssp_hil.errors import UsageError

QUEUED_PER_WORKER = 2  # local tasks built ahead of the workers
DASK_IN_FLIGHT = 1024  # tasks submitted to a cluster at once


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def run_local(tasks: Iterable[dict], workers: int, on_done: Callable[[dict], None]) -> None:
    """At most `workers` runs at a time, the tasks taken from `tasks` as runs finish (never more
    than QUEUED_PER_WORKER × workers built at once). On Ctrl-C the runs in flight are asked to stop
    (they quick-stop and keep their data), no further run process starts, and KeyboardInterrupt
    goes on."""
    start_running()
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="campaign")
    tasks = iter(tasks)
    pending = {pool.submit(run_one, task) for task in itertools.islice(tasks, QUEUED_PER_WORKER * workers)}
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            pending |= {pool.submit(run_one, task) for task in itertools.islice(tasks, len(done))}
            for future in done:
                on_done(future.result())
    except KeyboardInterrupt:
        for future in pending:
            future.cancel()
        stop_running()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_dask(tasks: Iterable[dict], scheduler: str, on_done: Callable[[dict], None]) -> None:
    """The tasks submitted to the cluster at `scheduler` (tcp://host:port), at most
    DASK_IN_FLIGHT at a time, more as they finish; results as they finish."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise UsageError(f"--scheduler needs dask.distributed ({exc})") from None
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc})") from None
    live = set()  # submitted and not yet handed to on_done

    def submit(task):
        future = client.submit(run_one, task, key=f"arssp-hil-run-{task['index']}-{task['seed']}", pure=False)
        live.add(future)
        return future

    try:
        tasks = iter(tasks)
        futures = as_completed([submit(task) for task in itertools.islice(tasks, DASK_IN_FLIGHT)])
        try:
            for future in futures:
                live.discard(future)
                for task in itertools.islice(tasks, 1):
                    futures.add(submit(task))
                on_done(future.result())
        except KeyboardInterrupt:
            client.cancel(list(live))
            raise
    finally:
        client.close()
