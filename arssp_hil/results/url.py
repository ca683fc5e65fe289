"""Which results database: `--db`, else `ARSSP_HIL_DB`, else the profile's `results_db:`, else
`index.sqlite` in the runs folder. A plain path is an SQLite file; a URL is `sqlite:///PATH` or
`postgresql://…` (driven by psycopg 3). Anything else is a UsageError naming where it came from,
raised before anything moves. A password is never shown: `masked(text)` hides it in a setting as
given (parsable or not, `password_mask.py`), `shown(url)` in a parsed URL, `redact` in a driver's
message."""

from __future__ import annotations

import os
import re
from pathlib import Path
from urllib.parse import parse_qsl, quote, unquote

from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError

from arssp_hil.errors import UsageError
from arssp_hil.password_mask import masked, split_userinfo
from arssp_hil.text import excerpt

ENV_VAR = "ARSSP_HIL_DB"
DEFAULT_NAME = "index.sqlite"
SCHEMES = {"sqlite": "sqlite", "sqlite+pysqlite": "sqlite", "postgresql": "postgresql+psycopg",
           "postgresql+psycopg": "postgresql+psycopg", "postgres": "postgresql+psycopg"}
_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*")
MAX_SHOWN_CHARS = 200  # the most of a database setting a message quotes


def chosen_setting(cli_value: str | None, profile_value: str | None = None) -> tuple[str, str] | None:
    """(text, where it came from) of the first database setting given, or None for the default."""
    for text, where in ((cli_value, "--db"), (os.environ.get(ENV_VAR), ENV_VAR),
                        (profile_value, "profile results_db")):
        if text is not None:
            return text, where
    return None


def parse_db(text: str, where: str = "--db") -> URL:
    """The database URL `text` names; UsageError if it does not parse or names an unknown scheme.
    Every message shows `text` with its password masked."""
    text = text.strip()
    if not text:
        raise UsageError(f"{where}: empty (give a file path, sqlite:///PATH or postgresql://…)")
    if "://" not in text:
        return URL.create("sqlite", database=str(Path(text)))
    quoted = f"{where} {excerpt(masked(text), MAX_SHOWN_CHARS)!r}"
    scheme = text.partition("://")[0]
    driver = SCHEMES.get(scheme)
    if not scheme or not _SCHEME.fullmatch(scheme):
        raise UsageError(f"{quoted}: not a database URL (no scheme before ://)")
    if driver is None:
        raise UsageError(f"{quoted}: unknown database scheme {excerpt(scheme)!r}; "
                         "expected a file path, sqlite:///PATH or postgresql://…")
    if driver == "sqlite":
        try:
            url = make_url(text)
        except (ArgumentError, ValueError) as exc:
            raise UsageError(f"{quoted}: not a database URL ({excerpt(exc)})") from None
        if not url.database:
            raise UsageError(f"{quoted}: names no file (an in-memory index would be lost at exit)")
        return url.set(drivername=driver)
    url = _parse_server_url(text, driver, quoted)
    if not url.database:
        raise UsageError(f"{quoted}: names no database (postgresql://HOST/DBNAME)")
    return url


def _parse_server_url(text: str, driver: str, quoted: str) -> URL:
    """scheme://[user[:password]@][host][:port][/database][?query]; the userinfo ends at the last `@`
    (`split_userinfo`), percent-escapes decoded as SQLAlchemy does."""
    userinfo, hostpart = split_userinfo(text.partition("://")[2])
    user, colon, password = userinfo.partition(":") if userinfo is not None else ("", "", "")
    authority, _, query_text = hostpart.partition("?")
    authority, slash, database = authority.partition("/")
    if authority.startswith("["):
        host, bracket, port_text = authority[1:].partition("]")
        if not bracket:
            raise UsageError(f"{quoted}: not a database URL (an IPv6 host's [ is not closed)")
        if port_text and not port_text.startswith(":"):
            raise UsageError(f"{quoted}: not a database URL (after the IPv6 host's ] comes :PORT or /)")
        port_text = port_text[1:]
    else:
        host, _, port_text = authority.partition(":")
    port = None
    if port_text:
        if not port_text.isascii() or not port_text.isdigit():
            raise UsageError(f"{quoted}: not a database URL (port {excerpt(port_text, 20)!r} is not a number)")
        port = int(port_text) if len(port_text) <= 5 else 0
        if not 0 < port < 65536:
            raise UsageError(f"{quoted}: not a database URL (port {excerpt(port_text, 20)} is not 1 … 65535)")
    query: dict = {}
    for key, value in parse_qsl(query_text, keep_blank_values=True):
        query[key] = value if key not in query else (*_as_tuple(query[key]), value)
    return URL.create(driver, username=unquote(user) or None, password=unquote(password) if colon else None,
                      host=unquote(host) or None, port=port, database=unquote(database) if slash else None,
                      query=query)


def _as_tuple(value) -> tuple:
    return value if isinstance(value, tuple) else (value,)


def redact(message: str, url: URL | None) -> str:
    """`message` (e.g. a driver's error) with `url`'s password, wherever it appears, replaced by `***`."""
    password = getattr(url, "password", None)
    if not password:
        return message
    for form in {str(password), quote(str(password), safe="")}:
        message = message.replace(form, "***")
    return message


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
