"""Profile loading and validation: one message per mistake with the field's path (SPEC §8)."""

import pytest

from arssp_hil.cli import main
from arssp_hil.errors import ProfileError
from arssp_hil.profile import builtin_names, load_profile


def problems_of(tmp_path, text):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ProfileError) as info:
        load_profile(str(path))
    return info.value.problems


def test_every_builtin_profile_is_valid():
    assert {"sim", "paper-2023", "vcan", "lab"} <= set(builtin_names())
    for name in builtin_names():
        assert load_profile(name).name == name


def test_paper_profile_carries_the_paper_parameters():
    data = load_profile("paper-2023").data
    assert data["plant"]["motors"]["pitch"] == {"k_t": 6.0, "k_e": 1.2, "n": 7.0, "R_ohm": 7.77, "L_H": 0.0, "b_m": 1.5}
    assert data["plant"]["motors"]["azimuth"]["n"] == 0.025
    assert data["plant"]["inertia_kg_m2"]["azimuth"] == [0.65, 0.413, 1.025]


def test_each_mistake_gets_its_own_message_with_its_path(tmp_path):
    problems = problems_of(tmp_path, """
extends: sim
name: bad
sample_time_s: fast
axes:
  pitch: {limits_deg: [5, -5], voltage_limit_V: 24}
controllers:
  default: lqr
plant:
  warp: 1
""")
    assert "sample_time_s: expected a number, got 'fast'" in problems
    assert any(p.startswith("axes.pitch.limits_deg: expected increasing numbers") for p in problems)
    assert any(p.startswith("controllers.default: unknown value 'lqr'") for p in problems)
    assert any(p.startswith("plant.warp: unknown key") for p in problems)
    assert len(problems) == 4


def test_missing_field_is_named(tmp_path):
    problems = problems_of(tmp_path, "name: tiny\nbackend: virtual\n")
    assert "sample_time_s: missing" in problems
    assert "plant: missing" in problems


def test_bad_yaml_names_the_line(tmp_path):
    (problem,) = problems_of(tmp_path, "name: x\naxes: [unclosed\n")
    assert "not valid YAML (line" in problem


def test_unknown_profile_name_lists_the_builtins():
    with pytest.raises(ProfileError) as info:
        load_profile("nope")
    assert "built-in: " in str(info.value) and "sim" in str(info.value)


def test_duplicate_node_ids_refused(tmp_path):
    problems = problems_of(tmp_path, "extends: sim\nname: d\ndevices:\n  amplifiers:\n"
                                     "    node_ids: {roll: 1, pitch: 1, azimuth: 3}\n")
    assert problems[0].startswith("devices.amplifiers.node_ids: node IDs must differ")


def test_profiles_cli(tmp_path, capsys):
    assert main(["profiles", "list"]) == 0
    assert "paper-2023" in capsys.readouterr().out
    assert main(["profiles", "show", "paper-2023"]) == 0
    assert "k_t: 6.0" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("extends: sim\nname: b\nsensors: {gyro_noise_rad_s: -1, gyro_bias_rad_s: 0, encoder_noise_rad: 0}\n")
    assert main(["profiles", "validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "sensors.gyro_noise_rad_s: expected a number in [0" in err and "Traceback" not in err
    assert main(["profiles", "validate", str(tmp_path / "absent.yaml")]) == 2
