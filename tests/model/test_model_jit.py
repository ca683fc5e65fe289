"""The kernel's numba cache: where it lives (never inside the package) and what happens when it cannot."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import arssp_hil
from arssp_hil.model import jit

PACKAGE = Path(arssp_hil.__file__).resolve().parent


@pytest.mark.parametrize("environ, expected", [
    ({"ARSSP_HIL_NUMBA_CACHE_DIR": "/c/ours", "NUMBA_CACHE_DIR": "/c/numba", "XDG_CACHE_HOME": "/x",
      "HOME": "/h"}, "/c/ours"),
    ({"NUMBA_CACHE_DIR": "/c/numba", "XDG_CACHE_HOME": "/x", "HOME": "/h"}, "/c/numba"),
    ({"XDG_CACHE_HOME": "/x", "HOME": "/h"}, "/x/arssp-hil/numba"),
    ({"XDG_CACHE_HOME": "relative/ignored", "HOME": "/h"}, "/h/.cache/arssp-hil/numba"),
    ({"ARSSP_HIL_NUMBA_CACHE_DIR": " ", "HOME": "/h"}, "/h/.cache/arssp-hil/numba"),
])
def test_cache_dir_resolution(environ, expected):
    assert jit.cache_dir(environ) == Path(expected)


def test_cache_dir_default_is_under_home():
    assert jit.cache_dir({}) == Path.home() / ".cache" / "arssp-hil" / "numba"


def test_the_kernel_caches_outside_the_package():
    """Stepping a compiled Plant leaves no numba file in the package; the kernel's cache is the
    configured directory."""
    from arssp_hil.model import Plant, PlantParams
    from arssp_hil.model.base_motion import Still
    from arssp_hil.profile import load_profile

    plant = Plant(PlantParams.from_profile(load_profile("sim").data), Still(), jit=True)
    plant.step([1.0, 0.0, 0.0])
    plant.gyro_rates()
    kernel = jit.load_kernel()
    cache = Path(os.environ["NUMBA_CACHE_DIR"])
    assert cache == jit.configure_cache() == jit.cache_dir().resolve()
    assert Path(kernel.step._cache._cache_path).resolve().is_relative_to(cache)
    assert list(cache.rglob("plant_kernel.step-*.nbi"))
    assert [p for p in PACKAGE.rglob("*") if p.suffix in (".nbi", ".nbc")] == []


def test_an_unwritable_cache_dir_warns_once_and_turns_the_cache_off(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    code = ("from arssp_hil.model.jit import configure_cache\n"
            "import sys\nprint(configure_cache(), configure_cache(), 'numba' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "ARSSP_HIL_NUMBA_CACHE_DIR": str(blocker / "numba")})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["None", "None", "False"]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "warning: numba cache directory" in lines[0] and str(blocker) in lines[0]


@pytest.mark.slow
def test_without_a_cache_dir_the_kernel_compiles_and_writes_nowhere(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    before = {p for p in PACKAGE.rglob("*")}
    code = ("from arssp_hil.model.jit import ensure_compiled\n"
            "from arssp_hil.model import Plant, PlantParams\n"
            "from arssp_hil.model.base_motion import Still\n"
            "from arssp_hil.profile import load_profile\n"
            "ensure_compiled()\n"
            "Plant(PlantParams.from_profile(load_profile('sim').data), Still()).step([1.0, 0.0, 0.0])\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "ARSSP_HIL_JIT": "1",
                               "ARSSP_HIL_NUMBA_CACHE_DIR": str(blocker / "numba")})
    assert proc.returncode == 0, proc.stderr
    warning, notice = proc.stderr.splitlines()
    assert "warning: numba cache directory" in warning
    assert notice.startswith("compiling the plant kernel") and notice.endswith("not cached)")
    new = {p for p in set(PACKAGE.rglob("*")) - before if p.suffix != ".pyc" and p.name != "__pycache__"}
    assert new == set()
