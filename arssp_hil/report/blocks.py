"""The report's document model: the blocks a report is written in, rendered to Markdown and HTML
(markdown.py, html_page.py), and the number formatting every table uses. Protocols build their report
sections from these (passed to `Protocol.report_sections`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from arssp_hil.report.answer import limits_text

__all__ = ["Bullets", "Document", "Figures", "Image", "Paragraph", "Section", "Table", "fmt", "limits_text"]


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Bullets:
    items: list[str]


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]


@dataclass(frozen=True)
class Image:
    title: str
    rel_path: str


@dataclass(frozen=True)
class Figures:
    """Images shown side by side where the page is wide enough."""

    images: list[Image]


@dataclass
class Section:
    heading: str
    blocks: list = field(default_factory=list)
    level: int = 2


@dataclass
class Document:
    title: str
    verdict: str
    reason: str
    banner: str | None
    sections: list[Section]


def fmt(value) -> str:
    """A number or other value as report text: None and a float that is not finite → '—' (the
    measurement's state says why), floats to 6 significant digits."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else "—"
    return str(value)
