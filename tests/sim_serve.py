"""`arssp-hil sim serve` in a process of its own, the served virtual devices the cross-process tests
talk to, and runs of `arssp-hil run` beside it.

`SimServe(workdir, profile, *sets, clock=...)` starts it and waits for its banner; `bench_sets` are
the `--set` overrides that point a bench at its CAN channels and ptys; `stop()` ends it with Ctrl-C
(it must exit 0). `udp_channels()` puts both CAN channels on udp_multicast groups and ports of their
own. `run_beside` runs a protocol on the in-process bench (`sim` profile) and on the served devices,
for tests that compare the two."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from conftest import run_cli
from peers.udp import unique_group

START_TIMEOUT_S = 300   # imports and the compiled kernel; under the VM's emulated CPU about a minute
RUN_TIMEOUT_S = 1500


def udp_channels() -> list[str]:
    """Profile overrides putting both channels on udp_multicast groups and ports of their own."""
    sets = []
    for role in ("actuators", "sensors"):
        group, port = unique_group()
        sets += [f"devices.can.{role}.interface=udp_multicast", f"devices.can.{role}.channel={group}",
                 f"devices.can.{role}.bus_kwargs={{port: {port}}}"]
    return sets


class SimServe:
    """`arssp-hil sim serve --profile PROFILE [--clock CLOCK] --set SETS…` with its working directory,
    XDG_RUNTIME_DIR and state file in `workdir`; started when constructed, and waited for on the
    first look at its banner, state or ports (so a test can do other work while it starts)."""

    def __init__(self, workdir: Path, profile: str = "vcan", *sets: str, clock: str | None = None):
        workdir.mkdir(parents=True, exist_ok=True)
        self.sets = list(sets)
        self.state_file = workdir / "serve.json"
        self.env = {**os.environ, "XDG_RUNTIME_DIR": str(workdir)}
        cmd = [sys.executable, "-m", "arssp_hil", "sim", "serve", "--profile", profile,
               "--state-file", str(self.state_file), *(["--clock", clock] if clock else []),
               *(a for s in sets for a in ("--set", s))]
        self.proc = subprocess.Popen(cmd, cwd=workdir, env=self.env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self._lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self._banner: str | None = None
        self._rest: str | None = None

    @property
    def banner(self) -> str:
        """What it printed up to "serving until Ctrl-C" (waits for that line)."""
        if self._banner is None:
            self._banner = self._until("serving until Ctrl-C", START_TIMEOUT_S)
        return self._banner

    @property
    def state(self) -> dict:
        """Its state file: channels, pty paths, clock (waits until it serves)."""
        assert self.banner
        return json.loads(self.state_file.read_text())

    def _read(self) -> None:
        for line in self.proc.stdout:
            self._lines.put(line)
        self._lines.put(None)

    def _until(self, marker: str | None, timeout_s: float) -> str:
        """The output up to the line holding `marker` (None: up to the end of the output)."""
        seen, end = [], time.monotonic() + timeout_s
        while True:
            try:
                line = self._lines.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                self.proc.kill()
                raise AssertionError(f"sim serve: no {marker!r} within {timeout_s} s: {''.join(seen)}") from None
            if line is None:
                if marker is None:
                    return "".join(seen)
                raise AssertionError(f"sim serve exited ({self.proc.wait()}): {''.join(seen)}")
            seen.append(line)
            if marker is not None and marker in line:
                return "".join(seen)

    @property
    def ports(self) -> dict[str, str]:
        """The twins' pty paths: {"turntable": …, "autocollimator": …}."""
        return dict(re.findall(r"(turntable|autocollimator): (/dev/pts/\d+)", self.banner))

    @property
    def bench_sets(self) -> list[str]:
        """`--set` arguments for a bench on these devices: the serve's own overrides and its ptys."""
        sets = [*self.sets, f"devices.turntable.port={self.state['turntable']}",
                f"devices.autocollimator.port={self.state['autocollimator']}"]
        return [a for s in sets for a in ("--set", s)]

    def bus_config(self, role: str) -> dict:
        """python-can's Bus keywords for the served `role` channel ("actuators", "sensors")."""
        interface, _, rest = self.state["can"][role].partition(":")
        channel, *extra = rest.split(" ")
        kwargs = {k: int(v) if v.isdigit() else v for k, v in (e.split("=", 1) for e in extra)}
        return {"interface": interface, "channel": channel, **kwargs}

    def stop(self, timeout_s: float = 120) -> str:
        """Ctrl-C (once); the output after the banner. Fails unless it exits 0."""
        if self._rest is None:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGINT)
            self._rest = self._until(None, timeout_s)
        assert self.proc.wait(timeout_s) == 0, self._rest
        return self._rest


def _start(out: Path, args, env=None) -> tuple[subprocess.Popen, Path]:
    proc = subprocess.Popen([sys.executable, "-m", "arssp_hil", "run", *args, "--quiet", "--out", str(out)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return proc, out


def _finish(started) -> dict:
    proc, out = started
    try:
        _, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    record = json.loads((out / "record.json").read_text())
    assert proc.returncode == record["exit_code"], err
    assert proc.returncode in (0, 1), err
    return record


def run_external(served: SimServe, out: Path, profile: str, args) -> dict:
    """`arssp-hil run ARGS --profile PROFILE` in a process of its own on the served devices,
    lockstep (their SYNC clock)."""
    return _finish(_start(out, [*args, "--profile", profile, "--set", "devices.clock=sync", *served.bench_sets],
                          served.env))


def run_beside(served: SimServe, tmp_path: Path, profile: str, args):
    """The protocol on the in-process bench (`sim`, in this process, while the served devices start)
    and then on the served devices from a process of its own: (external record, in-process record,
    their run directories)."""
    own_dir, own = run_cli(tmp_path, "in-process", *args, "--profile", "sim")
    assert own["exit_code"] in (0, 1)
    ext_dir = tmp_path / "external"
    ext = run_external(served, ext_dir, profile, args)
    assert ext["backend"] == "external" and own["backend"] == "virtual"
    return ext, own, ext_dir, own_dir
