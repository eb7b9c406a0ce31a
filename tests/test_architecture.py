"""The layout rules of the code base, read from the source with ``ast`` (nothing is imported).

- Size: no module of ``jaxauv/`` or ``optimize/`` over 800 lines, no function or method there
  over 100 (from its ``def`` line to its last, decorators excluded).
- No import cycle between the modules of ``jaxauv``, ``jaxauv_cli``, ``optimize`` and
  ``reproduction``, imports inside functions and under ``TYPE_CHECKING`` included.
- The layering docs/architecture.md states: ``jaxauv`` imports none of the other three
  packages, ``jaxauv_cli`` neither ``optimize`` nor ``reproduction`` (they plug their commands
  in through an entry point), ``optimize`` not ``reproduction``.
- Public names across the boundary: outside ``jaxauv/`` no ``_``-prefixed ``jaxauv`` name (a
  module ``jaxauv._x``, a name ``_y`` imported from a ``jaxauv`` module, or an attribute ``_y``
  of one) is used by the other packages, ``experiments/``, the docs' Python (its files, the
  ``python`` blocks of its pages and the README, the notebooks' code cells) or the tests,
  except in ``tests/_private.py``, the one file that names the few the tests need.

``test_each_check_reports_a_breach`` runs every check on a small tree that breaks its rule.
"""

from __future__ import annotations

import ast
import functools
import json
import pathlib
import re
import textwrap

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("jaxauv", "jaxauv_cli", "optimize", "reproduction")
SIZED = ("jaxauv", "optimize")
MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 100
# The packages each package must not import (docs/architecture.md, its first paragraph).
FORBIDDEN = {
    "jaxauv": ("jaxauv_cli", "optimize", "reproduction"),
    "jaxauv_cli": ("optimize", "reproduction"),
    "optimize": ("reproduction",),
}
PUBLIC_ONLY = ("jaxauv_cli", "optimize", "reproduction", "experiments", "tests")
PRIVATE_ALLOWED = "tests/_private.py"


@functools.cache
def parsed(path: pathlib.Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def is_private(name: str) -> bool:
    """A ``_``-prefixed name that is not a dunder (``__version__`` is public)."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


# ----------------------------------------------------------------------------------------- size


def oversized_modules(root: pathlib.Path) -> list[str]:
    return [f"{p.relative_to(root)}: {n} lines"
            for package in SIZED for p in sorted((root / package).rglob("*.py"))
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES]


def long_functions(root: pathlib.Path) -> list[str]:
    """``file:qualified.name:lines`` for each function or method (nested ones included) of
    ``jaxauv/`` and ``optimize/`` over ``MAX_FUNCTION_LINES`` lines."""
    found = []

    def visit(path: pathlib.Path, node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = child.end_lineno - child.lineno + 1  # lineno: the def, not a decorator
                if lines > MAX_FUNCTION_LINES:
                    found.append(f"{path.relative_to(root)}:{prefix}{child.name}:{lines}")
                visit(path, child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(path, child, f"{prefix}{child.name}.")
            else:
                visit(path, child, prefix)

    for package in SIZED:
        for path in sorted((root / package).rglob("*.py")):
            visit(path, parsed(path), "")
    return found


def test_no_module_over_800_lines():
    found = oversized_modules(ROOT)
    assert not found, f"modules over {MAX_MODULE_LINES} lines: " + "; ".join(found)


def test_no_function_over_100_lines():
    found = long_functions(ROOT)
    assert not found, f"functions over {MAX_FUNCTION_LINES} lines: " + "; ".join(found)


# -------------------------------------------------------------------------------------- imports


def project_modules(root: pathlib.Path) -> dict[str, pathlib.Path]:
    """Every module of the four packages by dotted name (a package is its ``__init__.py``)."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def imports_of(tree: ast.Module, name: str, is_package: bool, modules) -> list[tuple[str, int]]:
    """(module, line) for each import anywhere in ``tree``, the module ``name``, of one of
    ``modules``.

    ``import a.b`` depends on ``a.b``; ``from a.b import c`` on ``a.b.c`` when that is a module
    (the submodule is loaded whatever ``a/b/__init__.py`` holds at that moment), else on
    ``a.b`` itself: ``from pkg import name`` inside a submodule that ``pkg/__init__.py``
    imports is a true cycle, since it works only if ``__init__`` bound ``name`` before it
    imported that submodule. The parent packages Python initialises on the way are not
    counted, or every submodule would depend on the ``__init__`` that imports it.
    """
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names if alias.name in modules]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".") if is_package else name.split(".")[:-1]
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            for alias in node.names:
                if f"{base}.{alias.name}" in modules:
                    found.append((f"{base}.{alias.name}", node.lineno))
                elif base in modules:
                    found.append((base, node.lineno))
    return found


@functools.cache
def import_graph(root: pathlib.Path) -> dict[str, dict[str, int]]:
    """Each project module with the project modules it imports (each with its first line)."""
    modules = project_modules(root)
    graph = {}
    for name, path in modules.items():
        graph[name] = {}
        for target, line in imports_of(parsed(path), name, path.name == "__init__.py", modules):
            if target != name:
                graph[name].setdefault(target, line)
    return graph


def cycles(graph: dict[str, dict[str, int]]) -> tuple[list[list[str]], list[set[str]]]:
    """The strongly connected components of more than one module (Tarjan's algorithm), and a
    shortest closed list of modules through each one's first module."""
    index, low, stack, on_stack, components = {}, {}, [], set(), []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = {stack.pop()}
            while v not in component:
                component.add(stack.pop())
            on_stack.difference_update(component)
            if len(component) > 1:
                components.append(component)

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return [shortest_cycle(graph, min(c), c) for c in components], components


def shortest_cycle(graph, start: str, component: set[str]) -> list[str]:
    parents, frontier = {start: None}, [start]
    while frontier:
        following = []
        for v in frontier:
            for w in sorted(graph[v]):
                if w == start:
                    path = [v]
                    while parents[path[-1]] is not None:
                        path.append(parents[path[-1]])
                    return [*reversed(path), start]
                if w in component and w not in parents:
                    parents[w] = v
                    following.append(w)
        frontier = following
    raise AssertionError(f"{sorted(component)} is not strongly connected")


def shown_cycles(root: pathlib.Path) -> list[str]:
    """Each cycle with the line of each import; where more modules are tied into the same
    component, how many (breaking the cycle shown may leave another among them)."""
    graph, modules = import_graph(root), project_modules(root)
    shown = []
    for cycle, component in zip(*cycles(graph), strict=True):
        steps = [f"{a} ({modules[a].relative_to(root)}:{graph[a][b]})"
                 for a, b in zip(cycle[:-1], cycle[1:], strict=True)]
        more = len(component) - len(cycle) + 1
        shown.append(" -> ".join([*steps, cycle[-1]]) + (
            f" (and {more} more modules in the same component)" if more else ""))
    return shown


def layering_breaches(root: pathlib.Path) -> list[str]:
    modules = project_modules(root)
    return [f"{name} imports {target} ({modules[name].relative_to(root)}:{line})"
            for name, edges in import_graph(root).items()
            for target, line in edges.items()
            if target.split(".")[0] in FORBIDDEN.get(name.split(".")[0], ())]


def test_no_import_cycle():
    found = shown_cycles(ROOT)
    assert not found, "import cycles: " + "; ".join(found)


def test_no_import_against_the_layering():
    found = layering_breaches(ROOT)
    assert not found, "imports against the layering: " + "; ".join(found)


# -------------------------------------------------------------------------------- private names


def private_uses(tree: ast.Module) -> list[tuple[int, str]]:
    """(line, dotted name) for each ``_``-prefixed ``jaxauv`` name that ``tree`` imports, or
    reaches as an attribute of a ``jaxauv`` module or name it imported."""
    used, bound = [], {}  # bound: a local name -> the jaxauv name it stands for
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "jaxauv":
                    used.append((node.lineno, alias.name))
                    bound[alias.asname or "jaxauv"] = alias.name if alias.asname else "jaxauv"
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module and \
                node.module.split(".")[0] == "jaxauv":
            for alias in node.names:
                used.append((node.lineno, f"{node.module}.{alias.name}"))
                bound[alias.asname or alias.name] = f"{node.module}.{alias.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and is_private(node.attr):
            chain, value = [node.attr], node.value
            while isinstance(value, ast.Attribute):
                chain.append(value.attr)
                value = value.value
            if isinstance(value, ast.Name) and value.id in bound:
                used.append((node.lineno, ".".join([bound[value.id], *reversed(chain)])))
    return sorted({(line, name) for line, name in used
                   if any(map(is_private, name.split(".")))})


def docs_python(root: pathlib.Path) -> list[tuple[str, str, int]]:
    """(where, source, lines before it) of the docs' Python: the ``.py`` files of ``docs/``,
    the ``python`` blocks of its pages and the README, the code cells of the notebooks in
    ``experiments/`` and ``docs/`` (a notebook linked from both read once; IPython's ``%`` and
    ``!`` lines blanked)."""
    sources = [(str(p.relative_to(root)), p.read_text(encoding="utf-8"), 0)
               for p in sorted((root / "docs").rglob("*.py"))]
    fence = re.compile(r"^( *)```(?:python|py)\n(.*?)^\1```", re.M | re.S)
    for page in [root / "README.md", *sorted((root / "docs").rglob("*.md"))]:
        text = page.read_text(encoding="utf-8") if page.exists() else ""
        for match in fence.finditer(text):
            sources.append((str(page.relative_to(root)), textwrap.dedent(match[2]),
                            text.count("\n", 0, match.start()) + 1))
    books = {}  # docs/notebooks/ links to experiments/notebooks/
    for book in sorted((root / "experiments").rglob("*.ipynb")) + sorted(
            (root / "docs").rglob("*.ipynb")):
        books.setdefault(book.resolve(), book)
    for book in books.values():
        for i, cell in enumerate(json.loads(book.read_text(encoding="utf-8"))["cells"]):
            if cell["cell_type"] == "code":
                lines = "".join(cell["source"]).splitlines()
                code = "\n".join("" if ln.lstrip().startswith(("%", "!")) else ln for ln in lines)
                sources.append((f"{book.relative_to(root)}[cell {i}]", code, 0))
    return sources


def public_only_python(root: pathlib.Path) -> list[tuple[str, str, int]]:
    """(where, source, lines before it) of every Python file outside ``jaxauv/`` that must use
    public names, and of the docs' Python."""
    files = [p for folder in PUBLIC_ONLY for p in sorted((root / folder).rglob("*.py"))
             if str(p.relative_to(root)) != PRIVATE_ALLOWED]
    return [(str(p.relative_to(root)), p.read_text(encoding="utf-8"), 0) for p in files] + \
        docs_python(root)


def private_imports(root: pathlib.Path) -> list[str]:
    found = []
    for where, source, before in public_only_python(root):
        try:
            tree = ast.parse(source)
        except SyntaxError as err:  # shown, not skipped: an unread block could hide a use
            found.append(f"{where}:{before + (err.lineno or 0)}: not Python ({err.msg})")
            continue
        found += [f"{where}:{before + line}: {name}" for line, name in private_uses(tree)]
    return found


def test_private_jaxauv_names_are_used_only_inside_jaxauv():
    found = private_imports(ROOT)
    assert not found, ("private jaxauv names outside jaxauv/ (a test names the ones it needs in "
                       f"{PRIVATE_ALLOWED}): " + "; ".join(found))


# ------------------------------------------------------------------------- the checks can fail


def write_tree(root: pathlib.Path, files: dict[str, str]) -> pathlib.Path:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(textwrap.dedent(text))
    return root


def test_each_check_reports_a_breach(tmp_path):
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES - 1))
    root = write_tree(tmp_path, {
        "jaxauv/__init__.py": "from jaxauv.a import f\n",
        # f: a decorator, its def line and 99 more lines, so 100 lines; C.g is 101.
        "jaxauv/a.py": f"@decorator\ndef f():\n{body}\nclass C:\n    def g(self):\n"
                       f"{textwrap.indent(body, '    ')}"
                       "        from jaxauv.b import h\n",
        "jaxauv/b.py": "import jaxauv.a\n\ndef h():\n    from optimize import tune\n"
                       + "\n" * (MAX_MODULE_LINES - 3),
        # The package imports its submodules; of those only _bad imports a name of the
        # package's __init__ (a cycle), _part and _other import submodules (none).
        "jaxauv/sub/__init__.py": "from jaxauv.sub import _part, _other, _bad\n",
        "jaxauv/sub/_part.py": "X = 1\n",
        "jaxauv/sub/_other.py": "from jaxauv.sub import _part\nfrom . import _part as p\n",
        "jaxauv/sub/_bad.py": "from jaxauv.sub import X\n",
        "optimize/__init__.py": "def tune():\n    pass\n",
        "jaxauv_cli/__init__.py": "import reproduction.x\n",
        "reproduction/x.py": """\
            import jaxauv.sub._part
            from jaxauv import a, sub
            from jaxauv.a import _g, f
            a._h, sub._part.X, f._cache, a.__file__
            """,
        "tests/_private.py": "from jaxauv.a import _allowed\n",
        "tests/test_x.py": "import jaxauv\njaxauv.a._k()\n",
        "docs/page.md": "Text.\n\n    ```python\n    from jaxauv import _m\n    ```\n",
        "experiments/nb.ipynb": json.dumps({"cells": [{"cell_type": "code", "source": [
            "%matplotlib inline\n", "from jaxauv.closed_loop import _step\n"]}]}),
    })
    assert oversized_modules(root) == [f"jaxauv/b.py: {MAX_MODULE_LINES + 1} lines"]
    assert long_functions(root) == [f"jaxauv/a.py:C.g:{MAX_FUNCTION_LINES + 1}"]
    assert sorted(" -> ".join(c) for c in cycles(import_graph(root))[0]) == [
        "jaxauv.a -> jaxauv.b -> jaxauv.a", "jaxauv.sub -> jaxauv.sub._bad -> jaxauv.sub"]
    assert ("jaxauv.a (jaxauv/a.py:204) -> jaxauv.b (jaxauv/b.py:1) -> jaxauv.a"
            in shown_cycles(root))
    assert layering_breaches(root) == [
        "jaxauv.b imports optimize (jaxauv/b.py:4)",
        "jaxauv_cli imports reproduction.x (jaxauv_cli/__init__.py:1)"]
    assert private_imports(root) == [
        "reproduction/x.py:1: jaxauv.sub._part", "reproduction/x.py:3: jaxauv.a._g",
        "reproduction/x.py:4: jaxauv.a._h", "reproduction/x.py:4: jaxauv.a.f._cache",
        "reproduction/x.py:4: jaxauv.sub._part", "tests/test_x.py:2: jaxauv.a._k",
        "docs/page.md:4: jaxauv._m", "experiments/nb.ipynb[cell 0]:2: jaxauv.closed_loop._step"]


def test_the_checks_read_the_project():
    """The checks see the project's files, not an empty list: the fuzzy package's
    ``__init__`` imports its submodules, the notebooks and page blocks are read."""
    graph = import_graph(ROOT)
    assert len(graph) > 60 and "jaxauv.fuzzy._scheduler" in graph["jaxauv.fuzzy"]
    assert "jaxauv.closed_loop" in graph["jaxauv"]
    wheres = [where for where, _, _ in public_only_python(ROOT)]
    assert "experiments/benchmark.py" in wheres and PRIVATE_ALLOWED not in wheres
    assert any(w.startswith("experiments/notebooks/") for w in wheres)
    assert any(w.endswith(".md") for w in wheres)
