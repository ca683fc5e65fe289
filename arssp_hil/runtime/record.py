"""The run record (`record.json`, SPEC §7): one typed `RunRecord` holding a `VariantRecord` per variant.

These are the fields every protocol's record has; a protocol's own fields live in its record
extension, subclasses of `RunRecord` and `VariantRecord` its `Protocol` names (`record_type`,
`variant_type`), whose fields follow these in the JSON. The schema (every field, its type and unit)
is in docs/reports.md "The run record"; `record_json.py` writes and reads it.

Every field is written on every save, `null` where not known (yet), except a protocol's own fields
marked `when_set()`, written once they have a value; `schema_version` says which fields a record has.
Adding a field: a dataclass field with a default and `metadata=since(N)`, and SCHEMA_VERSION raised
to N; records older than N read it as the default. A record type may also declare `DERIVED` (read-only
properties written alongside), `ROWS` (lists of JSON objects and the keys each has, `Rows`),
`from_schema(raw, version)` (an older schema's object in this schema's terms) and `validate(where)`
(checks between its fields, RecordError naming the field).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any, ClassVar

SCHEMA_VERSION = 4


def since(version: int) -> dict:
    """Field metadata: the field is written (so required) from this schema version on."""
    return {"since": version}


def when_set() -> dict:
    """Field metadata: a protocol's own field, written only once it has a value (never required)."""
    return {"when_set": True}


class RecordError(ValueError):
    """Not a valid run record; the message starts with the path of the offending field."""


@dataclass(frozen=True)
class Rows:
    """A list-of-objects field's row keys: each key's type, the schema version that added a key (else
    1), and the keys a schema 0 row has."""

    columns: dict[str, type]
    since: dict[str, int] = field(default_factory=dict)
    legacy: tuple = ()

    def required(self, version: int) -> tuple:
        """The keys every row of a schema `version` record has."""
        if version == 0:
            return self.legacy
        return tuple(c for c in self.columns if self.since.get(c, 0) <= version)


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

    @property
    def cut_off(self) -> bool:
        """Killed before the record was closed (no `finished`)."""
        return self.finished is None


