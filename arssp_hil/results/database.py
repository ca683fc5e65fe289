"""The results database: open (and migrate) it, write a run's rows, query them.

One SQL layer for both databases: SQLAlchemy Core (docs/results.md says why). Every database error
becomes a `ResultsDBError` naming the database (password hidden) and the driver's first line:
unreachable, locked, refused credentials, not an index, newer than this code."""

from __future__ import annotations

import os
import sqlite3
import stat
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

from sqlalchemy import create_engine, delete, event, func, insert, or_, select, update
from sqlalchemy.engine import URL
from sqlalchemy.exc import DBAPIError, SQLAlchemyError

from arssp_hil.errors import BenchError
from arssp_hil.results import schema
from arssp_hil.results.schema import devices, measurements, runs, variants
from arssp_hil.results.url import redact, shown
from arssp_hil.text import visible

if TYPE_CHECKING:  # the rows' reader pulls in the report package; queries do not need it
    from arssp_hil.results.source import RunRows


class ResultsDBError(BenchError):
    """The results database cannot be used; the message names it and why (exit 2 for `runs`)."""

    exit_code = 2


class ResultsDB:
    """An open index: `with ResultsDB.open(url) as db: db.index(rows)`. Timeouts are class constants."""

    LOCK_TIMEOUT_S = 5.0  # SQLite: how long a write waits for another writer's lock
    CONNECT_TIMEOUT_S = 5  # PostgreSQL: how long a connection attempt may take
    STATEMENT_TIMEOUT_S = 30  # PostgreSQL: how long one statement may take (a stuck server ends no run)

    def __init__(self, url: URL, engine):
        self.url = url
        self.engine = engine

    @classmethod
    def open(cls, url: URL, create: bool = True) -> "ResultsDB":
        """Connect and migrate to the current schema. `create=False`: a missing SQLite file is an error
        (a query would find nothing) instead of a new empty index."""
        sqlite = url.get_backend_name() == "sqlite"
        if sqlite and not create and not Path(url.database).is_file():
            raise ResultsDBError(f"no results index at {url.database}: index run directories first "
                                 f"(arssp-hil runs index DIR…) or name one with --db")
        if sqlite:
            engine = create_engine(url, creator=_sqlite_creator(Path(url.database), cls.LOCK_TIMEOUT_S))
            _transactional_sqlite(engine)
        else:
            engine = create_engine(url, pool_pre_ping=True, connect_args={
                "connect_timeout": cls.CONNECT_TIMEOUT_S,
                "options": f"-c statement_timeout={cls.STATEMENT_TIMEOUT_S * 1000}"})
        db = cls(url, engine)
        with db._guard("cannot open"), engine.begin() as conn:
            schema.migrate(conn)
        return db

    @property
    def name(self) -> str:
        """The database as printed (password hidden)."""
        return shown(self.url)

    def index(self, rows: RunRows) -> int:
        """Write (or replace) one run's rows; its id."""
        return self.index_all([rows])[0]

    def index_all(self, many: list[RunRows]) -> list[int]:
        """Write (or replace) each run's rows, all in one transaction; their ids."""
        now = datetime.now(timezone.utc).replace(tzinfo=None)
        with self._guard("cannot index a run"), self.engine.begin() as conn:
            return [_write(conn, rows, now) for rows in many]

    def list_runs(self, dut=None, protocol=None, since=None, failed=False) -> list:
        """Runs, oldest first, filtered by DUT, protocol, start time (naive UTC) and verdict (the text
        filters compared as the index holds text: `visible`)."""
        query = select(runs)
        if dut is not None:
            query = query.where(runs.c.dut == visible(dut))
        if protocol is not None:
            query = query.where(runs.c.protocol == visible(protocol))
        if since is not None:
            query = query.where(runs.c.started >= since)
        if failed:
            query = query.where(runs.c.verdict != "PASS")
        return self._all(query.order_by(runs.c.started, runs.c.id))

    def find_run(self, key: str):
        """The run named `key`: its id, directory (path), name, or a unique start of the name; or None."""
        path, key = visible(Path(key).resolve()), visible(key)
        exact = [runs.c.name == key, runs.c.run_dir == path]
        if key.isdigit():
            exact.append(runs.c.id == int(key))
        found = self._all(select(runs).where(or_(*exact)))
        if not found:
            found = self._all(select(runs).where(runs.c.name.startswith(key, autoescape=True)))
        if len(found) > 1:
            raise ResultsDBError(f"run {key!r} is ambiguous: {', '.join(visible(r.name) for r in found[:5])}"
                                 f"{' …' if len(found) > 5 else ''}")
        return found[0] if found else None

    def details(self, run_id: int) -> tuple[list, list, list]:
        """A run's variants, measurements (with their variant's slug) and devices."""
        def with_slug(table):
            return (select(table, variants.c.slug)
                    .select_from(table.outerjoin(variants, table.c.variant_id == variants.c.id))
                    .where(table.c.run_id == run_id).order_by(table.c.id))
        return (self._all(select(variants).where(variants.c.run_id == run_id).order_by(variants.c.position)),
                self._all(with_slug(measurements)), self._all(with_slug(devices)))

    def trend(self, name: str, dut=None) -> list:
        """Every value of measurement `name`, oldest run first, with its run, DUT, variant and limits."""
        query = (select(runs.c.name.label("run"), runs.c.started, runs.c.dut, runs.c.verdict,
                        variants.c.slug.label("variant"), measurements.c.value, measurements.c.unit,
                        measurements.c.low, measurements.c.high, measurements.c.passed)
                 .select_from(measurements.join(runs, measurements.c.run_id == runs.c.id)
                              .outerjoin(variants, measurements.c.variant_id == variants.c.id))
                 .where(measurements.c.name == visible(name)))
        if dut is not None:
            query = query.where(runs.c.dut == visible(dut))
        return self._all(query.order_by(runs.c.started, runs.c.id, variants.c.position.nulls_last(),
                                         measurements.c.id))

    def measurement_names(self) -> list[str]:
        return [r[0] for r in self._all(select(measurements.c.name).distinct().order_by(measurements.c.name))]

    def count_runs(self) -> int:
        return self._all(select(func.count()).select_from(runs))[0][0]

    def _all(self, query) -> list:
        with self._guard("cannot read"), self.engine.connect() as conn:
            return list(conn.execute(query))

    def _guard(self, what: str):
        return _Guard(self.url, what)

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _write(conn, rows: RunRows, now: datetime) -> int:
    run_id = conn.execute(select(runs.c.id).where(runs.c.run_dir == rows.run["run_dir"])).scalar()
    if run_id is None:
        run_id = conn.execute(insert(runs).values(**rows.run, indexed_at=now)).inserted_primary_key[0]
    else:
        for table in (measurements, devices, variants):
            conn.execute(delete(table).where(table.c.run_id == run_id))
        conn.execute(update(runs).where(runs.c.id == run_id).values(**rows.run, indexed_at=now))
    ids = {}
    for v in rows.variants:
        ids[v["slug"]] = conn.execute(insert(variants).values(**v, run_id=run_id)).inserted_primary_key[0]
    for table, items in ((measurements, rows.measurements), (devices, rows.devices)):
        if items:
            conn.execute(insert(table), [{**item, "run_id": run_id, "variant_id": ids.get(slug)}
                                         for slug, item in items])
    return run_id


class _Guard:
    """Turns a database error inside `with` into a ResultsDBError naming the database."""

    def __init__(self, url: URL, what: str):
        self.url, self.what = url, what

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if exc is None:
            return False
        if isinstance(exc, schema.SchemaError):
            raise ResultsDBError(f"results database {shown(self.url)} {exc}") from None
        if isinstance(exc, SQLAlchemyError):
            cause = exc.orig if isinstance(exc, DBAPIError) and exc.orig is not None else exc
            reason = redact((str(cause).strip().splitlines() or [type(cause).__name__])[0], self.url)
            raise ResultsDBError(f"results database {shown(self.url)}: {self.what}: {reason}") from None
        return False


SQLITE_SIDE_FILES = ("-journal", "-wal", "-shm")  # the files SQLite keeps beside a database


def _sqlite_creator(path: Path, timeout_s: float):
    """pysqlite's connect for the SQLite file `path`, never through a symbolic link: the file, its
    folder and SQLite's side files are checked (`_sqlite_file`) before and after the connection opens
    the folder's real path as a `file:` URI, and a file swapped in between is refused."""

    def connect():
        before = _sqlite_file(path)
        real = Path(os.path.realpath(path.parent)) / path.name
        conn = sqlite3.connect(f"file:{quote(str(real))}?mode=rwc", uri=True, timeout=timeout_s,
                               check_same_thread=False)
        try:
            after = _sqlite_file(path)
            if before is not None and (before.st_dev, before.st_ino) != (after.st_dev, after.st_ino):
                raise ResultsDBError(f"results database {visible(path)}: replaced while it was opened; refused")
        except BaseException:
            conn.close()
            raise
        return conn

    return connect


def _sqlite_file(path: Path) -> os.stat_result | None:
    """The lstat of the SQLite file at `path` (None if it does not exist yet); ResultsDBError if it, its
    folder or one of SQLite's side files is a symbolic link, or the file is not a regular file."""
    checks = [(path.parent, "its folder"), (path, "the file")]
    checks += [(path.with_name(path.name + side), f"its {side[1:]} file") for side in SQLITE_SIDE_FILES]
    found = {}
    for place, what in checks:
        try:
            found[place] = os.lstat(place)
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise ResultsDBError(f"results database {visible(path)}: cannot open it ({exc.strerror or exc})") from None
        if stat.S_ISLNK(found[place].st_mode):
            raise ResultsDBError(f"results database {visible(path)}: {what} is a symbolic link "
                                 f"({visible(place)}); refused: name the real path")
    st = found.get(path)
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ResultsDBError(f"results database {visible(path)}: not a regular file; refused")
    return st


def _transactional_sqlite(engine) -> None:
    """pysqlite opens no transaction for DDL; emit BEGIN ourselves so a migration is all or nothing
    (SQLAlchemy's documented recipe). IMMEDIATE: the write lock is taken at BEGIN, where SQLite waits
    out another writer (the busy timeout); a deferred transaction that read first and then writes is
    refused at once ("database is locked") when another writes: two runs ending together."""

    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, _record):
        dbapi_conn.isolation_level = None

    @event.listens_for(engine, "begin")
    def _begin(conn):
        conn.exec_driver_sql("BEGIN IMMEDIATE")
