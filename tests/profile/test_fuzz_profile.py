"""Fuzzing the profile loader: random YAML text, random trees and mutations of the sim profile give
a valid Profile or a ProfileError whose problems each start with the path of what is wrong, never
another exception and never a hang (hypothesis, derandomized)."""

import copy
import re
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arssp_hil.errors import ProfileError
from arssp_hil.profile import Profile, load_profile, schema, validate

import hang_guard

CALL_S = 20.0  # bound on one load or validate; reaching it means a hang
FUZZ = settings(max_examples=300, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
LOADS = settings(FUZZ, max_examples=120)  # each example parses the sim profile's YAML
SIM = load_profile("sim").data


def bounded(call):
    return hang_guard.bounded(call, CALL_S, "the profile loader")


def outcome(call):
    """`call()`'s Profile/None, or the problems of its ProfileError (checked to be well formed)."""
    try:
        return bounded(call)
    except ProfileError as exc:
        assert exc.problems and all(isinstance(p, str) for p in exc.problems)
        for problem in exc.problems:
            path, sep, message = problem.partition(": ")
            assert sep and path.strip() and message.strip(), problem
        return exc.problems


def _paths(tree, prefix=""):
    """Every dotted path of a mapping tree (mappings only, as profile paths are written)."""
    for key, value in tree.items():
        path = f"{prefix}.{key}" if prefix else str(key)
        yield path
        if isinstance(value, dict):
            yield from _paths(value, path)


SCHEMA = schema()
SCHEMA_WORDS = sorted({p.rsplit(".", 1)[-1] for p in _paths(SCHEMA)} | {"roll", "pitch", "azimuth"})
key = st.one_of(st.sampled_from(SCHEMA_WORDS), st.from_regex(r"[A-Za-z_][A-Za-z0-9_-]{0,8}", fullmatch=True))
edge = st.sampled_from([10**400, -(10**400), 2**63, float("nan"), float("inf"), -0.0, 0, -1, "", "1", [], {}])
scalar = st.one_of(st.none(), st.booleans(), st.integers(), edge, st.floats(), st.text(max_size=12),
                   st.sampled_from(["sim", "virtual", "pid", "8N1"]))
tree_value = st.recursive(scalar, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                          st.dictionaries(key, inner, max_size=5)),
                          max_leaves=30)


@FUZZ
@given(st.dictionaries(key, tree_value, max_size=8))
@pytest.mark.slow
def test_validate_on_any_tree_is_silent_or_names_each_problem_by_its_path(tree):
    problems = outcome(lambda: validate(tree))
    if problems is None:
        return
    top = {str(k) for k in tree} | set(SCHEMA)
    for problem in problems:
        assert re.split(r"[.\[:]", problem, maxsplit=1)[0] in top, problem


def _pick_path(data, tree):
    """A hypothesis-chosen path (list of keys) into the mapping part of `tree`."""
    path, node = [], tree
    while True:
        path.append(data.draw(st.sampled_from(sorted(node, key=str))))
        node = node[path[-1]]
        if not isinstance(node, dict) or not node or data.draw(st.integers(0, 4)) == 0:  # mostly to a leaf
            return path


def _mutate(data, tree):
    """Delete, retype or rename one key of `tree` in place; the dotted path of the parent."""
    path = _pick_path(data, tree)
    parent = tree
    for k in path[:-1]:
        parent = parent[k]
    last = path[-1]
    action = data.draw(st.sampled_from(["delete", "retype", "rename"]))
    if action == "delete":
        del parent[last]
    elif action == "retype":
        parent[last] = data.draw(st.one_of(edge, scalar, tree_value))
    else:  # a key renamed to `extends` is not a misnamed key but another profile to load: not a rename
        parent[data.draw(key.filter(lambda k: k not in parent and k != "extends"))] = parent.pop(last)
    return ".".join(map(str, path[:-1]))


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory(prefix="fuzz-profile-") as name:
        yield Path(name)


@LOADS
@given(data=st.data(), mutations=st.integers(1, 3))
@pytest.mark.slow
def test_a_mutated_sim_profile_loads_or_names_only_what_was_changed(folder, data, mutations):
    tree = copy.deepcopy(SIM)
    parents = [_mutate(data, tree) for _ in range(mutations)]
    problems = outcome(lambda: validate(tree))
    path = folder / "mutated.yaml"
    path.write_text(yaml.safe_dump(tree, sort_keys=False), encoding="utf-8")
    loaded = outcome(lambda: load_profile(str(path)))
    if problems is None:
        assert isinstance(loaded, Profile)
        return
    assert loaded == problems  # the file says the same as the tree it was written from
    for problem in problems:
        assert any(parent == "" or problem.startswith(parent) for parent in parents), (parents, problem)


yaml_piece = st.one_of(
    st.sampled_from(["extends: sim", "extends: nope", "extends: [sim]", "extends: fuzz", "name: x",
                     "backend: virtual", "sample_time_s: 0.001", "sample_time_s: .nan", "plant:", "  substeps: 3",
                     "  substeps: 1" + "0" * 400, "  substeps: " + "9" * 5000, "name: 2001-13-45",
                     "name: 2001-12-14t21:59:43.10-99:00", "- a", "-", "? x", "&a [*a]", "*a", "<<: *a",
                     "x: &a {b: 1}", "y: *a", "!!python/object:os.system", "!!binary ~~", "%YAML 1.1", "---",
                     "...", "a: b: c", "{", "[", "'", '"', "\t", "  ", "#", ":", "[" * 2000 + "]" * 2000,
                     "x: " + "{a: " * 1000 + "1" + "}" * 1000, "x: " + "[" * 400 + "]" * 400, "faults: [{}]",
                     "axes: {pitch: {limits_deg: [1, 0]}}"]),
    st.text(max_size=30),
)


@FUZZ
@given(text=st.one_of(st.lists(yaml_piece, max_size=8).map("\n".join).map(str.encode),
                      st.binary(max_size=200)))
@pytest.mark.slow
def test_any_file_text_loads_or_gives_a_profile_error(folder, text):
    (folder / "fuzz.yaml").write_text("name: fuzz\nbackend: virtual\n")
    path = folder / "text.yaml"
    path.write_bytes(text.replace(b"extends: fuzz", f"extends: {folder / 'fuzz.yaml'}".encode()))
    loaded = outcome(lambda: load_profile(str(path)))
    assert isinstance(loaded, (Profile, list))


@LOADS
@given(st.lists(st.one_of(st.builds(lambda k, v: f"{k}={v}", st.sampled_from(sorted(p for p in _paths(SIM))),
                                    yaml_piece), st.text(max_size=20)), max_size=4))
@pytest.mark.slow
def test_any_set_override_loads_or_gives_a_profile_error(assignments):
    loaded = outcome(lambda: load_profile("sim", assignments))
    assert isinstance(loaded, (Profile, list))


def test_an_alias_bomb_is_refused_without_expanding_it(folder):
    """Nine levels of ten aliases each: 10⁹ leaves if anything walked or printed it in full."""
    text = 'extends: sim\nx0: &x0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    for level in range(1, 9):
        text += f"x{level}: &x{level} [" + ", ".join([f"*x{level - 1}"] * 10) + "]\n"
    text += "sample_time_s: *x8\nfaults: *x8\n"
    path = folder / "bomb.yaml"
    path.write_text(text)
    problems = outcome(lambda: load_profile(str(path)))
    assert problems == [f"{path}: more than 200000 values in all (YAML aliases repeating a large part?)"]
