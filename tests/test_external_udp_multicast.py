"""The HIL path across two processes on a host without vcan: `arssp-hil sim serve` serves the twins
on python-can udp_multicast (a group and port of this test's own per channel), the bench runs in
this process on the external backend."""

import json
import signal
import subprocess
import sys
import time

import pytest

from conftest import run_cli as run
from peers.udp import unique_group

SHORT_PAPER_SIM = ["--set", "protocols.paper-sim.duration_s=0.3",
                   "--set", "protocols.paper-sim.coupling_window_s=[0.2,0.3]"]


def udp_channels() -> list[str]:
    """--set overrides putting both channels on udp_multicast groups and ports of their own."""
    sets = []
    for role in ("actuators", "sensors"):
        group, port = unique_group()
        sets += [f"devices.can.{role}.interface=udp_multicast", f"devices.can.{role}.channel={group}",
                 f"devices.can.{role}.bus_kwargs={{port: {port}}}"]
    return sets


def serve(tmp_path, clock: str, sets: list[str]):
    """`sim serve --profile vcan` on the udp channels; (process, its state file's contents)."""
    state = tmp_path / "serve.json"
    cmd = [sys.executable, "-m", "arssp_hil", "sim", "serve", "--profile", "vcan", "--clock", clock,
           "--state-file", str(state), *(a for s in sets for a in ("--set", s))]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL)
    end = time.monotonic() + 120  # the serve process's imports and compiled kernels
    while not state.exists():
        assert proc.poll() is None, "sim serve exited"
        assert time.monotonic() < end, "sim serve did not start"
        time.sleep(0.05)
    return proc, json.loads(state.read_text())


@pytest.fixture
def served_sync(tmp_path):
    sets = udp_channels()
    proc, state = serve(tmp_path, "sync", sets)
    ports = [f"devices.turntable.port={state['turntable']}",
             f"devices.autocollimator.port={state['autocollimator']}"]
    try:
        yield state, [a for s in [*sets, *ports] for a in ("--set", s)]
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(60) == 0


@pytest.mark.slow  # about 20 s: sim serve's start-up, then 300 cycles across processes
def test_external_backend_across_two_processes_over_udp_multicast(served_sync, tmp_path):
    state, sets = served_sync
    port = next(s for s in sets if s.startswith("devices.can.actuators.bus_kwargs")).split(": ")[1][:-1]
    assert state["clock"] == "sync"
    assert state["can"]["actuators"].startswith("udp_multicast:239.")
    assert state["can"]["actuators"].endswith(f" port={port}")
    _, record = run(tmp_path, "udp", "paper-sim", "--profile", "vcan", "--controller", "smc",
                      "--decoupling", "on", "--pacing", "lockstep", *SHORT_PAPER_SIM, *sets)
    assert record["backend"] == "external"
    assert record["exit_code"] in (0, 1), record["faults"]
    (variant,) = record["variants"]
    assert variant["cycles_recorded"] == 300
    assert variant["can_counters"]["missed_cycles"] == 0
    amplifiers = variant["devices"]["amplifiers"]
    assert [amplifiers[a]["serial"] for a in ("roll", "pitch", "azimuth")] == [0x7F000001, 0x7F000002, 0x7F000003]
