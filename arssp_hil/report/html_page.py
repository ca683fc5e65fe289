"""report.html: the Document as one self-contained page (inline CSS, PNGs as base64 data: URIs).

Every text of the document passes through `text.html` (control characters shown, HTML escaped)."""

from __future__ import annotations

import base64
from pathlib import Path

from arssp_hil.report.blocks import Bullets, Document, Figures, Image, Paragraph, Table
from arssp_hil.text import html as escape

CSS = """
body { font-family: system-ui, sans-serif; max-width: 72em; margin: 1em auto; padding: 0 1em;
       color: #222; line-height: 1.35; }
h1 { font-size: 1.35em; margin: 0.3em 0; } h2 { font-size: 1.2em; margin: 1em 0 0.3em; }
h3 { font-size: 1.05em; margin: 0.8em 0 0.3em; }
.answer { font-size: 1.1em; margin: 0.4em 0; }
table { border-collapse: collapse; margin: 0.4em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.1em 0.5em; text-align: left; vertical-align: top; }
td.bad { color: #c62828; font-weight: bold; } td.good { color: #2e7d32; }
th { background: #f2f2f2; }
.verdict { display: inline-block; padding: 0.2em 0.8em; font-weight: bold; color: #fff; }
.PASS { background: #2e7d32; } .FAIL { background: #c62828; } .ABORTED { background: #6a1b9a; }
.banner { border-left: 0.4em solid #6a1b9a; background: #f3e5f5; padding: 0.5em 1em; font-weight: bold; }
figure { margin: 1em 0; } img { max-width: 100%; } figcaption { color: #555; font-size: 0.9em; }
.figures { display: flex; flex-wrap: wrap; gap: 1em; } .figures figure { flex: 1 1 30em; margin: 0.5em 0; }
"""


def to_html(doc: Document, run_dir: Path) -> str:
    """The page; figures are read from `run_dir` and embedded."""
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             f"<title>{escape(doc.title)}</title>", f"<style>{CSS}</style>", "</head>", "<body>",
             f"<h1>{escape(doc.title)}</h1>"]
    if doc.banner:
        parts.append(f'<p class="banner">{escape(doc.banner)}</p>')
    parts.append(f'<p class="answer">Verdict: <span class="verdict {escape(doc.verdict)}">{escape(doc.verdict)}</span> '
                 f'{escape(doc.reason)}</p>')
    for section in doc.sections:
        parts.append(f"<h{section.level}>{escape(section.heading)}</h{section.level}>")
        parts += [_block(block, run_dir) for block in section.blocks]
    parts += ["</body>", "</html>"]
    return "\n".join(parts) + "\n"


BAD, GOOD = {"FAIL", "NO", "did not settle", "no value"}, {"PASS"}  # verdict cells, coloured


def _cell(text: str) -> str:
    kind = " class=\"bad\"" if text in BAD else " class=\"good\"" if text in GOOD else ""
    return f"<td{kind}>{escape(text)}</td>"


def _block(block, run_dir: Path) -> str:
    if isinstance(block, Paragraph):
        return f"<p>{escape(block.text)}</p>"
    if isinstance(block, Bullets):
        return "<ul>" + "".join(f"<li>{escape(i)}</li>" for i in block.items) + "</ul>"
    if isinstance(block, Table):
        head = "".join(f"<th>{escape(c)}</th>" for c in block.header)
        body = "".join("<tr>" + "".join(_cell(c) for c in row) + "</tr>" for row in block.rows)
        return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    if isinstance(block, Image):
        data = base64.b64encode((run_dir / block.rel_path).read_bytes()).decode("ascii")
        return (f'<figure><img alt="{escape(block.title)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{escape(block.title)} ({escape(block.rel_path)})</figcaption></figure>")
    if isinstance(block, Figures):
        return '<div class="figures">' + "".join(_block(image, run_dir) for image in block.images) + "</div>"
    raise TypeError(f"unknown report block {type(block).__name__}")
