"""A throwaway PostgreSQL server for the results-database tests, from the machine's Debian packages.

initdb refuses root, so as root the server runs as an unprivileged user (`postgres`, else `nobody`)
through runuser; its data and its Unix socket live in a temporary directory that user owns; it
listens on no TCP port. `stop()` shuts it down and removes the directory. `start()` raises
`Unavailable` with the reason when no server can start here."""

from __future__ import annotations

import glob
import os
import pwd
import random
import shutil
import subprocess
import tempfile
from pathlib import Path

SUPERUSER = "arssp"
GUARDED_ROLE, GUARDED_PASSWORD = "guard", "right"  # a role that needs a password, for refused credentials


class Unavailable(Exception):
    """No PostgreSQL server can be started here; the message says why."""


def _bin_dir() -> Path:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(Path(p).parts[-3]))
    if found:
        return Path(found[-1]).parent
    initdb = shutil.which("initdb")
    if initdb is None:
        raise Unavailable("no PostgreSQL server binaries (apt-get install postgresql)")
    return Path(initdb).resolve().parent


def _server_user() -> str | None:
    """The user to run the server as: None (ourselves) unless we are root."""
    if os.geteuid() != 0:
        return None
    for name in ("postgres", "nobody"):
        try:
            pwd.getpwnam(name)
            return name
        except KeyError:
            continue
    raise Unavailable("running as root and no unprivileged user (postgres, nobody) to run the server as")


class PgServer:
    def __init__(self):
        self.bin = _bin_dir()
        self.user = _server_user()
        # in /tmp: a TMPDIR under a 0700 home would be out of the server user's reach, and a socket path
        # must stay short (108 bytes)
        self.dir = Path(tempfile.mkdtemp(prefix="arssp-pg-", dir="/tmp" if os.path.isdir("/tmp") else None))
        self.port = random.randint(20000, 60000)
        self.running = False

    def _run(self, *cmd, timeout=120):
        argv = [str(self.bin / cmd[0]), *cmd[1:]]
        if self.user is not None:
            argv = ["runuser", "-u", self.user, "--", *argv]
        proc = subprocess.run(argv, cwd=self.dir, capture_output=True, text=True, timeout=timeout)
        if proc.returncode != 0:
            raise Unavailable(f"{cmd[0]} failed ({proc.returncode}): {(proc.stderr or proc.stdout).strip()[-600:]}")
        return proc

    def start(self) -> "PgServer":
        if self.user is not None:
            entry = pwd.getpwnam(self.user)
            os.chown(self.dir, entry.pw_uid, entry.pw_gid)
        data = self.dir / "data"
        self._run("initdb", "-D", str(data), "-U", SUPERUSER, "-A", "trust", "-E", "UTF8", "--locale=C",
                  "--no-sync")
        hba = data / "pg_hba.conf"  # written by the server user; root may rewrite it
        hba.write_text(f"local all {SUPERUSER} trust\nlocal all all scram-sha-256\n")
        options = f"-k {self.dir} -c listen_addresses='' -p {self.port} -F"
        self._run("pg_ctl", "-D", str(data), "-l", str(self.dir / "server.log"), "-o", options, "-w", "-t", "60",
                  "start")
        self.running = True
        self.sql("postgres", f"CREATE ROLE {GUARDED_ROLE} LOGIN PASSWORD '{GUARDED_PASSWORD}'",
                 "CREATE DATABASE arssp_test")
        return self

    def url(self, user=SUPERUSER, password=None, database="arssp_test") -> str:
        auth = user if password is None else f"{user}:{password}"
        return f"postgresql://{auth}@/{database}?host={self.dir}&port={self.port}"

    def sql(self, database: str, *statements: str) -> None:
        import psycopg

        with psycopg.connect(host=str(self.dir), port=self.port, user=SUPERUSER, dbname=database,
                             autocommit=True) as conn:
            for statement in statements:
                conn.execute(statement)

    def reset(self) -> None:
        """An empty database again: the index's tables dropped."""
        self.sql("arssp_test", "DROP SCHEMA public CASCADE", "CREATE SCHEMA public",
                 f"GRANT ALL ON SCHEMA public TO {GUARDED_ROLE}")

    def stop(self) -> None:
        try:
            if self.running:
                self._run("pg_ctl", "-D", str(self.dir / "data"), "-m", "fast", "-w", "stop", timeout=60)
                self.running = False
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)
