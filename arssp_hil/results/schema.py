"""The index's tables (SQLAlchemy Core, one definition for SQLite and PostgreSQL) and its migrations.

`schema_version` holds one row, the version the database is at. `migrate` applies every step from
that version up to `CURRENT`, in order, in one transaction, so a database is never left between two
versions. Each step is written once and never changed afterwards: a new column or table is a new
step. The columns of every step come from the same factories as the tables the code queries, so the
two cannot drift apart (a test compares a migrated database with `metadata`).

1. runs, variants, measurements;
2. devices: per run (and variant) each device's role, axis, mode, end state and identity fields
   (vendor, product, revision, serial, firmware — filled once the record carries identities);
3. runs.dut and runs.operator (`--dut`, `--operator`), indexed by dut.
"""

from __future__ import annotations

from sqlalchemy import (BigInteger, Boolean, Column, DateTime, Float, ForeignKey, Integer, MetaData,
                        String, Table, Text, inspect, select, text)

CURRENT = 3


def _id() -> Column:
    return Column("id", Integer, primary_key=True, autoincrement=True)


def _run_ref() -> Column:
    return Column("run_id", Integer, ForeignKey("runs.id", ondelete="CASCADE"), nullable=False, index=True)


def _variant_ref() -> Column:
    return Column("variant_id", Integer, ForeignKey("variants.id", ondelete="CASCADE"), nullable=True)


def _version_columns() -> list:
    return [Column("version", Integer, nullable=False)]


def _run_columns_v1() -> list:
    return [
        _id(),
        Column("run_dir", Text, nullable=False, unique=True),  # absolute path of the run directory
        Column("name", String(255), nullable=False, index=True),  # its base name
        Column("protocol", String(64), nullable=False, index=True),
        Column("profile", Text), Column("profile_source", Text), Column("controller", Text),
        Column("decoupling", String(16)), Column("pacing", String(16)), Column("backend", String(16)),
        Column("seed", BigInteger),
        Column("started", DateTime, index=True), Column("finished", DateTime),  # naive UTC
        Column("passed", Boolean), Column("exit_code", Integer),
        Column("verdict", String(8), nullable=False),  # PASS, FAIL or ABORTED
        Column("cut_off", Boolean, nullable=False),  # killed before the record was closed
        Column("faults", Integer, nullable=False), Column("first_fault", Text),
        Column("indexed_at", DateTime, nullable=False),
    ]


def _run_columns_v3() -> list:
    return [Column("dut", String(200), index=True), Column("operator", String(200))]


def _variant_columns() -> list:
    return [
        _id(), _run_ref(), Column("position", Integer, nullable=False),
        Column("slug", String(128), nullable=False), Column("label", Text), Column("controller", String(64)),
        Column("decoupling", Boolean), Column("counts", Boolean), Column("completed", Boolean),
        Column("cycles_recorded", Integer), Column("backend", String(16)),
    ]


def _measurement_columns() -> list:
    return [
        _id(), _run_ref(), _variant_ref(), Column("name", String(128), nullable=False, index=True),
        Column("value", Float), Column("unit", String(32)), Column("low", Float), Column("high", Float),
        Column("passed", Boolean, nullable=False),
        Column("rebuilt", Boolean, nullable=False),  # of a cut-off run, rebuilt from its completed steps
    ]


IDENTITY_FIELDS = ("vendor", "product", "revision", "serial", "firmware")


def _device_columns() -> list:
    return [
        _id(), _run_ref(), _variant_ref(),
        Column("role", String(32), nullable=False),  # amplifier, turntable, autocollimator, sensor-board
        Column("axis", String(16)), Column("mode", String(16)), Column("end_state", Text),
        *(Column(name, Text) for name in IDENTITY_FIELDS),
    ]


metadata = MetaData()
schema_version = Table("schema_version", metadata, *_version_columns())
runs = Table("runs", metadata, *_run_columns_v1(), *_run_columns_v3())
variants = Table("variants", metadata, *_variant_columns())
measurements = Table("measurements", metadata, *_measurement_columns())
devices = Table("devices", metadata, *_device_columns())


def _v1(conn) -> None:
    old = MetaData()
    Table("schema_version", old, *_version_columns())
    Table("runs", old, *_run_columns_v1())
    Table("variants", old, *_variant_columns())
    Table("measurements", old, *_measurement_columns())
    old.create_all(conn)


def _v2(conn) -> None:
    old = MetaData()
    Table("runs", old, _id())  # the referenced table, already there
    Table("variants", old, _id())
    Table("devices", old, *_device_columns()).create(conn)


def _v3(conn) -> None:
    for column in _run_columns_v3():
        conn.execute(text(f"ALTER TABLE runs ADD COLUMN {column.name} {column.type.compile(conn.dialect)}"))
    conn.execute(text("CREATE INDEX ix_runs_dut ON runs (dut)"))


MIGRATIONS = {1: _v1, 2: _v2, 3: _v3}


class SchemaError(Exception):
    """The database is not an index this code can use (not ours, or from a newer version)."""


def version_of(conn) -> int:
    """The schema version the database is at; 0 for an empty database."""
    names = set(inspect(conn).get_table_names())
    if "schema_version" not in names:
        if names & {"runs", "variants", "measurements", "devices"}:
            raise SchemaError("holds tables named like the index's but no schema_version: not an arssp-hil index")
        return 0
    version = conn.execute(select(schema_version.c.version)).scalar()
    return int(version or 0)


def migrate(conn, target: int = CURRENT) -> tuple[int, int]:
    """Bring the database to `target` (in the caller's transaction); (version before, after)."""
    if conn.dialect.name == "postgresql":  # two runs ending at once migrate one after the other
        conn.execute(text("SELECT pg_advisory_xact_lock(140014)"))
    before = version_of(conn)
    if before > CURRENT:
        raise SchemaError(f"is at schema version {before}, newer than this arssp-hil knows ({CURRENT}): "
                          "upgrade arssp-hil to use it")
    for version in range(before + 1, target + 1):
        MIGRATIONS[version](conn)
        if version == 1:
            conn.execute(schema_version.insert().values(version=1))
        else:
            conn.execute(schema_version.update().values(version=version))
    return before, max(before, target)
