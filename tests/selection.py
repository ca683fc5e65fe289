"""Which tests a plain `pytest` runs, and how its skips are summed up (hooks called from conftest.py).

Tests marked `slow` (long end-to-end runs) are deselected unless `--run-slow` or ARSSP_HIL_SLOW=1 is
given, a `-m` expression chooses the tests itself (`-m slow` runs just them), or the test is named by
its node id on the command line. Skips print as one line, their reasons counted."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pytest

SLOW_ENV = "ARSSP_HIL_SLOW"


def add_options(parser) -> None:
    parser.addoption("--run-slow", action="store_true", default=False,
                     help=f"also run the tests marked slow (long end-to-end runs); or {SLOW_ENV}=1")


def _runs_slow(config) -> bool:
    return bool(config.getoption("--run-slow") or os.environ.get(SLOW_ENV) == "1" or config.option.markexpr)


def _named(item, args) -> bool:
    """Whether a command-line argument `PATH::NAME…` names this test (or its class)."""
    if "::" not in item.nodeid:
        return False
    own = item.nodeid.split("::", 1)[1]
    for arg in args:
        path, sep, rest = arg.partition("::")
        if sep and Path(path).resolve() == item.path and (own == rest or own.startswith(rest + "::")
                                                           or own.startswith(rest + "[")):
            return True
    return False


def deselect_slow(config, items) -> None:
    if _runs_slow(config):
        return
    args = [a for a in config.args if "::" in a]
    slow = [i for i in items if i.get_closest_marker("slow") is not None and not _named(i, args)]
    if slow:
        config.hook.pytest_deselected(items=slow)
        chosen = set(map(id, slow))
        items[:] = [i for i in items if id(i) not in chosen]
    config.stash[_SLOW_COUNT] = len(slow)
    if hasattr(config, "workeroutput"):  # an xdist worker: the count goes back to the controller
        config.workeroutput["slow_deselected"] = len(slow)


_SLOW_COUNT = pytest.StashKey[int]()


def worker_done(config, node) -> None:
    """On the xdist controller: the slow tests a worker left out (every worker collects the same)."""
    count = getattr(node, "workeroutput", {}).get("slow_deselected", 0)
    config.stash[_SLOW_COUNT] = max(config.stash.get(_SLOW_COUNT, 0), count)


def shares_a_module_fixture(item) -> bool:
    """Whether the test uses a fixture scoped to its module or class (built once for all its users)."""
    defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
    return any(getattr(d, "scope", "function") in ("module", "class") for ds in defs.values() for d in ds)


def _reason(report) -> str:
    longrepr = report.longrepr
    text = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
    return text.removeprefix("Skipped: ")


def summarise(terminalreporter, config) -> None:
    """One line for the skips (count per reason) and one for the slow tests left out."""
    skipped = [r for r in terminalreporter.stats.get("skipped", []) if r.when in ("setup", "call")]
    if skipped:
        counts = Counter(_reason(r) for r in skipped)
        terminalreporter.write_line(
            f"skipped {len(skipped)}: " + "; ".join(f"{n} × {reason}" for reason, n in counts.most_common()))
    slow = config.stash.get(_SLOW_COUNT, 0)
    if slow:
        terminalreporter.write_line(f"{slow} slow tests not run (pytest --run-slow runs them too, "
                                    "pytest -m slow only them)")
