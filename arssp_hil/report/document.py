"""The report's content as a document (blocks.py), written once and rendered to Markdown and HTML.

Both renderers walk the same `Document`, so report.md and report.html say the same things. Nothing
here depends on the time of rendering, so re-rendering a run gives an identical report.md. The
protocol's own sections (`Protocol.report_sections`) follow the measurements.
"""

from __future__ import annotations

from arssp_hil.protocols.registry import for_record
from arssp_hil.report import answer, blocks
from arssp_hil.report.blocks import Bullets, Document, Figures, Image, Paragraph, Section, Table, fmt
from arssp_hil.report.plots import TIMING_KEYS, main_plots, timing_rows
from arssp_hil.report.figure_files import Plot
from arssp_hil.report.record import Run
from arssp_hil.runtime.record import Calibration, Measurement, RunRecord, Software, Station, VariantRecord


def build_document(run: Run, cycles: dict[str, dict | None], plots: list[Plot]) -> Document:
    """Everything the report says about `run`, in order: the answer first (the verdict's reason, the
    measurements that decided it or a compare run's off→on table, the main figure), then the
    details, the run's facts and instruments last."""
    protocol = for_record(run.protocol)
    main = main_plots(plots, protocol.main_figures)
    sections = [_result(run, main)]
    sections += _measurements(run, cycles)
    sections += protocol.report_sections(run, blocks)
    if run.record.notes:
        sections.append(Section("Notes", [Bullets(list(run.record.notes))]))
    sections.append(_faults(run))
    sections.append(_loop(run))
    others = [p for p in plots if p not in main]
    if others:
        sections.append(Section("Figures", [Image(p.title, p.rel_path) for p in others]))
    sections += [_facts(run), _instruments(run.record)]
    return Document(
        title=f"arssp-hil {run.protocol} — {run.run_dir.name}",
        verdict=run.verdict,
        reason=verdict_reason(run),
        banner=_banner(run, cycles),
        sections=sections,
    )


def counted_measurements(run: Run) -> list[Measurement]:
    """The measurements the verdict counts: all but those of a variant that does not count (a
    compare run's baseline)."""
    counts = {v.slug: v.counts for v in run.variants}
    return [m for m in run.measurements if counts.get(m.variant, True)]


def verdict_reason(run: Run) -> str:
    """The verdict's one-line reason (`answer.reason`)."""
    labels = {v.slug: v.label for v in run.variants}
    first = run.faults[0] if run.faults else None
    fault = f"{first.kind}: {first.message}" if first else None
    many = len(run.variants) > 1
    return answer.reason(run.verdict, counted_measurements(run), fault,
                         (lambda m: labels.get(m.variant, m.variant)) if many else None)


def _compare_pair(run: Run) -> tuple[VariantRecord, VariantRecord] | None:
    """A compare run's (baseline, counted) variants, else None."""
    if run.record.decoupling != "compare" or len(run.variants) != 2:
        return None
    return run.variants[0], run.variants[1]


def _result(run: Run, main: list[Plot]) -> Section:
    """The first screen: the deciding measurements (or the off→on table) and the main figures."""
    blocks: list = []
    pair = _compare_pair(run)
    if pair is not None:
        off, on = pair
        rows = answer.compare_rows(run.variant_measurements(off), run.variant_measurements(on))
        blocks.append(Paragraph(f"{off.label} → {on.label}; the verdict judges {on.label}."))
        blocks.append(Table(answer.COMPARE_HEADER, rows) if rows else Paragraph("No measurements recorded."))
        others = [m for m in run.run_wide_measurements() if m.name not in run.reported_apart]
        if others:
            blocks.append(_deciding_table(run, others, all_rows=True))
    else:
        counted = counted_measurements(run)
        shown = answer.deciding(counted)
        if shown or counted:
            blocks.append(_deciding_table(run, shown or counted))  # none with limits: all, as reported
        else:
            blocks.append(Paragraph("No measurements recorded."))
    expired = [c for c in run.record.calibration if c.expired]
    if expired:
        blocks.append(Paragraph(_expired_text(expired)))
    if main:
        blocks.append(Figures([Image(p.title, p.rel_path) for p in main]))
    return Section("Result", blocks)


def _deciding_table(run: Run, ms: list[Measurement], all_rows: bool = False) -> Table:
    labels = {v.slug: v.label for v in run.variants}
    with_variant = len({m.variant for m in ms}) > 1
    header = ["measurement"] + (["variant"] if with_variant else []) + ["value", "unit", "limits", "verdict"]
    rows = [[m.name] + ([fmt(labels.get(m.variant, m.variant))] if with_variant else [])
            + [answer.fmt_number(m.value), m.unit, limits_text(m), answer.state(m)] for m in ms]
    return Table(header, rows)


limits_text = answer.limits_text


def _banner(run: Run, cycles: dict[str, dict | None]) -> str | None:
    if not run.aborted:
        return None
    rec = run.record
    if run.cut_off:
        found = "; ".join(_cut_off_variant(run, v, cycles.get(v.slug)) for v in run.variants)
        text = (f"ABORTED: this run did not finish (exit code {fmt(rec.exit_code)}): it was cut off "
                "(killed or power lost before it closed its record); rebuilt from its files: "
                f"{found or 'no variant had started'}.")
        if run.rebuilt:
            text += f" Rebuilt from the completed steps: {', '.join(m.name for m in run.rebuilt)}."
    else:
        text = (f"ABORTED: this run was stopped (exit code {fmt(rec.exit_code)}); "
                "the results below are only what was recorded before it stopped.")
    if run.faults:
        first = run.faults[0]
        text += f" First fault: {first.kind}: {first.message}"
    return text


def _cut_off_variant(run: Run, variant: VariantRecord, data: dict | None) -> str:
    n = 0 if data is None else len(data["t_s"])
    text = f"{variant.label}: {n} cycles recorded"
    if n:
        text += f" (t up to {fmt(float(data['t_s'][-1]))} s)"
    text += for_record(run.protocol).completed_text(run.record, variant)
    if variant.completed:
        text += " (variant finished)"
    return text


TRUTH = {  # what the cycle CSV's truth columns (base angles, boresight) hold, by backend
    "bare": "the plant model in this process: base angles and boresight recorded",
    "virtual": "the simulated plant in this process: base angles and boresight recorded",
    "external": "none: the devices are in another process or the rig, so the truth columns are empty "
                "and the boresight is known from the autocollimator alone",
}


def _facts(run: Run) -> Section:
    rec = run.record
    rows = [[key, fmt(None if getattr(rec, key) == "" else getattr(rec, key))] for key in
            ("protocol", "profile", "controller", "decoupling", "pacing", "backend", "seed", "started")]
    rows.append(["finished", rec.finished or "— (did not finish)"])
    rows.append(["verdict", f"{run.verdict} (exit code {fmt(rec.exit_code)})"])
    rows.append(["CAN log", fmt(rec.can_log)])
    rows.append(["simulated truth", TRUTH.get(rec.backend, "—")])
    rows.append(["controller model", fmt(rec.controller_model)])
    rows += [["device under test", fmt(rec.dut)], ["operator", fmt(rec.operator)],
             ["station", _station_text(rec.station)], ["software", _software_text(rec.software)],
             ["profile file", f"{rec.profile_file} (sha256 {rec.profile_sha256})" if rec.profile_file else "—"]]
    return Section("Run", [Table(["field", "value"], rows)])


def _station_text(station: Station | None) -> str:
    if station is None:
        return "—"
    return station.id + (f", {station.location}" if station.location else "")


def _software_text(sw: Software | None) -> str:
    """`arssp-hil 0.1.0, commit abc123… (uncommitted changes), Python 3.11.7, python-can 4.6.1, …`."""
    if sw is None:
        return "—"
    text = f"arssp-hil {sw.version}"
    if sw.git is not None:
        text += f", commit {sw.git.commit[:12]}" + (" (uncommitted changes)" if sw.git.dirty else "")
    libs = ", ".join(f"{k} {v}" for k, v in sw.libraries.items() if v)
    return f"{text}, Python {sw.python}" + (f", {libs}" if libs else "")


IDENTITY_FIELDS = ("maker", "model", "device_name", "vendor_id", "product_code", "revision",
                   "hardware_revision", "serial", "firmware", "software_version")


def _identity_text(identity: dict) -> str:
    if "error" in identity:
        return f"no identity: {identity['error']}"
    return ", ".join(f"{key} {identity[key]}" for key in IDENTITY_FIELDS if identity.get(key) is not None)


def _instruments(rec: RunRecord) -> Section:
    """Each device as it identified itself at start-up (the first variant that read them), and the
    profile's calibration due dates."""
    devices = next((v.devices for v in rec.variants if v.devices), {})
    due = {c.instrument: c for c in rec.calibration}
    rows = []
    for group in ("amplifiers", "sensor_boards"):
        for axis, identity in (devices.get(group) or {}).items():
            name = f"{group.replace('_', ' ')[:-1]} {axis}"
            rows.append([name, _identity_text(identity), _due_text(due.get(group))])
    for name in ("turntable", "autocollimator"):
        if name in devices:
            rows.append([name, _identity_text(devices[name]), _due_text(due.get(name))])
    if not rows:
        return Section("Instruments", [Paragraph("No device identities recorded.")])
    blocks = [Table(["device", "identity", "calibration due"], rows)]
    expired = [c for c in due.values() if c.expired]
    if expired:
        blocks.append(Paragraph(_expired_text(expired)))
    return Section("Instruments", blocks)


def _expired_text(expired: list[Calibration]) -> str:
    return "WARNING: " + "; ".join(f"{c.instrument} calibration expired (due {c.due}, run on {c.checked})"
                                   for c in expired)


def _due_text(state: Calibration | None) -> str:
    if state is None:
        return "—"
    return f"{state.due} (EXPIRED)" if state.expired else state.due


def _measurement_table(measurements: list[Measurement]) -> Table:
    return Table(["measurement", "value", "unit", "limits", "verdict"],
                 [[m.name, fmt(m.value), m.unit, limits_text(m), answer.state(m)] for m in measurements])


def _data_line(variant: VariantRecord, data: dict | None) -> Paragraph:
    if not variant.data:
        return Paragraph("Cycle data: none recorded.")
    if data is None:
        return Paragraph(f"Cycle data: {variant.data} is missing.")
    n = len(data["t_s"])
    if n == 0:
        return Paragraph(f"Cycle data: {variant.data}, no cycles recorded.")
    return Paragraph(f"Cycle data: {variant.data}, {n} cycles, t = {fmt(float(data['t_s'][0]))}"
                     f" … {fmt(float(data['t_s'][-1]))} s.")


def _measurements(run: Run, cycles: dict[str, dict | None]) -> list[Section]:
    sections = [Section("Measurements")]
    for variant in run.variants:
        blocks = [_data_line(variant, cycles.get(variant.slug))]
        ms = run.variant_measurements(variant)
        blocks.append(_measurement_table(ms) if ms else Paragraph("No measurements recorded."))
        sections.append(Section(variant.label, blocks, level=3))
    run_wide = [m for m in run.run_wide_measurements() if m.name not in run.reported_apart]
    if run_wide:
        heading = "Across variants" if run.variants else "Run"
        sections.append(Section(heading, [_measurement_table(run_wide)], level=3))
    if not run.measurements and not run.variants:  # else each variant says so
        sections[0].blocks.append(Paragraph("No measurements recorded."))
    return sections


def _faults(run: Run) -> Section:
    if not run.faults:
        return Section("Faults", [Paragraph("No faults recorded.")])
    labels = {v.slug: v.label for v in run.variants}
    rows = [[fmt(f.t_s), fmt(labels.get(f.variant, f.variant)), f.kind, f.message]
            for f in run.faults]
    return Section("Faults", [Table(["t (s)", "variant", "kind", "message"], rows)])


def _us(value) -> str:
    return "—" if value is None else f"{1e6 * float(value):.1f}"


def _loop(run: Run) -> Section:
    loops = [("run", run.record.loop)] + [(v.label, v.loop) for v in run.variants]
    rows = [[label, "—" if loop.period_s is None else f"{1e3 * loop.period_s:g}",
             fmt(loop.cycles), fmt(loop.deadline_misses)]
            + [_us(getattr(loop, key)) for key, _ in TIMING_KEYS]
            for label, loop in loops if loop is not None]
    if not rows:
        return Section("Loop timing", [Paragraph("No loop timing recorded.")])
    blocks = [Table(["", "period (ms)", "cycles", "deadline misses",
                     "jitter p50 (µs)", "jitter p99 (µs)", "jitter max (µs)"], rows)]
    if not timing_rows(run):
        why = " (lockstep pacing runs on virtual time, so there is no wall-clock jitter)" \
            if run.record.pacing == "lockstep" else ""
        blocks.append(Paragraph(f"No jitter figures recorded{why}."))
    return Section("Loop timing", blocks)
