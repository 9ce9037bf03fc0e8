"""The layout's rules, read from the source: dependencies point one way, and the wheel lists every package.

cli, bench and the app call the library; the library never imports them, and the app never imports the CLI.
Imports inside functions count too: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ROOT / "kinencode"
APP = ROOT / "app"
FRONT_ENDS = ("kinencode.cli", "kinencode.bench", "kinencode.__main__")


def _module_name(path: Path) -> str:
    if path.is_relative_to(APP):
        parts = ("kinencode_app",) + path.relative_to(APP).with_suffix("").parts
    else:
        parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(p for p in parts if p != "__init__")


def _imports(path: Path) -> list[tuple[str, tuple[str, ...], int]]:
    """(module, names, line) of every import in the file, relative imports resolved."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.extend((a.name, (), node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                base = _module_name(path).split(".")
                base = base[: len(base) - node.level + (path.name == "__init__.py")]
                module = ".".join(base + ([module] if module else []))
            out.append((module, tuple(a.name for a in node.names), node.lineno))
    return out


def _sources(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def _is_under(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


LIBRARY_FILES = [p for p in _sources(LIBRARY) if not any(_is_under(_module_name(p), f) for f in FRONT_ENDS)]


@pytest.mark.parametrize("path", LIBRARY_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_library_never_imports_the_cli_the_benchmarks_or_the_app(path):
    bad = [(m, line) for m, _, line in _imports(path)
           if any(_is_under(m, f) for f in (*FRONT_ENDS, "kinencode_app"))]
    assert not bad, f"{path.relative_to(ROOT)} imports a front end: {bad}"


@pytest.mark.parametrize("path", _sources(APP), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_app_never_imports_the_cli(path):
    bad = [(m, line) for m, _, line in _imports(path) if _is_under(m, "kinencode.cli")]
    assert not bad, f"{path.relative_to(ROOT)} imports the CLI: {bad}"


def test_the_corrector_never_imports_the_bundle():
    """The bundle trains and stores the corrector, so the dependency goes bundle → corrector only."""
    for path in _sources(LIBRARY / "corrector"):
        assert not [m for m, _, _ in _imports(path) if _is_under(m, "kinencode.model.bundle")], path


@pytest.mark.parametrize("path", _sources(LIBRARY) + _sources(APP), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_a_private_name_of_another(path):
    own = _module_name(path)
    bad = [(m, n, line) for m, names, line in _imports(path) for n in names
           if n.startswith("_") and not n.startswith("__") and _is_under(m, "kinencode") and m != own]
    bad += [(m, "", line) for m, _, line in _imports(path)
            if any(part.startswith("_") and not part.startswith("__") for part in m.split("."))
            and (_is_under(m, "kinencode") or _is_under(m, "kinencode_app"))
            and not (_is_private_helper(m) and path.is_relative_to(LIBRARY))]
    assert not bad, f"{path.relative_to(ROOT)} imports private names: {bad}"


def _is_private_helper(module: str) -> bool:
    """kinencode._numba, ._threads, ._cache: helpers private to the library, which its own modules share."""
    parts = module.split(".")
    return len(parts) == 2 and parts[0] == "kinencode" and parts[1].startswith("_") and not parts[1].startswith("__")


def test_the_top_level_holds_at_most_eleven_modules_beside_the_subpackages():
    # eleven since issue 33's _parallel.py (map_isolated), the lead's choice of a private helper beside _threads.py
    modules = sorted(p.name for p in LIBRARY.glob("*.py"))
    assert len(modules) <= 11, modules


def test_the_wheel_lists_every_package():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    on_disk = {_module_name(p) for p in LIBRARY.rglob("__init__.py") if "__pycache__" not in p.parts}
    assert on_disk <= listed, f"packages missing from pyproject.toml: {sorted(on_disk - listed)}"
    assert {"kinencode_app", "kinencode_assets"} <= listed
    assert config["package-dir"] == {"kinencode": "kinencode", "kinencode_app": "app", "kinencode_assets": "assets"}


def _picture(path: Path) -> str:
    """The layout picture of a page: the code block that starts with ``kinencode/``."""
    text = path.read_text()
    start = text.index("```\nkinencode/") + 4
    return text[start: text.index("```", start)]


def _entries(picture: str) -> dict[str, str]:
    """Every path the picture names (``kinencode/alter/registry.py``, ``app/``…) with the text that describes it.

    A line is ``<indent><names>  <description>``: two spaces per level, names apart by one space, folders ending in
    ``/``; a line indented deeper than any name continues the description above it.
    """
    out: dict[str, str] = {}
    stack: list[str] = []
    last: list[str] = []
    for line in picture.splitlines():
        indent = len(line) - len(line.lstrip(" "))
        if not line.strip():
            continue
        if indent > 8:  # a description's continuation
            for name in last:
                out[name] += " " + line.strip()
            continue
        names, _, description = line.strip().partition("  ")
        stack = stack[: indent // 2]
        parent = "".join(stack)
        last = [parent + n for n in names.split()]
        for name in last:
            out[name] = description.strip()
        folders = [n for n in names.split() if n.endswith("/")]
        if folders:
            stack.append(folders[0])
    return out


LAYOUT_PAGE = "docs/design.md"
"""The one page with a picture of the layout (issue 35: two pictures drifted apart)."""


def test_there_is_one_picture_of_the_layout():
    """Only docs/design.md draws the tree; the README and the other pages link to it."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    drawn = [p.relative_to(ROOT).as_posix() for p in pages if "```\nkinencode/" in p.read_text()]
    assert drawn == [LAYOUT_PAGE], f"pictures of the layout in {drawn}; keep the one in {LAYOUT_PAGE}"


@pytest.mark.parametrize("page", [LAYOUT_PAGE])
def test_the_layout_picture_matches_the_tree(page):
    """Every path the picture names exists; every package is there, with each of its modules named under it or in
    its description; every top-level folder and every example is named."""
    entries = _entries(_picture(ROOT / page))
    missing = [name for name in entries if not (ROOT / name).exists()]
    assert not missing, f"{page} names what is not in the tree: {missing}"
    for package in [LIBRARY, APP, *(p.parent for p in LIBRARY.rglob("__init__.py") if "__pycache__" not in p.parts)]:
        folder = package.relative_to(ROOT).as_posix() + "/"
        assert folder in entries, f"{page} leaves out {folder}"
        known = " ".join([entries[folder]] + [n for n in entries if n.startswith(folder)])
        for module in sorted(package.glob("*.py")):
            if module.name == "__init__.py" and package in (LIBRARY, APP):
                continue
            if module.name != "__init__.py":
                assert folder + module.name in entries or module.stem in known, f"{page}: {folder}{module.name}"
    top = ("kinencode/", "app/", "assets/", "docs/", "examples/", "tests/")
    assert not [f for f in top if f not in entries], f"{page} leaves out top-level folders"
    described = " ".join(v for k, v in entries.items() if k.startswith("examples/"))
    examples = sorted(p.name for p in (ROOT / "examples").glob("[0-9][0-9]_*.py"))
    assert not [e for e in examples if "examples/" + e not in entries and e not in described], \
        f"{page} leaves out examples"


# The import graph: every import of the library and the app, at module level, inside functions and under
# TYPE_CHECKING, plus the registry's "module:function" names. A package's lazy re-exports (the names of its
# ``_LAZY`` table, imported under TYPE_CHECKING for the type checker and loaded by ``__getattr__`` on first use) are
# not an edge: nothing imports them when the package is imported.

_REGISTRY_NAME = re.compile(r"^(kinencode(?:\.\w+)+):\w+$")
MODULES = {_module_name(p): p for p in _sources(LIBRARY) + _sources(APP)}


def _lazy_names(tree: ast.Module) -> set[str]:
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_LAZY" for t in node.targets):
            return set(ast.literal_eval(node.value))
    return set()


def _type_checking_blocks(tree: ast.Module) -> list[ast.If]:
    return [n for n in tree.body if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test)]


def _edges(path: Path) -> dict[str, int]:
    """The modules of the library and the app that ``path`` imports, each with the line of its first import."""
    tree = ast.parse(path.read_text(), str(path))
    declared: set[int] = set()  # lines of the lazy re-exports' declarations
    if path.name == "__init__.py" and (lazy := _lazy_names(tree)):
        for block in _type_checking_blocks(tree):
            declared |= {n.lineno for n in ast.walk(block) if isinstance(n, ast.ImportFrom)
                         and {a.name for a in n.names} <= lazy}
    out: dict[str, int] = {}
    for module, names, line in _imports(path):
        if line in declared or module not in MODULES:
            continue
        submodules = [f"{module}.{n}" for n in names if f"{module}.{n}" in MODULES]
        for target in submodules + ([module] if len(submodules) < len(names) or not names else []):
            out.setdefault(target, line)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and (m := _REGISTRY_NAME.match(node.value)):
            out.setdefault(m.group(1), node.lineno)
    out.pop(_module_name(path), None)
    return out


def _circles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One circle through each strongly connected component of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    components = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while (w := stack.pop()) != v:
                component.append(w)
            components.append({v, *component})

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [_circle_through(graph, c) for c in components if len(c) > 1]


def _circle_through(graph: dict[str, dict[str, int]], component: set[str]) -> list[str]:
    """A shortest circle inside the component through its first module: [m, …, m]."""
    start = min(component)
    parent: dict[str, str] = {}
    frontier = [start]
    while frontier:  # breadth first from the start, inside the component, until an edge leads back to it
        closing = next((v for v in frontier if start in graph[v]), None)
        if closing is not None:
            path = [closing]
            while path[0] != start:
                path.insert(0, parent[path[0]])
            return path + [start]
        nxt = []
        for v in frontier:
            for w in graph[v]:
                if w in component and w != start and w not in parent:
                    parent[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError("a strongly connected component always holds a circle")


def test_there_is_no_import_circle():
    graph = {m: _edges(p) for m, p in MODULES.items()}
    circles = _circles(graph)
    shown = ["  " + " → ".join(f"{a}:{graph[a][b]}" for a, b in zip(c, c[1:])) + f" → {c[-1]}" for c in circles]
    assert not circles, "import circles:\n" + "\n".join(shown)


def test_the_circle_finder_finds_a_circle_through_type_only_imports():
    """The check above can fail: a circle closed only by a TYPE_CHECKING import is found."""
    graph = {"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3}, "d": {"a": 4}}
    assert [sorted(c) for c in _circles(graph)] == [["a", "a", "b", "c"]]
    assert _circles({"a": {"b": 1}, "b": {}}) == []


@pytest.mark.parametrize("path", [p for p in MODULES.values() if p.is_relative_to(LIBRARY)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_the_library_imports_each_name_from_the_module_that_defines_it(path):
    """Never a name re-exported by ``kinencode/__init__.py``: from inside, the package's own imports come first."""
    tree = ast.parse(path.read_text(), str(path))
    init = ast.parse((LIBRARY / "__init__.py").read_text())
    defined = {t.id for n in init.body if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)}
    defined |= {n.name for n in init.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    used = [(n, line) for m, names, line in _imports(path) if m == "kinencode" for n in names
            if f"kinencode.{n}" not in MODULES]
    if any(m == "kinencode" and not names for m, names, _ in _imports(path)):
        used += [(n.attr, n.lineno) for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                 and isinstance(n.value, ast.Name) and n.value.id == "kinencode"
                 and f"kinencode.{n.attr}" not in MODULES]
    bad = [(n, line) for n, line in used if n not in defined]
    assert not bad, f"{path.relative_to(ROOT)} takes re-exported names from kinencode: {bad}"


MAX_FUNCTION_LINES = 80
"""No function in kinencode/ or app/ runs over this many lines (decorators and docstring included)."""


def _function_lengths(path: Path, root: Path = ROOT) -> dict[str, int]:
    """``<path>::<Class.name>`` -> lines of every (async) function of a file, nested ones included."""
    rel = path.relative_to(root).as_posix()
    out: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([child.lineno] + [d.lineno for d in child.decorator_list])
                out[f"{rel}::{prefix}{child.name}"] = child.end_lineno - start + 1
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(path.read_text(), str(path)), "")
    return out


def test_no_function_runs_over_80_lines():
    lengths = {k: n for p in _sources(LIBRARY) + _sources(APP) for k, n in _function_lengths(p).items()}
    long = {k: n for k, n in lengths.items() if n > MAX_FUNCTION_LINES}
    assert not long, f"over {MAX_FUNCTION_LINES} lines (split them into named helpers): {long}"


def test_the_length_rule_counts_decorators_docstrings_and_nested_functions(tmp_path):
    body = "\n".join(f"        x{i} = {i}" for i in range(76))
    source = f'@decorator\ndef outer():\n    """Doc."""\n    def inner():\n{body}\n    return inner\n'
    path = tmp_path / "probe.py"
    path.write_text(source)
    lengths = _function_lengths(path, tmp_path)
    assert lengths == {"probe.py::outer": 81, "probe.py::outer.inner": 77}
