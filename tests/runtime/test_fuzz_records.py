"""Fuzzing the record reader and the index: a good record with up to four fields replaced by hostile
JSON values (whole numbers beyond int64 or of thousands of digits, non-finite numbers, deep nesting,
strings with control characters, NUL, unpaired surrogates, long strings, wrong types), in a run
directory whose name may hold control characters, next to a good record; indexed with `runs index`
(SQLite), listed, and read as the report reads it. Never a traceback, exit 0 or 1 with the good run
indexed, nothing written but the index, no raw control character in what is printed or in junit.xml;
a record whose only oddity is control characters in its text is read and indexed (hypothesis,
derandomized)."""

import contextlib
import io
import json
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arssp_hil.cli import main
from arssp_hil.errors import UsageError
from arssp_hil.report.junit import to_junit
from arssp_hil.report.record import load_run
from arssp_hil.protocols.pointing_record import PointingPlan, PointingRecord, PointingVariant
from arssp_hil.runtime import record as rec
from arssp_hil.runtime import record_json
from test_results_db import make_run

FUZZ = settings(max_examples=30, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
HOLE = "\ue000{}\ue000"  # where a hostile fragment goes in the record's text (a JSON string)


def current_record() -> dict:
    """A schema-current record as the runner writes it: one variant, one measurement, one fault."""
    m = rec.Measurement("pitch_rms_error_arcsec", 1.0, "arcsec", None, 10.0, "pid-decoupling-off")
    variant = rec.VariantRecord(label="pid", slug="pid-decoupling-off", controller="pid", decoupling=False,
                                completed=True, measurements=[m], cycles_recorded=100,
                                amplifier_modes={"pitch": "cst"}, devices={"amplifiers": {"pitch": {"serial": "1"}}})
    record = rec.RunRecord(protocol="pointing-accuracy", controller="pid", decoupling="off", pacing="lockstep",
                           backend="virtual", seed=1, started="2026-01-01T00:00:00Z",
                           finished="2026-01-01T00:01:00Z", exit_code=3, measurements=[m], variants=[variant],
                           faults=[rec.Fault(0.5, "pid-decoupling-off", "CommandRefused", "ERR 5")],
                           dut="SN-1", operator="op", station=rec.Station("bench-1"))
    return json.loads(record_json.to_json(record))


def legacy_record() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        return json.loads((make_run(Path(tmp), "r", "2026-01-01T00:00:00Z", 1.0, dut="SN-1") / "record.json")
                          .read_text())


def cut_off_pointing_record() -> dict:
    """A pointing-accuracy record killed after its steps: `report` rebuilds its measurements from them."""
    step = {"axis": "pitch", "beta_deg": 0.0, "error_arcsec": 1.0, "spread_arcsec": 0.1, "samples": 10,
            "invalid_samples": 0, "dynamic_rms_arcsec": 1.0, "dynamic_peak_arcsec": 2.0, "dynamic_samples": 5,
            "holding_arcsec": 0.5, "estimate_drift_arcsec": 0.1}
    record = PointingRecord(protocol="pointing-accuracy", started="2026-01-01T00:00:00Z",
                            pointing_plan=PointingPlan(["pitch"], [0.0, 10.0], {"pitch_pointing_rms_arcsec": (None, 5.0)}),
                            variants=[PointingVariant(label="v", slug="v", steps=[step, {**step, "beta_deg": 10.0}])])
    return json.loads(record_json.to_json(record))


BASES = {"current": current_record(), "legacy": legacy_record(), "cut-off pointing": cut_off_pointing_record()}
PATHS = ["seed", "dut", "operator", "protocol", "controller", "pacing", "exit_code", "started", "passed",
         "profile", "notes", "faults", "station", "measurements.0.name", "measurements.0.value",
         "measurements.0.unit", "measurements.0.high", "variants.0.slug", "variants.0.label",
         "variants.0.cycles_recorded", "variants.0.devices", "variants.0.amplifier_modes",
         "variants.0.amplifier_end_states", "variants.0.turntable_end_state", "variants.0.data", "unknown_key",
         "faults.0.message", "faults.0.kind", "variants.0.measurements.0.name", "variants.0.devices.amplifiers",
         "variants.0.devices.amplifiers.pitch.serial", "station.id", "variants.0.steps.0.error_arcsec",
         "variants.0.steps.1.dynamic_peak_arcsec", "variants.0.steps.0.axis", "variants.0.steps.1.dynamic_samples",
         "pointing_plan.beta_deg", "pointing_plan.beta_deg.1", "pointing_plan.limits", "pointing_plan.axes.0"]


def _parent(record: dict, path: str):
    """The object or list holding `path`'s last key, or None where `record` has no such parent."""
    node = record
    for key in path.split(".")[:-1]:
        try:
            node = node[int(key)] if isinstance(node, list) else node[key]
        except (KeyError, IndexError, TypeError, ValueError):
            return None
    return node if isinstance(node, (dict, list)) else None


hostile_text = st.text(st.one_of(st.characters(max_codepoint=0x9F), st.sampled_from("\x1b\x00\u2028\ufffe\u202e")),
                       max_size=40)
fragment = st.recursive(
    st.one_of(
        st.integers(-(2**70), 2**70).map(str),
        st.integers(19, 6000).map(lambda n: "9" * n),
        st.sampled_from(["1e400", "-1e400", "NaN", "Infinity", "-Infinity", "true", "null", "{}", "[]", "0",
                         '"\\ud800"', '"\\udfff x"', '"\\u0000"', '"\\u001b]0;owned\\u0007\\u001b[2J"',
                         '"SN\\n# heading\\r\\u0001"', '"\\u202e\\u2028\\u0085"']),
        st.floats(allow_nan=False, allow_infinity=False).map(repr),
        st.integers(1, 100_000).map(lambda n: "[" * n + "]" * n),
        st.integers(1, 300).map(lambda n: "x" * n).map(json.dumps),
        hostile_text.map(json.dumps),
    ),
    lambda inner: st.one_of(st.lists(inner, max_size=3).map(lambda xs: "[" + ",".join(xs) + "]"),
                            st.lists(st.tuples(hostile_text.map(json.dumps), inner), max_size=3)
                            .map(lambda kv: "{" + ",".join(f"{k}:{v}" for k, v in kv) + "}")),
    max_leaves=6)


def hostile(base: dict, edits: list) -> str:
    """`base`'s JSON text with the value at each (path, text) of `edits` (dotted, list indices as
    numbers) replaced by the JSON text `text`; a path whose parent an earlier edit replaced is left out."""
    record = json.loads(json.dumps(base))
    for i, (path, _) in enumerate(edits):
        node, last = _parent(record, path), path.rsplit(".", 1)[-1]
        if node is not None:
            node[int(last) if isinstance(node, list) else last] = HOLE.format(i)
    out = json.dumps(record, ensure_ascii=False)
    for i, (_, text) in enumerate(edits):
        out = out.replace(json.dumps(HOLE.format(i), ensure_ascii=False), text, 1)
    return out


def assert_shown_safely(text: str) -> None:
    raw = sorted({c for c in text if not c.isprintable() and c != "\n"})
    assert not raw, f"raw control characters {raw!r} in {text[:300]!r}"


def files_under(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


names = st.one_of(st.sampled_from(["bad", "x\nfake-run", "\x1b[2Jbad\x07", "a\rb", "\u202ebad", "\x85"]),
                  hostile_text.filter(lambda s: s and "/" not in s and "\x00" not in s and s not in (".", "..", "good")))
STRING_PATHS = ["dut", "operator", "controller", "faults.0.message", "faults.0.kind", "variants.0.label",
                "variants.0.devices.amplifiers.pitch.serial", "variants.0.amplifier_modes.pitch", "notes.0",
                "station.id"]


@FUZZ
@given(base=st.sampled_from(sorted(BASES)), edits=st.lists(st.tuples(st.sampled_from(PATHS), fragment),
                                                            min_size=1, max_size=4), name=names)
def test_a_hostile_record_is_indexed_or_named_and_never_crashes(base, edits, name):
    index_and_read(hostile(BASES[base], edits), name)


@settings(FUZZ, max_examples=20)
@given(texts=st.lists(st.tuples(st.sampled_from(STRING_PATHS), hostile_text), min_size=1, max_size=5), name=names)
def test_control_characters_in_a_records_text_are_shown_escaped(texts, name):
    """Strings with control characters are a valid record: indexed (unless NUL or, escaped, longer than
    their column), read, and shown escaped in `runs list` and junit.xml."""
    record = {**BASES["current"], "notes": ["n"]}
    code, run, err = index_and_read(hostile(record, [(path, json.dumps(text)) for path, text in texts]), name)
    if not any("\x00" in text for _, text in texts):
        assert run is not None
        assert code == 0 or "characters, the index holds at most" in err


def index_and_read(text: str, name: str):
    """Index a run directory `name` holding `text` as its record next to a good one, list the index,
    read the record as the report does and write its junit.xml; check what the module docstring says.
    Returns the exit code of `runs index`, the run read (None: refused) and what was printed on stderr."""
    with tempfile.TemporaryDirectory() as tmp:
        top = Path(tmp)
        root, cwd = top / "runs", top / "cwd"
        make_run(root, "good", "2026-01-01T00:00:00Z", 1.0)
        bad = root / name
        bad.mkdir()
        (bad / "record.json").write_text(text, encoding="utf-8")
        cwd.mkdir()
        before = files_under(top)
        out, err, here = io.StringIO(), io.StringIO(), os.getcwd()
        os.chdir(cwd)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["runs", "index", str(root), "--db", str(top / "index.sqlite")])
                listed = main(["runs", "list", "--db", str(top / "index.sqlite")])
        finally:
            os.chdir(here)
        assert "Traceback" not in err.getvalue(), err.getvalue()
        assert code in (0, 1) and listed == 0, err.getvalue()
        assert ("indexed 2 runs" if code == 0 else "indexed 1 runs") in out.getvalue()
        assert (code == 1) == ("bad record: " in err.getvalue())
        assert_shown_safely(out.getvalue() + err.getvalue())
        assert files_under(top) - before == {"index.sqlite"}
        try:
            run = load_run(bad)
        except UsageError as exc:
            assert_shown_safely(str(exc))
            return code, None, err.getvalue()
        junit = to_junit(run).decode("utf-8")
        ET.fromstring(junit)
        assert_shown_safely(junit)
        return code, run, err.getvalue()
