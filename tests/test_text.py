"""`arssp_hil.text`: control characters shown, never passed on; excerpts bounded."""

from arssp_hil.text import excerpt, visible


def test_visible_escapes_controls_and_keeps_printable_text():
    assert visible("ERR 5,\x1b]0;x\x07\x1b[2J\x01") == "ERR 5,\\x1b]0;x\\x07\\x1b[2J\\x01"
    assert visible("a\nb\tc\x00") == "a\\nb\\tc\\x00"
    assert visible("θ = 5° ″") == "θ = 5° ″"
    assert visible("line\u2028sep") == "line\\u2028sep"
    assert visible(12) == "12"


def test_excerpt_is_bounded_and_says_the_length():
    assert excerpt("short") == "short"
    long = "x" * 10_000
    out = excerpt(long)
    assert len(out) < 120 and out.endswith("(10000 characters)")
    assert excerpt("\x1b" * 50, limit=20).startswith("\\x1b")
    assert len(excerpt("\x1b" * 50, limit=20).split("…")[0]) <= 20


def test_markdown_is_inert_and_one_line():
    from arssp_hil.text import html, markdown

    assert markdown("<script>x</script>") == "&lt;script&gt;x&lt;/script&gt;"
    assert markdown("a\n# b") == "a\\\\n# b"  # the newline shown: no heading can start
    assert markdown("*a* `b` |c| ~d~ [e](f)") == "\\*a\\* \\`b\\` \\|c\\| \\~d\\~ [e\\](f)"
    assert markdown("pitch_rms_deg _x_") == "pitch_rms_deg \\_x\\_"  # inside a word `_` is no emphasis
    assert markdown("# h", opens_line=True) == "\\# h" and markdown("1. x", opens_line=True) == "1\\. x"
    assert markdown("# h") == "# h"  # inside a line nothing opens a heading
    assert html("<b>\"&\x1b") == "&lt;b&gt;&quot;&amp;\\x1b"
