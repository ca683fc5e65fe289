"""The external backend on this host: the devices are a `VirtualBench` that the bench does not own
(as `sim serve` would run them, here on private python-can virtual channels and ptys), and the bench
reaches them only through the profile's channels and ports. The same comparisons run across processes
on udp_multicast in tests/runtime/test_external_udp_protocols.py (and paper-sim's on SocketCAN in the VM)."""

import uuid

import numpy as np
import pytest

from arssp_hil.profile import load_profile
from arssp_hil.runtime.backend import ExternalBackend
from arssp_hil.runtime.recorder import read_cycles
from arssp_hil.sim.bench import VirtualBench
from conftest import run_cli as run

SHORT_PAPER_SIM = ["--set", "protocols.paper-sim.duration_s=0.6", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.6]"]


@pytest.fixture
def devices():
    """Served devices on private virtual channels; yields the `--set` overrides that point a run at them."""
    tag = uuid.uuid4().hex[:8]
    channels = [f"devices.can.actuators.channel=ext-act-{tag}", f"devices.can.sensors.channel=ext-sen-{tag}"]
    with VirtualBench(load_profile("sim", channels).data) as bench:
        ports = [f"devices.turntable.port={bench.turntable.slave_path}",
                 f"devices.autocollimator.port={bench.autocollimator.slave_path}"]
        sets = [item for pair in (("--set", s) for s in ["backend=external", "devices.clock=sync", "model=plant",
                                                         *channels, *ports])
                for item in pair]
        yield bench, sets


@pytest.mark.slow
def test_paper_sim_on_external_devices_matches_the_in_process_bench(devices, tmp_path):
    bench, sets = devices
    args = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "compare", "--set", "devices.amplifiers.mode=cst",
            *SHORT_PAPER_SIM]
    ext_dir, ext = run(tmp_path, "external", *args, *sets)
    own_dir, own = run(tmp_path, "in-process", *args)
    assert ext["backend"] == "external" and own["backend"] == "virtual"
    assert ext["exit_code"] in (0, 1) and bench.rig.restarts >= 2  # a fresh plant for each variant
    for ve, vo in zip(ext["variants"], own["variants"], strict=True):
        a, b = read_cycles(ext_dir / ve["data"]), read_cycles(own_dir / vo["data"])
        for axis in ("roll", "pitch", "azimuth"):
            assert np.max(np.abs(a[f"theta_{axis}_rad"] - b[f"theta_{axis}_rad"])) <= 1e-6
        assert np.all(np.isnan(a["boresight_x_rad"])) and np.all(np.isnan(a["base_roll_rad"]))
        for me, mo in zip(ve["measurements"], vo["measurements"], strict=True):
            assert me["value"] == pytest.approx(mo["value"], rel=1e-6, abs=1e-12), me["name"]


@pytest.mark.slow
def test_paper_sim_on_external_devices_runs_the_papers_variants_and_says_the_claims_need_the_virtual_bench(
        devices, tmp_path):
    bench, sets = devices
    out, record = run(tmp_path, "paper", "paper-sim", *SHORT_PAPER_SIM, *sets)
    assert record["backend"] == "external" and record["exit_code"] in (0, 1) and not record["faults"]
    assert [v["slug"] for v in record["variants"]] == ["cmac-pid-decoupling-off", "cmac-pid-decoupling-on",
                                                       "smc-cmac-decoupling-on"]
    assert bench.rig.restarts >= 3  # the three variants, and no counterfactual or friction-scale run
    analysis = record["claim_analysis"]
    assert "claims" not in record and analysis["runs"] == []
    assert "needs the virtual bench" in analysis["not_evaluated"]
    assert any("claims not evaluated" in note for note in record["notes"])
    assert "Not evaluated: the claim analysis needs the virtual bench" in (out / "report.md").read_text()
    assert not list((out / "data").glob("claims/*")) and "paper-sim.claims" not in (out / "junit.xml").read_text()


def test_external_lockstep_stops_on_a_missing_frame_instead_of_holding_it(devices, tmp_path, monkeypatch):
    bench, sets = devices
    monkeypatch.setattr(ExternalBackend, "FRAME_TIMEOUT_S", 0.5)
    bench.rig.bus_off("sensors", 1)  # the served boards are off the bus from the first SYNC on
    out, record = run(tmp_path, "mute", "paper-sim", "--controller", "smc", "--decoupling", "on",
                      *SHORT_PAPER_SIM, *sets)
    assert record["exit_code"] == 3
    fault = record["faults"][0]
    assert fault["kind"] == "DeviceTimeout" and "board:roll, board:pitch, board:azimuth" in fault["message"]
    assert "holds none" in fault["message"]
    variant = record["variants"][0]
    assert variant["cycles_recorded"] == 0 and variant["can_counters"]["missed_cycles"] == 1
    assert set(variant["amplifier_end_states"].values()) == {"SWITCH ON DISABLED"}


ISOLATION_VM = ["isolation", "--set", "protocols.isolation.axes=[pitch]", "--set", "protocols.isolation.frequencies_hz=[2.0, 4.0]",
                "--set", "protocols.isolation.cycles_per_point=2"]  # the VM's configuration: two frequencies, two cycles


@pytest.mark.slow
def test_isolation_on_external_devices_agrees_with_the_in_process_bench(devices, tmp_path):
    """Only the drivers see the devices: the base amplitude from the turntable's reported angle, the
    residual from the autocollimator's lines, stamped with the cycle that read them. Decoupling off:
    with pointing's inertial decoupler the residual at 2–4 Hz is down to −81…−87 dB (0.03–0.06″), the
    sensors' noise, whose streams the two benches do not share; off it is −48…−58 dB."""
    bench, sets = devices
    _, ext = run(tmp_path, "external", *ISOLATION_VM, "--decoupling", "off", *sets)
    _, own = run(tmp_path, "in-process", *ISOLATION_VM, "--decoupling", "off")
    assert ext["backend"] == "external" and own["backend"] == "virtual" and ext["exit_code"] == own["exit_code"] == 0
    pe, po = ext["variants"][0]["isolation"], own["variants"][0]["isolation"]
    assert [(p["axis"], p["frequency_hz"]) for p in pe] == [("pitch", 2.0), ("pitch", 4.0)]
    for a, b in zip(pe, po, strict=True):
        assert a["base_amplitude_rad"] == pytest.approx(b["base_amplitude_rad"], rel=1e-3)
        assert a["attenuation_db"] == pytest.approx(b["attenuation_db"], abs=0.5)
        assert a["attenuation_db"] > 30.0
