"""report.md: the Document as GitHub-flavoured Markdown (figures linked by relative path).

Every text of the document (run directory name, DUT, operator, station, device identities, fault
messages as well as the report's own words) passes through `text.markdown`: one line, inert."""

from __future__ import annotations

from arssp_hil.report.blocks import Bullets, Document, Figures, Image, Paragraph, Table
from arssp_hil.text import markdown as md


def to_markdown(doc: Document) -> str:
    lines = [f"# {md(doc.title)}", ""]
    if doc.banner:
        lines += [f"> **{md(doc.banner)}**", ""]
    lines += [f"**Verdict: {md(doc.verdict)}** — {md(doc.reason)}", ""]
    for section in doc.sections:
        lines += ["#" * section.level + " " + md(section.heading), ""]
        for block in section.blocks:
            lines += _block(block) + [""]
    return "\n".join(lines).rstrip("\n") + "\n"


def _block(block) -> list[str]:
    if isinstance(block, Paragraph):
        return [md(block.text, opens_line=True)]
    if isinstance(block, Bullets):
        return [f"- {md(item)}" for item in block.items]
    if isinstance(block, Table):
        rows = [[md(c) for c in block.header], ["---"] * len(block.header)] + [[md(c) for c in r] for r in block.rows]
        return ["| " + " | ".join(row) + " |" for row in rows]
    if isinstance(block, Image):
        return [f"![{md(block.title)}]({block.rel_path})"]
    if isinstance(block, Figures):
        return [line for image in block.images for line in _block(image) + [""]][:-1]
    raise TypeError(f"unknown report block {type(block).__name__}")
