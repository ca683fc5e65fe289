"""`arssp-hil run identify`: it recovers the simulated plant it cannot see from a prior ≥ 30 % off,
writes a model.yaml usable as --profile, and refuses bad data with exit 1 and no model.yaml."""

import pytest
import yaml

from arssp_hil.control.knowledge import controller_knowledge, controller_model
from arssp_hil.control.nominal import AxisNominal
from arssp_hil.profile import load_profile
from conftest import run_cli

AXES = ("roll", "pitch", "azimuth")
# The prior the protocol starts from: every parameter ≥ 30 % off the plant.
PRIOR_OFF = ["model_error.inertia=1.4", "model_error.k_t=0.7", "model_error.k_e=0.7", "model_error.R_ohm=1.3",
             "model_error.b_m=1.5", "model_error.friction=1.5"]


def _truth(axis):
    """The sim plant's own numbers (the test may read plant:, identify may not)."""
    plant = load_profile("sim").data["plant"]
    nom = AxisNominal.from_profile({**load_profile("sim").data, "model": plant}, axis)
    fr = plant["friction"][axis]
    return {"J": nom.J_kg_m2, "n_k_t": nom.n * nom.k_t, "n_k_e": nom.n * nom.k_e, "R_ohm": nom.R_ohm,
            "D": nom.b_m + fr["k_v_Nms"], "F_c": fr["F_c_Nm"]}


TOLERANCE = {"J": 0.05, "n_k_t": 0.05, "n_k_e": 0.05, "R_ohm": 0.05, "D": 0.15, "F_c": 0.20}


@pytest.fixture(scope="module")
def identified_run(tmp_path_factory):
    """identify on the full virtual stack (sensor noise on) from the prior ≥ 30 % off: (run dir, record)."""
    args = ["identify"] + [x for s in PRIOR_OFF for x in ("--set", s)]
    return run_cli(tmp_path_factory.mktemp("identify"), "id", *args)


@pytest.mark.slow
def test_identify_recovers_the_sim_plant_on_the_virtual_bench(identified_run):
    out, record = identified_run
    assert record["exit_code"] == 0 and record["backend"] == "virtual"
    assert load_profile("sim").data["sensors"]["gyro_noise_rad_s"] > 0  # sensor noise on
    identified = record["variants"][0]["identified"]
    errors = {}
    for axis in AXES:
        truth = _truth(axis)
        for key, tol in TOLERANCE.items():
            err = identified[axis][key] / truth[key] - 1
            errors[f"{axis} {key}"] = round(100 * err, 2)
            assert abs(err) <= tol, (axis, key, identified[axis][key], truth[key])
    print("identified vs plant, %:", errors)
    # model.yaml: a profile extending sim whose model: is the identified one, loadable by path
    model_yaml = out / "model.yaml"
    tree = yaml.safe_load(model_yaml.read_text())
    assert tree["extends"] == "sim" and "torque_constant" not in tree
    assert "k_t = k_e" in model_yaml.read_text()  # the assumption fixing J's scale is written down
    profile = load_profile(str(model_yaml))
    assert controller_knowledge(profile.data) == "model_error: {inertia: 1, k_t: 1, k_e: 1, R_ohm: 1, b_m: 1, " \
                                                 "friction: 1} on profile model:"
    for axis in AXES:
        nom = AxisNominal.from_profile(profile.data, axis)
        assert nom.J_kg_m2 == pytest.approx(_truth(axis)["J"], rel=0.05)
        assert nom.n * nom.k_t == pytest.approx(_truth(axis)["n_k_t"], rel=0.05)
        fr = controller_model(profile.data)["friction"][axis]
        assert fr["F_c_Nm"] == pytest.approx(_truth(axis)["F_c"], rel=0.2)
    # the report shows the validation torque per axis
    report = (out / "report.md").read_text()
    assert "## Identification" in report and all((out / "plots" / f"identify_{a}.png").is_file() for a in AXES)


@pytest.mark.slow
def test_pointing_with_the_identified_model_is_within_20pct_of_perfect_knowledge(identified_run, tmp_path):
    """None of pointing-accuracy's eight error measurements with the identified model is more than
    20 % above the perfect-knowledge run's (numbers in docs/identify.md). A lower one is no
    failure: the dynamic peak is one sample's maximum during a move (measured: roll 1.49″ with
    perfect knowledge, 0.88″ with the identified model)."""
    model_yaml = identified_run[0] / "model.yaml"
    _, perfect = run_cli(tmp_path, "perfect", "pointing-accuracy")
    _, ident = run_cli(tmp_path, "ident", "pointing-accuracy", "--profile", str(model_yaml))
    assert perfect["controller_model"] == "plant (perfect knowledge)"
    assert ident["controller_model"].endswith("on profile model:")
    values = {m["name"]: m["value"] for m in ident["measurements"]}
    errors = [m for m in perfect["measurements"] if "_pointing_" in m["name"]]  # not the error's parts
    assert len(perfect["measurements"]) == len(values) == 12 and len(errors) == 8
    print("pointing, perfect → identified:", {m["name"]: (round(m["value"], 3), round(values[m["name"]], 3))
                                              for m in perfect["measurements"]})
    for m in errors:
        assert values[m["name"]] <= 1.2 * m["value"], m["name"]


def _bad(tmp_path, name, *args):
    out, record = run_cli(tmp_path, name, "identify", "--set", "protocols.identify.axes=[pitch]", *args)
    assert record["exit_code"] == 1
    assert not (out / "model.yaml").exists()
    problems = record["variants"][0]["identification_problems"]
    assert problems and all(p.startswith("pitch: ") for p in problems)
    assert any(f["kind"] == "IdentificationFailed" for f in record["faults"])
    return problems


def test_identify_an_axis_that_cannot_move_is_refused_naming_it(tmp_path, capsys):
    problems = _bad(tmp_path, "never", "--bare", "--set", "axes.pitch.voltage_limit_V=0.05")
    assert any("never moved" in p and "inertia" in p for p in problems)
    assert "pitch: the encoder never moved" in capsys.readouterr().err


@pytest.mark.slow
def test_identify_a_saturated_excitation_is_refused(tmp_path):
    # the prior's R is 4× too low: the excitation it plans needs more than the 3 V limit's clip
    problems = _bad(tmp_path, "sat", "--bare", "--set", "axes.pitch.voltage_limit_V=3",
                    "--set", "model_error.R_ohm=0.25")
    assert any("saturated" in p for p in problems)


@pytest.mark.slow
def test_identify_a_stuck_encoder_is_a_safety_stop_and_no_model(tmp_path, capsys):
    """The bench's encoder/gyro cross-check (runtime/encoder_check.py) stops the run as soon as the
    excited axis moves under a frozen encoder: exit 3, the axis named, no model.yaml."""
    out, record = run_cli(tmp_path, "stuck", "identify", "--set", "protocols.identify.axes=[pitch]",
                          "--fault", "stuck-encoder:at_s=0.1,axis=pitch")
    assert record["exit_code"] == 3 and not (out / "model.yaml").exists()
    assert record["faults"][0]["kind"] == "SafetyTrip" and "pitch axis: encoder" in record["faults"][0]["message"]
    assert "pitch axis: encoder disagrees with the gyros" in capsys.readouterr().err


def test_identify_a_frozen_encoder_in_the_data_is_refused_naming_the_axis():
    """Where no cross-check stops the run (an external rig without turntable reports), the fit itself
    finds the encoder that never moved while commanded, and the excitation abandoned on it."""
    import numpy as np

    from arssp_hil.protocols.identify_fit import fit_axis
    from arssp_hil.protocols.identify_model import prior_axes
    from arssp_hil.runtime.recorder import CYCLE_COLUMNS

    data = load_profile("sim").data
    n = 4000
    c = {name: np.zeros(n) for name in CYCLE_COLUMNS}
    c["t_s"] = np.arange(1, n + 1) * 1e-3
    c["ref_pitch_rad"] = 0.05 * np.sin(2 * np.pi * 2 * c["t_s"])
    c["u_pitch_V"] = 3 * np.sin(2 * np.pi * 2 * c["t_s"])
    c["current_pitch_A"] = c["u_pitch_V"] / 2
    segments = [{"axis": "pitch", "kind": "multisine", "t0_s": 0.5, "t1_s": 3.0},
                {"axis": "pitch", "kind": "validation", "t0_s": 3.0, "t1_s": 4.0}]
    params, problems, _ = fit_axis(c, "pitch", segments, 1e-3, prior_axes(data)["pitch"],
                                   data["protocols"]["identify"], 10.8, aborted_t_s=0.62)
    assert params is None
    assert any(p.startswith("pitch: the excitation was abandoned at t = 0.620 s") for p in problems)
    assert any(p.startswith("pitch: the encoder never moved") and "inertia" in p for p in problems)


def test_identify_refuses_a_controller(tmp_path, capsys):
    from arssp_hil.cli import main

    assert main(["run", "identify", "--bare", "--controller", "pid", "--out", str(tmp_path / "x")]) == 2
    assert "--controller" in capsys.readouterr().err


def test_profile_extends_a_path_relative_to_its_own_file(tmp_path, monkeypatch):
    (tmp_path / "base").mkdir()
    (tmp_path / "base" / "parent.yaml").write_text("extends: sim\nname: parent\nsample_time_s: 0.002\n")
    (tmp_path / "base" / "child.yaml").write_text("extends: parent.yaml\nname: child\n")
    monkeypatch.chdir(tmp_path)  # not the files' directory
    profile = load_profile(str(tmp_path / "base" / "child.yaml"))
    assert profile.name == "child" and profile.data["sample_time_s"] == 0.002
    (tmp_path / "abs.yaml").write_text(f"extends: {tmp_path / 'base' / 'parent.yaml'}\nname: abs\n")
    assert load_profile(str(tmp_path / "abs.yaml")).data["sample_time_s"] == 0.002


@pytest.mark.slow
def test_identify_moves_only_the_identifiable_moments_of_a_wrong_prior(tmp_path):
    """A prior whose moments are off unevenly (bare: no noise): the three M(0)_ii sums come out right,
    the moments no motion here can show (Jrx, Jrz with the base still) stay at the prior, and the
    record says which moment was identified how far."""
    sim = load_profile("sim").data
    prior = {"roll": [0.042, 0.03, 0.07], "pitch": [0.03, 0.02, 0.015], "azimuth": [0.05, 0.07, 0.06]}
    model = {"inertia_kg_m2": prior, "motors": sim["plant"]["motors"], "friction": sim["plant"]["friction"]}
    path = tmp_path / "prior.yaml"
    path.write_text(yaml.safe_dump({"name": "prior", "extends": "sim", "model": model}))
    out, record = run_cli(tmp_path, "id", "identify", "--bare", "--profile", str(path))
    assert record["exit_code"] == 0
    regression = record["variants"][0]["inertia_regression"]
    fraction = regression["identified_fraction"]
    assert fraction["Jrx"] < 0.01 and fraction["Jrz"] < 0.01 and fraction["Jyz"] > 0.99
    identified = load_profile(str(out / "model.yaml")).data
    inertia = controller_model(identified)["inertia_kg_m2"]
    assert inertia["roll"][0] == pytest.approx(0.042) and inertia["roll"][2] == pytest.approx(0.07)
    for axis in AXES:
        assert AxisNominal.from_profile(identified, axis).J_kg_m2 == pytest.approx(_truth(axis)["J"], rel=0.01)
    # Jyy − Jyx is seen through the azimuth angle: the identified split is nearer the plant's than the prior's
    truth = sim["plant"]["inertia_kg_m2"]["azimuth"]
    assert abs((inertia["azimuth"][1] - inertia["azimuth"][0]) - (truth[1] - truth[0])) < \
        abs((prior["azimuth"][1] - prior["azimuth"][0]) - (truth[1] - truth[0]))
    assert "directions identified" in (out / "model.yaml").read_text()


def test_identify_measures_only_what_it_declares():
    from arssp_hil.protocols import identify

    p = {k: 1.0 for k in ("J", "n_k_t", "n_k_e", "R_ohm", "D", "F_c", "F_m", "torque_fit_rms_pct",
                          "torque_validation_rms_pct", "voltage_validation_rms_pct")}
    names = [m.name for axis in AXES for m in identify._measurements(axis, p, {})]
    assert len(names) == 30 and all(identify.protocol.declares(n) for n in names)
    assert not identify.protocol.declares("yaw_R_ohm")


def test_the_excitation_stays_inside_the_angle_and_voltage_limits():
    import numpy as np

    from arssp_hil.protocols.identify_excitation import build_plan, peak_voltage_V
    from arssp_hil.protocols.identify_model import prior_axes

    data = load_profile("sim", ["axes.pitch.voltage_limit_V=3"]).data
    cfg, prior = data["protocols"]["identify"], prior_axes(data)
    plan = build_plan(cfg, data["axes"], prior, data["sample_time_s"])
    assert [s.kind for s in plan.segments] == ["multisine", "validation", "passes"] * 3 + ["coupled"]
    for j, axis in enumerate(AXES):
        low, high = data["axes"][axis]["limits_deg"]
        peak_deg = np.degrees(np.max(np.abs(plan.refs[j, 0])))
        assert peak_deg <= cfg["amplitude_fraction"] * min(-low, high) + 1e-9
        for seg in plan.segments:
            if seg.kind in ("multisine", "validation") and seg.axis == axis:
                k = slice(int(round(seg.t0_s / plan.dt_s)), int(round(seg.t1_s / plan.dt_s)))
                u = peak_voltage_V(prior[axis], plan.refs[j, 1, k], plan.refs[j, 2, k])
                assert u <= cfg["voltage_fraction"] * data["axes"][axis]["voltage_limit_V"] + 1e-9
        assert plan.refs[j, 0, 0] == 0.0 and abs(plan.refs[j, 0, -1]) < 1e-9  # starts and ends at rest at 0


def test_identify_on_torque_drives_is_refused_before_the_run_directory(tmp_path, capsys):
    """The fit is the armature voltage law: drives in CST cannot give it, which is known from the
    profile before anything is touched (exit 2, no run directory)."""
    from arssp_hil.cli import main

    out = tmp_path / "run"
    assert main(["run", "identify", "--quiet", "--set", "devices.amplifiers.mode=cst", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "identify fits the armature voltage law: it needs devices.amplifiers.mode: voltage" in err
    assert "motors stopped" not in err and not out.exists()
