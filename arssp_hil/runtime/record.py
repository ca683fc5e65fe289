"""The run record (`record.json`, SPEC §7): one typed `RunRecord` holding a `VariantRecord` per variant,
and the one serializer both the runtime (which writes it) and the report (which reads it) use.

The schema (every field, its type and unit) is in docs/reports.md "The run record". Every field is
written on every save, `null` where not known (yet), except a protocol's own fields (`only_for`),
written once they have a value; `schema_version` says which fields a record has. Reading (`from_json`) checks every field's type and that every field the
record's schema version writes is there, and raises `RecordError` naming the field
(`variants[0].completed: expected true or false, got "yes"`). A record without `schema_version` is
from before the typed record (schema 0): read leniently (see `_LEGACY`).

Reading is bounded (`read_record`, `_parse`): a regular file of at most MAX_RECORD_BYTES, nesting at
most MAX_DEPTH, whole numbers within int64, finite numbers, no NUL or unpaired surrogate in a string;
a record beyond them is a RecordError naming the field, like any other malformed record.

The runner rewrites the record atomically (`write_record`) as each variant starts, as each step
completes, at the end and on abort.

Adding a field: a dataclass field with a default and `metadata=since(N)`, and SCHEMA_VERSION
raised to N; records older than N read it as the default. Schema 2: a paper-sim claim
is judged at a friction scale and carries its measurement (`Claim`), and `claim_analysis` says how.
Schema 3: a pointing step carries its error's decomposition (`holding_arcsec`, `estimate_drift_arcsec`).
Schema 4: isolation's quantity is the attenuation 20·log10(base / residual) (`attenuation_db`, band
limits on `<axis>_attenuation_db`); an older record's `isolation_db` = 20·log10(residual / base) and
its band limits read converted (`_isolation_as_attenuation`), its measurements as recorded.
"""

from __future__ import annotations

import functools
import json
import math
import re
import types
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from datetime import datetime, timezone
from itertools import accumulate
from pathlib import Path
from typing import Any, ClassVar, Union, get_args, get_origin, get_type_hints

from arssp_hil.errors import UsageError, storage_error
from arssp_hil.text import excerpt, visible
from arssp_hil.safe_files import BadFile, TooLarge, read_regular_file, replace_text

SCHEMA_VERSION = 4
RECORD_NAME = "record.json"
MAX_RECORD_BYTES = 16 * 2**20  # a pointing sweep of thousands of steps is well under 1 MiB
MAX_DEPTH = 32  # nesting of JSON arrays and objects; the schema's deepest is under 10
INT64 = (-(2**63), 2**63 - 1)  # a record's whole numbers: what the index's BIGINT holds


def since(version: int) -> dict:
    """Field metadata: the field is written (so required) from this schema version on."""
    return {"since": version}


def only_for(protocol: str) -> dict:
    """Field metadata: a protocol's own field, written only once it has a value (never required)."""
    return {"only_for": protocol}


class RecordError(ValueError):
    """Not a valid run record; the message starts with the path of the offending field."""


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")


@dataclass(frozen=True, slots=True)
class Measurement:
    """One named result with its unit and inclusive limits (None: no limit on that side); `variant` is
    the slug of the variant it belongs to in the run-wide list (None in a variant's own list, and for a
    run-wide measurement). `passed` is derived, and written alongside for readers of the JSON."""

    name: str
    value: float
    unit: str
    low: float | None = None
    high: float | None = None
    variant: str | None = None

    DERIVED: ClassVar[tuple] = ("passed",)

    @property
    def passed(self) -> bool:
        if not math.isfinite(self.value):
            return False
        return (self.low is None or self.value >= self.low) and (self.high is None or self.value <= self.high)


@dataclass(slots=True)
class Fault:
    """What stopped the run: bench time (s, None if not known), the variant's slug, the error's type."""

    t_s: float | None
    variant: str | None
    kind: str
    message: str


@dataclass(slots=True)
class LoopStats:
    """Loop statistics (s, counts). Run-wide: cycles and misses summed, jitter the worst variant's.
    Per variant also the pacer's figures: lockstep has no jitter but `cycle_time_*` (wall time per
    cycle); realtime has `sched` and `cpu`."""

    period_s: float | None = None
    cycles: int | None = None
    deadline_misses: int | None = None
    jitter_p50_s: float | None = None
    jitter_p99_s: float | None = None
    jitter_max_s: float | None = None
    syncs_sent: int | None = None
    syncs_paced: int | None = None
    period_mean_s: float | None = None
    period_std_s: float | None = None  # the measured SYNC-to-SYNC period's standard deviation
    period_max_s: float | None = None  # and its longest
    cycle_time_p50_s: float | None = None
    cycle_time_p99_s: float | None = None
    cycle_time_max_s: float | None = None
    sched: str | None = None
    cpu: int | None = None


@dataclass(slots=True)
class Claim:
    """One of the paper's claims (paper-sim, its three variants) judged at one friction scale: its
    measurement with the profile's limits (`holds` is whether that passed, checked on reading),
    whether a failure fails the run (`binding`), the values it compares (variant slug → value in
    `values_unit`: coupling-induced RMS pitch error, deg, or step overshoot, %) and how much
    decoupling cut CMAC-PID's coupling-induced error at that scale (`reduction_pct`)."""

    text: str
    holds: bool
    evidence: str
    friction_scale: float | None = field(default=None, metadata=since(2))
    binding: bool = field(default=False, metadata=since(2))
    measurement: Measurement | None = field(default=None, metadata=since(2))
    values: dict[str, float] = field(default_factory=dict, metadata=since(2))
    values_unit: str = field(default="", metadata=since(2))
    reduction_pct: float | None = field(default=None, metadata=since(2))


@dataclass(slots=True)
class IdentifyPlan:
    """identify's plan: the axes it excites and how the J / n·k_t scale is fixed (`torque_constant`)."""

    axes: list[str]
    torque_constant: str


@dataclass(slots=True)
class Station:
    """The profile's `station:` block: where the bench stands."""

    id: str
    location: str | None = None


@dataclass(slots=True)
class GitCommit:
    """The checkout the package ran from: HEAD, and whether tracked files differed from it."""

    commit: str
    dirty: bool


@dataclass(slots=True)
class Software:
    """What ran: the package version, its git checkout (None for an installed package), Python's and
    the result-relevant libraries' versions (None: not installed)."""

    version: str
    git: GitCommit | None
    python: str
    libraries: dict[str, str | None]


@dataclass(slots=True)
class Calibration:
    """One instrument's `calibration_due` (ISO date) and whether it had passed on `checked` (ISO date)."""

    instrument: str
    due: str
    checked: str
    expired: bool


@dataclass(slots=True)
class PointingPlan:
    """pointing-accuracy's plan, so `report` can judge the completed steps of a cut-off run."""

    axes: list[str]
    beta_deg: list[float]
    limits: dict[str, tuple[float | None, float | None]]


@dataclass(slots=True)
class IsolationPoint:
    """isolation: one frequency on one axis — the fitted base and boresight-residual amplitudes (rad)
    and attenuation_db = 20·log10(base / residual), positive when the residual is below the base."""

    axis: str
    frequency_hz: float
    base_amplitude_rad: float
    residual_amplitude_rad: float
    attenuation_db: float


@dataclass(slots=True)
class IsolationBand:
    """One frequency band of isolation's limits: low ≤ f < high (Hz), and the limits on its points."""

    band_hz: tuple[float, float]
    limits: dict[str, tuple[float | None, float | None]]


@dataclass(slots=True)
class IsolationPlan:
    """isolation's plan, so `report` can judge the completed points of a cut-off run."""

    axes: list[str]
    frequencies_hz: list[float]
    bands: list[IsolationBand]


ROW_KEYS = {  # the keys every row of a variant's protocol results has (the rows stay JSON objects)
    "steps": {"axis": str, "beta_deg": float, "error_arcsec": float, "spread_arcsec": float, "samples": int,
              "invalid_samples": int, "dynamic_rms_arcsec": float, "dynamic_peak_arcsec": float,
              "dynamic_samples": int, "holding_arcsec": float, "estimate_drift_arcsec": float},
    "segments": {"axis": str, "kind": str, "t0_s": float, "t1_s": float},
}
ROW_KEYS_SINCE = {"holding_arcsec": 3, "estimate_drift_arcsec": 3}  # row keys a later schema added
LEGACY_ROW_KEYS = {"steps": ("axis", "beta_deg", "error_arcsec"), "segments": ("axis", "kind", "t0_s", "t1_s")}


def row_keys(key: str, version: int) -> tuple:
    """The keys every `key` row ("steps", "segments") of a schema `version` record has."""
    if version == 0:
        return LEGACY_ROW_KEYS[key]
    return tuple(c for c in ROW_KEYS[key] if ROW_KEYS_SINCE.get(c, 0) <= version)


@dataclass(slots=True)
class VariantRecord:
    """One controller/decoupling combination of the run: what it ran with, what it measured, and what
    its session left (written when the session closes; null before)."""

    label: str = ""
    slug: str = ""
    controller: str = ""
    decoupling: bool | None = None
    controller_model: str | None = None
    counts: bool = True
    completed: bool = False
    measurements: list[Measurement] = field(default_factory=list)
    data: str | None = None
    loop: LoopStats | None = None
    can_log: str | None = None
    backend: str | None = None
    cycles_recorded: int | None = None
    amplifier_modes: dict[str, str] | None = None
    amplifier_end_states: dict[str, str] | None = None
    can_counters: dict[str, int] | None = None
    stop_errors: list[str] = field(default_factory=list)
    motors_stopped: str | None = None  # the safe state's summary: which drives confirmed it, which not
    faults_injected: list[dict[str, Any]] | None = None
    autocollimator_data: str | None = None
    autocollimator_samples_recorded: int | None = None
    turntable_end_state: dict[str, Any] | None = None
    serial_counters: dict[str, dict[str, int]] | None = None
    devices: dict[str, Any] | None = None  # identities read at start-up (docs/reports.md)
    steps: list[dict[str, Any]] | None = field(default=None, metadata=only_for("pointing-accuracy"))
    segments: list[dict[str, Any]] | None = field(default=None, metadata=only_for("tracking"))  # and identify
    identified: dict[str, dict[str, Any]] | None = field(default=None, metadata=only_for("identify"))
    aborted_axes: dict[str, float] | None = field(default=None, metadata=only_for("identify"))
    identification_problems: list[str] | None = field(default=None, metadata=only_for("identify"))
    torque_data: str | None = field(default=None, metadata=only_for("identify"))
    model_yaml: str | None = field(default=None, metadata=only_for("identify"))
    inertia_regression: dict[str, Any] | None = field(default=None, metadata=only_for("identify"))
    isolation: list[IsolationPoint] | None = field(default=None, metadata=only_for("isolation"))


@dataclass(slots=True)
class ClaimAnalysis:
    """How paper-sim judged its claims: the friction scales (plant friction torques × scale; 0 is
    friction off, 1 the profile's own) and those whose failures fail the run, the pitch breakaway
    friction at scale 1 and the torque the other axes' motion puts on pitch (N·m, over the coupling
    window), and the extra runs (each variant per scale with the other axes moving and held still).
    `not_evaluated` says why there are no claims (an external backend: no simulated plant)."""

    friction_scales: list[float]
    binding_friction_scales: list[float]
    breakaway_friction_Nm: float | None = None
    coupling_torque_rms_Nm: float | None = None
    coupling_torque_peak_Nm: float | None = None
    runs: list[VariantRecord] = field(default_factory=list)
    not_evaluated: str | None = None


@dataclass(slots=True)
class RunRecord:
    """The whole run: what was asked, on what, what the controllers knew, the outcome and the variants."""

    schema_version: int = SCHEMA_VERSION
    protocol: str = ""
    profile: str | None = None
    profile_source: str | None = None
    controller: str = ""
    decoupling: str = ""
    pacing: str = ""
    backend: str = ""
    controller_model: str | None = None
    seed: int | None = None
    started: str | None = None
    finished: str | None = None
    passed: bool = False
    exit_code: int | None = None
    measurements: list[Measurement] = field(default_factory=list)
    loop: LoopStats | None = None
    faults: list[Fault] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    variants: list[VariantRecord] = field(default_factory=list)
    can_log: str | None = None
    dut: str | None = None
    operator: str | None = None
    station: Station | None = None
    software: Software | None = None
    profile_file: str | None = None
    profile_sha256: str | None = None
    calibration: list[Calibration] = field(default_factory=list)
    claims: list[Claim] | None = field(default=None, metadata=only_for("paper-sim"))  # its three variants
    coupling_window_s: tuple[float, float] | None = field(default=None, metadata=only_for("paper-sim"))
    claim_analysis: ClaimAnalysis | None = field(default=None, metadata=only_for("paper-sim"))
    pointing_plan: PointingPlan | None = field(default=None, metadata=only_for("pointing-accuracy"))
    identify_plan: IdentifyPlan | None = field(default=None, metadata=only_for("identify"))
    isolation_plan: IsolationPlan | None = field(default=None, metadata=only_for("isolation"))

    @property
    def cut_off(self) -> bool:
        """Killed before the record was closed (no `finished`)."""
        return self.finished is None


# Schema 0 (no `schema_version`): records from before the typed record. Only these fields are
# required (elsewhere the fields without a default); a missing field takes its default, unknown keys
# are ignored, `{}` loop statistics read as null, a variant without a label is labelled by its slug.
_LEGACY = {RunRecord: ("protocol",), VariantRecord: ("slug",), Measurement: ("name",)}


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
    record = _decode(RunRecord, raw, "", version)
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
               if not ("only_for" in f.metadata and getattr(value, f.name) is None)}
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


def _decode(tp, raw, where: str, version: int):
    """`raw` (parsed JSON) as type `tp`, checked; `where` is the field path for messages."""
    origin, args = get_origin(tp), get_args(tp)
    if tp is Any:
        return raw
    if origin in (Union, types.UnionType):
        if raw is None and type(None) in args:
            return None
        (inner,) = (a for a in args if a is not type(None))
        return _decode(inner, raw, where, version)
    if is_dataclass(tp):
        return _object(tp, raw, where, version)
    if origin in (list, tuple, dict):
        want = dict if origin is dict else list
        if not isinstance(raw, want):
            raise RecordError(f"{where}: expected {'an object' if want is dict else 'a list'}, got {_show(raw)}")
        if origin is dict:
            return {k: _decode(args[1], v, f"{where}.{k}", version) for k, v in raw.items()}
        if origin is tuple:
            if len(raw) != len(args):
                raise RecordError(f"{where}: expected a list of {len(args)}, got {len(raw)} items")
            return tuple(_decode(a, v, f"{where}[{i}]", version) for i, (a, v) in enumerate(zip(args, raw)))
        return [_decode(args[0], v, f"{where}[{i}]", version) for i, v in enumerate(raw)]
    if tp is float and raw is None:
        return math.nan  # JSON has no NaN: a non-finite number is written as null
    if tp is float:
        ok = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    else:  # a JSON true is a Python int too: not a whole number here
        ok = isinstance(raw, tp) and (tp is bool or not isinstance(raw, bool))
    if not ok:
        raise RecordError(f"{where}: expected {_KINDS[tp]}, got {_show(raw)}")
    return float(raw) if tp is float else raw


def _object(cls, raw, where: str, version: int):
    """A record dataclass from a JSON object: required fields there, no unknown keys (schema ≥ 1)."""
    prefix = f"{where}." if where else ""
    if not isinstance(raw, dict):
        raise RecordError(f"{where or 'record'}: expected an object, got {_show(raw)}")
    if version == 0 and cls is LoopStats and not raw:
        return None  # schema 0 wrote {} for loop statistics not yet known
    if version < 4 and cls in (IsolationPoint, IsolationBand):
        raw = _isolation_as_attenuation(raw)
    known = {f.name: f for f in fields(cls)}
    derived = getattr(cls, "DERIVED", ())
    if version > 0:
        unknown = sorted(set(raw) - set(known) - set(derived))
        if unknown:
            raise RecordError(f"{prefix}{unknown[0]}: not a field of a schema {version} record")
        required = [name for name, f in known.items()
                    if f.metadata.get("since", 1) <= version and "only_for" not in f.metadata]
    else:
        required = _LEGACY.get(cls) or [name for name, f in known.items()
                                         if f.default is MISSING and f.default_factory is MISSING]
    for name in required:
        if name not in raw:
            raise RecordError(f"{prefix}{name}: missing (a required field)")
    hints = _hints(cls)
    obj = cls(**{name: _decode(hints[name], raw[name], prefix + name, version)
                 for name in known if name in raw})
    if version > 0:
        for name in derived:
            if name in raw and raw[name] != getattr(obj, name):
                raise RecordError(f"{prefix}{name}: recorded {_show(raw[name])}, but the value and limits "
                                  f"give {_show(getattr(obj, name))}")
    if cls is Claim and obj.measurement is not None and obj.holds != obj.measurement.passed:
        raise RecordError(f"{prefix}holds: recorded {_show(obj.holds)}, but its measurement "
                          f"{'passed' if obj.measurement.passed else 'failed'} its limits")
    if cls is RunRecord and obj.exit_code is not None and not 0 <= obj.exit_code <= 255:
        raise RecordError(f"exit_code: expected a process exit code 0 … 255, got {obj.exit_code}")
    if cls is VariantRecord:
        _check_rows(obj, prefix, version)
        if version == 0 and not obj.label:
            obj.label = obj.slug
    return obj


def _isolation_as_attenuation(raw: dict) -> dict:
    """A schema < 4 isolation point or band in schema 4's terms: `isolation_db` (residual / base) as
    `attenuation_db` (its negative), a band's `<axis>_isolation_db: [lo, hi]` as
    `<axis>_attenuation_db: [-hi, -lo]`."""
    out = dict(raw)
    if "isolation_db" in out:
        value = out.pop("isolation_db")
        out["attenuation_db"] = -value if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    limits = out.get("limits")
    if isinstance(limits, dict):
        out["limits"] = {k.replace("_isolation_db", "_attenuation_db"): _flipped(v) if k.endswith("_isolation_db") else v
                         for k, v in limits.items()}
    return out


def _flipped(pair):
    if not (isinstance(pair, list) and len(pair) == 2):
        return pair
    return [None if v is None else -v if isinstance(v, (int, float)) and not isinstance(v, bool) else v
            for v in reversed(pair)]


@functools.cache
def _hints(cls) -> dict:
    return get_type_hints(cls)


def _check_rows(variant: VariantRecord, prefix: str, version: int) -> None:
    """Each step / segment row is an object with the keys the report reads, of the right types; a
    number column holds a float (a null, a non-finite number as written, is NaN)."""
    for key, columns in ROW_KEYS.items():
        required = row_keys(key, version)
        for i, row in enumerate(getattr(variant, key) or []):
            where = f"{prefix}{key}[{i}]"
            if not isinstance(row, dict):
                raise RecordError(f"{where}: expected an object, got {_show(row)}")
            for column in required:
                if column not in row:
                    raise RecordError(f"{where}.{column}: missing (a required field)")
            for column, tp in columns.items():
                if column in row:
                    row[column] = _decode(tp, row[column], f"{where}.{column}", version)


def _show(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."
