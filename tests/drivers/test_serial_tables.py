"""The serial wire definitions: their values are the paper's tables, and their templates round-trip."""

import pytest

from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.drivers.serial_tables import LineFormat, Template, TurntableTable, number_grammar, parse_framing
from arssp_hil.drivers.serial_turntable import TurntableDriver
from arssp_hil.errors import UsageError
from arssp_hil.profile import load_profile
from arssp_hil.sim.serial_autocollimator import AutocollimatorTwin
from arssp_hil.sim.serial_turntable import TurntableTwin


def test_turntable_table_holds_paper_table_1():
    table = TurntableTable()
    assert table.limits == {"angle_deg": 45.0, "max_rate_deg_s": 90.0, "min_rate_deg_s": 0.01,
                            "accel_deg_s2": 150.0, "accuracy_arcsec": 15.0, "in_position_deg": 0.0001}
    assert table.axis_names == {1: "roll", 2: "pitch"}
    assert table.modes == ("OFF", "POS", "RATE", "SINE")
    assert len(set(table.by_keyword)) == len(table.commands)  # every command has its own keyword
    readings = table.readings
    assert readings["angle_deg"] == readings["min_deg"] == readings["max_deg"] == (-45.0, 45.0)
    assert readings["max_rate_deg_s"][0] == 90.0 and readings["accel_deg_s2"][0] == 150.0  # "at least"
    assert table.status_mask == 0b11111 and table.reply_words["state"] == ("OPEN", "CLOSED")


def test_a_reply_field_without_a_range_is_refused_when_the_table_loads():
    """Whoever adds a query to the table must say what its reply may be, or it would pass unchecked."""
    data = TurntableTable().data
    data = {**data, "readings": {k: v for k, v in data["readings"].items() if k != "rate_deg_s"}}
    with pytest.raises(UsageError, match=r"turntable_commands.yaml: readings: no range .* rate_deg_s"):
        TurntableTable(data)


def test_autocollimator_format_holds_paper_table_2():
    fmt = LineFormat.load("elcomat")
    inst = fmt.instrument
    assert (inst["rate_hz"], inst["accuracy_range_arcsec"], inst["acquisition_range_arcsec"]) == (25.0, 1000.0, 1500.0)
    assert inst["precision_bands_arcsec"] == [[10.0, 0.1], [20.0, 0.2], [1000.0, 0.5]]
    assert (inst["resolution_arcsec"], inst["repeatability_arcsec"]) == (0.01, 0.04)
    assert fmt.valid_status == {0}
    assert fmt.grammar["x_arcsec"].fullmatch("-1499.99") and not fmt.grammar["x_arcsec"].fullmatch("1499.99")
    assert not fmt.grammar["y_arcsec"].fullmatch("+0012.345")  # finer than the 0.01″ resolution
    assert fmt.read_measurement("2 1 -1500.00 +0000.00") == (2, 1, -1500.0, 0.0)
    assert fmt.bad_readings == {"in_a_row": 3, "in_window": 5, "window_lines": 250}


@pytest.mark.parametrize("spec, good, bad", [
    ("+08.2f", ["+0012.34", "-1500.00", "+12.34"], ["12.34", "+12.3", "+1e3", "+12.345", "+ 12.34"]),
    (".3f", ["1.000", "-0.250"], ["+1.000", "1.00"]),
    ("d", ["7", "-2"], ["+7", "7.0"]),
    ("", ["0", "12"], ["1.5", "x"]),
])
def test_number_grammar_follows_the_format_spec(spec, good, bad):
    grammar = number_grammar(spec, "here")
    assert all(grammar.fullmatch(text) for text in good) and not any(grammar.fullmatch(text) for text in bad)
    with pytest.raises(UsageError, match="here: format spec '>8s' not supported"):
        number_grammar(">8s", "here")


@pytest.mark.parametrize("text, fields", [
    ("POS {axis},{angle_deg:.6f}", {"axis": 2, "angle_deg": -12.5}),
    ("{type} {status} {x_arcsec:+08.2f} {y_arcsec:+08.2f}", {"type": 2, "status": 0, "x_arcsec": -1499.99,
                                                               "y_arcsec": 0.01}),
    ("ERR {code},{message}", {"code": 200, "message": "beyond, limit 45"}),
])
def test_templates_round_trip(text, fields):
    template = Template(text)
    parsed = template.parse(template.format(**fields))
    assert {name: type(value)(parsed[name]) for name, value in fields.items()} == fields


def test_template_tolerates_padding_and_rejects_other_lines():
    template = Template("{type} {status} {x_arcsec} {y_arcsec}")
    assert template.parse("  2   0  +0001.00 -0002.00 ") == {"type": "2", "status": "0", "x_arcsec": "+0001.00",
                                                           "y_arcsec": "-0002.00"}
    assert template.parse("2 0 +0001.00") is None
    assert Template("*IDN?").parse("*IDN? 3") is None


def test_framing_is_parsed_or_refused_naming_where():
    assert parse_framing("7e2", "x") == (7, "E", 2)
    with pytest.raises(UsageError, match="devices.turntable.framing: framing '9Q1'"):
        parse_framing("9Q1", "devices.turntable.framing")


def test_drivers_read_their_profile_sections():
    devices = load_profile("sim").data["devices"]
    with TurntableTwin() as turntable, AutocollimatorTwin(lambda: (0.0, 0.0)) as autocollimator:
        with TurntableDriver.from_config(devices["turntable"], port=turntable.slave_path) as driver:
            assert (driver.baudrate, driver.timeout_s, driver.retries) == (115200, 0.5, 2)
            assert driver.identify()["port"] == turntable.slave_path
        with AutocollimatorDriver.from_config(devices["autocollimator"], port=autocollimator.slave_path) as driver:
            assert driver.format.name == "elcomat" and driver.identify()["model"] == "NORMAT5000"
    with pytest.raises(UsageError, match="'virtual'"):
        TurntableDriver.from_config(devices["turntable"])
