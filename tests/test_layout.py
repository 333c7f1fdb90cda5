"""The floor plan of the code, checked (``docs/architecture.md`` draws it).

Read from the source files with :mod:`ast` (nothing is imported), so a
violation names the file and line:

- no import circles among the modules of ``kfcore/``, ``workbench/`` and
  ``apps/`` (every import counts, also one inside a function);
- no Python file over 700 lines in ``kfcore/``, ``workbench/``, ``apps/``,
  ``notebooks/``;
- at most 8 modules directly in ``kfcore/`` besides ``__init__``;
- ``__all__`` in every module of ``kfcore/`` and ``workbench/``;
- no ``importlib`` in ``workbench/`` or ``apps/``;
- the workbench, the apps, the notebooks and the command line use kfcore only
  through its public names: ``from kfcore import X`` or
  ``from kfcore.<subpackage> import X`` with X in that package's ``__all__``;
- an import inside a function says why it is lazy (a ``# lazy:`` comment on
  its line or the line before).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CODE_DIRS = ("kfcore", "workbench", "apps")
MAX_LINES = 700
MAX_TOP_MODULES = 8
#: packages whose ``__all__`` is the public API of kfcore for the layers above it
PUBLIC_PACKAGES = ("kfcore", "kfcore.matching", "kfcore.mapping", "kfcore.io",
                   "kfcore.evaluation", "kfcore.sim")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _python_files(*dirs: str) -> list[Path]:
    files = []
    for d in dirs:
        files += sorted((REPO / d).rglob("*.py"))
    return [f for f in files if ".ipynb_checkpoints" not in f.parts]


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


MODULES = {_module_name(p): p for p in _python_files(*CODE_DIRS)}


def _is_package(name: str) -> bool:
    return name in MODULES and MODULES[name].name == "__init__.py"


def _resolve_from(node: ast.ImportFrom, current: str) -> str:
    if not node.level:
        return node.module or ""
    base = current.split(".")
    if not _is_package(current):
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(name: str, path: Path):
    """(target module, line, inside a function?) for every import of a project module."""
    tree = _tree(path)
    inside = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                inside.add(id(node))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in MODULES:
                    yield alias.name, node.lineno, id(node) in inside, None
        elif isinstance(node, ast.ImportFrom):
            target = _resolve_from(node, name)
            if target not in MODULES:
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if _is_package(target) and sub in MODULES:
                    yield sub, node.lineno, id(node) in inside, None
                else:
                    yield target, node.lineno, id(node) in inside, alias.name


def _all_of(path: Path) -> list[str] | None:
    for node in _tree(path).body:
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) else [])
        if any(getattr(t, "id", None) == "__all__" for t in targets):
            return [elt.value for elt in node.value.elts]
    return None


def test_no_import_circles():
    graph = {name: set() for name in MODULES}
    where = {}
    for name, path in MODULES.items():
        for target, line, _inside, _what in _imports(name, path):
            if target != name:
                graph[name].add(target)
                where.setdefault((name, target), f"{path.relative_to(REPO)}:{line}")
    # Tarjan's strongly connected components
    index, low, stack, on_stack, circles = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    described = []
    for comp in circles:
        edges = [where[(a, b)] for a in comp for b in comp if (a, b) in where]
        described.append(f"{' <-> '.join(comp)} (imports at {', '.join(sorted(edges))})")
    assert not described, "import circles:\n" + "\n".join(described)


def test_no_file_over_the_limit():
    long = []
    for path in _python_files(*CODE_DIRS, "notebooks"):
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES:
            long.append(f"{path.relative_to(REPO)}: {n} lines")
    assert not long, f"files over {MAX_LINES} lines:\n" + "\n".join(long)


def test_few_modules_directly_in_kfcore():
    top = sorted(p.name for p in (REPO / "kfcore").glob("*.py") if p.name != "__init__.py")
    assert len(top) <= MAX_TOP_MODULES, f"{len(top)} modules directly in kfcore/: {top}"


@pytest.mark.parametrize("folder", ["kfcore", "workbench"])
def test_every_module_has_all(folder):
    missing = [str(p.relative_to(REPO)) for p in _python_files(folder)
               if p.name != "__main__.py" and _all_of(p) is None]
    assert not missing, "modules without __all__:\n" + "\n".join(missing)


def test_all_names_exist():
    """Every name in an ``__all__`` is defined or imported in its module."""
    wrong = []
    for name, path in MODULES.items():
        names = _all_of(path)
        if not names:
            continue
        tree = _tree(path)
        defined = set()
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
                defined.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for t in targets:
                    for n in ast.walk(t):
                        if isinstance(n, ast.Name):
                            defined.add(n.id)
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                for alias in node.names:
                    defined.add((alias.asname or alias.name).split(".")[0])
        wrong += [f"{path.relative_to(REPO)}: {n}" for n in names if n not in defined]
    assert not wrong, "names in __all__ that the module does not define:\n" + "\n".join(wrong)


def test_no_importlib_in_workbench_or_apps():
    found = []
    for path in _python_files("workbench", "apps"):
        for node in ast.walk(_tree(path)):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = [node.module or ""]
            if any(m.split(".")[0] == "importlib" for m in mods):
                found.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert not found, "importlib in the workbench or apps:\n" + "\n".join(found)


def _public_api_users() -> list[Path]:
    files = _python_files("workbench", "apps", "notebooks")
    files += [p for p in _python_files("kfcore/cli")]
    return files


def test_layers_above_kfcore_use_its_public_api():
    public = {pkg: set(_all_of(MODULES[pkg]) or ()) for pkg in PUBLIC_PACKAGES}
    wrong = []
    for path in _public_api_users():
        name = _module_name(path)
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.ImportFrom):
                target = _resolve_from(node, name)
                if not target.startswith("kfcore") or target.startswith("kfcore.cli"):
                    continue
                if target not in public:
                    wrong.append(f"{path.relative_to(REPO)}:{node.lineno}: from {target} import ...")
                    continue
                for alias in node.names:
                    if alias.name not in public[target] and f"{target}.{alias.name}" not in public:
                        wrong.append(f"{path.relative_to(REPO)}:{node.lineno}: {alias.name} is not "
                                     f"in {target}.__all__")
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("kfcore") and alias.name not in public:
                        wrong.append(f"{path.relative_to(REPO)}:{node.lineno}: import {alias.name}")
    assert not wrong, "private kfcore imports above the engine:\n" + "\n".join(wrong)


def test_lazy_imports_say_why():
    unexplained = []
    for path in _python_files(*CODE_DIRS):
        lines = path.read_text(encoding="utf-8").splitlines()
        tree = _tree(path)
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    near = " ".join(lines[max(0, node.lineno - 2): node.end_lineno])
                    if "lazy:" not in near:
                        unexplained.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert not unexplained, ("imports inside functions without a '# lazy: why' comment:\n"
                             + "\n".join(sorted(set(unexplained))))
