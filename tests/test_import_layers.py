"""The import graph against the layers of ARCHITECTURE.md ("Backends and the direction of imports",
its fenced `layers` block): every import of every module under arssp_hil/ and drivers/ (installed as
arssp_hil.drivers), absolute or relative, at the top or inside a function, goes to its own layer or
one below; no two packages import each other. `PENDING` holds the layer edges being removed, each
with its reason; an entry whose edge has gone fails too."""

import ast
import fnmatch
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "arssp_hil"
SOURCES = {PACKAGE: ROOT / "arssp_hil", f"{PACKAGE}.drivers": ROOT / "drivers"}
SECTION = "## Backends and the direction of imports"

PENDING: dict[tuple[str, str], str] = {}


class Layers:
    """The `layers` block: each line `name: members -> layers below`, `#` starts a comment."""

    def __init__(self, block: str):
        self.members: dict[str, str] = {}  # member pattern (dotted, under arssp_hil) -> layer
        direct: dict[str, list[str]] = {}
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            name, _, rest = line.partition(":")
            members, _, below = rest.partition("->")
            name = name.strip()
            assert name and name not in direct, f"layers block: layer {name!r} named twice or empty"
            direct[name] = below.split()
            for member in members.split():
                assert member not in self.members, f"layers block: {member} in two layers"
                self.members[member] = name
        unknown = {b for below in direct.values() for b in below} - set(direct)
        assert not unknown, f"layers block: unknown layers {sorted(unknown)}"
        self.below = {name: self._closure(name, direct) for name in direct}

    @staticmethod
    def _closure(name: str, direct: dict) -> set[str]:
        seen, todo = set(), list(direct[name])
        while todo:
            layer = todo.pop()
            if layer not in seen:
                seen.add(layer)
                todo += direct[layer]
        assert name not in seen, f"layers block: layer {name} lies below itself"
        return seen

    def layer_of(self, module: str) -> str | None:
        """The layer of the most specific member covering `module` (a module or one of its packages)."""
        parts = module.split(".")[1:]
        if not parts:
            return self.members.get("__init__")
        for k in range(len(parts), 0, -1):
            found = {layer for member, layer in self.members.items()
                     if member != "__init__" and len(member.split(".")) == k
                     and all(fnmatch.fnmatchcase(p, m) for p, m in zip(parts[:k], member.split(".")))}
            assert len(found) <= 1, f"layers block: {module} matches members of {sorted(found)}"
            if found:
                return found.pop()
        return None

    def allows(self, importer: str, imported: str) -> bool:
        return importer == imported or imported in self.below[importer]


def layers_block(text: str) -> str:
    """The fenced `layers` block of ARCHITECTURE.md's section SECTION."""
    section = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    match = re.search(r"^```layers\n(.*?)^```", section, re.M | re.S)
    assert match, f"ARCHITECTURE.md: no ```layers block under {SECTION!r}"
    return match.group(1)


def package_modules() -> dict[str, tuple[str, bool]]:
    """Every module's dotted name -> (source, is it a package's __init__)."""
    modules = {}
    for prefix, folder in SOURCES.items():
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            name = ".".join([prefix, *(parts[:-1] if is_package else parts)])
            modules[name] = (path.read_text(encoding="utf-8"), is_package)
    return modules


def import_graph(modules: dict[str, tuple[str, bool]]) -> dict[str, set[str]]:
    """module -> the package modules it imports (each resolved to the nearest module there is)."""
    def nearest(name: str) -> str:
        while name not in modules and "." in name:
            name = name.rpartition(".")[0]
        return name

    graph = {}
    for name, (source, is_package) in modules.items():
        here = name.split(".") if is_package else name.split(".")[:-1]
        targets = set()
        for node in ast.walk(ast.parse(source, filename=name)):
            if isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(here[:len(here) - node.level + 1] + ([node.module] if node.module else []))
                targets.update(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                               for alias in node.names)
        graph[name] = {nearest(t) for t in targets
                       if t == PACKAGE or t.startswith(PACKAGE + ".")} - {name}
    return graph


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def problems(modules: dict[str, tuple[str, bool]], layers: Layers, pending: dict) -> list[str]:
    """Every import against the layers, every cycle between packages, every stale PENDING entry."""
    graph = import_graph(modules)
    out = [f"{m} is in no layer of ARCHITECTURE.md's layers block" for m in graph if layers.layer_of(m) is None]
    layer_edges, kept = set(), []
    for importer, targets in sorted(graph.items()):
        for target in sorted(targets):
            a, b = layers.layer_of(importer), layers.layer_of(target)
            if a is None or b is None:
                continue
            layer_edges.add((a, b))
            if (a, b) in pending:
                continue
            kept.append((importer, target))
            if not layers.allows(a, b):
                out.append(f"{importer} → {target}: layer {a} may not import {b}")
    for (a, b), reason in pending.items():
        if (a, b) not in layer_edges:
            out.append(f"PENDING {a} → {b} ({reason}): no such import any more, remove the entry")
        elif layers.allows(a, b):
            out.append(f"PENDING {a} → {b}: allowed by the layers, remove the entry")
    out += _cycles(kept)
    return out


def _cycles(edges: list[tuple[str, str]]) -> list[str]:
    """One line per group of packages that import each other: each package edge in the group, with
    the first module edge that makes it."""
    first: dict[tuple[str, str], str] = {}
    for a, b in edges:
        if _package(a) != _package(b):
            first.setdefault((_package(a), _package(b)), f"{a} → {b}")
    reach: dict[str, set[str]] = {}
    for start in {a for a, _ in first}:
        seen, todo = set(), [b for a, b in first if a == start]
        while todo:
            package = todo.pop()
            if package not in seen:
                seen.add(package)
                todo += [b for a, b in first if a == package]
        reach[start] = seen
    groups = {frozenset({p} | {q for q in seen if p in reach.get(q, ())}) for p, seen in reach.items() if p in seen}
    return [f"import cycle between packages {', '.join(sorted(group))}: "
            + "; ".join(edge for (a, b), edge in sorted(first.items()) if a in group and b in group)
            for group in sorted(groups, key=sorted)]


@pytest.fixture(scope="module")
def layers() -> Layers:
    return Layers(layers_block((ROOT / "ARCHITECTURE.md").read_text(encoding="utf-8")))


def test_every_import_follows_the_layers_of_architecture_md(layers):
    found = problems(package_modules(), layers, PENDING)
    assert not found, "\n".join(found)


def test_the_checker_names_a_back_edge_a_cycle_and_a_stale_pending_entry(layers):
    """A fake model module importing control inside a function (relative), and control importing it."""
    fake = {
        "arssp_hil": ("AXES = ()\n", True),
        "arssp_hil.model": ("", True),
        "arssp_hil.model.fake_plant": ("import math\n\ndef law():\n    from ..control import fake_law\n"
                                       "    return fake_law\n", False),
        "arssp_hil.control": ("", True),
        "arssp_hil.control.fake_law": ("from arssp_hil import AXES\nfrom arssp_hil.model import fake_plant\n", False),
        "arssp_hil.campaign": ("", True),
        "arssp_hil.campaign.cli": ("from arssp_hil.cli import main\n", False),
        "arssp_hil.cli": ("from arssp_hil.campaign import cli\n", False),
    }
    assert problems(fake, layers, {("sim", "runtime"): "a reason"}) == [
        "arssp_hil.model.fake_plant → arssp_hil.control.fake_law: layer model may not import control",
        "PENDING sim → runtime (a reason): no such import any more, remove the entry",
        "import cycle between packages arssp_hil.campaign, arssp_hil.cli: "
        "arssp_hil.campaign.cli → arssp_hil.cli; arssp_hil.cli → arssp_hil.campaign.cli",
        "import cycle between packages arssp_hil.control, arssp_hil.model: "
        "arssp_hil.control.fake_law → arssp_hil.model.fake_plant; "
        "arssp_hil.model.fake_plant → arssp_hil.control.fake_law",
    ]
    assert layers.layer_of("arssp_hil.campaign.cli") == "cli" and layers.layer_of("arssp_hil.drivers.can_bench") == "drivers"
