"""The model's compiler: which functions numba compiles, whether it is on, where it caches them.

The plant's maths (kinematics, dynamics, motor, friction, the step) is written once, as plain
functions on floats, tuples and numpy arrays that numba compiles in nopython mode. `jitable`
marks such a function; `entry` marks one that Python calls compiled (the step, the decoupler's
nominal h and M rows, the gyros). Marking changes nothing: the functions stay plain Python, and
that is what runs with the compiler off. `load_kernel` imports numba, registers every marked
function with it (`numba.extending.register_jitable`: compiled wherever compiled code calls it),
and compiles each entry or loads it from numba's disk cache; `compiled(fn)` is the compiled entry.

`ARSSP_HIL_JIT=0` (or false/no/off) turns the compiler off: a Plant steps in Python and numba is
never imported. numba's disk cache lives in a user cache directory, never inside the installed
package: `$ARSSP_HIL_NUMBA_CACHE_DIR`, else the user's own `$NUMBA_CACHE_DIR`, else
`$XDG_CACHE_HOME/arssp-hil/numba`, else `~/.cache/arssp-hil/numba`. numba reads NUMBA_CACHE_DIR
when it is imported, so `configure_cache` sets it first. A directory that cannot be created or
written means no disk cache: one warning line, and each process compiles again. numba checks a
cached entry against the entry's own source file only; here each entry's cache is stamped with the
hash of every source file that holds marked functions, so an edit to any of them compiles again.

The first use in a process loads the entries from the cache or compiles them (seconds); a compile
says so on stderr before it starts.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import os
import sys
import tempfile
import time
from pathlib import Path

COMPILE_SECONDS = 20   # a cold compile on a loaded 2-core host (about 5 s on an idle one)
MODULES = ("arssp_hil.model.plant_kernel",)   # importing these marks every function of the maths
_UNSET = object()
_cache = _UNSET        # configure_cache's answer, once per process
_jitable = []          # the marked functions, in marking order
_entries = {}          # entry -> (signature(numba.types) -> argument types, or None; example arguments)
_registered = False    # the marked functions registered with numba
_compiled = None       # entry -> its numba dispatcher, once loaded


def jitable(fn):
    """Mark `fn`, a plain function numba can compile, as part of the compiled maths; returns `fn`."""
    _jitable.append(fn)
    return fn


def entry(signature=None, example=None):
    """Mark a function Python calls compiled. `signature(numba.types)` gives its argument types:
    one signature, compiled on load, arguments of other types converted to it (a Python int to a
    float). Without one, `example()` gives arguments it is compiled for on load."""
    def mark(fn):
        jitable(fn)
        _entries[fn] = (signature, example)
        return fn
    return mark


def jit_enabled() -> bool:
    """Whether a Plant uses the compiled maths by default: unless ARSSP_HIL_JIT is 0/false/no/off."""
    return os.environ.get("ARSSP_HIL_JIT", "1").strip().lower() not in ("0", "false", "no", "off")


def cache_dir(environ=None) -> Path:
    """The directory numba's cache of the compiled maths belongs in, from `environ` (default
    os.environ)."""
    env = os.environ if environ is None else environ
    for var in ("ARSSP_HIL_NUMBA_CACHE_DIR", "NUMBA_CACHE_DIR"):
        if env.get(var, "").strip():
            return Path(env[var]).expanduser()
    xdg = env.get("XDG_CACHE_HOME", "")
    if os.path.isabs(xdg):   # the XDG base directory spec ignores a relative value
        return Path(xdg) / "arssp-hil" / "numba"
    home = env.get("HOME") or str(Path.home())
    return Path(home) / ".cache" / "arssp-hil" / "numba"


def configure_cache() -> Path | None:
    """Point numba's cache at `cache_dir()` (NUMBA_CACHE_DIR); None, after one warning line on
    stderr, when that directory cannot be created or written (nothing is then cached)."""
    global _cache
    if _cache is not _UNSET:
        return _cache
    path = None
    try:
        path = cache_dir()
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except (OSError, RuntimeError) as exc:   # RuntimeError: no home directory to be found
        where = f" {path}" if path is not None else ""
        print(f"arssp-hil: warning: numba cache directory{where}: {getattr(exc, 'strerror', None) or exc}; "
              "the plant kernel is compiled in every process", file=sys.stderr)
        path = None
    else:
        path = path.resolve()
        os.environ["NUMBA_CACHE_DIR"] = str(path)
        config = sys.modules.get("numba.core.config")
        if config is not None:   # numba already imported: it reads the variable again
            config.reload_config()
    _cache = path
    return path


def _stderr_line(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def ensure_compiled(notify=_stderr_line):
    """Load the compiled maths (numba's cache) or compile it, unless the compiler is off.

    Call before a run so the compile does not land in its first period. Returns the seconds spent,
    or None when the compiler is off."""
    if not jit_enabled():
        return None
    start = time.perf_counter()
    load_kernel(notify)
    return time.perf_counter() - start


def compiled(fn):
    """The compiled form of the entry `fn` (loading or compiling the maths on first use)."""
    return load_kernel()[fn]


def sources_stamp() -> str:
    """The SHA-256 of the source files holding the marked functions (each entry's cache stamp)."""
    digest = hashlib.sha256()
    for path in sorted({inspect.getsourcefile(fn) for fn in _jitable}):
        digest.update(path.encode() + b"\0" + Path(path).read_bytes() + b"\0")
    return digest.hexdigest()


def load_kernel(notify=_stderr_line):
    """{entry: its numba dispatcher}, every entry compiled or loaded from the cache. A real compile
    calls `notify(line)` once, first."""
    global _compiled, _registered
    if _compiled is not None:
        return _compiled
    cache = configure_cache()
    for name in MODULES:
        importlib.import_module(name)
    import numba
    from numba.core import event
    from numba.extending import register_jitable

    if not _registered:
        for fn in _jitable:
            register_jitable(fn)
        _registered = True
    stamp = sources_stamp()
    announced = []

    class _Announce(event.Listener):
        def on_start(self, ev):
            if not announced:
                where = f"cached in {cache}" if cache is not None else "not cached"
                notify(f"compiling the plant kernel (first run, ~{COMPILE_SECONDS} s; {where})")
                announced.append(ev)

        def on_end(self, ev):
            pass

    out = {}
    with event.install_listener("numba:compile", _Announce()):
        for fn, (signature, example) in _entries.items():
            dispatcher = numba.njit(fn)
            if cache is not None:
                dispatcher._cache = _stamped_cache(fn, stamp)
            if signature is not None:
                dispatcher.compile(tuple(signature(numba.types)))
                dispatcher.disable_compile()
            else:
                dispatcher(*example())
            out[fn] = dispatcher
    _compiled = out
    return out


def _stamped_cache(fn, stamp):
    """numba's disk cache of `fn`, its index stamped with `stamp` instead of fn's file alone."""
    from numba.core.caching import FunctionCache, IndexDataCacheFile

    cache = FunctionCache(fn)
    cache._cache_file = IndexDataCacheFile(cache_path=cache.cache_path,
                                           filename_base=cache._impl.filename_base, source_stamp=stamp)
    return cache
