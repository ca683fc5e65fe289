"""Reading a profile file within limits: what the profile loader reads before it merges and validates.

A profile file is a regular file of at most MAX_PROFILE_BYTES, parsed by a YAML loader that refuses
a key given twice in one mapping (naming the key and both lines) instead of keeping the last. The
tree read (and the tree after `--set`) is then walked once, within MAX_VALUES values however its
YAML aliases repeat them: a list of more than MAX_LIST_ITEMS items or a string of more than
MAX_STRING_CHARS characters is refused naming its path. Messages quote at most a short escaped
excerpt of the file (`text.excerpt`), never its lines.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from arssp_hil.errors import ProfileError
from arssp_hil.safe_files import read_regular_file
from arssp_hil.text import excerpt

MAX_PROFILE_BYTES = 1 << 20  # a profile is a few kB; 1 MiB is far beyond any real one
MAX_LIST_ITEMS = 10_000
MAX_STRING_CHARS = 10_000
MAX_VALUES = 200_000  # values in a whole profile, each alias counted where it is used
KEY_CHARS = 40  # the most of a key a message quotes


class _UniqueKeyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """yaml's safe loader (libyaml's parser where installed) refusing a mapping that holds a key
    twice (merge keys `<<` allowed)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the base loader says so
                    continue
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key {excerpt(key, KEY_CHARS)!r} given twice (lines {first} and {line}); "
                        "each key once", key_node.start_mark)
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


def load_yaml_file(path: Path):
    """The YAML tree of the profile file at `path` (ProfileError naming the file if refused)."""
    try:
        raw = read_regular_file(path, MAX_PROFILE_BYTES, follow_links=True)
    except OSError as exc:
        raise ProfileError([f"{excerpt(path, 200)}: cannot read it as a profile ({excerpt(exc.strerror or exc, 200)})"
                            ]) from None
    try:
        return yaml.load(raw.decode("utf-8"), Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except (yaml.YAMLError, ValueError, RecursionError) as exc:  # ValueError: not UTF-8, a bad date,
        # an integer of over 4300 digits; RecursionError: nesting too deep for the YAML composer
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ProfileError([f"{excerpt(path, 200)}: not valid YAML{where}: "
                            f"{excerpt(getattr(exc, 'problem', None) or exc, 200)}"]) from None


def check_limits(tree, where: str) -> None:
    """ProfileError naming the first list, string or whole tree of `tree` beyond its limit."""
    budget = [MAX_VALUES]
    problem = _walk(tree, "", budget)
    if problem:
        raise ProfileError([f"{where}: {problem}"])


def _walk(node, path: str, budget: list) -> str | None:
    budget[0] -= 1
    if budget[0] < 0:
        return f"more than {MAX_VALUES} values in all (YAML aliases repeating a large part?)"
    if isinstance(node, str):
        if len(node) > MAX_STRING_CHARS:
            return f"{path or 'the file'}: a string of {len(node)} characters; at most {MAX_STRING_CHARS}"
    elif isinstance(node, list):
        if len(node) > MAX_LIST_ITEMS:
            return f"{path or 'the file'}: a list of {len(node)} items; at most {MAX_LIST_ITEMS}"
        for i, item in enumerate(node):
            if problem := _walk(item, f"{path}[{i}]", budget):
                return problem
    elif isinstance(node, dict):
        for key, value in node.items():
            shown = excerpt(key, KEY_CHARS)
            if problem := _walk(value, f"{path}.{shown}" if path else shown, budget):
                return problem
    return None
