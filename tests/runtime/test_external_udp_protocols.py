"""Every protocol on the external backend across two processes (SPEC §5): `arssp-hil sim serve --profile
udp --clock sync` on udp_multicast groups of this test's own and ptys, `arssp-hil run … --profile udp`
in another process, and beside it the same run on the in-process bench (`sim` profile), which it must
agree with (tests/external_agreement.py). The SocketCAN VM runs one of these on vcan0/vcan1
(tests/runtime/test_external_backend_socketcan.py)."""

import pytest

import external_agreement as agree
from sim_serve import run_beside, run_external, udp_channels

pytestmark = pytest.mark.slow  # each 10–30 s here: sim serve's start-up, then two runs side by side


@pytest.fixture
def served(sim_serve):
    return sim_serve("udp", *udp_channels(), clock="sync")


def test_paper_sim_across_processes_agrees_with_in_process(served, tmp_path):
    agree.paper_sim_agrees(*run_beside(served, tmp_path, "udp", agree.PAPER_SIM))


def test_pointing_across_processes_agrees_with_in_process(served, tmp_path):
    ext, own, _, _ = run_beside(served, tmp_path, "udp", agree.POINTING)
    agree.pointing_agrees(ext, own)


def test_tracking_across_processes_agrees_with_in_process(served, tmp_path):
    ext, own, _, _ = run_beside(served, tmp_path, "udp", agree.TRACKING)
    agree.tracking_agrees(ext, own)


def test_isolation_across_processes_agrees_with_in_process(served, tmp_path):
    ext, own, _, _ = run_beside(served, tmp_path, "udp", agree.ISOLATION)
    agree.isolation_agrees(ext, own)


def test_identify_across_processes_recovers_the_served_plant(served, tmp_path):
    """identify against devices in another process sees only what the buses and ports carry; the
    served plant is sim's, so the fit must find its pitch motor and inertia (4.5 simulated s)."""
    from arssp_hil.control.nominal import AxisNominal
    from arssp_hil.profile import load_profile

    record = run_external(served, tmp_path / "external", "udp", agree.IDENTIFY)
    assert record["backend"] == "external" and record["exit_code"] == 0
    sim = load_profile("sim").data  # the served plant (the test may read plant:, identify may not)
    truth = AxisNominal.from_profile({**sim, "model": sim["plant"]}, "pitch")
    p = record["variants"][0]["identified"]["pitch"]
    assert p["J"] == pytest.approx(truth.J_kg_m2, rel=0.05)
    assert p["n_k_t"] == pytest.approx(truth.n * truth.k_t, rel=0.05) and p["R_ohm"] == pytest.approx(truth.R_ohm, rel=0.05)
    assert p["F_c"] == pytest.approx(sim["plant"]["friction"]["pitch"]["F_c_Nm"], rel=0.2)
    assert (tmp_path / "external" / "model.yaml").exists()
    assert any("external backend" in n for n in record["notes"])
