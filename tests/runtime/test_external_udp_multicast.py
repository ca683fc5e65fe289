"""The HIL path across two processes on a host without vcan: `arssp-hil sim serve` serves the twins
on python-can udp_multicast (a group and port of this test's own per channel), the bench runs in
this process on the external backend. One profile key, `devices.clock`, says on both sides whether
the devices keep wall time (the default: realtime pacing) or count SYNCs (lockstep)."""

import pytest
from can.io.canutils import CanutilsLogReader

from conftest import run_cli as run
from sim_serve import udp_channels

SHORT_PAPER_SIM = ["--set", "protocols.paper-sim.duration_s=0.3",
                   "--set", "protocols.paper-sim.coupling_window_s=[0.2,0.3]"]


@pytest.fixture
def served(request, sim_serve):
    """`sim serve --profile vcan` on udp channels with `devices.clock` = the test's parameter."""
    return sim_serve("vcan", *udp_channels(), f"devices.clock={request.param}")


def check_run(record, out):
    assert record["backend"] == "external"
    assert record["exit_code"] in (0, 1), record["faults"]
    (variant,) = record["variants"]
    assert variant["cycles_recorded"] == 300
    amplifiers = variant["devices"]["amplifiers"]
    assert [amplifiers[a]["serial"] for a in ("roll", "pitch", "azimuth")] == [0x7F000001, 0x7F000002, 0x7F000003]
    loop = variant["loop"]
    assert loop["period_mean_s"] > 0 and loop["period_std_s"] >= 0
    assert loop["period_max_s"] >= loop["period_mean_s"]
    stamps = [msg.timestamp for msg in CanutilsLogReader(out / variant["can_log"])]
    assert min(stamps) > 1e9  # the wall clock (Unix time), not the bench's cycle × period
    return variant


@pytest.mark.slow  # about 20 s: sim serve's start-up, then 300 cycles across processes
@pytest.mark.parametrize("served", ["sync"], indirect=True)
def test_sync_clocked_devices_run_lockstep_across_two_processes_over_udp_multicast(served, tmp_path):
    state, sets = served.state, served.bench_sets
    port = next(s for s in sets if s.startswith("devices.can.actuators.bus_kwargs")).split(": ")[1][:-1]
    assert state["clock"] == "sync"
    assert state["can"]["actuators"].startswith("udp_multicast:239.")
    assert state["can"]["actuators"].endswith(f" port={port}")
    out, record = run(tmp_path, "udp", "paper-sim", "--profile", "vcan", "--controller", "smc",
                      "--decoupling", "on", *SHORT_PAPER_SIM, *sets)
    assert record["pacing"] == "lockstep"
    variant = check_run(record, out)
    assert variant["can_counters"]["missed_cycles"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("served", ["wall"], indirect=True)
def test_wall_clocked_devices_run_realtime_by_default(served, tmp_path):
    state, sets = served.state, served.bench_sets
    assert state["clock"] == "wall"
    out, record = run(tmp_path, "udp", "paper-sim", "--profile", "vcan", "--controller", "smc",
                      "--decoupling", "on",
                      # a frame deadline (200 ms) and a consumer time (2 × 500 ms) no scheduler stall of
                      # a loaded build host reaches: this test is about the pacing; frame deadlines and
                      # the heartbeat's margins have tests of their own
                      "--set", "devices.sensor_boards.frame_deadline_ms=200",
                      "--set", "devices.amplifiers.bench_heartbeat_ms=500",
                      *SHORT_PAPER_SIM, *sets)
    assert record["pacing"] == "realtime"
    check_run(record, out)
