"""Render a run directory into its reports (SPEC §7) from its recorded files alone.

`render(run_dir)` reads RUN_DIR/record.json and the cycle CSVs it names (never in-memory state) and
writes RUN_DIR/plots/*.png, report.md, report.html and junit.xml, overwriting earlier ones. See
docs/reports.md for what each report holds.
"""

from __future__ import annotations

from pathlib import Path

from arssp_hil.errors import UsageError
from arssp_hil.report.document import build_document
from arssp_hil.report.html_page import to_html
from arssp_hil.report.junit import to_junit
from arssp_hil.report.markdown import to_markdown
from arssp_hil.report.plots import render_plots
from arssp_hil.report.record import load_run
from arssp_hil.safe_files import replace_bytes

__all__ = ["render"]


def render(run_dir: Path) -> list[Path]:
    """Write the reports of RUN_DIR; returns the paths written (plots first, then md, html, junit).

    Raises UsageError naming the path if RUN_DIR is not a readable run directory.
    """
    run = load_run(run_dir)
    cycles = {v.slug: run.cycles(v) for v in run.variants}
    try:
        plots = render_plots(run, cycles)
    except OSError as exc:
        where = exc.filename or run.run_dir / "plots"
        raise UsageError(f"{where}: cannot write the plots ({exc.strerror or exc})") from None
    doc = build_document(run, cycles, plots)
    outputs = {
        "report.md": to_markdown(doc).encode("utf-8"),
        "report.html": to_html(doc, run.run_dir).encode("utf-8"),
        "junit.xml": to_junit(run),
    }
    written = [run.run_dir / p.rel_path for p in plots]
    for name, content in outputs.items():
        path = run.run_dir / name
        try:
            replace_bytes(path, content)  # a fresh file renamed over it: never written through a link
        except OSError as exc:
            raise UsageError(f"{path}: cannot write the report ({exc.strerror})") from exc
        written.append(path)
    return written
