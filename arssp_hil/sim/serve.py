"""`arssp-hil sim serve`: the virtual devices alone, for other programs to talk to, until Ctrl-C.

The plant, the three virtual amplifiers and three sensor boards (on the profile's CAN channels, e.g.
SocketCAN vcan0/vcan1 with the `vcan` profile, or python-can `udp_multicast` groups, which need no
kernel support, with the channels' `bus_kwargs` such as the UDP port) and the turntable and
autocollimator twins on ptys.
`--clock wall` (the default, what hardware does): the devices keep the monotonic clock — heartbeats,
timeouts, the plant, the turntable and the autocollimator's 25 Hz stream run at the profile's period
whether or not a master sends SYNC. `--clock sync`: the plant advances one step per actuators SYNC
and nothing moves until a master sends one — the bench's lockstep across processes (deterministic,
as in process). Either way an NMT reset communication from the master starts the devices afresh (a
new plant at rest, `sim/bench.py`). The CAN channels and pty paths are printed and written (atomically)
to `serve_state_path()`, or the `state_path` given, so that a profile with `port: auto` finds the
ptys.
"""

from __future__ import annotations

import json
import os
import signal
import tempfile
import threading
from pathlib import Path

from arssp_hil.safe_files import replace_text

from .bench import VirtualBench


def serve_state_path() -> Path:
    """Where a running `sim serve` publishes its channels and pty paths."""
    return Path(os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()) / "arssp-hil-serve.json"


def serve(profile, seed: int = 0, clock: str = "wall", state_path: Path | None = None) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with VirtualBench(profile.data, seed, clock=clock) as bench:
        d = bench.describe()
        state = state_path or serve_state_path()
        replace_text(state, json.dumps({"pid": os.getpid(), "profile": profile.name, "clock": clock, **d}))
        print(f"arssp-hil sim serve: profile {profile.name}, clock {clock}", flush=True)
        for role, where in d["can"].items():
            print(f"  CAN {role}: {where}", flush=True)
        print(f"  amplifiers: node IDs {d['amplifier_node_ids']}", flush=True)
        print(f"  sensor boards: board IDs {d['sensor_board_ids']}", flush=True)
        print(f"  turntable: {d['turntable']}", flush=True)
        print(f"  autocollimator: {d['autocollimator']}", flush=True)
        print("  serving until Ctrl-C", flush=True)
        try:
            while not stop.wait(0.2):
                pass
        finally:
            state.unlink(missing_ok=True)
        behind = (f", {bench.rig.wall_periods_skipped} periods skipped behind the wall clock"
                  if clock == "wall" else "")
    print(f"arssp-hil sim serve: stopped after {bench.rig.cycle} periods{behind}", flush=True)
    return 0
