"""Shared fixtures. `can_profile` runs a CAN test once per bus interface (python-can's back-to-back
pattern): the in-process rig's synchronous `arssp_rig` and python-can `virtual` (receive threads, as
on a real bus) always, SocketCAN vcan0/vcan1 (or the xdist worker's own pair) where
/sys/class/net/vcan0 exists (marked `socketcan`; tools/vcan-vm runs them inside a VM). The hooks
choose the tests a plain `pytest` runs (tests/selection.py) and keep tests that share a bus or a
module fixture on one xdist worker."""

import copy
import importlib.util
import json
import os
import sys
import uuid
from pathlib import Path

import pytest

import selection

CHECKOUT = Path(__file__).resolve().parent.parent
# The tests live in a folder per package (tests/model, tests/drivers, …) and some import helpers from
# others by module name (`from test_results_db import make_run`): every such folder is on sys.path.
sys.path += [str(d) for d in sorted(CHECKOUT.joinpath("tests").iterdir())
             if d.is_dir() and d.name[0].isalpha() and not (d / "__init__.py").exists() and str(d) not in sys.path]


def _test_the_installed_package() -> None:
    """`python -m pytest` puts the checkout first on sys.path, and the checkout's `arssp_hil/` has no
    `drivers` (`drivers/` and `bench_profiles/` install into the package): with a non-editable install
    the checkout would shadow it. Then the checkout leaves sys.path and the installed package is tested.
    (An editable install maps `arssp_hil.drivers` itself: nothing changes.)"""
    if importlib.util.find_spec("arssp_hil.drivers") is not None:
        return
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != CHECKOUT]
    for name in [m for m in sys.modules if m == "arssp_hil" or m.startswith("arssp_hil.")]:
        del sys.modules[name]


_test_the_installed_package()
# The same for the test's own `python -m arssp_hil …` processes, started in the checkout: Python puts
# their working directory first on sys.path unless told not to (3.11+).
os.environ["PYTHONSAFEPATH"] = "1"

from arssp_hil.cli import main  # noqa: E402
from arssp_hil.profile import load_profile  # noqa: E402

HAVE_VCAN = Path("/sys/class/net/vcan0").exists() and Path("/sys/class/net/vcan1").exists()


def _worker_vcan_pair() -> tuple[str, str] | None:
    """Under pytest-xdist, worker gwK's own vcan pair vcan(10+2K)/vcan(11+2K) (tools/vcan-vm makes one
    per CPU), when every worker has its pair; None otherwise, and the SocketCAN tests share vcan0/vcan1."""
    worker, count = os.environ.get("PYTEST_XDIST_WORKER", ""), int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0"))
    names = [(f"vcan{10 + 2 * k}", f"vcan{11 + 2 * k}") for k in range(count)]
    if not worker.startswith("gw") or not all(Path(f"/sys/class/net/{n}").exists() for p in names for n in p):
        return None
    return names[int(worker[2:])]


WORKER_VCAN = _worker_vcan_pair()

CAN_INTERFACES = [
    "arssp_rig",
    "virtual",
    pytest.param("socketcan", marks=[
        pytest.mark.socketcan,
        pytest.mark.skipif(not HAVE_VCAN, reason="no vcan0/vcan1 here (run tools/vcan-vm)")]),
]


@pytest.fixture(params=CAN_INTERFACES)
def can_interface(request) -> str:
    return request.param


@pytest.fixture
def can_profile(can_interface) -> dict:
    """The `sim` profile's data with both CAN channels on `can_interface` (private virtual channels
    per test, or vcan0 = actuators and vcan1 = sensors)."""
    data = copy.deepcopy(load_profile("sim").data)
    cans = data["devices"]["can"]
    if can_interface in ("arssp_rig", "virtual"):
        tag = uuid.uuid4().hex[:8]
        cans["actuators"] = {"interface": can_interface, "channel": f"act-{tag}", "bitrate": 1_000_000}
        cans["sensors"] = {"interface": can_interface, "channel": f"sen-{tag}", "bitrate": 1_000_000}
    else:
        actuators, sensors = WORKER_VCAN or ("vcan0", "vcan1")
        cans["actuators"] = {"interface": "socketcan", "channel": actuators, "bitrate": 1_000_000}
        cans["sensors"] = {"interface": "socketcan", "channel": sensors, "bitrate": 1_000_000}
    return data


def pytest_addoption(parser):
    selection.add_options(parser)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    selection.deselect_slow(config, items)
    # xdist groups (one worker each): SocketCAN tests that name vcan0/vcan1 themselves (all of them,
    # without per-worker pairs), since two at once would hear each other's frames; and a module's tests
    # that share a module-scoped fixture, which would otherwise be built once per worker.
    for item in items:
        if item.get_closest_marker("socketcan") and (WORKER_VCAN is None or "can_interface" not in item.fixturenames):
            item.add_marker(pytest.mark.xdist_group("vcan0"))
        elif selection.shares_a_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(f"module:{item.module.__name__}"))


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    selection.worker_done(node.config, node)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    selection.summarise(terminalreporter, config)


@pytest.fixture(scope="session", autouse=True)
def private_runtime_dir(tmp_path_factory):
    """XDG_RUNTIME_DIR private to this test process: a `sim serve` a test starts publishes its state
    file there, out of reach of other workers' tests and of a `sim serve` running outside the tests."""
    before = os.environ.get("XDG_RUNTIME_DIR")
    os.environ["XDG_RUNTIME_DIR"] = str(tmp_path_factory.mktemp("xdg-runtime"))
    yield
    if before is None:
        os.environ.pop("XDG_RUNTIME_DIR", None)
    else:
        os.environ["XDG_RUNTIME_DIR"] = before


@pytest.fixture
def sim_serve(tmp_path):
    """`sim_serve(profile, *sets, clock=None)`: `arssp-hil sim serve` started in a process of its own
    (tests/sim_serve.py); each one started is stopped at the test's end and must exit 0."""
    from sim_serve import SimServe

    started = []

    def start(profile="vcan", *sets, clock=None):
        started.append(SimServe(tmp_path / f"serve-{len(started)}", profile, *sets, clock=clock))
        return started[-1]

    yield start
    for served in started:
        served.stop()


class AmplifierTwins(list):
    """The amplifier twins (a dict by axis) of every virtual bench a test builds, in order; each
    `quirks[axis] = {attribute: value}` is set on every later bench's twin of that axis."""

    def __init__(self):
        super().__init__()
        self.quirks: dict[str, dict] = {}


@pytest.fixture
def amplifier_twins(monkeypatch) -> AmplifierTwins:
    """The virtual amplifiers of the benches the test's runs build in this process, kept for a look
    at their end state (sim/bench.py's VirtualBench, spied on)."""
    from arssp_hil.sim.bench import VirtualBench

    twins = AmplifierTwins()
    build = VirtualBench.__init__

    def spying(self, *args, **kwargs):
        build(self, *args, **kwargs)
        if self.rig is not None:
            for axis, values in twins.quirks.items():
                for name, value in values.items():
                    setattr(self.rig.amplifiers[axis], name, value)
            twins.append(self.rig.amplifiers)
    monkeypatch.setattr(VirtualBench, "__init__", spying)
    return twins


@pytest.fixture
def no_can_threads_left():
    """Fails the test if it leaves a python-can Notifier thread running."""
    import threading

    yield
    alive = [t.name for t in threading.enumerate() if t.name.startswith("Notifier for bus")]
    assert not alive, f"Notifier threads left running: {alive}"


def run_cli(tmp_path, name, *args):
    """`arssp-hil run ARGS --quiet --out tmp_path/name`: (run dir, record); the exit code is the record's."""
    out = tmp_path / name
    code = main(["run", *args, "--quiet", "--out", str(out)])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"]
    return out, record


@pytest.fixture(scope="session")
def pg_server():
    """A PostgreSQL server from the machine's packages for this test session (tests/pg_server.py), or a
    skip saying why none could start; with ARSSP_HIL_REQUIRE_POSTGRES=1 (CI) a failure instead."""
    import os

    from pg_server import PgServer, Unavailable

    server = None
    try:
        server = PgServer()
        server.start()
    except (Unavailable, OSError) as exc:
        if server is not None:
            server.stop()
        if os.environ.get("ARSSP_HIL_REQUIRE_POSTGRES") == "1":
            pytest.fail(f"ARSSP_HIL_REQUIRE_POSTGRES=1 but no PostgreSQL server could start: {exc}")
        pytest.skip(f"no PostgreSQL server could start here: {exc}")
    yield server
    server.stop()


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def db_url(request, tmp_path) -> str:
    """A results database to test on, empty: an SQLite file, then a database on `pg_server`."""
    if request.param == "sqlite":
        return str(tmp_path / "index.sqlite")
    server = request.getfixturevalue("pg_server")
    server.reset()
    return server.url()
