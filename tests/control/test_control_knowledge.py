"""What the controllers know of the plant: `model:` apart from `plant:`, `model_error:`,
and the record saying which."""

import json

import pytest

from arssp_hil.cli import main
from arssp_hil.control import AxisNominal, build_control_law
from arssp_hil.errors import ProfileError
from arssp_hil.model.plant import PlantParams
from arssp_hil.profile import load_profile

SHORT = ["--set", "protocols.paper-sim.duration_s=0.6", "--set", "protocols.paper-sim.coupling_window_s=[0.45,0.6]"]
ERROR = ["model_error.inertia=1.2", "model_error.k_t=0.8", "model_error.k_e=0.8", "model_error.friction=1.3"]


def test_a_profile_without_model_runs_on_perfect_knowledge_and_says_so(tmp_path):
    out = tmp_path / "run"
    code = main(["run", "paper-sim", "--bare", "--quiet", "--controller", "smc", "--decoupling", "on",
                 "--out", str(out), *SHORT])
    record = json.loads((out / "record.json").read_text())
    assert code == record["exit_code"] in (0, 1)
    assert record["controller_model"] == "plant (perfect knowledge)"
    assert [v["controller_model"] for v in record["variants"]] == ["plant (perfect knowledge)"]
    assert "| controller model | plant (perfect knowledge) |" in (out / "report.md").read_text()


def test_model_error_scales_what_the_controllers_use_and_not_the_plant():
    exact = load_profile("paper-2023").data
    wrong = load_profile("paper-2023", ERROR).data
    law_exact = build_control_law(exact, "smc", decoupling=True)
    law_wrong = build_control_law(wrong, "smc", decoupling=True)
    smc_exact, smc_wrong = law_exact.controllers[1].nominal, law_wrong.controllers[1].nominal
    assert smc_wrong.J_kg_m2 == pytest.approx(1.2 * smc_exact.J_kg_m2)
    assert smc_wrong.B == pytest.approx(smc_exact.B * 0.8 / 1.2)
    dyn_exact, dyn_wrong = law_exact.decoupler.nominal, law_wrong.decoupler.nominal
    q = [0.05, -0.03, 0.2]
    assert dyn_wrong.mass_matrix(q) == pytest.approx(1.2 * dyn_exact.mass_matrix(q))
    assert law_wrong.decoupler.step([0, 0, 0], [0.0, 0.1, 0.0], [0, 0, 0])[1] == pytest.approx(
        0.8 * law_exact.decoupler.step([0, 0, 0], [0.0, 0.1, 0.0], [0, 0, 0])[1])  # back-EMF k_e n θ'
    fric_exact, fric_wrong = law_exact.friction[1].step(0.3), law_wrong.friction[1].step(0.3)
    assert fric_wrong == pytest.approx(fric_exact * 1.3 / 0.8)  # torque × 1.3, volts per N·m ÷ 0.8
    plant_exact, plant_wrong = PlantParams.from_profile(exact), PlantParams.from_profile(wrong)
    assert plant_wrong == plant_exact  # the simulated truth is untouched
    assert AxisNominal.from_profile(wrong, "pitch").k_t == pytest.approx(0.8 * plant_exact.motors[1].k_t)


def test_model_error_is_stated_in_the_record(tmp_path):
    out = tmp_path / "run"
    main(["run", "paper-sim", "--bare", "--quiet", "--controller", "pid", "--decoupling", "off",
          "--out", str(out), *SHORT, *[a for s in ERROR for a in ("--set", s)]])
    record = json.loads((out / "record.json").read_text())
    expected = "model_error: {inertia: 1.2, k_t: 0.8, k_e: 0.8, friction: 1.3} on plant"
    assert record["controller_model"] == expected == record["variants"][0]["controller_model"]


@pytest.mark.parametrize("setting, message", [
    ("model_error.mass=1.1", "model_error.mass: unknown key; known keys here: inertia, k_t, k_e, R_ohm"),
    ("model_error.k_t=0", "model_error.k_t: expected a number > 0, got 0"),
    ("model_error.inertia=-1.2", "model_error.inertia: expected a number > 0"),
    ("model=exact", "model: expected `plant` or a mapping, got 'exact'"),
])
def test_bad_model_settings_name_the_field(setting, message):
    with pytest.raises(ProfileError) as info:
        load_profile("sim", [setting])
    assert [p for p in info.value.problems if message in p]


def test_an_external_profile_without_model_is_refused_naming_model(tmp_path, capsys):
    rig = tmp_path / "rig.yaml"
    rig.write_text("name: rig\nextends: sim\nbackend: external\n")
    assert main(["profiles", "validate", str(rig)]) == 2
    assert "model: missing" in capsys.readouterr().err
    assert main(["run", "paper-sim", "--profile", str(rig), "--quiet", "--out", str(tmp_path / "r")]) == 2
    assert "model: missing" in capsys.readouterr().err


def test_the_lab_profile_model_is_what_its_controllers_use():
    data = load_profile("lab", ["model.motors.pitch.k_t=0.2", "model.inertia_kg_m2.pitch=[0.1, 0.1, 0.1]"]).data
    pitch = AxisNominal.from_profile(data, "pitch")
    assert pitch.k_t == 0.2 and pitch.J_kg_m2 == pytest.approx(0.1 + data["model"]["inertia_kg_m2"]["azimuth"][0])
    assert data["plant"]["motors"]["pitch"]["k_t"] == 0.12
