"""The run record (`record.json`, SPEC §7): rewritten atomically as each variant and step completes, at the
end and on abort."""

from __future__ import annotations

import json
import math
import os
from datetime import datetime, timezone
from pathlib import Path

from arssp_hil.errors import storage_error


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")


def _clean(value):
    """JSON-safe copy: non-finite floats become null, numpy scalars become Python numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_record(run_dir: Path, record: dict) -> Path:
    """Write record.json atomically (temp file + rename), so a reader never sees half a record.
    A write the disk refuses is a StorageError naming the record; the temp file is removed."""
    path = Path(run_dir) / "record.json"
    tmp = path.with_suffix(".json.tmp")
    text = json.dumps(_clean(record), indent=2) + "\n"
    try:
        with tmp.open("w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise storage_error(path, exc, "cannot write the run record") from None
    return path

