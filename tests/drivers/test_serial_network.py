"""Serial devices on a network device server: the drivers take pyserial URLs (socket://, rfc2217://)
and run against the twins behind `SerialTcpBridge` on 127.0.0.1 as they do on a pty."""

import socket
import threading

import pytest

from arssp_hil import __version__
from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.drivers.serial_turntable import TurntableDriver
from arssp_hil.errors import DeviceError, DeviceTimeout, ProfileError, UsageError
from arssp_hil.profile import load_profile
from arssp_hil.sim.serial_autocollimator import AutocollimatorTwin
from arssp_hil.sim.serial_tcp import SerialTcpBridge
from arssp_hil.sim.serial_turntable import TurntableTwin
from arssp_hil.units import arcsec_to_rad, deg_to_rad, rad_to_arcsec

KINDS = pytest.mark.parametrize("rfc2217", [False, True], ids=["socket", "rfc2217"])
pytestmark = pytest.mark.filterwarnings("ignore:set(Daemon|Name)\\(\\) is deprecated:DeprecationWarning")  # pyserial


@pytest.fixture
def no_threads_left():
    """Fails the test if it leaves a thread running (the bridge's, pyserial's RFC 2217 reader, ...)."""
    before = set(threading.enumerate())
    yield
    left = [t.name for t in set(threading.enumerate()) - before if t.is_alive()]
    assert not left, f"threads left running: {left}"


@KINDS
@pytest.mark.slow
def test_turntable_driver_over_a_device_server(rfc2217, no_threads_left):
    with TurntableTwin(seed=1) as twin, SerialTcpBridge(twin.slave_path, rfc2217=rfc2217) as bridge:
        assert bridge.url.startswith("rfc2217://127.0.0.1:" if rfc2217 else "socket://127.0.0.1:")
        with TurntableDriver(bridge.url, timeout_s=0.5, retries=1) as driver:
            assert driver.identify() == {"maker": "ARSSP-HIL", "model": "TURNTABLE-TWIN-2AX", "serial": "SIM0001",
                                         "firmware": __version__, "port": bridge.url}
            assert driver.interlock_state() == "open"
            driver.interlock("close")
            driver.set_mode("pitch", "POS")
            driver.move_to("pitch", deg_to_rad(-4.0), rate_rad_s=deg_to_rad(20.0))
            for _ in range(1000):  # one virtual second: 4° at 20°/s with its ramps takes 0.33 s
                twin.advance(0.001)
            assert driver.read_position("pitch") == pytest.approx(deg_to_rad(-4.0), abs=1e-8)
            assert driver.read_status("pitch")["in_position"] and driver.interlock_state() == "closed"
            assert driver.counters["resends"] == driver.counters["bad_replies"] == 0
        assert bridge.connections == 1


@pytest.mark.slow
def test_an_rfc2217_client_sets_the_line_so_a_wrong_baud_rate_gets_no_answer(no_threads_left):
    with TurntableTwin(baudrate=115200) as twin, SerialTcpBridge(twin.slave_path, rfc2217=True) as bridge:
        with TurntableDriver(bridge.url, baudrate=9600, timeout_s=0.2, retries=0) as driver:
            with pytest.raises(DeviceTimeout, match=rf"turntable on {bridge.url}: no reply.*9600 baud 8N1"):
                driver.identify()
        assert twin._pty.garbled_bytes_in > 0 and twin.lines_answered == 0
        with TurntableDriver(bridge.url, baudrate=115200, timeout_s=0.5) as driver:  # set right: it answers
            assert driver.identify()["serial"] == "SIM0001"


@KINDS
def test_autocollimator_stream_over_a_device_server(rfc2217, no_threads_left):
    residual = (arcsec_to_rad(12.0), arcsec_to_rad(-3.0))
    with AutocollimatorTwin(lambda: residual, seed=4) as twin, \
            SerialTcpBridge(twin.slave_path, rfc2217=rfc2217) as bridge, \
            AutocollimatorDriver(bridge.url, timeout_s=2.0) as driver:
        assert driver.identify()["model"] == "NORMAT5000"
        driver.start_continuous()
        driver.identify()  # the twin has the start command before time moves
        for _ in range(400):  # 0.4 s of virtual time: ten lines at 25 Hz
            twin.advance(0.001)
        driver.wait_for_count(10)
        mean = driver.mean(driver.samples_since(0))
        assert mean.n_valid == 10 and rad_to_arcsec(mean.x_rad) == pytest.approx(12.0, abs=0.1)
        driver.stop()


def test_a_device_losing_power_behind_the_server_is_a_device_error_naming_the_url(no_threads_left):
    with TurntableTwin() as twin, SerialTcpBridge(twin.slave_path) as bridge:
        with TurntableDriver(bridge.url, timeout_s=0.5, retries=0) as driver:
            assert driver.identify()["maker"] == "ARSSP-HIL"
            twin.close()
            with pytest.raises(DeviceError, match=rf"turntable on {bridge.url}: port lost"):
                driver.interlock_state()
        with pytest.raises(DeviceError, match=rf"cannot connect to serial port {bridge.url}: .*refused"):
            TurntableDriver(bridge.url)  # the server takes no one on a dead line


def _closed_port() -> int:
    """A loopback TCP port nothing listens on (bound and released)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.parametrize("scheme", ["socket", "rfc2217"])
def test_a_refused_connection_is_one_device_error_naming_the_url(scheme):
    url = f"{scheme}://127.0.0.1:{_closed_port()}"
    with pytest.raises(DeviceError, match=rf"^turntable: cannot connect to serial port {url}: .*Connection refused$") \
            as excinfo:
        TurntableDriver(url)
    assert excinfo.value.exit_code == 3
    with pytest.raises(DeviceError, match=rf"^autocollimator: cannot connect to serial port {url}"):
        AutocollimatorDriver(url)


@pytest.mark.parametrize("url, why", [
    ("socket://127.0.0.1", r"expected socket://HOST:PORT with a port number 1-65535"),
    ("rfc2217://127.0.0.1:99999", r"expected rfc2217://HOST:PORT"),
    ("sockets://127.0.0.1:4001", r"unknown URL scheme 'sockets' \(pyserial handles: .*rfc2217, socket"),
])
def test_a_bad_url_is_one_device_error_naming_it_and_a_profile_error_before_any_run(url, why):
    with pytest.raises(DeviceError, match=rf"^turntable: serial port URL {url}: {why}"):
        TurntableDriver(url)
    with pytest.raises(ProfileError, match=rf"devices.autocollimator.port: {why}.*got '{url}'"):
        load_profile("lab", [f"devices.autocollimator.port={url}"])


def test_the_profile_takes_device_paths_and_pyserial_urls_as_ports():
    for port in ("/dev/ttyUSB0", "socket://192.0.2.10:4001", "rfc2217://lab-ds1.local:4002", "loop://"):
        devices = load_profile("lab", [f"devices.turntable.port={port}"]).data["devices"]
        assert devices["turntable"]["port"] == port


def test_the_bridge_serves_loopback_only():
    with pytest.raises(UsageError, match="'0.0.0.0' is not a loopback address"):
        SerialTcpBridge("/dev/null", host="0.0.0.0")
