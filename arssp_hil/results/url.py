"""Which results database: `--db`, else `ARSSP_HIL_DB`, else the profile's `results_db:`, else
`index.sqlite` in the runs folder. A plain path is an SQLite file; a URL is `sqlite:///PATH` or
`postgresql://…` (driven by psycopg 3). Anything else is a UsageError naming where it came from,
raised before anything moves."""

from __future__ import annotations

import os
from pathlib import Path

from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError

from arssp_hil.errors import UsageError

ENV_VAR = "ARSSP_HIL_DB"
DEFAULT_NAME = "index.sqlite"
SCHEMES = {"sqlite": "sqlite", "sqlite+pysqlite": "sqlite", "postgresql": "postgresql+psycopg",
           "postgresql+psycopg": "postgresql+psycopg", "postgres": "postgresql+psycopg"}


def chosen_setting(cli_value: str | None, profile_value: str | None = None) -> tuple[str, str] | None:
    """(text, where it came from) of the first database setting given, or None for the default."""
    for text, where in ((cli_value, "--db"), (os.environ.get(ENV_VAR), ENV_VAR),
                        (profile_value, "profile results_db")):
        if text is not None:
            return text, where
    return None


def parse_db(text: str, where: str = "--db") -> URL:
    """The database URL `text` names; UsageError if it does not parse or names an unknown scheme."""
    text = text.strip()
    if not text:
        raise UsageError(f"{where}: empty (give a file path, sqlite:///PATH or postgresql://…)")
    if "://" not in text:
        return URL.create("sqlite", database=str(Path(text)))
    try:
        url = make_url(text)
    except (ArgumentError, ValueError) as exc:
        raise UsageError(f"{where} {text!r}: not a database URL ({exc})") from None
    if url.port is not None and not 0 < url.port < 65536:
        raise UsageError(f"{where} {text!r}: not a database URL (port {url.port} is not 1 … 65535)")
    driver = SCHEMES.get(url.drivername)
    if driver is None:
        raise UsageError(f"{where} {url.render_as_string()!r}: unknown database scheme {url.drivername!r}; "
                         "expected a file path, sqlite:///PATH or postgresql://…")
    if driver == "sqlite" and not url.database:
        raise UsageError(f"{where} {text!r}: names no file (an in-memory index would be lost at exit)")
    if driver != "sqlite" and not url.database:
        raise UsageError(f"{where} {url.render_as_string()!r}: names no database (postgresql://HOST/DBNAME)")
    return url.set(drivername=driver)


def resolve(setting: tuple[str, str] | None, runs_root: Path) -> URL:
    """The URL of `setting`, or the default SQLite file in `runs_root`."""
    if setting is None:
        return URL.create("sqlite", database=str(Path(runs_root) / DEFAULT_NAME))
    return parse_db(*setting)


def shown(url: URL) -> str:
    """The URL as printed: the password hidden, an SQLite file as its path."""
    if url.get_backend_name() == "sqlite":
        return str(url.database)
    return url.set(drivername=url.get_backend_name()).render_as_string(hide_password=True)
