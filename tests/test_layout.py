"""The package's layout: data flows one way, and no module imports one that imports it back.

Every import of every module is read with ``ast``: module level, inside functions and in
``if TYPE_CHECKING:`` blocks alike (a type-only import that closes a cycle is a cycle a reader
meets all the same), and an import of ``a.b.c`` from outside
package ``a.b`` also counts as an import of ``a.b``, whose ``__init__`` runs first. The stages, each
importing only from its own and earlier ones::

    base (errors, _validate, _json, _digits, _version, modes, _cache, _build)
      -> model -> symbolic -> lmi -> controllers, loop, synthesis -> analysis, tuning, limits
      -> spectral, selection -> ccode -> cli -> api

Nothing outside ``cli`` imports from it: the commands are a shell over the stages, and the API
(``api``, ``results``) reads the stages directly. The rooms (each subpackage, the base modules as one,
each other top-level module its own) import one another without a cycle, and each folder holds at most
:data:`MAX_MODULES` modules.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = "lqrdob_casadi"
ROOT = Path(__file__).resolve().parents[1] / PKG
STAGES = [
    ("errors", "_validate", "_json", "_digits", "_version", "modes", "_cache", "_build"),
    ("model",),
    ("symbolic",),
    ("lmi",),
    ("controllers", "loop", "synthesis"),
    ("analysis", "tuning", "limits"),
    ("spectral", "selection"),
    ("ccode",),
    ("cli",),
    ("api", "results", ""),  # "" is the package's own __init__: the public API
]
MAX_LINES = 400
MAX_MODULES = 12  # a room a reader can hold in mind: its modules, not counting __init__


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


MODULES = _modules()


def _imports(tree: ast.AST):
    """The import nodes of ``tree``, wherever they are (``if TYPE_CHECKING:`` bodies included)."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node


def _owner(name: str) -> str:
    """The module of ``MODULES`` that a dotted name lies in (``a.b.c`` -> ``a.b`` if ``c`` is a name)."""
    while name not in MODULES and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


def _edges() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {}
    for mod, path in MODULES.items():
        here = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        found: set[str] = set()
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = ".".join(here[: len(here) - node.level + 1] + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
            else:
                targets = [a.name for a in node.names]
            for t in targets:
                if not t.startswith(PKG):
                    continue
                t = _owner(t)
                found.add(t)
                # Importing a.b.c runs a.b's __init__ first: an edge to every enclosing package not ours.
                parts = t.split(".")
                for k in range(2, len(parts)):
                    pkg = ".".join(parts[:k])
                    if not mod.startswith(pkg + ".") and mod != pkg:
                        found.add(pkg)
        found.discard(mod)
        edges[mod] = found
    return edges


EDGES = _edges()


def _stage(mod: str) -> int:
    rest = mod[len(PKG) :].lstrip(".")
    top = rest.split(".", 1)[0]
    for i, names in enumerate(STAGES):
        if top in names:
            return i
    raise AssertionError(f"{mod}: no stage for its top-level name {top!r}; add it to STAGES")


def test_every_module_has_a_stage():
    for mod in MODULES:
        _stage(mod)


def test_no_import_from_a_later_stage():
    bad = [
        f"{m} (stage {_stage(m)}) imports {t} (stage {_stage(t)})"
        for m, ts in sorted(EDGES.items())
        for t in sorted(ts)
        if _stage(t) > _stage(m)
    ]
    assert not bad, "imports against the flow:\n" + "\n".join(bad)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of ``edges``: each of more than one module is a cycle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return cycles


def test_no_import_cycle():
    cycles = _cycles(EDGES)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_check_finds_a_cycle_through_three_modules():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_the_reader_sees_a_lazy_import_and_a_type_checking_one():
    """The test can fail: an import inside a function and a type-only one are edges too."""
    src = "def f():\n    from .b import x\nif TYPE_CHECKING:\n    from .c import y\n"
    names = [n for n in _imports(ast.parse(src)) if isinstance(n, ast.ImportFrom)]
    assert sorted(n.module for n in names) == ["b", "c"]


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_modules_are_small_enough_to_read_in_one_sitting(mod):
    n = len(MODULES[mod].read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{mod} has {n} lines (at most {MAX_LINES})"


def test_the_module_map_names_every_module():
    """docs/layout.md, the one-line-a-module map, names every module of the package."""
    text = (ROOT.parent / "docs" / "layout.md").read_text(encoding="utf-8")
    missing = [
        p.relative_to(ROOT.parent).as_posix()
        for p in ROOT.rglob("*.py")
        if p.parent.name != "presets" and f"`{p.relative_to(ROOT.parent).as_posix()}`" not in text
    ]
    assert not missing, f"docs/layout.md does not list {missing}"


def test_nothing_outside_cli_imports_cli():
    """The API and the stages borrow nothing from the commands (JSON documents, what runs): the CLI
    imports them from the stage they belong to."""
    cli = f"{PKG}.cli"
    bad = [
        f"{m} imports {t}"
        for m, ts in sorted(EDGES.items())
        if not (m == cli or m.startswith(cli + "."))
        for t in sorted(ts)
        if t == cli or t.startswith(cli + ".")
    ]
    assert not bad, "imports of the CLI from outside it:\n" + "\n".join(bad)


def _room(mod: str) -> str:
    """A module's room: its subpackage (``design``), ``base`` for the base modules, else its own name."""
    top = mod[len(PKG) :].lstrip(".").split(".", 1)[0]
    return "base" if top in STAGES[0] else (top or "__init__")


def _room_edges(edges: dict[str, set[str]]) -> dict[str, set[str]]:
    rooms: dict[str, set[str]] = {}
    for m, ts in edges.items():
        rooms.setdefault(_room(m), set()).update(_room(t) for t in ts)
    for r, ts in rooms.items():
        ts.discard(r)
    return rooms


def test_the_rooms_import_one_another_without_a_cycle():
    cycles = _cycles(_room_edges(EDGES))
    assert not cycles, "room cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def _folders() -> dict[str, list[str]]:
    """Each folder of the package and the modules in it (``__init__`` and the presets' data aside)."""
    out: dict[str, list[str]] = {}
    for p in ROOT.rglob("*.py"):
        if p.name != "__init__.py":
            out.setdefault(p.parent.relative_to(ROOT.parent).as_posix(), []).append(p.stem)
    return out


@pytest.mark.parametrize("folder", sorted(_folders()))
def test_each_room_holds_few_enough_modules_to_hold_in_mind(folder):
    mods = _folders()[folder]
    assert len(mods) <= MAX_MODULES, f"{folder} holds {len(mods)} modules (at most {MAX_MODULES}): {sorted(mods)}"


def test_the_room_graph_groups_modules_by_subpackage():
    """The test can fail: two modules of different rooms importing each other make a room cycle."""
    edges = {f"{PKG}.design.a": {f"{PKG}.loop.b"}, f"{PKG}.loop.b": {f"{PKG}.errors"}, f"{PKG}.errors": set()}
    assert _room_edges(edges) == {"design": {"loop"}, "loop": {"base"}, "base": set()}
    edges[f"{PKG}.loop.c"] = {f"{PKG}.design.d"}
    assert _cycles(_room_edges(edges)) == [["design", "loop"]]


def test_no_two_classes_share_a_name():
    # Two different things under one name (a Comparison here and another there) is a reader's trap
    # and an import's: each class of the package has a name of its own (issue 30).
    where: dict[str, list[str]] = {}
    for mod, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                where.setdefault(node.name, []).append(mod)
    assert not {name: mods for name, mods in where.items() if len(mods) > 1}
