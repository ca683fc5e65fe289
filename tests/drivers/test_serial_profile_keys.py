"""The turntable's and autocollimator's line keys in a profile: each checked when the profile loads
(one line naming the key, exit 2), the command table file loaded once and used by driver and twin."""

import copy

import pytest
import yaml

from arssp_hil.cli import main
from arssp_hil.drivers.serial_tables import turntable_table
from arssp_hil.errors import ProfileError
from arssp_hil.profile import load_profile


@pytest.mark.parametrize("assignment, words", [
    ("devices.turntable.reply_terminator=CRX", "devices.turntable.reply_terminator: unknown value 'CRX'"),
    ("devices.autocollimator.command_terminator=NUL", "devices.autocollimator.command_terminator: unknown value"),
    ("devices.turntable.remote_arming=1", "devices.turntable.remote_arming: expected true or false"),
    ("devices.turntable.echo=maybe", "devices.turntable.echo: expected true or false"),
    ("devices.turntable.late_reply_s=0", "devices.turntable.late_reply_s: expected a number > 0"),
    ("devices.turntable.commands=/no/such/table.yaml", "devices.turntable.commands: "),
    ("devices.turntable.late_reply_s=1e9", "devices.turntable.late_reply_s: "),
    ("devices.turntable.late_reply_s=0.3", "devices.turntable.late_reply_s: 0.3 s is shorter than timeout_s 0.5 s"),
    ("devices.turntable.model=acme-9", "devices.turntable.model: unknown model 'acme-9' (registered in entry "
                                       "point group arssp_hil.turntables: acutrol"),
    ("devices.autocollimator.model=elcomat-3000", "devices.autocollimator.model: unknown model 'elcomat-3000'"),
    ("devices.turntable.model=3", "devices.turntable.model: expected a string"),
    ("devices.amplifiers.heartbeat_ms=0.5", "devices.amplifiers.heartbeat_ms: "),
    ("devices.amplifiers.bench_heartbeat_ms=40000", "devices.amplifiers.bench_heartbeat_ms: "),
    ("devices.amplifiers.rpdo_timeout_ms=70000", "devices.amplifiers.rpdo_timeout_ms: "),
])
def test_a_bad_line_key_is_named_when_the_profile_loads(assignment, words):
    with pytest.raises(ProfileError) as info:
        load_profile("sim", [assignment])
    assert words in str(info.value)


def test_a_file_that_is_no_command_table_is_refused_with_one_line(tmp_path, capsys):
    table = tmp_path / "table.yaml"
    table.write_text("name: turntable\ncommands: {}\n")
    code = main(["run", "pointing-accuracy", "--quiet", "--out", str(tmp_path / "run"),
                 "--set", f"devices.turntable.commands={table}"])
    err = capsys.readouterr().err
    assert code == 2 and "devices.turntable.commands: " in err and "not a turntable command table" in err
    assert "Traceback" not in err


def test_the_profiles_table_reaches_the_profile_checks(tmp_path):
    """The still-base tolerance is checked against the profile's table's slowest rate, not the built-in's."""
    data = copy.deepcopy(turntable_table().data)
    data["limits"]["min_rate_deg_s"] = 1.0  # 50 ms at 1°/s is 180″: a 1″ tolerance still holds
    path = tmp_path / "slow.yaml"
    path.write_text(yaml.safe_dump(data))
    load_profile("sim", [f"devices.turntable.commands={path}", "devices.turntable.still_tolerance_arcsec=100"])
    with pytest.raises(ProfileError, match="still_tolerance_arcsec: must be below 1.8″"):  # the built-in 0.01°/s
        load_profile("sim", ["devices.turntable.still_tolerance_arcsec=100"])
    with pytest.raises(ProfileError, match="still_tolerance_arcsec: must be below 180″"):
        load_profile("sim", [f"devices.turntable.commands={path}", "devices.turntable.still_tolerance_arcsec=200"])


@pytest.mark.parametrize("key, value, words", [
    ("terminator", "", "terminator: ; expected CR, LF or CRLF"),
    ("reply_terminator", "\u00e9", "reply_terminator: é; expected CR, LF or CRLF"),
    ("echo", "false", "echo: false; expected true or false"),
    ("max_line_bytes", 0, "max_line_bytes: 0; expected 1"),
])
def test_a_command_table_with_a_bad_line_setting_is_refused(tmp_path, key, value, words):
    from arssp_hil.drivers import files
    from arssp_hil.errors import UsageError

    data = yaml.safe_load(files.path("turntable_commands.yaml").read_text())
    data[key] = value
    table = tmp_path / f"table-{key}.yaml"
    table.write_text(yaml.safe_dump(data))
    with pytest.raises(UsageError) as info:
        turntable_table({"commands": str(table)})
    assert words in str(info.value)
