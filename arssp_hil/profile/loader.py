"""Bench profiles: find, read, merge and override the YAML files of `bench_profiles/`, then validate.

A profile may start with `extends: NAME` and then carries only what differs from that profile; the
merged tree, with every `--set KEY=VALUE` applied, is validated as a whole (rules.py) and comes back
as a `Profile`. A mistake raises one `ProfileError` naming each, never a traceback.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import yaml

from arssp_hil.errors import ProfileError
from arssp_hil.profile import protocol_sections
from arssp_hil.profile.rules import validate
from arssp_hil.profile.schema import schema
from arssp_hil.profile.vocabulary import show_value
from arssp_hil.profile_limits import check_limits, load_yaml_file
from arssp_hil.text import excerpt

DEFAULT_PROFILE = "sim"
_FLOAT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)[eE][+-]?\d+")  # exponent forms YAML 1.1 leaves as strings


@dataclass
class Profile:
    """A validated bench profile: `name`, where it came from, and the merged tree `data`."""

    name: str
    source: str
    data: dict


def builtin_names() -> list[str]:
    """Names of the profiles shipped in `arssp_hil.bench_profiles`."""
    folder = resources.files("arssp_hil.bench_profiles")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def builtin_path(name: str) -> Path:
    return Path(str(resources.files("arssp_hil.bench_profiles").joinpath(f"{name}.yaml")))


def _read(name_or_path: str, chain: tuple = ()) -> dict:
    """Read one profile file (by built-in name or path) and resolve its `extends` chain; `chain`
    holds (file, name as written) of the files that extend this one, for a loop's message."""
    path = Path(name_or_path)
    if name_or_path in builtin_names():
        path = builtin_path(name_or_path)
    elif not (path.suffix in (".yaml", ".yml") or path.exists()):
        known = ", ".join(builtin_names())
        raise ProfileError([f"profile {excerpt(name_or_path)!r}: no such built-in profile or file; built-in: {known}"])
    if not path.is_file():
        what = "not a regular file" if path.exists() else "file not found"
        raise ProfileError([f"profile {excerpt(name_or_path)!r}: {what}"])
    chain = chain + ((_identity(path), name_or_path),)
    tree = load_yaml_file(path)
    if not isinstance(tree, dict):
        raise ProfileError([f"{excerpt(path, 200)}: expected a mapping at the top level"])
    known = schema()
    if tree and not any(isinstance(key, str) and key in known for key in tree):
        raise ProfileError([f"{excerpt(path, 200)}: not a bench profile (none of its {len(tree)} top-level keys "
                            "is a profile key: name, backend, plant, …)"])
    check_limits(tree, excerpt(path, 200))
    parent = tree.get("extends")
    if parent is None:
        return tree
    if not isinstance(parent, str):
        raise ProfileError([f"extends: expected a profile name, got {show_value(parent)}"])
    parent = _beside(path, parent)
    parent_path = builtin_path(parent) if parent in builtin_names() else Path(parent)
    if any(identity == _identity(parent_path) for identity, _ in chain):
        names = " extends ".join(excerpt(name) for _, name in chain + ((None, parent),))
        raise ProfileError([f"extends: {names} (a loop)"])
    base = _read(parent, chain)
    return merge(base, tree)


def _identity(path: Path) -> str:
    """One name per file however it is reached (relative, through links)."""
    try:
        return str(path.resolve())
    except (OSError, RuntimeError):
        return str(path)


def _beside(path: Path, parent: str) -> str:
    """`extends: PARENT` of the file at `path`: a built-in name, an absolute path, or a path relative
    to that file's directory, else to the working directory."""
    if parent in builtin_names() or Path(parent).is_absolute():
        return parent
    beside = path.parent / parent
    return str(beside) if beside.exists() or not Path(parent).exists() else parent


def merge(base: dict, over: dict) -> dict:
    """Deep-merge `over` onto a copy of `base`: mappings merge key by key, everything else replaces."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def apply_overrides(tree: dict, assignments) -> dict:
    """Apply `--set KEY=VALUE` assignments (dotted keys, YAML values) to a copy of `tree`."""
    out = copy.deepcopy(tree)
    problems = []
    for text in assignments:
        key, sep, raw = text.partition("=")
        if not sep or not key.strip():
            problems.append(f"--set {excerpt(text)!r}: expected KEY=VALUE, e.g. axes.pitch.voltage_limit_V=12")
            continue
        try:
            value = yaml_value(raw) if raw.strip() else ""
        except (yaml.YAMLError, ValueError, RecursionError):  # as in _read
            value = raw
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        node[parts[-1]] = value
    if problems:
        raise ProfileError(problems)
    return out


def yaml_value(text: str):
    """The YAML value a command-line `text` means: yaml.safe_load, with an exponent YAML 1.1 leaves
    as a string (2e-5, no dot) read as the number a user means, alone or as a list's item."""
    value = yaml.safe_load(text)
    if isinstance(value, list):
        return [_exponent_float(v) for v in value]
    return _exponent_float(value)


def _exponent_float(value):
    if isinstance(value, str) and _FLOAT.fullmatch(value.strip()):
        return float(value)
    return value


def load_profile(name_or_path: str | None = None, overrides=()) -> Profile:
    """Load a built-in profile by name or a YAML file by path, give it the default section of each
    protocol it has none for (`protocol_sections.with_defaults`), apply overrides, validate."""
    name_or_path = name_or_path or DEFAULT_PROFILE
    tree = apply_overrides(protocol_sections.with_defaults(_read(name_or_path)), overrides)
    if overrides:
        check_limits(tree, "the profile with --set applied")
    validate(tree)
    return Profile(name=tree["name"], source=name_or_path, data=tree)
