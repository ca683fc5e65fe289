"""The turntable's line split over control cycles (docs/decisions/turntable-queue.md): the driver's
split-phase queries and settings, the run's one `TurntableQueue` that the poll and the protocols
share, and runs whose cycles each write at most one line and go on while a reply is held back — on a
real line each transaction is 1–3 ms, and a realtime cycle must not wait for one, nor a protocol
between cycles."""

import os
import select
import threading
import time
import tty
from collections import Counter

import numpy as np
import pytest

from arssp_hil.control import StateEstimator
from arssp_hil.drivers.serial_turntable import DemandOutOfRange, TurntableDriver
from arssp_hil.errors import DeviceTimeout, ProtocolViolation
from arssp_hil.protocols import isolation
from arssp_hil.runtime.encoder_check import EncoderGyroCheck
from arssp_hil.runtime.loop import ControlLoop
from arssp_hil.runtime.session import VariantSession
from arssp_hil.runtime.turntable_queue import TurntableQueue
from arssp_hil.sim.serial_turntable import TurntableTwin
from arssp_hil.units import arcsec_to_rad, deg_to_rad
from conftest import run_cli as run

SPIN_S = 10.0  # the most a test polls a reply that must come (a stall, not a timing assertion)


class _GatedDevice:
    """A pty whose far end answers each line with the next reply once `release()` lets it (None:
    stay silent); `lines` counts the lines it read."""

    def __init__(self, replies, held=False):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.queue, self.lines, self.received = list(replies), 0, []
        self.go = threading.Event()
        if not held:
            self.go.set()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def release(self):
        self.go.set()

    def _serve(self):
        buffer = b""
        while not self.stop.is_set() and self.queue:
            if not select.select([self.master], [], [], 0.02)[0]:
                continue
            buffer += os.read(self.master, 256)
            while b"\n" in buffer and self.queue:
                line, buffer = buffer.split(b"\n", 1)
                self.lines += 1
                self.received.append(line.strip().decode())
                while not self.go.wait(0.02):
                    if self.stop.is_set():
                        return
                reply = self.queue.pop(0)
                if reply is not None:
                    os.write(self.master, reply)

    def close(self):
        self.stop.set()
        self.thread.join()
        os.close(self.master)
        os.close(self.slave)


def _take(driver):
    """Poll `take_reply` without waiting until it gives the reply (or raises)."""
    end = time.monotonic() + SPIN_S
    while time.monotonic() < end:
        value = driver.take_reply()
        if value is not None:
            return value
        time.sleep(0.001)
    raise AssertionError("no reply and no error")


def test_a_query_returns_at_once_and_its_reply_is_taken_when_it_has_come():
    device = _GatedDevice([b"12.5\n"], held=True)
    try:
        with TurntableDriver(device.path, timeout_s=5.0, retries=0) as driver:
            driver.send_query("position", "pitch")
            end = time.monotonic() + SPIN_S
            while device.lines == 0 and time.monotonic() < end:   # the device has the query
                time.sleep(0.001)
            assert device.lines == 1
            assert all(driver.take_reply() is None for _ in range(20))   # held back: pending, no wait
            device.release()
            assert _take(driver) == pytest.approx(deg_to_rad(12.5))
            assert driver.counters["commands"] == 1 and driver.counters["resends"] == 0
    finally:
        device.close()


@pytest.mark.parametrize("replies, query, error, match, counted", [
    ([None, None], ("interlock",), DeviceTimeout, r"no reply to 'ILK\?'.*2 tries", {"timeouts": 2, "resends": 1}),
    ([b"\xfe\xff\x13garbage\n", b"99.0\n"], ("position", "roll"), ProtocolViolation,
     r"reply '99.0' to 'POS\? 1'", {"garbage_replies": 1, "bad_replies": 1, "resends": 1}),
], ids=["silence", "garbage-then-impossible"])
def test_a_query_fails_as_a_command_does_after_its_resends(replies, query, error, match, counted):
    device = _GatedDevice(replies)
    try:
        with TurntableDriver(device.path, timeout_s=0.05, retries=1) as driver:
            driver.send_query(*query)
            with pytest.raises(error, match=rf"{device.path}: {match}"):
                _take(driver)
            assert {key: driver.counters[key] for key in counted} == counted
    finally:
        device.close()


def test_a_command_sent_while_a_query_is_in_flight_leaves_the_query_its_own_reply():
    """The protocols' blocking commands run between cycles; the command's flush of stale input must
    not throw away the poll's reply, nor must either take the other's."""
    with TurntableTwin(seed=1) as twin, TurntableDriver(twin.slave_path, timeout_s=0.5, retries=0) as driver:
        driver.interlock("close")
        driver.send_query("status", "roll")
        assert driver.interlock_state() == "closed"
        assert driver.take_reply() == driver.read_status("roll")
        driver.send_query("interlock")
        assert driver.take_reply(wait=True) == "closed"


class _Loop:
    """What the queue's hooks read of the loop."""
    dt_s = 1e-3

    def __init__(self):
        self.cycle = 0


def _until_done(queue, loop, reply):
    """Run the queue's take hook (realtime: no wait) until `reply` is done."""
    end = time.monotonic() + SPIN_S
    while not reply.done and time.monotonic() < end:
        queue.before_sync(loop)
        time.sleep(0.001)
    assert reply.done


def test_the_queue_writes_its_requests_in_order_one_line_at_a_time_and_never_waits_in_realtime():
    """A query, a move (two lines: slew rate, then position) and a status read, queued together: one
    line written per `after_io`, none while a line is in flight, and a reply held back leaves the
    line in flight — `before_sync` returns at once, nothing else goes out."""
    device = _GatedDevice([b"12.5\n", b"OK\n", b"OK\n", b"2\n"], held=True)  # STAT? 2: in position
    try:
        with TurntableDriver(device.path, timeout_s=5.0, retries=0) as driver:
            queue, loop = TurntableQueue(driver, wait=False), _Loop()
            start = queue.query("position", "pitch")
            moved = queue.setting("move_to", "pitch", deg_to_rad(1.0), deg_to_rad(10.0))
            status = queue.query("status", "pitch")
            assert driver.counters["commands"] == 0 and not queue.idle  # asked: nothing written yet
            queue.after_io(loop)
            queue.after_io(loop)
            assert driver.counters["commands"] == 1
            for loop.cycle in range(1, 20):  # the reply held back: no cycle waits, nothing more is written
                queue.before_sync(loop)
                queue.after_io(loop)
            assert not start.done and driver.counters["commands"] == 1
            device.release()
            _until_done(queue, loop, start)
            assert start.value == pytest.approx(deg_to_rad(12.5)) and start.cycle == 19
            end = time.monotonic() + SPIN_S
            while not status.done and time.monotonic() < end:  # the cycles go on: a line each, then its reply
                loop.cycle += 1
                queue.before_sync(loop)
                queue.after_io(loop)
                time.sleep(0.001)
            assert moved.value == {} and status.value["in_position"] and queue.idle
            assert device.received == ["POS? 2", "VLIM 2,10.000000", "POS 2,1.000000", "STAT? 2"]
    finally:
        device.close()


def test_a_setting_is_checked_when_it_is_queued():
    with TurntableTwin(seed=1) as twin, TurntableDriver(twin.slave_path, timeout_s=0.5, retries=0) as driver:
        queue = TurntableQueue(driver, wait=True)
        with pytest.raises(DemandOutOfRange, match="pitch position demand 50°"):
            queue.setting("move_to", "pitch", deg_to_rad(50.0), deg_to_rad(10.0))
        assert queue.idle and driver.counters["commands"] == 0


def test_the_encoder_check_closes_the_interval_where_the_angles_were_read():
    """Samples after `end_interval` (the cycles until the poll's reply is in) belong to the next
    interval: a report taken late compares the same encoders and gyros as one taken at once."""
    results = []
    for late in (0, 4):
        check = EncoderGyroCheck(1e-3, gyro_output="mean")
        theta = np.zeros(3)
        for n in range(200):
            theta[1] += 1e-3 if n % 50 < 45 else 0.9e-3  # a slipping encoder now and then
            check.observe(theta, np.array([0.0, 1.0, 0.0]), [])
            if n % 50 == 0:
                check.end_interval(n * 1e-3)
            if n % 50 == late:
                check.base_report(np.zeros(3))
        results.append(np.array(check._window))
    assert len(results[0]) == 3 and np.abs(results[0]).max() > 1e-4
    assert np.array_equal(results[0], results[1])


def test_the_estimator_judges_the_interval_where_the_angles_were_read():
    """A still verdict corrects the periods up to `end_interval`, not the ones after it (the base may
    have started to turn while the poll's last replies were on their way)."""
    biases = []
    for late in (0, 3):
        est = StateEstimator(1e-3, gyro_output="mean")
        for k in range(60):
            turning = k > 50  # the base turns from right after the angles were read
            est.step(np.zeros(3), np.array([0.0, 1e-2 if turning else 1e-4, 0.0]))
            if k == 50:
                est.end_interval()
            if k == 50 + late:
                est.base_still(True)
        biases.append(est.bias_rad_s[1])
    assert biases[0] == biases[1] == pytest.approx(0.3 * 1e-4, rel=1e-9)  # bias_gain × the still bias


POINTING = ["pointing-accuracy", "--bare", "--set", "protocols.pointing-accuracy.axes=[pitch]",
            "--set", "protocols.pointing-accuracy.beta_deg=[-1]",
            "--set", "protocols.pointing-accuracy.settle_s=0.2", "--set", "protocols.pointing-accuracy.window_s=0.2"]
@pytest.fixture
def lines_per_cycle(monkeypatch):
    """(the cycle the loop is in — None between cycles —, Counter: cycle → turntable lines written in it)."""
    cycle, sent = {"now": None}, Counter()
    step, send = ControlLoop.step, TurntableDriver._send

    def counted_step(loop, refs):
        cycle["now"] = loop.cycle
        try:
            step(loop, refs)
        finally:
            cycle["now"] = None

    def counted_send(driver, exchange):
        if cycle["now"] is not None:
            sent[cycle["now"]] += 1
        send(driver, exchange)

    monkeypatch.setattr(ControlLoop, "step", counted_step)
    monkeypatch.setattr(TurntableDriver, "_send", counted_send)
    return cycle, sent


# the table at rest (SINE mode, no sine): a reply held back 20 ms would otherwise end its interval
# 20 ms after the angle was read (the latest it can have been, docs/control.md), 2 mrad at 6°/s
TRACKING = ["tracking", "--bare", "--set", "protocols.tracking.axes=[pitch]", "--set", "protocols.tracking.segment_s=1.0",
            "--set", "protocols.tracking.turntable_excitation.amplitude_deg=0"]
HELD_CYCLES = 20


def test_a_realtime_run_writes_one_query_a_cycle_and_cycles_on_while_a_reply_is_held(tmp_path, monkeypatch,
                                                                                      lines_per_cycle):
    """The twin holds back its reply to one poll's pitch angle until the loop has tried to take it in
    HELD_CYCLES cycles (tracking: no blocking command of the protocol's own between cycles, which
    would wait for that reply first): the run goes on cycling meanwhile (a blocking poll would hang
    in that cycle and time out), no cycle writes more than one turntable line, and the poll completes."""
    cycle, sent = lines_per_cycle
    taken = []  # (cycle, reply there?) of every attempt in a cycle to take a poll's reply
    hold = {"line": None, "pending": 0, "release": threading.Event(), "done": threading.Event()}
    take, on_line = TurntableDriver.take_reply, TurntableTwin._on_line

    def logged_take(driver, wait=False):
        value = take(driver, wait)
        if cycle["now"] is not None:
            taken.append((cycle["now"], value is not None))
            if hold["line"] is not None and value is None:
                hold["pending"] += 1  # (only the held query is in flight from the hold on)
                if hold["pending"] >= HELD_CYCLES:
                    hold["release"].set()
        return value

    def holding(twin, raw):  # the reply is the angle at receipt, as a device's is; only its write waits
        if not (raw.startswith(b"POS? 2") and hold["line"] is None and cycle["now"] is not None):
            return on_line(twin, raw)
        hold["line"], write = raw, twin._pty.write

        def held_write(data):
            hold["release"].wait(30.0)
            hold["done"].set()
            write(data)
        twin._pty.write = held_write
        try:
            on_line(twin, raw)
        finally:
            del twin._pty.write

    monkeypatch.setattr(TurntableDriver, "take_reply", logged_take)
    monkeypatch.setattr(TurntableTwin, "_on_line", holding)
    _, record = run(tmp_path, "rt", *TRACKING, "--pacing", "realtime")
    assert record["exit_code"] == 0, record.get("error")
    assert hold["done"].is_set()
    assert max(sent.values()) == 1 and sum(sent.values()) >= 5 * 10   # polls ran, one line a cycle at most
    pending = longest = 0
    for _, there in taken:
        pending = 0 if there else pending + 1
        longest = max(longest, pending)
    assert longest >= HELD_CYCLES  # cycles ran on, one after another, with the reply pending
    assert len({c for c, _ in taken}) == len(taken)  # one take a cycle
    counters = record["variants"][0]["serial_counters"]["turntable"]
    assert counters["timeouts"] == 0 and counters["resends"] == 0


def test_a_lockstep_run_polls_one_query_a_cycle_too(tmp_path, lines_per_cycle):
    """Lockstep waits for each reply before the next SYNC (deterministic), but still one line a cycle."""
    _, sent = lines_per_cycle
    _, record = run(tmp_path, "ls", *POINTING)
    assert record["exit_code"] == 0
    polls = record["variants"][0]["loop"]["cycles"] // 50
    assert max(sent.values()) == 1 and sum(sent.values()) >= 5 * (polls - 1)


REALTIME_RUNS = {
    "pointing": POINTING,
    "isolation": ["isolation", "--bare", "--set", "protocols.isolation.axes=[pitch]",
                  "--set", "protocols.isolation.frequencies_hz=[2.0]"],
    "tracking": TRACKING,
}


@pytest.mark.parametrize("protocol", REALTIME_RUNS)
def test_a_realtime_run_never_blocks_on_the_turntable_and_keeps_one_line_in_flight(tmp_path, monkeypatch,
                                                                                   lines_per_cycle, protocol):
    """From the first SYNC until the session closes, no blocking turntable transaction at all — not
    inside a cycle (isolation's base angle), not between cycles (a move's start angle, its in-position
    status, its commands): each would hold the next SYNC for 1–3 ms on a real line. Every line goes
    through the run's one queue, the poll's and the protocol's alike: at most one in flight, at most
    one written a cycle, and the protocol still completes."""
    cycle, sent = lines_per_cycle
    state = {"running": False, "in_flight": 0, "most": 0, "blocking": []}
    step, close = ControlLoop.step, VariantSession._close
    transact, send_split, take = TurntableDriver._transact, TurntableDriver._send_split, TurntableDriver.take_reply

    def stepping(loop, refs):
        state["running"] = True
        step(loop, refs)

    def closing(session, cause):
        state["running"] = False
        close(session, cause)

    def blocking(driver, name, **fields):
        if state["running"]:
            state["blocking"].append((cycle["now"], name))
        return transact(driver, name, **fields)

    def sending(driver, name, fields, convert):
        send_split(driver, name, fields, convert)
        state["in_flight"] += 1
        state["most"] = max(state["most"], state["in_flight"])

    def taking(driver, wait=False):
        value = take(driver, wait)
        state["in_flight"] -= value is not None
        return value

    monkeypatch.setattr(ControlLoop, "step", stepping)
    monkeypatch.setattr(VariantSession, "_close", closing)
    monkeypatch.setattr(TurntableDriver, "_transact", blocking)
    monkeypatch.setattr(TurntableDriver, "_send_split", sending)
    monkeypatch.setattr(TurntableDriver, "take_reply", taking)
    _, record = run(tmp_path, protocol, *REALTIME_RUNS[protocol], "--pacing", "realtime")
    assert record["exit_code"] == 0, record.get("error")
    assert state["blocking"] == []
    assert state["most"] == 1 and max(sent.values()) == 1
    assert record["variants"][0]["serial_counters"]["turntable"]["timeouts"] == 0


def test_isolations_base_angle_is_timed_by_the_cycle_whose_state_it_reports(tmp_path, monkeypatch):
    """Lockstep: each base sample of the fitted periods is what the table reported in the period of
    its time — the twin's own time when it answered that `POS?` — and none is missing or late."""
    answered = {}  # twin time (rounded to the cycle) -> the pitch angle reported then
    traces = []
    on_line, trace_init = TurntableTwin._on_line, isolation._Trace.__init__

    def answering(twin, raw):
        if raw.startswith(b"POS? 2"):
            answered[round(twin.t_s / 1e-3)] = twin.encoder_angles_rad()["pitch"]
        return on_line(twin, raw)

    def tracing(trace, *args):
        trace_init(trace, *args)
        traces.append(trace)

    monkeypatch.setattr(TurntableTwin, "_on_line", answering)
    monkeypatch.setattr(isolation._Trace, "__init__", tracing)
    _, record = run(tmp_path, "iso", *REALTIME_RUNS["isolation"])
    assert record["exit_code"] == 0
    (trace,) = traces
    t_s, angle_rad = trace.base()
    cycles = np.round(t_s / 1e-3).astype(int)
    assert len(t_s) >= 0.9 * 2 * 500 / isolation.BASE_POLL_CYCLES  # two 0.5 s periods, a read every 10 cycles
    assert np.allclose(angle_rad, [answered[c] for c in cycles], rtol=0, atol=deg_to_rad(1e-6))
    assert np.ptp(angle_rad) > deg_to_rad(0.39)  # the sine's ±0.2°, sampled over its periods


# measured on the in-process bench (lockstep, seed 0, decoupling on: the continuous turntable twin and
# the inertial decoupler) with the protocols' blocking reads and commands (cd11c21, the branch before
# the queue): a request now goes out in the cycle after it is asked, one line a cycle
BLOCKING_ISOLATION = {0.5: (0.0034923481382018516, 3.02581896325619e-07),
                      2.0: (0.003510520438528257, 5.543419898488775e-07)}
RESIDUAL_TOLERANCE_RAD = arcsec_to_rad(0.1)  # the residual (0.06–0.1″) is at the noise floor, where a
# shift of a few cycles redraws the noise: measured 0.064″ and 0.019″ apart (-81.2 → -75.2 dB,
# -76.0 → -77.6 dB); a dB tolerance means nothing at the floor
BLOCKING_POINTING = {("pitch", -3.0): 0.053, ("pitch", 3.0): 0.447, ("roll", -3.0): -0.368, ("roll", 3.0): -0.527}
STEP_TOLERANCE_ARCSEC = 0.2  # each step's gyro random walk over its moves (≈ 0.07″ a step), which a
# shift of the moves by a few cycles against the 50-cycle still-base intervals draws anew


@pytest.mark.slow
def test_isolation_and_pointing_in_process_are_the_same_as_with_blocking_reads(tmp_path):
    _, iso = run(tmp_path, "iso", "isolation", "--decoupling", "on", "--set", "protocols.isolation.axes=[pitch]",
                 "--set", "protocols.isolation.frequencies_hz=[0.5, 2.0]")
    assert iso["exit_code"] == 0 and iso["backend"] == "virtual"
    for point in iso["variants"][0]["isolation"]:
        base, residual = BLOCKING_ISOLATION[point["frequency_hz"]]
        assert point["base_amplitude_rad"] == pytest.approx(base, rel=1e-4)
        assert point["residual_amplitude_rad"] == pytest.approx(residual, abs=RESIDUAL_TOLERANCE_RAD)
    _, pt = run(tmp_path, "pt", "pointing-accuracy", "--decoupling", "on",
                "--set", "protocols.pointing-accuracy.beta_deg=[-3, 3]")
    assert pt["exit_code"] == 0
    steps = {(s["axis"], s["beta_deg"]): s["error_arcsec"] for s in pt["variants"][0]["steps"]}
    assert steps.keys() == BLOCKING_POINTING.keys()
    for key, error in BLOCKING_POINTING.items():
        assert steps[key] == pytest.approx(error, abs=STEP_TOLERANCE_ARCSEC), key


def test_a_move_that_never_reports_in_position_ends_the_run_after_its_budget(tmp_path, monkeypatch, capsys):
    """The move's budget — its distance at its rate, from the start angle's reply, plus 2 s — counted in
    cycles: a table that never reports in position stops the run (exit 3), naming axis and target."""
    status_bits = TurntableDriver._status_bits
    monkeypatch.setattr(TurntableDriver, "_status_bits",
                        lambda driver, reply: {**status_bits(driver, reply), "in_position": False})
    _, record = run(tmp_path, "stuck", *POINTING)
    assert record["exit_code"] == 3
    assert "stopped: turntable pitch axis not in position at -1.000°" in capsys.readouterr().err
    rate_deg_s = 20.0  # the sim profile's move_rate_deg_s
    assert record["variants"][0]["loop"]["cycles"] == pytest.approx((1.0 / rate_deg_s + 2.0) / 1e-3, abs=20)
