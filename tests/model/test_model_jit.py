"""The compiled maths: one source for the Python and the compiled path, numba's cache (where it lives,
never inside the package, its stamp) and what happens when it cannot be written."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import arssp_hil
from arssp_hil.model import jit, plant_kernel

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
    step = jit.compiled(plant_kernel.step)
    cache = Path(os.environ["NUMBA_CACHE_DIR"])
    assert cache == jit.configure_cache() == jit.cache_dir().resolve()
    assert Path(step._cache.cache_path).resolve().is_relative_to(cache)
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


def test_one_source_the_python_path_runs_the_functions_the_jit_compiles():
    """No mirror: each compiled entry is numba's compile of the very function the Python path calls."""
    from arssp_hil.model import GimbalDynamics, Plant, PlantParams, dynamics, kinematics
    from arssp_hil.model.base_motion import Still
    from arssp_hil.profile import load_profile

    params = PlantParams.from_profile(load_profile("sim").data)
    py, compiled = Plant(params, Still(), jit=False), Plant(params, Still(), jit=True)
    for name, fn in (("_step_fn", plant_kernel.step), ("_gyros", kinematics.gyros_of),
                     ("_stage_times", plant_kernel.stage_times)):
        assert getattr(py, name) is fn
        assert getattr(compiled, name).py_func is fn
    dyn_py, dyn_jit = GimbalDynamics(*params.inertia_kg_m2), GimbalDynamics(*params.inertia_kg_m2, jit=True)
    assert dyn_py._rows is dynamics.bias_and_mass_rows_of
    assert dyn_jit._rows.py_func is dynamics.bias_and_mass_rows_of
    assert dyn_jit._rows_carried.py_func is dyn_py._rows_carried is dynamics.bias_mass_rows_carried_of
    assert set(jit.load_kernel()) == {plant_kernel.step, plant_kernel.stage_times, kinematics.gyros_of,
                                      dynamics.bias_and_mass_rows_of, dynamics.bias_mass_rows_carried_of}


def test_each_entry_cache_is_stamped_with_every_source_of_the_maths():
    """numba checks a cache against the entry's own file; the stamp here covers every module the
    compiled maths comes from, so an edit to kinematics.py compiles the step again."""
    import inspect

    model = PACKAGE / "model"
    files = {Path(inspect.getsourcefile(fn)) for fn in jit._jitable}
    assert files == {model / f"{name}.py" for name in ("kinematics", "dynamics", "motor", "friction",
                                                       "plant_kernel")}
    for dispatcher in jit.load_kernel().values():
        assert dispatcher._cache._cache_file._source_stamp == jit.sources_stamp()


@pytest.mark.slow
def test_a_changed_source_stamp_compiles_again(tmp_path):
    """A cache written under one stamp of the maths' sources is not used under another."""
    code = """
        import sys
        from arssp_hil.model import jit
        if sys.argv[1:] == ["edited"]:
            jit.sources_stamp = lambda: "another version of the sources"
        lines = []
        jit.ensure_compiled(lines.append)
        print(len(lines))
    """
    env = {**os.environ, "ARSSP_HIL_NUMBA_CACHE_DIR": str(tmp_path / "numba"), "ARSSP_HIL_JIT": "1"}

    def compiles(*args):
        proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], capture_output=True,
                              text=True, env=env, timeout=600)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.split()

    assert compiles() == ["1"]
    assert compiles() == ["0"]
    assert compiles("edited") == ["1"]


def test_what_a_marked_function_calls_is_marked_too():
    """Compiled code can call only compiled functions: every plain function a marked one names is
    marked (checked without numba), and the entries are the five Python calls compiled."""
    import types

    from arssp_hil.model import dynamics, kinematics

    marked = set(jit._jitable)
    assert len(marked) == len(jit._jitable) > 20
    for fn in jit._jitable:
        for name in fn.__code__.co_names:
            called = fn.__globals__.get(name)
            if isinstance(called, types.FunctionType):
                assert called in marked, f"{fn.__qualname__} calls {name}, which is not marked jitable"
    assert set(jit._entries) == {plant_kernel.step, plant_kernel.stage_times, kinematics.gyros_of,
                                 dynamics.bias_and_mass_rows_of, dynamics.bias_mass_rows_carried_of}
