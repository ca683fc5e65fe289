"""The README's two set-up blocks (the main job: `pip install .` and a run; the tests: `pip install -e
'.[test]'`) work one after the other in either order in one clone, and a run writes nothing into the
installed package (numba's cache goes to the user's cache directory)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# the main job, shortened to two β steps on one axis (the README's command runs all 22)
SHORT_RUN = ["--set", "protocols.pointing-accuracy.axes=[pitch]",
             "--set", "protocols.pointing-accuracy.beta_deg=[-1.0, 1.0]", "--can-log", "none"]
NOTICE = "compiling the plant kernel"


def _clone(dest: Path) -> Path:
    """The repository's files (tracked, and new ones not ignored) copied into `dest`."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            cwd=ROOT, capture_output=True, check=True, timeout=60).stdout
    for name in filter(None, listed.decode().split("\0")):
        source = ROOT / name
        if source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    return dest


def _env(home: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in (
        "XDG_CACHE_HOME", "NUMBA_CACHE_DIR", "ARSSP_HIL_NUMBA_CACHE_DIR", "VIRTUAL_ENV", "PYTHONPATH",
        "ARSSP_HIL_DB")}
    pip_cache = os.environ.get("PIP_CACHE_DIR") or str(Path.home() / ".cache" / "pip")
    return {**env, "HOME": str(home), "PIP_CACHE_DIR": pip_cache, "ARSSP_HIL_JIT": "1",
            "PIP_DISABLE_PIP_VERSION_CHECK": "1"}


def _sh(args, cwd: Path, env: dict, timeout: float = 900) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, f"{args}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc


def _site_package(clone: Path) -> Path:
    (site,) = (clone / ".venv" / "lib").glob("python3*/site-packages")
    return site / "arssp_hil"


def _files(path: Path) -> set:
    return {p.relative_to(path) for p in path.rglob("*")} if path.exists() else set()


def _block1(clone: Path, env: dict) -> subprocess.CompletedProcess:
    """python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/arssp-hil run pointing-accuracy"""
    _sh([sys.executable, "-m", "venv", ".venv"], clone, env)
    _sh([".venv/bin/pip", "install", "-q", "."], clone, env)
    installed = _files(_site_package(clone))
    assert installed, "pip install . put no arssp_hil into site-packages"
    run = _sh([".venv/bin/arssp-hil", "run", "pointing-accuracy", *SHORT_RUN], clone, env)
    assert _files(_site_package(clone)) == installed, "the run wrote into the installed package"
    return run


def _block2(clone: Path, env: dict, elsewhere: Path) -> None:
    """python3 -m venv .venv && .venv/bin/pip install -e '.[test]' && .venv/bin/pytest (a subset)"""
    _sh([sys.executable, "-m", "venv", ".venv"], clone, env)
    _sh([".venv/bin/pip", "install", "-q", "-e", ".[test]"], clone, env)
    assert not _site_package(clone).exists(), "a copy in site-packages shadows the editable install"
    imported = _sh([clone / ".venv/bin/python", "-c", "import arssp_hil; from arssp_hil import AXES; "
                    "print(arssp_hil.__file__)"], elsewhere, env).stdout.strip()
    assert Path(imported) == clone / "arssp_hil" / "__init__.py"
    _sh([clone / ".venv/bin/arssp-hil", "--help"], elsewhere, env)
    _sh([".venv/bin/pytest", "-q", "-p", "no:cacheprovider", "tests/model/test_model_jit.py"], clone, env)


def _cache_holds_the_kernel(home: Path) -> None:
    assert list((home / ".cache" / "arssp-hil" / "numba").rglob("plant_kernel.step-*.nbi"))


@pytest.mark.slow
def test_readme_blocks_main_job_then_tests(tmp_path):
    clone, home = _clone(tmp_path / "clone"), tmp_path / "home"
    env = _env(home)
    run = _block1(clone, env)
    assert run.stderr.count(NOTICE) == 1, run.stderr
    _cache_holds_the_kernel(home)
    _block2(clone, env, tmp_path)
    again = _sh([clone / ".venv/bin/arssp-hil", "run", "pointing-accuracy", *SHORT_RUN], clone, env)
    assert NOTICE not in again.stderr   # the cache serves: no compile, no notice


@pytest.mark.slow
def test_readme_blocks_tests_then_main_job(tmp_path):
    clone, home = _clone(tmp_path / "clone"), tmp_path / "home"
    env = _env(home)
    _block2(clone, env, tmp_path)
    _cache_holds_the_kernel(home)
    _block1(clone, env)
    _sh([clone / ".venv/bin/arssp-hil", "--help"], tmp_path, env)
    assert not [p for p in clone.rglob("*.nb[ic]") if ".venv" not in p.parts or "arssp_hil" in p.parts]
