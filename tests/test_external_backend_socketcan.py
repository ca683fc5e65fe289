"""Every protocol on the external backend (SPEC §5): `arssp-hil sim serve --profile vcan`
in one process, `arssp-hil run … --profile vcan` in another, over SocketCAN vcan0/vcan1 and ptys —
and the same run on the in-process bench (`sim` profile), which it must agree with.

Kept short: the VM emulates its CPU, and one simulated second takes about a minute there. Each
in-process reference run goes beside its external run (the VM has the host's two cores).
"""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from arssp_hil.runtime.recorder import read_cycles

pytestmark = [pytest.mark.socketcan,
              pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"), reason="no vcan0 here (run tools/vcan-vm)")]

PAPER_SIM = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "compare", "--set", "devices.amplifiers.mode=cst",
             "--set", "protocols.paper-sim.duration_s=0.6", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.6]"]
POINTING = ["pointing-accuracy", "--set", "protocols.pointing-accuracy.axes=[pitch]",
            "--set", "protocols.pointing-accuracy.beta_deg=[-1.0,0.0,1.0]",
            "--set", "protocols.pointing-accuracy.settle_s=0.2", "--set", "protocols.pointing-accuracy.window_s=0.2"]
TRACKING = ["tracking", "--set", "protocols.tracking.segment_s=1.0", "--set", "protocols.tracking.axes=[pitch]"]
ISOLATION = ["isolation", "--set", "protocols.isolation.axes=[pitch]", "--set", "protocols.isolation.frequencies_hz=[2.0,4.0]",
             "--set", "protocols.isolation.cycles_per_point=2"]  # two frequencies, two periods: 3.3 simulated s


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """`sim serve --profile vcan` in its own process for the whole module (its runtime dir private)."""
    runtime_dir = tmp_path_factory.mktemp("xdg")
    env = {**os.environ, "XDG_RUNTIME_DIR": str(runtime_dir)}
    proc = subprocess.Popen([sys.executable, "-m", "arssp_hil", "sim", "serve", "--profile", "vcan", "--clock", "sync"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            cwd=runtime_dir)
    lines = []
    for line in proc.stdout:  # the banner; under emulation the imports alone can take a minute
        lines.append(line)
        if "serving until Ctrl-C" in line:
            break
    assert proc.poll() is None, "".join(lines)
    yield env
    proc.send_signal(signal.SIGINT)
    assert proc.wait(120) == 0


def start(env, out, profile, args):
    """`arssp-hil run` in a process of its own; `finish` it for (exit code, record, stderr)."""
    # the served devices count SYNCs (`sim serve --clock sync`): the bench's profile says so too,
    # so both sides run lockstep
    clock = ["--set", "devices.clock=sync"] if profile == "vcan" else []
    proc = subprocess.Popen([sys.executable, "-m", "arssp_hil", "run", *args, "--profile", profile, *clock,
                             "--quiet", "--out", str(out)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    return proc, out


def finish(started):
    proc, out = started
    _, err = proc.communicate(timeout=1500)
    record = json.loads((out / "record.json").read_text())
    assert proc.returncode == record["exit_code"], err
    assert proc.returncode in (0, 1), err
    return record


def both(served, tmp_path, args):
    """The protocol on the external backend and, beside it, on the in-process bench: (records, run dirs)."""
    runs = [start(served, tmp_path / "external", "vcan", args), start(dict(os.environ), tmp_path / "in-process", "sim", args)]
    try:
        ext, own = (finish(r) for r in runs)
    finally:
        for proc, _ in runs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert ext["backend"] == "external" and own["backend"] == "virtual"
    return ext, own, tmp_path / "external", tmp_path / "in-process"


def test_paper_sim_external_agrees_with_in_process(served, tmp_path):
    """Two variants in one command: the served plant restarts on each start-up's NMT reset, and
    the prescribed roll/azimuth motion reaches it (cyclic synchronous position); pitch in cyclic
    synchronous torque, as off-the-shelf drives take it (pointing and tracking run voltage mode)."""
    ext, own, ext_dir, own_dir = both(served, tmp_path, PAPER_SIM)
    assert [v["slug"] for v in ext["variants"]] == [v["slug"] for v in own["variants"]]
    for ve, vo in zip(ext["variants"], own["variants"]):
        assert ve["amplifier_modes"] == {"roll": "csp", "pitch": "cst", "azimuth": "csp"}
        a, b = read_cycles(ext_dir / ve["data"]), read_cycles(own_dir / vo["data"])
        assert len(a["t_s"]) == len(b["t_s"]) == 600
        for axis in ("roll", "pitch", "azimuth"):
            assert np.max(np.abs(a[f"theta_{axis}_rad"] - b[f"theta_{axis}_rad"])) <= 1e-6, axis
        assert np.max(np.abs(a["theta_roll_rad"])) > np.radians(1.0)  # the roll step reached the served plant
        assert np.all(np.isnan(a["boresight_x_rad"])) and not np.any(np.isnan(b["boresight_x_rad"]))
        for me, mo in zip(ve["measurements"], vo["measurements"]):
            assert me["name"] == mo["name"]
            assert me["value"] == pytest.approx(mo["value"], rel=1e-6, abs=1e-12), me["name"]


def test_pointing_external_agrees_with_in_process(served, tmp_path):
    ext, own, _, _ = both(served, tmp_path, POINTING)
    steps_e, steps_o = ext["variants"][0]["steps"], own["variants"][0]["steps"]
    assert [(s["axis"], s["beta_deg"]) for s in steps_e] == [("pitch", -1.0), ("pitch", 0.0), ("pitch", 1.0)]
    for se, so in zip(steps_e, steps_o):
        assert se["samples"] >= 4
        sigma_mean = max(se["spread_arcsec"], so["spread_arcsec"]) / np.sqrt(se["samples"])
        assert abs(se["error_arcsec"] - so["error_arcsec"]) <= 3 * sigma_mean + 0.01, (se, so)
        # the decomposition needs only the loop's own estimate: on the external backend too
        assert se["holding_arcsec"] + se["estimate_drift_arcsec"] == pytest.approx(se["error_arcsec"], abs=1e-9)
        assert abs(se["holding_arcsec"]) < 0.2, se  # the controller holds its own estimate (0.03–0.06″ in process)


def test_tracking_external_agrees_with_in_process(served, tmp_path):
    ext, own, _, _ = both(served, tmp_path, TRACKING)
    for me, mo in zip(ext["measurements"], own["measurements"]):
        assert me["name"] == mo["name"]
        assert me["value"] == pytest.approx(mo["value"], rel=0.05, abs=1e-4), me["name"]


def test_isolation_external_agrees_with_in_process(served, tmp_path):
    """Decoupling off, as in tests/test_external_backend.py: with pointing's inertial decoupler the
    residual at 2–4 Hz is down to the sensors' noise (−81…−87 dB, 0.03–0.06″), whose samples the two
    benches do not share (the lines reach the bench in different cycles); off it is −48…−58 dB."""
    ext, own, _, _ = both(served, tmp_path, [*ISOLATION, "--decoupling", "off"])
    pe, po = ext["variants"][0]["isolation"], own["variants"][0]["isolation"]
    assert [(p["axis"], p["frequency_hz"]) for p in pe] == [("pitch", 2.0), ("pitch", 4.0)]
    for a, b in zip(pe, po, strict=True):
        assert a["base_amplitude_rad"] == pytest.approx(b["base_amplitude_rad"], rel=1e-3)
        assert a["attenuation_db"] == pytest.approx(b["attenuation_db"], abs=0.5)


IDENTIFY = ["identify", "--set", "protocols.identify.axes=[pitch]", "--set", "protocols.identify.multisine_s=1.0",
            "--set", "protocols.identify.validation_s=0.5", "--set", "protocols.identify.pass_rates_deg_s=[24.0]",
            "--set", "protocols.identify.pass_amplitude_deg=3.0", "--set", "protocols.identify.coupled_s=0"]


def test_identify_on_the_external_backend_recovers_the_served_plant(served, tmp_path):
    """identify against devices in another process sees only what the buses and ports carry; the
    served plant is sim's, so the fit must find its pitch motor and inertia (4.5 simulated s)."""
    from arssp_hil.control.nominal import AxisNominal
    from arssp_hil.profile import load_profile

    record = finish(start(served, tmp_path / "external", "vcan", IDENTIFY))
    assert record["backend"] == "external" and record["exit_code"] == 0
    sim = load_profile("sim").data  # the served plant (the test may read plant:, identify may not)
    truth = AxisNominal.from_profile({**sim, "model": sim["plant"]}, "pitch")
    p = record["variants"][0]["identified"]["pitch"]
    assert p["J"] == pytest.approx(truth.J_kg_m2, rel=0.05)
    assert p["n_k_t"] == pytest.approx(truth.n * truth.k_t, rel=0.05) and p["R_ohm"] == pytest.approx(truth.R_ohm, rel=0.05)
    assert p["F_c"] == pytest.approx(sim["plant"]["friction"]["pitch"]["F_c_Nm"], rel=0.2)
    assert (tmp_path / "external" / "model.yaml").exists()
    assert any("external backend" in n for n in record["notes"])
