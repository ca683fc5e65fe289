"""A stop signal during a backend's start-up ends it at once.

While the drives are booted, configured and enabled nothing polls a stop request, so a Ctrl-C
waiting for the first cycle would let a slow enable finish first. Inside `interrupting()`,
SIGINT, SIGTERM or SIGHUP first runs the handler installed before (the run's `StopRequest`,
which records the reason and detaches a hung-up terminal), then raises `StartUpStopped` (exit 3)
wherever the start-up is — an SDO wait, a state poll — so the backend's own clean-up stops
every drive it touched. Only the first signal raises: one arriving while that clean-up runs goes
to the handler before alone, so nothing interrupts the stop. Outside the main thread (where
Python delivers no signal) it does nothing.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from arssp_hil.errors import SafetyTrip

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StartUpStopped(SafetyTrip):
    """A stop signal arrived during the start-up."""


@contextmanager
def interrupting():
    """Raise `StartUpStopped` on the first stop signal inside the block (module docstring)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {sig: signal.getsignal(sig) for sig in SIGNALS}
    raised = []

    def handle(signum, frame):
        old = before[signum]
        if old is signal.SIG_IGN:
            return
        if callable(old) and old is not signal.default_int_handler:
            old(signum, frame)
        if not raised:
            raised.append(signum)
            raise StartUpStopped(f"{signal.Signals(signum).name} received during the start-up (operator "
                                 f"stop)")

    for sig in SIGNALS:
        signal.signal(sig, handle)
    try:
        yield
    finally:
        for sig, old in before.items():
            if old is not None:  # None: a handler not set from Python, left as it is
                signal.signal(sig, old)
