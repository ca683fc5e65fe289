"""The index update around one `arssp-hil run` (docs/results.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from arssp_hil.errors import BenchError, UsageError
from arssp_hil.results import url as db_url
from arssp_hil.results.database import ResultsDB, ResultsDBError
from arssp_hil.results.source import read_run
from arssp_hil.text import visible


class RunIndexer:
    """The index update of one `arssp-hil run`: the setting parsed before anything moves (`prepare`,
    exit 2 if bad), the database tried once before the run (`try_open`), the run indexed once its
    record is final (`index`, also when the run raised). A database that fails is a warning: the run
    goes on, keeps its exit code, and `arssp-hil runs index RUN_DIR` adds it later."""

    def __init__(self, setting):
        self.setting = setting
        self.db = None
        self.problem = None
        self.url = None

    @classmethod
    def prepare(cls, cli_value: str | None, profile_value: str | None) -> "RunIndexer":
        setting = db_url.chosen_setting(cli_value, profile_value)
        if setting is not None:
            db_url.parse_db(*setting)
        return cls(setting)

    def try_open(self, runs_root: Path) -> None:
        self.url = db_url.resolve(self.setting, runs_root)
        try:
            self.db = ResultsDB.open(self.url)
            self.db.close()  # no connection held while the run runs; the engine reconnects at the end
        except BenchError as exc:
            self.problem = str(exc)
            _warn(f"{exc}; the run goes on without the index")

    def index(self, run_dir: Path) -> None:
        """Index the run's final record (a cut-off one is flagged), or warn that it is not in the index
        and how to add it; never raises for the database. Called on every way out of the run."""
        if self.db is not None:
            try:
                self.db.index(read_run(run_dir))
            except (ResultsDBError, UsageError) as exc:
                self.problem = str(exc)
            finally:
                self.db.close()
                self.db = None
        if self.problem is not None:
            _warn(f"{run_dir} is not in the results index ({self.problem}); its directory has everything: "
                  f"`arssp-hil runs index {run_dir}` adds it")


def _warn(message: str) -> None:
    print(f"arssp-hil: warning: {visible(message)}", file=sys.stderr)
