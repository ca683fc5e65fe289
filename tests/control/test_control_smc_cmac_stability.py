"""SMC-CMAC cannot run away: the CMAC learns the SMC's switching correction only, so with
decoupling off (back-EMF cancelled by the SMC's own model) it is as stable as plain SMC, at nominal
parameters and with the controllers' model 20 % off."""

import json

import pytest

from arssp_hil.cli import main
from arssp_hil.control import CMAC, SMC, AxisMeas, AxisNominal, AxisRef, CmacControl

SHORT = ["--set", "protocols.paper-sim.duration_s=0.8", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.8]"]


def _paper_sim(tmp_path, profile, controller, errors=()):
    out = tmp_path / f"{profile}-{controller}-{'-'.join(errors) or 'nominal'}"
    sets = [a for e in errors for a in ("--set", f"model_error.{e}")]
    code = main(["run", "paper-sim", "--profile", profile, "--controller", controller, "--decoupling", "off",
                 "--bare", "--quiet", "--out", str(out), *SHORT, *sets])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"]
    return record, {m["name"]: m["value"] for m in record["measurements"]}


@pytest.mark.parametrize("profile, errors", [
    ("paper-2023", ()),                       # diverged: pitch −10.11° at t = 0.517 s, safety stop
    pytest.param("paper-2023", ("k_t=1.2", "k_e=1.2", "friction=1.2"), marks=pytest.mark.slow),
    pytest.param("paper-2023", ("inertia=0.8", "friction=0.8"), marks=pytest.mark.slow),
    ("sim", ("inertia=1.2", "k_t=0.8", "k_e=0.8")),
])
def test_smc_cmac_without_decoupling_is_as_stable_as_plain_smc(tmp_path, profile, errors):
    record, m = _paper_sim(tmp_path, profile, "smc-cmac", errors)
    _, smc = _paper_sim(tmp_path, profile, "smc", errors)
    assert record["faults"] == [] and record["exit_code"] in (0, 1)
    assert m["pitch_overshoot_pct"] <= smc["pitch_overshoot_pct"] + 1.0
    assert m["pitch_settling_time_s"] < 0.8                      # settled inside the run
    assert m["pitch_coupling_rms_deg"] <= smc["pitch_coupling_rms_deg"]


def test_smc_cmac_without_decoupling_on_the_full_virtual_stack(tmp_path):
    out = tmp_path / "full"
    code = main(["run", "paper-sim", "--profile", "paper-2023", "--controller", "smc-cmac", "--decoupling", "off",
                 "--quiet", "--out", str(out), *SHORT])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"] in (0, 1) and record["backend"] == "virtual" and record["faults"] == []
    overshoot = {m["name"]: m["value"] for m in record["measurements"]}["pitch_overshoot_pct"]
    assert overshoot < 1.0


class _Feedback:
    """A feedback controller's outputs, fixed: total `u_V`, of which `correction_V` is correction."""

    def __init__(self, u_V, correction_V):
        self.u_V, self.correction_V = u_V, correction_V

    def step(self, ref, meas):
        return self.u_V

    def reset(self):
        pass


def _learned_after_one_step(u_fb_V, correction_V, limit_V=24.0):
    cmac = CMAC(10, 1, 10, (-1.0, 1.0), eta=0.1, momentum=0.0)
    ctrl = CmacControl(_Feedback(u_fb_V, correction_V), cmac, output_limit_V=limit_V)
    applied = ctrl.step(AxisRef(0.0, 0.0, 0.0), AxisMeas(0.0, 0.0))
    return applied, cmac.output(0.0)


def test_the_cmac_learns_the_correction_not_the_model_share():
    assert _learned_after_one_step(5.0, 1.5) == (5.0, pytest.approx(0.15))     # η · correction
    # the model's share saturates the output against the correction: the correction only
    assert _learned_after_one_step(-500.0, 1.76) == (-24.0, pytest.approx(0.176))
    # the clip takes part of the correction off: what was applied of it
    assert _learned_after_one_step(30.0, 10.0) == (24.0, pytest.approx(0.4))
    # ... or all of it: nothing
    assert _learned_after_one_step(30.0, 4.0) == (24.0, 0.0)


def test_the_smc_correction_is_its_switching_term_faded_outside_the_boundary_layer():
    nominal = AxisNominal(J_kg_m2=0.89, n=7.0, k_t=6.0, k_e=1.2, R_ohm=7.77, b_m=1.5)
    smc = SMC(nominal, c=30.0, eta=15.1, delta0=0.03, delta1=5.0)
    u_rest = smc.step(AxisRef(0.0, 0.0, 0.0), AxisMeas(0.0, 0.0))
    assert u_rest == 0.0 and smc.correction_V == 0.0
    smc.step(AxisRef(0.0, 0.0, 0.0), AxisMeas(0.0, 0.02))          # s = 0.02 inside λ = 0.03
    assert smc.correction_V == pytest.approx(-15.1 * 0.02 / 0.05 / nominal.B)
    u = smc.step(AxisRef(0.0, 0.0, 0.0), AxisMeas(0.0, 0.3))         # s = 0.3, reaching phase
    switching = -15.1 * 0.3 / 0.33 / nominal.B
    assert smc.correction_V == pytest.approx(switching * 0.03 / 0.3)
    # the output is the equivalent control (−c e' − A)/B plus the whole switching term
    assert u == pytest.approx((-30.0 * 0.3 + nominal.damping_per_s * 0.3) / nominal.B + switching)
