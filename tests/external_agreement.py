"""Short runs of each protocol for the cross-process tests, and what an external-backend run must share
with the same run on the in-process bench (SPEC §5): the served devices are `sim`'s, so lockstep
across processes reproduces the in-process trajectories; measurements that read the sensors' noise
agree within that noise."""

import numpy as np
import pytest

from arssp_hil.runtime.recorder import read_cycles

PAPER_SIM = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "compare", "--set", "devices.amplifiers.mode=cst",
             "--set", "protocols.paper-sim.duration_s=0.6", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.6]"]
# One variant of it: the comparison the SocketCAN VM runs, where each simulated second costs minutes.
PAPER_SIM_ONE = ["paper-sim", "--controller", "smc-cmac", "--decoupling", "on", "--set", "devices.amplifiers.mode=cst",
                 "--set", "protocols.paper-sim.duration_s=0.6", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.6]"]
POINTING = ["pointing-accuracy", "--set", "protocols.pointing-accuracy.axes=[pitch]",
            "--set", "protocols.pointing-accuracy.beta_deg=[-1.0,0.0,1.0]",
            "--set", "protocols.pointing-accuracy.settle_s=0.2", "--set", "protocols.pointing-accuracy.window_s=0.2"]
TRACKING = ["tracking", "--set", "protocols.tracking.segment_s=1.0", "--set", "protocols.tracking.axes=[pitch]"]
# Decoupling off: with pointing's inertial decoupler the residual at 2–4 Hz is down to the sensors'
# noise (−81…−87 dB, 0.03–0.06″), whose samples the two benches do not share (the lines reach the
# bench in different cycles); off it is −48…−58 dB. Two frequencies, two periods: 3.3 simulated s.
ISOLATION = ["isolation", "--set", "protocols.isolation.axes=[pitch]", "--set", "protocols.isolation.frequencies_hz=[2.0,4.0]",
             "--set", "protocols.isolation.cycles_per_point=2", "--decoupling", "off"]
IDENTIFY = ["identify", "--set", "protocols.identify.axes=[pitch]", "--set", "protocols.identify.multisine_s=1.0",
            "--set", "protocols.identify.validation_s=0.5", "--set", "protocols.identify.pass_rates_deg_s=[24.0]",
            "--set", "protocols.identify.pass_amplitude_deg=3.0", "--set", "protocols.identify.coupled_s=0"]


def paper_sim_agrees(ext, own, ext_dir, own_dir) -> None:
    """Every variant the same trajectory (with two in one command the served plant restarts on each
    start-up's NMT reset), the prescribed roll/azimuth motion reaching the served plant (cyclic
    synchronous position); pitch in cyclic synchronous torque, as off-the-shelf drives take it."""
    assert [v["slug"] for v in ext["variants"]] == [v["slug"] for v in own["variants"]]
    for ve, vo in zip(ext["variants"], own["variants"], strict=True):
        assert ve["amplifier_modes"] == {"roll": "csp", "pitch": "cst", "azimuth": "csp"}
        a, b = read_cycles(ext_dir / ve["data"]), read_cycles(own_dir / vo["data"])
        assert len(a["t_s"]) == len(b["t_s"]) == 600
        for axis in ("roll", "pitch", "azimuth"):
            assert np.max(np.abs(a[f"theta_{axis}_rad"] - b[f"theta_{axis}_rad"])) <= 1e-6, axis
        assert np.max(np.abs(a["theta_roll_rad"])) > np.radians(1.0)  # the roll step reached the served plant
        assert np.all(np.isnan(a["boresight_x_rad"])) and not np.any(np.isnan(b["boresight_x_rad"]))
        for me, mo in zip(ve["measurements"], vo["measurements"], strict=True):
            assert me["name"] == mo["name"]
            assert me["value"] == pytest.approx(mo["value"], rel=1e-6, abs=1e-12), me["name"]


def pointing_agrees(ext, own) -> None:
    steps_e, steps_o = ext["variants"][0]["steps"], own["variants"][0]["steps"]
    assert [(s["axis"], s["beta_deg"]) for s in steps_e] == [("pitch", -1.0), ("pitch", 0.0), ("pitch", 1.0)]
    for se, so in zip(steps_e, steps_o, strict=True):
        assert se["samples"] >= 4
        sigma_mean = max(se["spread_arcsec"], so["spread_arcsec"]) / np.sqrt(se["samples"])
        assert abs(se["error_arcsec"] - so["error_arcsec"]) <= 3 * sigma_mean + 0.01, (se, so)
        # the decomposition needs only the loop's own estimate: on the external backend too
        assert se["holding_arcsec"] + se["estimate_drift_arcsec"] == pytest.approx(se["error_arcsec"], abs=1e-9)
        assert abs(se["holding_arcsec"]) < 0.2, se  # the controller holds its own estimate (0.03–0.06″ in process)


def tracking_agrees(ext, own) -> None:
    assert ext["measurements"]
    for me, mo in zip(ext["measurements"], own["measurements"], strict=True):
        assert me["name"] == mo["name"]
        assert me["value"] == pytest.approx(mo["value"], rel=0.05, abs=1e-4), me["name"]


def isolation_agrees(ext, own) -> None:
    pe, po = ext["variants"][0]["isolation"], own["variants"][0]["isolation"]
    assert [(p["axis"], p["frequency_hz"]) for p in pe] == [("pitch", 2.0), ("pitch", 4.0)]
    for a, b in zip(pe, po, strict=True):
        assert a["base_amplitude_rad"] == pytest.approx(b["base_amplitude_rad"], rel=1e-3)
        assert a["attenuation_db"] == pytest.approx(b["attenuation_db"], abs=0.5)
