"""Text from devices, users and records made safe to show: every edge that prints, logs or writes
such text (console messages, records, JUnit, Markdown, `runs` output) passes it through here.

`visible(text)` escapes every control and non-printable character as Python would write it
(`\\x1b`, `\\n`, `\\u2028`), so a terminal escape, a NUL or a line break from a device reply or a
record is shown, never acted on. `excerpt(text, limit)` is the same, cut to at most `limit`
characters of output with the cut said (`… (12345 characters)`): what an error message quotes of
a bad input. `markdown(text)` and `html(text)` are `visible(text)` made inert for report.md and
report.html: Markdown's metacharacters backslash-escaped and `<`, `>`, `&` written as entities;
HTML escaped by `html.escape`. Either way the text stays on one line.
"""

from __future__ import annotations

import html as _html
import re

EXCERPT_CHARS = 80  # the most of a bad input an error message quotes


def visible(text: object) -> str:
    """`text` (str() of it) with every non-printable character escaped visibly; printable text,
    non-ASCII letters included, unchanged."""
    s = str(text)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)


def excerpt(text: object, limit: int = EXCERPT_CHARS) -> str:
    """`visible(text)` cut to at most `limit` characters, the cut said with the input's length."""
    s = str(text)
    shown = visible(s[: limit + 1])
    if len(s) <= limit and len(shown) <= limit:
        return shown
    return f"{shown[: max(1, limit - 1)]}… ({len(s)} characters)"


_MD_ALWAYS = re.compile(r"([\\`*|~]|\](?=[(\[]))")  # escaped wherever they are (`]` where it closes a link)
_MD_ENTITIES = {"&": "&amp;", "<": "&lt;", ">": "&gt;"}
_MD_LINE_START = re.compile(r"^([#+=>-]|\d+[.)])")  # a heading, list, quote or rule when they open a line


def markdown(text: object, opens_line: bool = False) -> str:
    """`visible(text)` as inert Markdown text on one line: `\\ ` * | ~` backslash-escaped, `]` before
    `(` or `[` (a link's end), `_` where it could open or close emphasis (not inside a word such as
    `pitch_rms_deg`), `<` `>` `&` as entities; with `opens_line` (a paragraph's text) a first
    character that would open a heading, list, quote or rule escaped."""
    s = _MD_ALWAYS.sub(r"\\\1", visible(text))
    s = re.sub(r"(?<![0-9A-Za-z])_|_(?![0-9A-Za-z])", r"\\_", s)
    s = "".join(_MD_ENTITIES.get(c, c) for c in s)
    if not opens_line:
        return s
    return _MD_LINE_START.sub(lambda m: "\\" + m.group(0) if m.group(0)[0] in "#+=>-" else
                              m.group(0)[:-1] + "\\" + m.group(0)[-1], s)


def html(text: object) -> str:
    """`visible(text)` escaped for HTML text and attribute values (quotes included)."""
    return _html.escape(visible(text), quote=True)
