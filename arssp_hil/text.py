"""Text from devices, users and records made safe to show: every edge that prints, logs or writes
such text (console messages, records, JUnit, Markdown, `runs` output) passes it through here.

`visible(text)` escapes every control and non-printable character as Python would write it
(`\\x1b`, `\\n`, `\\u2028`), so a terminal escape, a NUL or a line break from a device reply or a
record is shown, never acted on. `excerpt(text, limit)` is the same, cut to at most `limit`
characters of output with the cut said (`… (12345 characters)`): what an error message quotes of
a bad input.
"""

from __future__ import annotations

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
