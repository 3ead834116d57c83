"""The import graph of ``neuroant/`` and ``fit/``: no cycles, and no module importing a higher floor.

Every ``import`` and ``from ... import`` statement of every module is read with :mod:`ast`,
module-level and inside functions alike (and under ``if TYPE_CHECKING:``): a function-level
import is still an arrow. ``from a.b import c`` is an arrow to the module ``a.b.c`` if there is
one, else to ``a.b``; relative imports are resolved. Importing ``a.b.c`` also runs the package
``a.b``'s ``__init__``, but that implicit arrow is not counted (a package's ``__init__`` that
re-exports its modules would otherwise close a circle with each of them); only the modules a
statement names are. Imports by string (``importlib.import_module``, the command table) are
not statements and are not arrows.

Floors, low to high (a module may import its own floor and any lower one):

0. ``neuroant`` (its ``__init__``: the version), ``errors``, ``paths``, ``integrity``,
   ``config``, ``config_fields``, ``config_protocol``, ``config_io``, ``plugins``
1. ``world``
2. ``vision``
3. ``brain``
4. ``sim``
5. ``analysis``, ``agent`` (a trained agent's files use the analysis' atomic writers)
6. ``experiments``
7. ``fit`` (on sim, analysis and the experiment base: its runs use the run-folder rules)
8. ``cli``, ``__main__``, ``notebook``, ``bench`` (``bench.fit`` times the fit)
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("neuroant", "fit")

#: The package root is on the top floor by itself: its prefix does not cover its submodules.
ROOT_PACKAGE = "neuroant"
FLOORS: list[tuple[str, ...]] = [
    (
        "neuroant._version",
        "neuroant.errors",
        "neuroant.paths",
        "neuroant.integrity",
        "neuroant.config",
        "neuroant.config_fields",
        "neuroant.config_protocol",
        "neuroant.config_io",
        "neuroant.plugins",
    ),
    ("neuroant.world",),
    ("neuroant.vision",),
    ("neuroant.brain",),
    ("neuroant.sim",),
    ("neuroant.analysis", "neuroant.agent"),
    ("neuroant.experiments",),
    ("fit",),
    # the top level: the package root (the scripting API, whose lazy entry points import every layer)
    (ROOT_PACKAGE, "neuroant.cli", "neuroant.__main__", "neuroant.notebook", "neuroant.bench"),
]

#: Upward arrows allowed, each with its reason; every one must be an import inside a function
#: (checked), so that importing the lower module never loads the higher one.
CALL_TIME_UP: dict[tuple[str, str], str] = {
    (
        "neuroant.sim.walks",
        "neuroant.analysis.measures",
    ): "LearningWalkResult.to_dataframe(): the scripting view of a result is walks.csv's table "
    "(analysis.measures.walk_table), built at call time",
}


def modules() -> dict[str, Path]:
    """Every module of the packages: dotted name -> file (a package is its ``__init__.py``)."""
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The modules of ``known`` that module ``name`` (file ``path``) imports, anywhere in its code."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")  # `import a.b.c` names a.b.c (the longest known prefix)
                for i in range(len(parts), 0, -1):
                    if ".".join(parts[:i]) in known:
                        found.add(".".join(parts[:i]))
                        break
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for alias in node.names:
                if f"{mod}.{alias.name}" in known:
                    found.add(f"{mod}.{alias.name}")
                elif mod in known:
                    found.add(mod)
    found.discard(name)
    return found


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {n: imports(n, p, known) for n, p in mods.items()}


def floor(name: str) -> int:
    """The floor of module ``name``: that of the longest prefix listed in :data:`FLOORS`."""
    best, level = -1, None
    for i, names in enumerate(FLOORS):
        for prefix in names:
            below = prefix != ROOT_PACKAGE and name.startswith(prefix + ".")
            if (name == prefix or below) and len(prefix) > best:
                best, level = len(prefix), i
    assert level is not None, f"module {name} is on no floor: add it to FLOORS"
    return level


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:  # recursion depth <= number of modules (~150)
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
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
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_the_walker_sees_every_kind_of_import(tmp_path):
    pkg = tmp_path / "p"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from . import c\n")
    for m in ("a", "b", "d"):
        (pkg / f"{m}.py").write_text("")
    (pkg / "sub" / "c.py").write_text("")
    src = pkg / "x.py"
    src.write_text(
        "import p.a\nfrom p import b\nfrom .sub import c\nif False:\n    from p.sub.c import thing\n"
        "def f():\n    from . import d\n    import os\n"
    )
    known = {"p", "p.a", "p.b", "p.d", "p.sub", "p.sub.c", "p.x"}
    assert imports("p.x", src, known) == {"p.a", "p.b", "p.sub.c", "p.d"}
    assert imports("p.sub", pkg / "sub" / "__init__.py", known) == {"p.sub.c"}
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    found = cycles(graph())
    assert not found, "import cycles (function-level imports included):\n" + "\n".join(" <-> ".join(c) for c in found)


def test_no_module_imports_a_higher_floor():
    bad = [
        f"{a} (floor {floor(a)}) imports {b} (floor {floor(b)})"
        for a, bs in sorted(graph().items())
        for b in sorted(bs)
        if floor(b) > floor(a) and (a, b) not in CALL_TIME_UP
    ]
    assert not bad, "arrows up the floors:\n" + "\n".join(bad)


def test_the_allowed_upward_arrows_are_call_time_imports():
    mods = modules()
    for a, b in CALL_TIME_UP:
        tree = ast.parse(mods[a].read_text(encoding="utf-8"))
        top = {n.module for n in tree.body if isinstance(n, ast.ImportFrom)}
        top |= {alias.name for n in tree.body if isinstance(n, ast.Import) for alias in n.names}
        assert b not in top, f"{a} imports {b} at module level; only a call-time import is allowed"
        assert b in graph()[a], f"{a} no longer imports {b}: drop it from CALL_TIME_UP"


def test_every_module_is_on_a_floor():
    for name in modules():
        floor(name)
