"""Who ran what on which software: the run's provenance for its record.

- `software()`: this package's version, and in a git checkout its commit and whether the tree had
  uncommitted changes (`dirty`); Python's version and the versions of the libraries a result depends
  on. A non-editable install has no checkout: `git` is None.
- `resolved_profile()` / `write_resolved_profile()`: the profile exactly as the run used it — every `extends` merged and
  every `--set` applied — as `RUN_DIR/profile.yaml`, loadable with `--profile RUN_DIR/profile.yaml`
  to run it again, and the sha256 of that file for the record.
- `check_label()` / `label_problem()`: `--dut`, `--operator` and the profile's `station` labels are
  free text, but one printable line of at most 64 characters (they go into file names of reports and
  into the results database).
"""

from __future__ import annotations

import getpass
import hashlib
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

import yaml

from arssp_hil import __version__
from arssp_hil.errors import UsageError, storage_error
from arssp_hil.password_mask import masked_tree
from arssp_hil.runtime.record import GitCommit, Software
from arssp_hil.safe_files import create_new
from arssp_hil.text import excerpt

LIBRARIES = ("python-can", "canopen", "cantools", "pyserial", "numpy", "numba", "pyyaml", "matplotlib")
PROFILE_FILE = "profile.yaml"
MAX_LABEL = 64


def software() -> Software:
    """The package version, its checkout, Python's and the libraries' versions."""
    libs = {}
    for name in LIBRARIES:
        try:
            libs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            libs[name] = None
    return Software(version=__version__, git=_git(Path(__file__).resolve().parents[2]),  # the checkout
                    python=platform.python_version(), libraries=libs)                   # holding arssp_hil/


def _git(folder: Path) -> GitCommit | None:
    """The checkout `folder` lies in: HEAD and whether tracked files differ from it; None if none."""
    def git(*args):  # GIT_OPTIONAL_LOCKS=0: `status` must not lock the user's index (a timeout would leave it)
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True, timeout=10,
                              check=True, env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"}).stdout.strip()
    try:
        if Path(git("rev-parse", "--show-toplevel")) != folder:
            return None  # the package is not the checkout's own (e.g. site-packages inside another repo)
        return GitCommit(commit=git("rev-parse", "HEAD"),
                         dirty=bool(git("status", "--porcelain", "--untracked-files=no")))
    except (OSError, subprocess.SubprocessError):
        return None


def resolved_profile(data: dict) -> tuple[bytes, str]:
    """The run's resolved profile as the bytes of `profile.yaml`, and their sha256 (hex); a results
    database password is masked (`***`), never written."""
    tree = {key: value for key, value in masked_tree(data).items() if key != "extends"}  # merged in
    text = ("# The profile of this run, fully resolved (extends merged, every --set applied).\n"
            "# Run it again with: arssp-hil run PROTOCOL --profile THIS_FILE\n"
            + yaml.safe_dump(tree, sort_keys=False, allow_unicode=True))
    raw = text.encode()
    return raw, hashlib.sha256(raw).hexdigest()


def write_resolved_profile(out_dir: Path, raw: bytes) -> None:
    """Write `resolved_profile`'s bytes to `out_dir/profile.yaml` (StorageError naming it if refused)."""
    path = Path(out_dir) / PROFILE_FILE
    try:
        with create_new(path, "wb") as f:
            f.write(raw)
    except OSError as exc:
        raise storage_error(path, exc, "cannot write the resolved profile") from None


def check_label(flag: str, value: str | None) -> str | None:
    """`value` if it is one printable line of 1..MAX_LABEL characters; else a UsageError naming `flag`."""
    if value is not None and (problem := label_problem(value)):
        raise UsageError(f"{flag}: {problem}")
    return value


def label_problem(value: str, max_chars: int = MAX_LABEL) -> str | None:
    """What is wrong with `value` as a label (one printable line of 1..`max_chars` characters), or None."""
    if not value.strip() or len(value) > max_chars or not value.isprintable():
        return f"expected one printable line of 1 to {max_chars} characters, got \"{excerpt(value)}\""
    return None


def login_name() -> str | None:
    """The operator when `--operator` is not given: the login name of the process, if there is one."""
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return None
