"""The compiled plant kernel's loader: whether it is on, where numba caches it, loading it.

`ARSSP_HIL_JIT=0` (or false/no/off) turns the kernel off: the Python step runs and numba is never
imported. numba's disk cache lives in a user cache directory, never inside the installed package:
`$ARSSP_HIL_NUMBA_CACHE_DIR`, else the user's own `$NUMBA_CACHE_DIR`, else
`$XDG_CACHE_HOME/arssp-hil/numba`, else `~/.cache/arssp-hil/numba`. numba reads NUMBA_CACHE_DIR
when it is imported, so `configure_cache` sets it first (`plant_kernel` calls it before importing
numba). A directory that cannot be created or written means no disk cache: one warning line, and
each process compiles the kernel again.

The first use in a process loads the kernel from the cache or compiles it (seconds); a compile says
so on stderr before it starts.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

COMPILE_SECONDS = 20   # a cold compile on a loaded 2-core host (about 5 s on an idle one)
_UNSET = object()
_cache = _UNSET        # configure_cache's answer, once per process
_kernel = None         # the plant_kernel module once loaded and warmed up


def jit_enabled() -> bool:
    """Whether a Plant uses the compiled kernel by default: unless ARSSP_HIL_JIT is 0/false/no/off."""
    return os.environ.get("ARSSP_HIL_JIT", "1").strip().lower() not in ("0", "false", "no", "off")


def cache_dir(environ=None) -> Path:
    """The directory numba's cache of the kernel belongs in, from `environ` (default os.environ)."""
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
    stderr, when that directory cannot be created or written (the kernel is then not cached)."""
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
    """Load the plant kernel (numba's cache) or compile it, unless the kernel is off.

    Call before a run so the compile does not land in its first period. Returns the seconds spent,
    or None when the kernel is off."""
    if not jit_enabled():
        return None
    start = time.perf_counter()
    load_kernel(notify)
    return time.perf_counter() - start


def load_kernel(notify=_stderr_line):
    """The plant_kernel module, its functions compiled (or loaded from the cache) and `step` run
    once on dummy arrays of the Plant's types. A real compile calls `notify(line)` once, first."""
    global _kernel
    if _kernel is not None:
        return _kernel
    cache = configure_cache()
    from numba.core import event

    announced = []

    class _Announce(event.Listener):
        def on_start(self, ev):
            if not announced:
                where = f"cached in {cache}" if cache is not None else "not cached"
                notify(f"compiling the plant kernel (first run, ~{COMPILE_SECONDS} s; {where})")
                announced.append(ev)

        def on_end(self, ev):
            pass

    with event.install_listener("numba:compile", _Announce()):
        from arssp_hil.model import plant_kernel   # compiles its eagerly typed functions (or loads them)

        plant_kernel.warm_up()
    _kernel = plant_kernel
    return _kernel
