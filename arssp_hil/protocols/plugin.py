"""The protocol plug-in interface: one `Protocol` subclass per bench protocol, registered as an entry
point of the group `arssp_hil.protocols` (`arssp_hil/plugins.py`) whose name is the protocol's name
and whose object is an instance of it.

A protocol declares what `run --help` says of it, its profile section (`protocols.<name>`: the schema
fragment in the profile package's vocabulary, the section's defaults, its cross-field checks), the
measurements it may record (name patterns over `{axis}` and `{hz}`, with units), how it plans and runs
its variants, its record extension (`record_type`, `variant_type`: runtime/record.py) and its part of
the report (sections, figures, the figures it leads with). Everything but `run_variant` has a
default: a protocol that needs no more leaves it.

The report parts are built from the blocks and figure helpers the report passes in (`blocks`:
report/blocks.py, `figures`: report/figure_files.py), so a protocol never imports the report.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import ClassVar

from arssp_hil.profile.vocabulary import AnyMap, Vec, join_path
from arssp_hil.protocols.variants import plan_variants
from arssp_hil.runtime.record import Measurement, RunRecord, VariantRecord

LIMITS = AnyMap(Vec(2, ordered=True))  # a section's `limits`: measurement name → [low, high]
MAX_DURATION_S = 3600.0  # a protocol's simulated time: an hour is 3.6 M cycles, far beyond any test
FREQUENCY = r"\d+(?:\.\d+)?(?:e[+-]?\d+)?"  # `{hz}` in a name: the frequency as Python's `{:g}` writes it
AXES_MEASURED = ("pitch", "roll")  # the axes a per-axis measurement names, unless a protocol says others


@dataclass(frozen=True)
class JudgedCase:
    """A testcase of the protocol's own in junit.xml: classname `<protocol>.<group>`, named by its
    measurement; a failed measurement is a <failure> of `failure_type` when it `counts`, else <skipped>
    saying `why_not_counted`, its message led by `what`, its text `detail`."""

    group: str
    measurement: Measurement
    counts: bool
    what: str
    detail: str
    failure_type: str
    why_not_counted: str = "reported; not counted"


class Protocol:
    """A bench protocol (see the module docstring); class attributes declare, methods act."""

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""  # one line: what it does
    bench_time: ClassVar[str] = ""  # on the sim profile, one variant (e.g. "27 s", "3 × 2 s")
    listed: ClassVar[int] = 100  # the place in listings; equal places by name
    uses_instruments: ClassVar[bool] = True  # the turntable and autocollimator

    schema: ClassVar[dict] = {}  # the `protocols.<name>` section's schema (profile vocabulary)
    defaults: ClassVar[dict | None] = None  # the section a profile without one gets; None: required

    measurements: ClassVar[tuple] = ()  # (name pattern, unit)
    band_limits: ClassVar[tuple] = ()  # quantities limited per frequency band: (pattern, unit)
    higher_is_better: ClassVar[tuple] = ()  # patterns; every other measurement: lower is better
    axes: ClassVar[tuple] = AXES_MEASURED  # what `{axis}` stands for

    record_type: ClassVar[type] = RunRecord
    variant_type: ClassVar[type] = VariantRecord
    main_figures: ClassVar[tuple] = ()  # figure file names the report leads with, in preference

    # --- the measurement catalog ---

    def declares(self, name: str) -> bool:
        """Whether this protocol may record a measurement called `name`."""
        return self._matches(p for p, _ in self.measurements)(name)

    def declares_band_limit(self, name: str) -> bool:
        """Whether `name` is a quantity this protocol takes limits on per frequency band."""
        return self._matches(p for p, _ in self.band_limits)(name)

    def is_higher_better(self, name: str) -> bool:
        """Whether a larger value of `name` is better (an attenuation); else it is an error, a time or an
        overshoot."""
        return self._matches(self.higher_is_better)(name)

    def measurement_names(self) -> str:
        """The declared patterns, for a message."""
        return ", ".join(pattern for pattern, _ in self.measurements)

    def first_measurement(self) -> str:
        """The first declared measurement, on pitch where it measures pitch (a campaign's default metric)."""
        axis = AXES_MEASURED[0] if AXES_MEASURED[0] in self.axes else self.axes[0]
        return self.measurements[0][0].replace("{axis}", axis)

    def _matches(self, patterns):
        axes_re = "|".join(self.axes)
        regexes = [re.escape(p).replace(re.escape("{axis}"), f"(?:{axes_re})").replace(re.escape("{hz}"), FREQUENCY)
                   for p in patterns]
        return lambda name: any(re.fullmatch(r, name) for r in regexes)

    # --- the profile ---

    def check_section(self, section: dict, problems: list[str]) -> None:
        """Rules between the fields of a schema-valid `protocols.<name>` section the schema cannot
        express, one message each appended to `problems`; by default every `limits` key is a declared
        measurement."""
        limits = section.get("limits")
        if isinstance(limits, dict):
            for key in limits:
                if not self.declares(key):
                    problems.append(f"{join_path(f'protocols.{self.name}.limits', key)}: {self.name} measures no "
                                    f"such quantity; it measures {self.measurement_names()} "
                                    f"(axis: {' or '.join(self.axes)})")

    def preflight(self, data: dict) -> None:
        """Refusals (UsageError) against the profile `data` before the run directory exists."""

    # --- the run ---

    def plan(self, opts):
        """The `decoupling` value the record states and the variants to run (variants.py)."""
        return plan_variants(opts)

    def record_facts(self, opts, record: RunRecord) -> None:
        """Run-wide facts written into the record before the first variant."""

    def run_variant(self, opts, variant, progress, stop, result: VariantRecord) -> None:
        """Run one variant; its measurements go to `result.measurements`."""
        raise NotImplementedError

    def analyse(self, opts, record: RunRecord, progress, stop) -> None:
        """Once every variant completed: run-wide work that may add measurements that count."""

    def summarize(self, record: RunRecord) -> None:
        """At the end of a run that completed: notes for the record."""

    def console_lines(self, record: RunRecord) -> list[str]:
        """Lines the console prints after the measurement tables."""
        return []

    # --- the report ---

    def rebuild(self, record: RunRecord) -> list[Measurement]:
        """A cut-off run's measurements rebuilt from what completed (each with its variant's slug)."""
        return []

    def completed_text(self, record: RunRecord, variant: VariantRecord) -> str:
        """What of a cut-off variant completed, as `, …` after its cycles (e.g. `, 3 of 22 β steps
        completed`)."""
        return ""

    def reported_apart(self, record: RunRecord) -> set[str]:
        """Names of run-wide measurements this protocol's own sections report (not listed twice)."""
        return set()

    def judged_cases(self, record: RunRecord) -> list[JudgedCase]:
        """junit.xml's testcases besides the measurements (those `reported_apart`)."""
        return []

    def report_sections(self, run, blocks) -> list:
        """The report's sections after the measurements (`blocks.Section`, …)."""
        return []

    def plots(self, run, with_data, out, figures) -> list:
        """Figures written into `out` (`figures.save`), for the variants `with_data` [(variant, cycles)]."""
        return []
