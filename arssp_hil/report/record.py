"""Read a finished (or aborted) run directory back: record.json and the per-variant cycle CSVs.

Everything the reports show comes from here, so `arssp-hil report RUN_DIR` can re-render a run from
its files alone. The record is parsed and checked by the runtime's own serializer
(`runtime/record_json.py`: `read_record`, a UsageError naming the file and the field when malformed).
What the report decides on top:

- a run is ABORTED when `finished` is null or `exit_code` is 3 (device fault / safety stop); else
  PASS when `passed` and `exit_code` is 0, else FAIL;
- a measurement's `variant` may name a variant by slug or by label (schema 0 records wrote labels);
  both resolve to the slug; with a single variant, a measurement of no variant is that variant's,
  else it is run-wide;
- the run's measurements are the top-level `measurements` plus any per-variant measurement not already
  listed there (same variant and name), so either convention yields each measurement exactly once;
- a variant whose CSV is missing is reported as such (no plots for it), never an error: an aborted
  run may have died before writing it. A CSV that exists but cannot be parsed is a UsageError naming
  the line; a last row cut short (killed mid-write) is left out;
- a run is CUT OFF when `finished` is null: killed (SIGKILL, power) before it closed its record. The
  record holds every variant that started and every step that completed; the protocol rebuilds what
  measurements it can from the completed steps (`Protocol.rebuild`, `Run.rebuilt`: pointing-accuracy
  each axis whose β steps all completed, isolation each axis whose frequency points all did);
- only files inside RUN_DIR are read: a variant's `data` that resolves outside it is a UsageError.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from arssp_hil.errors import UsageError
from arssp_hil.protocols.registry import for_record
from arssp_hil.runtime.record import Fault, Measurement, RunRecord, VariantRecord
from arssp_hil.runtime.record_json import RECORD_NAME, read_record
from arssp_hil.runtime.recorder import CYCLE_COLUMNS, read_cycles


@dataclass(frozen=True)
class Run:
    """The parsed record of one run directory; `measurements` each carry their variant's slug (None:
    run-wide)."""

    run_dir: Path
    record: RunRecord
    measurements: list[Measurement]
    rebuilt: list[Measurement] = field(default_factory=list)  # of a cut-off run, from its completed steps

    @property
    def protocol(self) -> str:
        return self.record.protocol

    @property
    def variants(self) -> list[VariantRecord]:
        return self.record.variants

    @property
    def cut_off(self) -> bool:
        return self.record.cut_off

    @property
    def aborted(self) -> bool:
        return self.record.finished is None or self.record.exit_code == 3

    @property
    def verdict(self) -> str:
        """ABORTED, PASS or FAIL (see the module docstring)."""
        if self.aborted:
            return "ABORTED"
        if self.record.passed and self.record.exit_code == 0:
            return "PASS"
        return "FAIL"

    @property
    def faults(self) -> list[Fault]:
        return list(self.record.faults)

    def variant_measurements(self, variant: VariantRecord) -> list[Measurement]:
        return [m for m in self.measurements if m.variant == variant.slug]

    def run_wide_measurements(self) -> list[Measurement]:
        slugs = {v.slug for v in self.variants}
        return [m for m in self.measurements if m.variant not in slugs]

    @property
    def reported_apart(self) -> set[str]:
        """The names of the run-wide measurements the protocol's own sections report (paper-sim's
        claims), not listed twice."""
        return for_record(self.protocol).reported_apart(self.record)

    def cycles(self, variant: VariantRecord) -> dict | None:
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
    """Parse RUN_DIR/record.json; UsageError naming the path (and the field) if it is not a run."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir}: no such run directory")
    record = read_record(run_dir)
    variants = record.variants
    slug_of = {v.label: v.slug for v in variants} | {v.slug: v.slug for v in variants}
    if len(variants) == 1:
        slug_of[None] = variants[0].slug
    top = [replace(m, variant=slug_of.get(m.variant, m.variant)) for m in record.measurements]
    listed = {(m.variant, m.name) for m in top}
    extra = [replace(m, variant=v.slug) for v in variants for m in v.measurements
             if (v.slug, m.name) not in listed]
    rebuilt = for_record(record.protocol).rebuild(record) if record.cut_off else []
    return Run(run_dir, record, top + extra + rebuilt, rebuilt)
