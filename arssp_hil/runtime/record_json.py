"""The run record's JSON codec: `record.json` written atomically and read back checked.

`to_json` / `write_record` write every field of the record's dataclasses (`runtime/record.py` and the
protocol's record extension), `null` for a number not known or not finite; a `when_set()` field only
once it has a value. `from_json` / `read_record` read a record as its protocol's record types (the
protocol plug-in registry, `plugins.PROTOCOLS`; the generic record for a protocol not installed),
check every field's type and that every field the record's schema version writes is there, and raise
`RecordError` naming the field (`variants[0].completed: expected true or false, got "yes"`). A record
without `schema_version` is from before the typed record (schema 0): read leniently (see `_LEGACY`).

Reading is bounded (`read_record`, `_parse`): a regular file of at most MAX_RECORD_BYTES, nesting at
most MAX_DEPTH, whole numbers within int64, finite numbers, no NUL or unpaired surrogate in a string;
a record beyond them is a RecordError naming the field, like any other malformed record.

The runner rewrites the record atomically (`write_record`) as each variant starts, as each step
completes, at the end and on abort.
"""

from __future__ import annotations

import functools
import json
import math
import re
import types as types_
from dataclasses import MISSING, fields, is_dataclass
from itertools import accumulate
from pathlib import Path
from typing import Any, Union, get_args, get_origin, get_type_hints

from arssp_hil import plugins
from arssp_hil.errors import UsageError, storage_error
from arssp_hil.runtime.record import SCHEMA_VERSION, LoopStats, Measurement, RecordError, RunRecord, VariantRecord
from arssp_hil.safe_files import BadFile, TooLarge, read_regular_file, replace_text
from arssp_hil.text import excerpt, visible

RECORD_NAME = "record.json"
MAX_RECORD_BYTES = 16 * 2**20  # a pointing sweep of thousands of steps is well under 1 MiB
MAX_DEPTH = 32  # nesting of JSON arrays and objects; the schema's deepest is under 10
INT64 = (-(2**63), 2**63 - 1)  # a record's whole numbers: what the index's BIGINT holds

# Schema 0 (no `schema_version`): records from before the typed record. Only these fields are
# required (elsewhere the fields without a default); a missing field takes its default, unknown keys
# are ignored, `{}` loop statistics read as null, a variant without a label is labelled by its slug.
_LEGACY = {RunRecord: ("protocol",), VariantRecord: ("slug",), Measurement: ("name",)}


def record_types(protocol: str) -> tuple[type, type]:
    """The record and variant types of `protocol`'s records: its plug-in's extension, else the generic."""
    plugin = plugins.registered(plugins.PROTOCOLS).get(protocol)
    if plugin is None:
        return RunRecord, VariantRecord
    return plugin.record_type, plugin.variant_type


def to_json(record: RunRecord) -> str:
    """The record as JSON text (non-finite numbers as null, numpy scalars as numbers, every string with
    its control characters escaped visibly: `text.visible`)."""
    return json.dumps(_encode(record), indent=2, ensure_ascii=False) + "\n"


def from_json(text: str) -> RunRecord:
    """Parse and check a record; RecordError naming the field on any mismatch, also for a record beyond
    the reading limits (`_parse`)."""
    raw = _parse(text)
    if not isinstance(raw, dict):
        raise RecordError("not a run record (expected a JSON object)")
    version = raw.get("schema_version", 0)
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise RecordError(f"schema_version: expected a whole number, got {json.dumps(version)}")
    if version > SCHEMA_VERSION:
        raise RecordError(f"schema_version: {version} is newer than this arssp-hil reads (up to "
                          f"{SCHEMA_VERSION}); update arssp-hil")
    if "protocol" not in raw:
        raise RecordError("protocol: missing; not a run record")
    name = raw["protocol"]
    record_type, variant_type = record_types(name) if isinstance(name, str) else (RunRecord, VariantRecord)
    try:
        record = _decode(RunRecord, raw, "", version, {RunRecord: record_type, VariantRecord: variant_type})
    except _UnknownField as exc:
        if not isinstance(name, str) or name in plugins.registered(plugins.PROTOCOLS):
            raise
        raise RecordError(f"{exc} (protocol {excerpt(name, 40)!r} is not installed here: its own fields "
                          "are unknown)") from None
    record.schema_version = version
    return record


def read_record(run_dir) -> RunRecord:
    """RUN_DIR/record.json; UsageError naming the file (and the field) if it is missing, not a regular
    file, larger than MAX_RECORD_BYTES or malformed."""
    path = Path(run_dir) / RECORD_NAME
    try:
        text = _read_bounded(path).decode("utf-8")
    except FileNotFoundError:
        raise UsageError(visible(f"{path}: missing; {run_dir} is not a run directory")) from None
    except RecordError as exc:
        raise UsageError(visible(f"{path}: {exc}")) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(visible(f"{path}: unreadable ({excerpt(exc)})")) from None
    try:
        return from_json(text)
    except RecordError as exc:
        raise UsageError(visible(f"{path}: {exc}")) from None


def _read_bounded(path: Path) -> bytes:
    """The bytes of `path` if it is a regular file of at most MAX_RECORD_BYTES (a FIFO or a device is
    refused without blocking on it); RecordError otherwise."""
    try:
        return read_regular_file(path, MAX_RECORD_BYTES, follow_links=True)
    except TooLarge:
        raise RecordError(f"larger than a record may be ({MAX_RECORD_BYTES // 2**20} MiB)") from None
    except BadFile as exc:
        raise RecordError(str(exc)) from None


def write_record(run_dir: Path, record: RunRecord) -> Path:
    """Write record.json atomically (temp file + rename), so a reader never sees half a record.
    A write the disk refuses is a StorageError naming the record; the temp file is removed."""
    path = Path(run_dir) / RECORD_NAME
    try:
        replace_text(path, to_json(record), fsync=True)
    except OSError as exc:
        raise storage_error(path, exc, "cannot write the run record") from None
    return path


class _UnknownField(RecordError):
    """A key the record type being read has no field for."""


class _Unfit:
    """A JSON number a record cannot hold (beyond int64, not finite), kept as its text until `_check`
    names the field it is in."""

    __slots__ = ("text",)

    def __init__(self, text: str):
        self.text = text


class _Numbers:
    """The number hooks of one `json.loads`: a number a record cannot hold becomes an `_Unfit`, counted."""

    def __init__(self):
        self.unfit = 0

    def whole(self, text: str):
        if len(text) <= 20 and INT64[0] <= (value := int(text)) <= INT64[1]:
            return value
        return self.refused(text)

    def real(self, text: str):
        value = float(text)
        return value if math.isfinite(value) else self.refused(text)

    def refused(self, text: str) -> _Unfit:
        self.unfit += 1
        return _Unfit(text)


_NOT_STRUCTURE = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"|[^\[\]{}"\n]+|"')  # strings and all but [ ] { } \n
_DEPTH_STEP = {"[": 1, "{": 1, "]": -1, "}": -1, "\n": 0}
_BAD_CHAR = re.compile("[\x00\ud800-\udfff]")  # NUL (no database stores it), an unpaired surrogate
_BAD_ESCAPE = re.compile(r"\\u(?:0000|[dD][89a-fA-F])")  # how JSON text writes them (no raw NUL is JSON)


def _parse(text: str):
    """JSON text as Python values within the reading limits: nesting at most MAX_DEPTH (measured on
    the text before parsing, so a deep one never reaches the recursive parser), whole numbers within
    int64, numbers finite (a record writes null for a non-finite one), strings without NUL or unpaired
    surrogates; RecordError naming the field otherwise. The values are walked (`_check`) only when the
    text or its numbers hold something to refuse."""
    structure = _NOT_STRUCTURE.sub("", text)
    if structure and max(accumulate(map(_DEPTH_STEP.__getitem__, structure))) > MAX_DEPTH:
        depths = accumulate(map(_DEPTH_STEP.__getitem__, structure))
        at = next(i for i, depth in enumerate(depths) if depth > MAX_DEPTH)
        raise RecordError(f"line {structure.count(chr(10), 0, at) + 1}: nested deeper than {MAX_DEPTH} "
                          "levels; not a run record")
    numbers = _Numbers()
    try:
        raw = json.loads(text, parse_int=numbers.whole, parse_float=numbers.real, parse_constant=numbers.refused)
    except json.JSONDecodeError as exc:
        raise RecordError(f"not JSON ({exc})") from None
    if numbers.unfit or _BAD_ESCAPE.search(text) or not _encodes(text):
        _check(raw, "")
    return raw


def _encodes(text: str) -> bool:
    """Whether `text` is valid UTF-8 material (no unpaired surrogate)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _check(value, where: str) -> None:
    """RecordError naming the first value under `where` that breaks `_parse`'s limits."""
    if isinstance(value, str):
        if bad := _BAD_CHAR.search(value):
            raise RecordError(f"{where or 'record'}: a string with {visible(bad.group())} in it "
                              f"({excerpt(value, 40)})")
    elif isinstance(value, _Unfit):
        kind = "a whole number beyond int64" if value.text.lstrip("-").isdigit() else "not a finite number"
        raise RecordError(f"{where or 'record'}: {kind} ({excerpt(value.text, 24)})")
    elif isinstance(value, dict):
        prefix = f"{where}." if where else ""
        for key, item in value.items():
            name = prefix + excerpt(key, 40)
            _check(key, name)
            _check(item, name)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _check(item, f"{where}[{i}]")


def _encode(value):
    if is_dataclass(value):
        out = {f.name: _encode(getattr(value, f.name)) for f in fields(value)
               if not ("when_set" in f.metadata and getattr(value, f.name) is None)}
        for name in getattr(value, "DERIVED", ()):
            out[name] = getattr(value, name)
        return out
    if isinstance(value, dict):
        return {visible(k): _encode(v) for k, v in value.items()}
    if isinstance(value, str):
        return visible(value)
    if isinstance(value, (list, tuple)):
        return [_encode(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


_KINDS = {str: "a string", bool: "true or false", int: "a whole number", float: "a number or null"}


def _decode(tp, raw, where: str, version: int, types: dict | None = None):
    """`raw` (parsed JSON) as type `tp`, checked; `where` is the field path for messages, `types` the
    record types a protocol reads in place of the generic ones."""
    origin, args = get_origin(tp), get_args(tp)
    if tp is Any:
        return raw
    if origin in (Union, types_.UnionType):
        if raw is None and type(None) in args:
            return None
        (inner,) = (a for a in args if a is not type(None))
        return _decode(inner, raw, where, version, types)
    if is_dataclass(tp):
        return _object((types or {}).get(tp, tp), raw, where, version, types)
    if origin in (list, tuple, dict):
        want = dict if origin is dict else list
        if not isinstance(raw, want):
            raise RecordError(f"{where}: expected {'an object' if want is dict else 'a list'}, got {_show(raw)}")
        if origin is dict:
            return {k: _decode(args[1], v, f"{where}.{k}", version, types) for k, v in raw.items()}
        if origin is tuple:
            if len(raw) != len(args):
                raise RecordError(f"{where}: expected a list of {len(args)}, got {len(raw)} items")
            return tuple(_decode(a, v, f"{where}[{i}]", version, types) for i, (a, v) in enumerate(zip(args, raw)))
        return [_decode(args[0], v, f"{where}[{i}]", version, types) for i, v in enumerate(raw)]
    if tp is float and raw is None:
        return math.nan  # JSON has no NaN: a non-finite number is written as null
    if tp is float:
        ok = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    else:  # a JSON true is a Python int too: not a whole number here
        ok = isinstance(raw, tp) and (tp is bool or not isinstance(raw, bool))
    if not ok:
        raise RecordError(f"{where}: expected {_KINDS[tp]}, got {_show(raw)}")
    return float(raw) if tp is float else raw


def _object(cls, raw, where: str, version: int, types: dict | None = None):
    """A record dataclass from a JSON object: required fields there, no unknown keys (schema ≥ 1)."""
    prefix = f"{where}." if where else ""
    if not isinstance(raw, dict):
        raise RecordError(f"{where or 'record'}: expected an object, got {_show(raw)}")
    if version == 0 and cls is LoopStats and not raw:
        return None  # schema 0 wrote {} for loop statistics not yet known
    if (upgrade := getattr(cls, "from_schema", None)) is not None:
        raw = upgrade(raw, version)
    known = {f.name: f for f in fields(cls)}
    derived = getattr(cls, "DERIVED", ())
    if version > 0:
        unknown = sorted(set(raw) - set(known) - set(derived))
        if unknown:
            raise _UnknownField(f"{prefix}{unknown[0]}: not a field of a schema {version} record")
        required = [name for name, f in known.items()
                    if f.metadata.get("since", 1) <= version and "when_set" not in f.metadata]
    else:
        legacy = next((names for base, names in _LEGACY.items() if issubclass(cls, base)), None)
        required = legacy or [name for name, f in known.items()
                              if f.default is MISSING and f.default_factory is MISSING]
    for name in required:
        if name not in raw:
            raise RecordError(f"{prefix}{name}: missing (a required field)")
    hints = _hints(cls)
    obj = cls(**{name: _decode(hints[name], raw[name], prefix + name, version, types)
                 for name in known if name in raw})
    if version > 0:
        for name in derived:
            if name in raw and raw[name] != getattr(obj, name):
                raise RecordError(f"{prefix}{name}: recorded {_show(raw[name])}, but the value and limits "
                                  f"give {_show(getattr(obj, name))}")
    _check_rows(obj, getattr(cls, "ROWS", {}), prefix, version)
    if (validate := getattr(obj, "validate", None)) is not None:
        validate(prefix)
    if isinstance(obj, RunRecord) and obj.exit_code is not None and not 0 <= obj.exit_code <= 255:
        raise RecordError(f"exit_code: expected a process exit code 0 … 255, got {obj.exit_code}")
    if isinstance(obj, VariantRecord) and version == 0 and not obj.label:
        obj.label = obj.slug
    return obj


@functools.cache
def _hints(cls) -> dict:
    return get_type_hints(cls)


def _check_rows(obj, rows: dict, prefix: str, version: int) -> None:
    """Each row of a `ROWS` field is an object with the keys the report reads, of the right types; a
    number column holds a float (a null, a non-finite number as written, is NaN)."""
    for key, spec in rows.items():
        required = spec.required(version)
        for i, row in enumerate(getattr(obj, key) or []):
            where = f"{prefix}{key}[{i}]"
            if not isinstance(row, dict):
                raise RecordError(f"{where}: expected an object, got {_show(row)}")
            for column in required:
                if column not in row:
                    raise RecordError(f"{where}.{column}: missing (a required field)")
            for column, tp in spec.columns.items():
                if column in row:
                    row[column] = _decode(tp, row[column], f"{where}.{column}", version)


def _show(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."
