"""Hostile inputs at the bench's edges: random profiles (the sim profile's tree with values replaced by
hostile ones, keys added or dropped, `extends:` and `results_db:` aimed at files of someone else's)
through `profiles validate` / `profiles show`, and random device replies (control characters, terminal
escapes, NUL, overlong and malformed lines) into the turntable's and the autocollimator's parsers.
Never a traceback or an exception other than the bench's own, no file outside the test's directories
touched, no secret and no raw control character in what is printed, raised or returned (hypothesis,
derandomized)."""

from __future__ import annotations

import contextlib
import copy
import io
import os
import tempfile
from collections import deque
from pathlib import Path
from unittest import mock

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arssp_hil.cli import main
from arssp_hil.drivers import serial_autocollimator, serial_turntable
from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.drivers.serial_turntable import TurntableDriver
from arssp_hil.errors import BenchError
from arssp_hil.profile import load_profile
from test_fuzz_autocollimator import ScriptedPort as StreamPort
from test_fuzz_profile import _paths
from test_fuzz_turntable import CALLS, TABLE
from test_fuzz_turntable import ScriptedPort as ReplyPort

FUZZ = settings(max_examples=60, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
SIM = load_profile("sim").data
PATHS = sorted(_paths(SIM))
SECRET = "s3cr3t-PW"
VICTIM_TEXT = "root:VICTIM-LINE:0:0\n"

control_text = st.text(st.one_of(st.characters(max_codepoint=0x9F),
                                 st.sampled_from("\x1b\x00\x07\u2028\u202e\ufffe\x85")), max_size=40)
escapes = st.sampled_from(["\x1b]0;owned\x07", "\x1b[2J", "\x01\x02", "a\rb", "x\n# heading", "\x00", "\u202e"])
leaf = st.one_of(
    control_text, escapes, st.integers(-(2**70), 2**70), st.floats(), st.booleans(), st.none(),
    st.integers(1, 20_000).map(lambda n: "x" * n),
    st.just(f"postgresql://user:{SECRET}@127.0.0.1:99999/db"), st.just(f"postgresql://u:{SECRET}@[::1/db"),
)
hostile_value = st.recursive(leaf, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                          st.dictionaries(control_text, inner, max_size=3)),
                             max_leaves=8)


def _parent(tree: dict, path: str) -> dict | None:
    """The mapping holding `path`'s last key, or None where the tree has none."""
    node = tree
    for key in path.split(".")[:-1]:
        node = node.get(key) if isinstance(node, dict) else None
    return node if isinstance(node, dict) else None


def _set(tree: dict, path: str, value) -> None:
    if (node := _parent(tree, path)) is not None:
        node[path.rsplit(".", 1)[-1]] = value


def _drop(tree: dict, path: str) -> None:
    if (node := _parent(tree, path)) is not None:
        node.pop(path.rsplit(".", 1)[-1], None)


def raw_controls(text: str) -> list[str]:
    return sorted({c for c in text if not c.isprintable() and c != "\n"})


def tree_state(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, None if p.is_dir() else p.read_bytes())
            for p in folder.rglob("*")}


@FUZZ
@given(edits=st.lists(st.tuples(st.sampled_from(PATHS), hostile_value), max_size=4),
       dropped=st.lists(st.sampled_from(PATHS), max_size=2),
       added=st.dictionaries(control_text, hostile_value, max_size=2),
       aim=st.sampled_from(["none", "extends", "results_db", "both"]),
       duplicate=st.booleans())
def test_a_hostile_profile_is_valid_or_named_escaped_and_touches_nothing(edits, dropped, added, aim, duplicate):
    with tempfile.TemporaryDirectory() as tmp:
        top = Path(tmp)
        victim, cwd = top / "victim", top / "cwd"
        victim.mkdir()
        cwd.mkdir()
        (victim / "shadow").write_text(VICTIM_TEXT)
        (victim / "index.sqlite").write_bytes(b"not a database")
        tree = copy.deepcopy(SIM)
        for path, value in edits:
            _set(tree, path, value)
        for path in dropped:
            _drop(tree, path)
        tree.update(added)
        if aim in ("extends", "both"):
            tree["extends"] = str(victim / "shadow")
        if aim in ("results_db", "both"):
            tree["results_db"] = f"postgresql://user:{SECRET}@{victim}/db"
        text = yaml.safe_dump(tree, allow_unicode=True, sort_keys=False)
        if duplicate:
            text += "seed: 1\nseed: 2\n"
        profile = cwd / "p.yaml"
        profile.write_text(text, encoding="utf-8")
        before_victim, before_cwd = tree_state(victim), tree_state(cwd)
        out, err, here = io.StringIO(), io.StringIO(), os.getcwd()
        os.chdir(cwd)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                codes = [main(["profiles", "validate", str(profile)]), main(["profiles", "show", str(profile)])]
        finally:
            os.chdir(here)
        printed = out.getvalue() + err.getvalue()
        assert "Traceback" not in printed, printed[-2000:]
        assert codes[0] in (0, 2) and codes[1] == codes[0], printed[-2000:]
        assert not raw_controls(err.getvalue()), (raw_controls(err.getvalue()), err.getvalue()[:500])
        assert not raw_controls(out.getvalue()), out.getvalue()[:500]
        assert SECRET not in printed and "VICTIM-LINE" not in printed
        assert all(len(line) <= 2000 for line in err.getvalue().splitlines())
        assert tree_state(victim) == before_victim and tree_state(cwd) == before_cwd


def _device_text(value) -> str:
    """Every string a driver handed back (an identity, a mode), joined."""
    if isinstance(value, dict):
        return " ".join(f"{k} {_device_text(v)}" for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return " ".join(_device_text(v) for v in value)
    return value if isinstance(value, str) else ""


def _checked_call(call):
    """`call()`'s result, or the bench's error it raised; anything else fails the test. What comes back
    or is said holds no raw control character."""
    try:
        result = call()
    except BenchError as exc:
        assert not raw_controls(str(exc)), repr(str(exc))
        return exc
    assert not raw_controls(_device_text(result)), repr(result)
    return result


reply_line = st.one_of(
    st.builds(lambda code, msg: f"ERR {code},{msg}", st.integers(-5, 999), st.one_of(control_text, escapes)),
    st.builds(lambda a, b: f"{a}{b}", st.sampled_from([TABLE.ok, "OPEN", "CLOSED", *TABLE.modes, "12.5", "1,2,3,4"]),
              st.one_of(control_text, escapes)),
    control_text, escapes,
)
device_reply = st.one_of(reply_line.map(lambda t: t.encode("utf-8", "surrogatepass") + b"\n"),
                         st.binary(max_size=2 * TABLE.max_line_bytes), st.just(b""))


@pytest.fixture(scope="module")
def turntable():
    port = ReplyPort()
    with mock.patch.object(serial_turntable, "open_port", lambda *args, **kwargs: port):
        driver = TurntableDriver("/dev/fuzz-turntable", timeout_s=0.05, retries=1, table=TABLE)
    return port, driver


@settings(FUZZ, max_examples=150)
@given(call=st.sampled_from(sorted(CALLS)), replies=st.lists(device_reply, min_size=1, max_size=3))
def test_a_hostile_turntable_reply_is_a_reading_or_the_benchs_error_shown_escaped(turntable, call, replies):
    port, driver = turntable
    port.replies = deque(replies)
    port._input.clear()
    _checked_call(lambda: CALLS[call](driver))


class InfoPort(StreamPort):
    """The autocollimator's port: a command written makes the next scripted reply arrive."""

    def __init__(self):
        super().__init__()
        self.replies = deque()

    def write(self, data):
        if self.replies:
            self.feed([self.replies.popleft()])
        return len(data)


@pytest.fixture(scope="module")
def autocollimator():
    port = InfoPort()
    with mock.patch.object(serial_autocollimator, "open_port", lambda *args, **kwargs: port):
        driver = AutocollimatorDriver("/dev/fuzz-autocollimator", timeout_s=0.1)
    yield port, driver
    driver.close()


info_line = st.builds(lambda *fields: "INFO " + ",".join(fields),
                      *[st.one_of(st.sampled_from(["ELCOMAT-3000", "SN123", "1.2", "300", "10"]), control_text,
                                  escapes)] * 5)


@settings(FUZZ, max_examples=100)
@given(before=st.lists(st.one_of(reply_line, info_line), max_size=3), info=st.one_of(info_line, reply_line))
def test_a_hostile_autocollimator_line_is_read_refused_or_counted_and_shown_escaped(autocollimator, before, info):
    port, driver = autocollimator
    port.feed([(line + "\r\n").encode("utf-8", "surrogatepass") for line in before])
    assert port.wait_idle(driver._thread) and driver._thread.is_alive()
    port.replies = deque([(info + "\r\n").encode("utf-8", "surrogatepass")])
    _checked_call(driver.identify)
    _checked_call(driver.latest)
    _checked_call(driver.status)
    assert driver._thread.is_alive()
