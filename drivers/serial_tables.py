"""The serial wire definitions as objects: the turntable's command table and the autocollimator's
line format, loaded from the YAML files beside this module and shared by the drivers and the twins.

A `Template` is one line of the protocol written as a Python format string (``"POS {axis},{angle_deg:.6f}"``):
`format` fills it in, `parse` reads a received line back into its fields (as strings) or returns None.
Literal spaces match any run of whitespace, so a device that pads its columns still parses.

A received line that reads as its template is still checked field by field: its grammar (the field's
type, or the template's format spec) and the instrument's physical range, both from the YAML files.
`BadReply` says which field broke which rule.
"""

import re
import string
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import yaml

from arssp_hil.errors import UsageError
from arssp_hil.safe_files import BadFile, TooLarge, read_regular_file
from arssp_hil.text import excerpt

from . import files

TURNTABLE_FILE = "turntable_commands.yaml"
MAX_TABLE_BYTES = 1 << 20  # a command table file beyond this is refused unread
TERMINATORS = {"CR": "\r", "LF": "\n", "CRLF": "\r\n"}  # a profile's terminator names
AUTOCOLLIMATOR_FILE = "autocollimator_lines.yaml"


class BadReply(ValueError):
    """A line that reads as its template but whose field breaks its grammar or range (the message says how)."""


# A reply field's text by its type (drivers/turntable_commands.yaml `fields`); words are checked
# against their fixed set instead.
FIELD_GRAMMAR = {
    "int": re.compile(r"[+-]?\d+", re.ASCII),
    "float": re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII),
    "text": re.compile(r"[ -~]+"),  # printable ASCII
}
_GRAMMAR_NAMES = {"int": "an integer", "float": "a decimal number", "text": "printable ASCII text"}
_NUMBER_SPEC = re.compile(r"(?P<sign>[+-]?)0?\d*(?:\.(?P<decimals>\d+))?(?P<type>[df]?)")


def number_grammar(spec: str, where: str) -> re.Pattern:
    """What a number formatted with `spec` (``+08.2f``, ``d``, ``""``) may look like on the wire: the
    sign as the spec writes it (``+``: always there), digits and exactly the spec's decimals (zero
    padding is not required)."""
    match = _NUMBER_SPEC.fullmatch(spec)
    if match is None:
        raise UsageError(f"{where}: format spec {spec!r} not supported (a number, like +08.2f or d)")
    sign = "[+-]" if match["sign"] == "+" else "-?"
    decimals = match["decimals"] or ("6" if match["type"] == "f" else None)
    return re.compile(sign + r"\d+" + (rf"\.\d{{{decimals}}}" if decimals else ""), re.ASCII)


class Template:
    """One protocol line with named fields (`specs`: each field's format spec, "" if none)."""

    def __init__(self, text: str):
        self.text = text
        parts = list(string.Formatter().parse(text))
        self.fields = tuple(name for _, name, _, _ in parts if name)
        self.specs = {name: spec or "" for _, name, spec, _ in parts if name}
        pattern = ""
        for literal, name, _, _ in parts:
            pattern += r"\s+".join(re.escape(chunk) for chunk in literal.split(" "))
            if name:
                pattern += rf"(?P<{name}>.+?)"
        self._regex = re.compile(rf"^\s*{pattern}\s*$")
        self.keyword = text.split(" ", 1)[0]
        """The first word: what a device dispatches on."""

    def format(self, **fields) -> str:
        return self.text.format(**fields)

    def parse(self, line: str) -> dict | None:
        match = self._regex.match(line)
        return match.groupdict() if match else None


def parse_framing(text: str, where: str) -> tuple[int, str, int]:
    """``"8N1"`` → (bytesize 8, parity "N", stopbits 1); a UsageError naming `where` otherwise."""
    match = re.fullmatch(r"([5-8])([NEO])([12])", str(text).upper())
    if not match:
        raise UsageError(f"{where}: framing {text!r} is not like 8N1 (data bits 5-8, parity N/E/O, stop bits 1/2)")
    return int(match.group(1)), match.group(2), int(match.group(3))


def _load(name: str) -> dict:
    with open(files.path(name), encoding="utf-8") as stream:
        return yaml.safe_load(stream)


@dataclass(frozen=True)
class TurntableCommand:
    name: str
    send: Template
    reply: Template | None  # None: the reply is the table's `ok` line (or none at all: `answered`)
    answered: bool = True   # False (`reply: none`): the device sends no reply to this line
    confirm: str | None = None  # the query that confirms a reply-less line (its reply: done)


def turntable_table(config: dict | None = None) -> "TurntableTable":
    """The command table of the profile section `devices.turntable` (its `commands: FILE`, else the
    built-in drivers/turntable_commands.yaml), built once per file. The file is read as a regular
    file, never through a symbolic link (`safe_files.read_regular_file`)."""
    name = (config or {}).get("commands")
    return _table(str(Path(name).absolute()) if name else None)


@lru_cache(maxsize=8)
def _table(path: str | None) -> "TurntableTable":
    if path is None:
        return TurntableTable()
    where = f"devices.turntable.commands: {path}"
    try:
        data = yaml.safe_load(read_regular_file(Path(path), MAX_TABLE_BYTES).decode("utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{where}: no such file") from None
    except TooLarge:
        raise UsageError(f"{where}: larger than {MAX_TABLE_BYTES} bytes: no command table") from None
    except BadFile as exc:
        raise UsageError(f"{where}: {exc}") from None
    except OSError as exc:
        raise UsageError(f"{where}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise UsageError(f"{where}: not UTF-8 text") from None
    except (yaml.YAMLError, ValueError, RecursionError) as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise UsageError(f"{where}: not YAML{at}") from None
    try:
        return TurntableTable(data)
    except UsageError:
        raise
    except KeyError as exc:
        raise UsageError(f"{where}: not a turntable command table (no {excerpt(exc.args[0])!s} key)") from None
    except (TypeError, ValueError, AttributeError) as exc:
        raise UsageError(f"{where}: not a turntable command table ({excerpt(exc)})") from None


class TurntableTable:
    """drivers/turntable_commands.yaml."""

    def __init__(self, data: dict | None = None):
        data = data if data is not None else _load(TURNTABLE_FILE)
        self.data = data
        self.encoding = data["encoding"]
        self.terminator = data["terminator"]
        self.command_terminator = data.get("command_terminator", self.terminator)  # bench → device
        self.reply_terminator = data.get("reply_terminator", self.terminator)      # device → bench
        self.echo = data.get("echo", False)  # the device sends each line back before its reply
        self.max_line_bytes = int(data["max_line_bytes"])
        for key in ("terminator", "command_terminator", "reply_terminator"):
            if getattr(self, key) not in TERMINATORS.values():
                raise ValueError(f"{key}: {excerpt(getattr(self, key))}; expected CR, LF or CRLF")
        if not isinstance(self.echo, bool):
            raise ValueError(f"echo: {excerpt(self.echo)}; expected true or false")
        if not 1 <= self.max_line_bytes <= MAX_TABLE_BYTES:
            raise ValueError(f"max_line_bytes: {self.max_line_bytes}; expected 1 … {MAX_TABLE_BYTES}")
        self.framing = parse_framing(data["framing"], TURNTABLE_FILE)
        self.axis_names = {int(number): name for number, name in data["axes"].items()}
        self.axis_numbers = {name: number for number, name in self.axis_names.items()}
        self.modes = tuple(data["modes"])
        self.limits = dict(data["limits"])
        self.status_bits = dict(data["status_bits"])
        self.field_types = dict(data["fields"])
        self.commands = {
            name: TurntableCommand(name, Template(spec["send"]),
                                   None if spec["reply"] in ("ok", "none") else Template(spec["reply"]),
                                   answered=spec["reply"] != "none", confirm=spec.get("confirm"))
            for name, spec in data["commands"].items()
        }
        for command in self.commands.values():
            target = self.commands.get(command.confirm) if command.confirm else None
            if command.answered and command.confirm:
                raise UsageError(f"{TURNTABLE_FILE}: commands.{command.name}: confirm is for a line with reply: none")
            if not command.answered and (target is None or not target.answered):
                raise UsageError(f"{TURNTABLE_FILE}: commands.{command.name}: reply: none needs confirm: naming "
                                 "a query of the table that answers (e.g. *OPC?), got "
                                 f"{excerpt(command.confirm)!r}")
            if target is not None and not set(target.send.fields) <= set(command.send.fields):
                raise UsageError(f"{TURNTABLE_FILE}: commands.{command.name}: its confirm: {command.confirm} "
                                 f"asks for {', '.join(sorted(set(target.send.fields) - set(command.send.fields)))}, "
                                 "which the setting does not give")
        self.by_keyword = {command.send.keyword: command for command in self.commands.values()}
        self.interlock_words = dict(data["interlock_words"])
        self.power_up_interlock = data["power_up_interlock"]
        self.ok = data["ok"]
        self.error = Template(data["error"])
        self.errors = {int(code): text for code, text in data["errors"].items()}
        self.readings = {name: (float(low), float(high)) for name, (low, high) in data["readings"].items()}
        self.reply_words = {"mode": self.modes,
                            "state": (self.interlock_words["open"], self.interlock_words["closed"])}
        self.status_mask = sum(1 << int(bit) for bit in self.status_bits.values())
        unchecked = sorted({name for command in self.commands.values() if command.reply
                            for name in command.reply.fields if not self._checkable(name)})
        if unchecked:
            raise UsageError(f"{TURNTABLE_FILE}: readings: no range or word set for reply field(s) "
                             f"{', '.join(unchecked)}")

    def error_code(self, meaning: str) -> int:
        """The code of an error by its table text, e.g. ``error_code("interlock open")`` → 201."""
        for code, text in self.errors.items():
            if text == meaning:
                return code
        raise KeyError(meaning)

    def encode(self, line: str) -> bytes:
        return (line + self.terminator).encode(self.encoding)

    def read_reply(self, command: TurntableCommand, reply: str) -> dict:
        """The reply's fields as values (int, float in the wire's unit, word, text); `BadReply` for a
        line that is not this command's reply or breaks a field's grammar or range."""
        if command.reply is None:
            if reply != self.ok:
                raise BadReply(f"expected {self.ok!r}")
            return {}
        fields = command.reply.parse(reply)
        if fields is None:
            raise BadReply(f"not like {command.reply.text!r}")
        values = {name: self._reading(name, text) for name, text in fields.items()}
        if "min_deg" in values and not values["min_deg"] < values["max_deg"]:
            raise BadReply(f"min_deg {fields['min_deg']} is not below max_deg {fields['max_deg']}")
        return values

    def _checkable(self, name: str) -> bool:
        kind = self.field_types[name]
        return (kind == "text" or name == "bits" or (kind == "word" and name in self.reply_words)
                or (kind == "float" and name in self.readings))

    def _reading(self, name: str, text: str):
        kind = self.field_types[name]
        if kind == "word":
            if text not in self.reply_words[name]:
                raise BadReply(f"{name} {text!r} is not one of {', '.join(self.reply_words[name])}")
            return text
        if not FIELD_GRAMMAR[kind].fullmatch(text):
            raise BadReply(f"{name} {text!r} is not {_GRAMMAR_NAMES[kind]}")
        if kind == "text":
            return text
        if name == "bits":
            bits = int(text)
            if bits & ~self.status_mask:
                raise BadReply(f"status {text} sets bits the table does not define (status_bits: "
                               f"{', '.join(f'{bit} {flag}' for flag, bit in self.status_bits.items())})")
            return bits
        value = float(text)
        low, high = self.readings[name]
        if not low <= value <= high:
            raise BadReply(f"{name} {text} outside its range [{low:g}, {high:g}]")
        return value


@dataclass(frozen=True)
class LineFormat:
    """One entry of drivers/autocollimator_lines.yaml `formats`, plus the instrument section."""

    name: str
    encoding: str
    command_terminator: str
    line_terminator: str
    max_line_bytes: int
    framing: tuple[int, str, int]
    commands: dict
    measurement: Template
    info: Template
    types: dict
    status: dict
    valid_status: frozenset
    instrument: dict
    bad_readings: dict  # the driver's thresholds for impossible readings: in_a_row, in_window, window_lines
    grammar: dict       # measurement field → what its text may look like (`number_grammar`)

    @classmethod
    def load(cls, name: str = "elcomat", data: dict | None = None) -> "LineFormat":
        data = data if data is not None else _load(AUTOCOLLIMATOR_FILE)
        formats = data["formats"]
        if name not in formats:
            raise UsageError(f"devices.autocollimator.line_format: unknown format {name!r} "
                             f"(known in {AUTOCOLLIMATOR_FILE}: {', '.join(sorted(formats))})")
        spec = formats[name]
        measurement = Template(spec["measurement"])
        where = f"{AUTOCOLLIMATOR_FILE}: formats.{name}.measurement"
        return cls(
            name=name,
            encoding=spec["encoding"],
            command_terminator=spec["command_terminator"],
            line_terminator=spec["line_terminator"],
            max_line_bytes=int(spec["max_line_bytes"]),
            framing=parse_framing(spec["framing"], f"{AUTOCOLLIMATOR_FILE}: formats.{name}"),
            commands=dict(spec["commands"]),
            measurement=measurement,
            info=Template(spec["info"]),
            types={kind: int(code) for kind, code in spec["types"].items()},
            status={int(code): text for code, text in spec["status"].items()},
            valid_status=frozenset(int(code) for code in spec["valid_status"]),
            instrument=dict(data["instrument"]),
            bad_readings={key: int(value) for key, value in data["bad_readings"].items()},
            grammar={field: number_grammar(text, where) for field, text in measurement.specs.items()},
        )

    def read_measurement(self, text: str) -> tuple[int, int, float, float] | None:
        """(type, status, x, y in arcsec) of a measurement line. None for a line that is not one: not
        its fields one word each, a type or status the format does not know, x or y no number at all
        (line noise). `BadReply` for an impossible reading: x or y a number, but not of the
        template's form (sign, two decimals: the resolution) or beyond the ±acquisition range."""
        fields = self.measurement.parse(text)
        if fields is None or any(value.split() != [value] for value in fields.values()):
            return None
        if not all(self.grammar[name].fullmatch(fields[name]) for name in ("type", "status")):
            return None
        kind, status = int(fields["type"]), int(fields["status"])
        if kind not in self.types.values() or status not in self.status:
            return None
        if not all(FIELD_GRAMMAR["float"].fullmatch(fields[name]) for name in ("x_arcsec", "y_arcsec")):
            return None
        limit = float(self.instrument["acquisition_range_arcsec"])
        reading = []
        for name in ("x_arcsec", "y_arcsec"):
            if not self.grammar[name].fullmatch(fields[name]):
                raise BadReply(f"{name} {fields[name]!r} is not a reading like {self.measurement.specs[name]}")
            value = float(fields[name])
            if abs(value) > limit:
                raise BadReply(f"{name} {fields[name]} beyond the ±{limit:g}″ acquisition range")
            reading.append(value)
        return kind, status, reading[0], reading[1]

    def command_bytes(self, command: str) -> bytes:
        return (self.commands[command] + self.command_terminator).encode(self.encoding)

    def status_code(self, meaning: str) -> int:
        for code, text in self.status.items():
            if text == meaning:
                return code
        raise KeyError(meaning)
