"""Read a finished (or aborted) run directory back: record.json and the per-variant cycle CSVs.

Everything the reports show comes from here, so `arssp-hil report RUN_DIR` can re-render a run from
its files alone. Decisions where the run-directory contract is loose:

- a run is ABORTED when `finished` is null or `exit_code` is 3 (device fault / safety stop); else
  PASS when `passed` and `exit_code` is 0, else FAIL;
- a measurement's `variant` may name a variant by slug or by label; both resolve to the slug; with
  a single variant, a measurement of no variant is that variant's, else it is run-wide;
- the run's measurements are the top-level `measurements` plus any per-variant measurement not already
  listed there (same variant and name), so either convention yields each measurement exactly once;
- a variant whose CSV is missing is reported as such (no plots for it), never an error: an aborted
  run may have died before writing it. A CSV that exists but cannot be parsed is a UsageError naming
  the line; a last row cut short (killed mid-write) is left out;
- a run is CUT OFF when `finished` is null: killed (SIGKILL, power) before it closed its record. The
  record holds every variant that started and every step that completed; for pointing-accuracy the
  measurements of each axis whose β steps all completed are rebuilt from those steps
  (`Run.rebuilt`), with the limits the run recorded (`pointing_plan`);
- only files inside RUN_DIR are read: a variant's `data` that resolves outside it is a UsageError.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from arssp_hil.errors import UsageError
from arssp_hil.runtime.recorder import CYCLE_COLUMNS, read_cycles

RECORD_NAME = "record.json"


@dataclass(frozen=True)
class Measurement:
    """One recorded measurement; `variant` is the slug of the variant it belongs to, or None."""

    name: str
    value: float
    unit: str
    low: float | None
    high: float | None
    passed: bool
    variant: str | None


@dataclass(frozen=True)
class Variant:
    """One controller/decoupling combination of the run, with its protocol results."""

    label: str
    slug: str
    controller: str
    decoupling: bool | None
    measurements: list[Measurement]
    data: str | None
    loop: dict | None
    steps: list[dict] = field(default_factory=list)
    segments: list[dict] = field(default_factory=list)
    completed: bool | None = None  # None: a record from before variants said so


@dataclass(frozen=True)
class Run:
    """The parsed record of one run directory."""

    run_dir: Path
    record: dict
    variants: list[Variant]
    measurements: list[Measurement]
    rebuilt: list[Measurement] = field(default_factory=list)  # of a cut-off run, from its completed steps

    @property
    def protocol(self) -> str:
        return self.record["protocol"]

    @property
    def cut_off(self) -> bool:
        """Killed before the record was closed (no `finished`)."""
        return self.record.get("finished") is None

    @property
    def aborted(self) -> bool:
        return self.record.get("finished") is None or self.record.get("exit_code") == 3

    @property
    def verdict(self) -> str:
        """ABORTED, PASS or FAIL (see the module docstring)."""
        if self.aborted:
            return "ABORTED"
        if self.record.get("passed") and self.record.get("exit_code") == 0:
            return "PASS"
        return "FAIL"

    @property
    def faults(self) -> list[dict]:
        return list(self.record.get("faults") or [])

    def variant_measurements(self, variant: Variant) -> list[Measurement]:
        return [m for m in self.measurements if m.variant == variant.slug]

    def run_wide_measurements(self) -> list[Measurement]:
        slugs = {v.slug for v in self.variants}
        return [m for m in self.measurements if m.variant not in slugs]

    def cycles(self, variant: Variant) -> dict | None:
        """The variant's cycle data as {column: array}, or None when its CSV was never written."""
        if not variant.data:
            return None
        path = self.run_dir / variant.data
        if not path.resolve().is_relative_to(self.run_dir.resolve()):
            raise UsageError(f"{self.run_dir / RECORD_NAME}: variant {variant.slug}: data {variant.data!r} "
                             "lies outside the run directory (refused)")
        if not path.is_file():
            return None
        try:
            data = read_cycles(path)
        except (ValueError, StopIteration, OSError) as exc:
            raise UsageError(f"{path}: not a readable cycle CSV ({exc})") from exc
        missing = [c for c in CYCLE_COLUMNS if c not in data]
        if missing:
            raise UsageError(f"{path}: not a cycle CSV, missing columns {', '.join(missing)}")
        return data


def load_run(run_dir) -> Run:
    """Parse RUN_DIR/record.json; UsageError naming the path if it is not a run directory."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir}: no such run directory")
    path = run_dir / RECORD_NAME
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{path}: missing; {run_dir} is not a run directory") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: unreadable ({exc})") from exc
    if not isinstance(record, dict) or not isinstance(record.get("protocol"), str):
        raise UsageError(f"{path}: not a run record (no 'protocol')")
    variants = [_variant(path, i, v) for i, v in enumerate(_list(path, record, "variants"))]
    slug_of = {v.label: v.slug for v in variants} | {v.slug: v.slug for v in variants}
    if len(variants) == 1:
        slug_of[None] = variants[0].slug
    top = [_measurement(path, f"measurements[{i}]", m, slug_of)
           for i, m in enumerate(_list(path, record, "measurements"))]
    listed = {(m.variant, m.name) for m in top}
    extra = [m for v in variants for m in v.measurements if (m.variant, m.name) not in listed]
    rebuilt = _rebuild_pointing(record, variants) if record.get("finished") is None else []
    return Run(run_dir, record, variants, top + extra + rebuilt, rebuilt)


def _rebuild_pointing(record: dict, variants: list[Variant]) -> list[Measurement]:
    """A cut-off pointing run's measurements for each axis whose β steps all completed."""
    plan = record.get("pointing_plan")
    if record.get("protocol") != "pointing-accuracy" or not isinstance(plan, dict):
        return []
    from arssp_hil.protocols.pointing import evaluate

    out = []
    for v in variants:
        if v.measurements or v.completed:
            continue
        done = [a for a in plan.get("axes", [])
                if sum(1 for s in v.steps if s.get("axis") == a) == len(plan.get("beta_deg", []))]
        if done:
            for m in evaluate(v.steps, {"axes": done, "limits": plan.get("limits") or {}}):
                out.append(Measurement(m.name, m.value, m.unit, m.low, m.high, m.passed, v.slug))
    return out


def _list(path: Path, container: dict, key: str, where: str = "") -> list:
    value = container.get(key) or []
    if not isinstance(value, list):
        raise UsageError(f"{path}: {where}{key}: expected a list")
    return value


def _variant(path: Path, i: int, raw) -> Variant:
    where = f"variants[{i}]"
    if not isinstance(raw, dict) or "slug" not in raw:
        raise UsageError(f"{path}: {where}: expected an object with a 'slug'")
    slug = str(raw["slug"])
    measurements = [
        _measurement(path, f"{where}.measurements[{j}]", {**m, "variant": slug}, {slug: slug})
        for j, m in enumerate(_list(path, raw, "measurements", where + "."))
    ]
    return Variant(
        label=str(raw.get("label", slug)), slug=slug, controller=str(raw.get("controller", "")),
        decoupling=raw.get("decoupling"), measurements=measurements, data=raw.get("data"),
        loop=raw.get("loop"), steps=_list(path, raw, "steps", where + "."),
        segments=_list(path, raw, "segments", where + "."), completed=raw.get("completed"),
    )


def _measurement(path: Path, where: str, raw, slug_of: dict) -> Measurement:
    if not isinstance(raw, dict) or "name" not in raw:
        raise UsageError(f"{path}: {where}: expected an object with a 'name'")
    try:
        value = math.nan if raw.get("value") is None else float(raw["value"])
        low = None if raw.get("low") is None else float(raw["low"])
        high = None if raw.get("high") is None else float(raw["high"])
    except (TypeError, ValueError):
        raise UsageError(f"{path}: {where}: value/low/high must be numbers or null") from None
    variant = raw.get("variant")
    if variant is not None and not isinstance(variant, str):
        raise UsageError(f"{path}: {where}.variant: expected a variant slug or label")
    return Measurement(
        name=str(raw["name"]), value=value, unit=str(raw.get("unit", "")), low=low, high=high,
        passed=bool(raw.get("passed")), variant=slug_of.get(variant, variant),
    )
