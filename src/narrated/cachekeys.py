"""Cache keys that change when what made a cached thing changes: its settings and the code that made it.

A cached stage or dataset is reused only while its key is the same. The key hashes the full settings
(`settings_digest`) and the code that produces it (`code_digest`), so editing the generator re-runs it
even while the package version stays 0.1.0. The code is not listed by hand: it is computed from the
entry functions a cache names (``code_digest(generate_dataset)``) as the narrated modules they reach
through imports (`code_modules`), so no list can fall behind the code.

How the reach is computed, statically over the source files (nothing is imported):

* an entry function contributes its own source text, that of the module-level functions, classes and
  constants of its module that it names (transitively), and the modules those names were imported from;
* a reached module contributes its whole file and every narrated module it imports anywhere in it (at
  the top, inside functions, relative imports, and strings that name a module, such as a Gymnasium
  ``entry_point="narrated.policy.envs.place:PlaceObjectEnv"``), plus the ``__init__`` of each package
  above it (Python runs those on import).

So a module is over-counted where it is imported but not used by the path the entry takes (never
stale), and only a module imported for its side effects alone by the entry's own module would be
missed (ruff's F401 flags such an import).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import json
import os
from collections.abc import Callable, Iterable
from functools import cache
from pathlib import Path
from typing import Any

#: The folder that holds the ``narrated`` package's source (``src/`` in a checkout).
SOURCE_ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "narrated"

#: What a cache may name as its code: a function (or `functools.partial` of one), or a module's name.
Entry = Callable[..., Any] | str


def plain(value: Any) -> Any:
    """`value` with every dataclass in it (at any depth, in dicts, lists and tuples) turned into a dict."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


def settings_digest(settings: Any) -> str:
    """A short hash of JSON-able settings (dataclasses, dicts, lists, paths and numbers)."""
    blob = json.dumps(plain(settings), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def code_digest(*entries: Entry, root: str | Path | None = None) -> str:
    """A short hash of the code `entries` run: the files of `code_modules` and the entry functions' source.

    Args:
        entries: functions (a `functools.partial` counts as its function) or module names; a function
            outside the narrated package (a test's lambda) adds nothing.
        root: the folder holding the ``narrated`` source to read (default: the one imported).
    """
    tree = _Tree(Path(root) if root is not None else SOURCE_ROOT)
    modules, pieces = tree.reach(entries)
    digest = hashlib.sha256()
    for name in sorted(modules):
        digest.update(f"module {name}\n".encode())
        digest.update(hashlib.sha256(tree.source(name)).digest())
    for label, text in sorted(pieces.items()):
        digest.update(f"piece {label}\n".encode())
        digest.update(text.encode())
    return digest.hexdigest()[:16]


def code_modules(*entries: Entry, root: str | Path | None = None) -> frozenset[str]:
    """The narrated modules whose whole source is part of `code_digest` of `entries` (see the module docstring)."""
    tree = _Tree(Path(root) if root is not None else SOURCE_ROOT)
    return frozenset(tree.reach(entries)[0])


def entry_name(entry: Entry) -> str:
    """``"module"`` or ``"module:qualified.name"`` of an entry (a `functools.partial` counts as its function)."""
    if isinstance(entry, str):
        return entry
    while isinstance(entry, functools.partial):
        entry = entry.func
    return f"{entry.__module__}:{entry.__qualname__}"


@cache
def _parse(source: bytes) -> ast.Module:
    return ast.parse(source)


class _Tree:
    """The narrated source files under one root, read once each."""

    def __init__(self, root: Path):
        self.root = root
        self._files = _module_files(str(root))
        self._sources: dict[str, bytes] = {}

    def source(self, module: str) -> bytes:
        if module not in self._files:
            raise ValueError(f"no module named {module!r} under {self.root} to hash")
        if module not in self._sources:
            with open(self._files[module], "rb") as handle:
                self._sources[module] = handle.read()
        return self._sources[module]

    def exists(self, module: str) -> bool:
        return module in self._files

    def is_package(self, module: str) -> bool:
        return module in self._files and self._files[module].endswith("__init__.py")

    def reach(self, entries: Iterable[Entry]) -> tuple[set[str], dict[str, str]]:
        """(modules reached as whole files, {label: source text} of the entry functions' pieces)."""
        start: list[str] = []
        pieces: dict[str, str] = {}
        for entry in entries:
            module, _, qualname = entry_name(entry).partition(":")
            if not self.exists(module):
                continue
            if not qualname:
                start.append(module)
                continue
            start += _parents(module)
            start += self._function_reach(module, qualname.split(".")[0], pieces)
        return self._closure(start), pieces

    def _closure(self, start: list[str]) -> set[str]:
        """The modules `start` imports, transitively, with the packages above each (run first on import)."""
        levels: dict[str, int] = {}  # 1: run as a package above an imported module, 2: imported itself
        todo = [(name, 2) for name in start]
        while todo:
            module, level = todo.pop()
            if levels.get(module, 0) >= level or not self.exists(module):
                continue
            levels[module] = level
            todo += [(parent, 1) for parent in _parents(module)]
            todo += [(name, 2) for name in self._imports(module, as_parent=level == 1)]
        return set(levels)

    def _imports(self, module: str, node: ast.AST | None = None, as_parent: bool = False) -> list[str]:
        """The narrated modules that the code under `node` (default: the whole of `module`) imports or names in
        a string. `as_parent`: only what running the package's ``__init__`` imports, not its lazy
        ``__getattr__`` (which runs for a name only code that imports the package itself asks for)."""
        if node is None:
            pairs = _candidates(module, self.is_package(module), self.source(module), as_parent)
        else:
            pairs = _candidates_under(module, self.is_package(module), node)
        # ``from a import b``: the module a.b where there is one (a then runs as the package above it), else a.
        found = [f"{base}.{name}" if name and self.exists(f"{base}.{name}") else base for base, name in pairs]
        return [name for name in found if self.exists(name)]

    def _function_reach(self, module: str, name: str, pieces: dict[str, str]) -> list[str]:
        """Modules reached from the top-level definition `name` of `module`; its pieces go into `pieces`."""
        source = self.source(module)
        tree = _parse(source)
        lines = source.decode().splitlines(keepends=True)
        bound = _top_level_bindings(tree)
        lazy = any(isinstance(node, ast.ImportFrom) and node.module == "__future__"
                   and any(alias.name == "annotations" for alias in node.names) for node in tree.body)
        modules: list[str] = []
        todo = [name]
        while todo:
            current = todo.pop()
            label = f"{module}:{current}"
            if label in pieces or current not in bound:
                continue
            _, node = bound[current]
            if isinstance(node, ast.Import | ast.ImportFrom):
                modules += self._imported(module, node, current)
                pieces[label] = ""
                continue
            first = min([node.lineno, *(d.lineno for d in getattr(node, "decorator_list", []))])
            pieces[label] = "".join(lines[first - 1:node.end_lineno])  # whole lines: comments count too
            modules += self._imports(module, node)  # imports inside the function
            todo += _names(node, skip_annotations=lazy)
        return modules

    def _imported(self, module: str, node: ast.Import | ast.ImportFrom, name: str) -> list[str]:
        """The narrated module a top-level import binds `name` to (or the one its object comes from)."""
        for alias in node.names:
            if (alias.asname or alias.name.split(".")[0]) != name:
                continue
            if isinstance(node, ast.Import):
                return [alias.name]  # importing it runs it, whichever name it is bound to
            base = _absolute(module, self.is_package(module), node)
            return [f"{base}.{alias.name}" if self.exists(f"{base}.{alias.name}") else base]
        return []


@cache
def _module_files(root: str) -> dict[str, str]:
    """{module name: file} of every narrated module under `root` (listed once per process: the files' contents
    are read again for each digest, the list of files is not)."""
    files: dict[str, str] = {}
    for folder, _, names in os.walk(os.path.join(root, PACKAGE)):
        package = os.path.relpath(folder, root).replace(os.sep, ".")
        for name in names:
            if name.endswith(".py"):
                files[package if name == "__init__.py" else f"{package}.{name[:-3]}"] = os.path.join(folder, name)
    return files


@cache
def _candidates(module: str, is_package: bool, source: bytes, as_parent: bool) -> tuple[tuple[str, str], ...]:
    parsed = _parse(source)
    if as_parent:
        parsed = ast.Module([node for node in parsed.body if not (isinstance(node, ast.FunctionDef)
                                                                  and node.name == "__getattr__")], [])
    return _candidates_under(module, is_package, parsed)


def _candidates_under(module: str, is_package: bool, node: ast.AST) -> tuple[tuple[str, str], ...]:
    """(module, name) pairs for every import under `node`: ``import a.b`` gives (``a.b``, ""), ``from a import b``
    (``a``, ``b``), and a string that starts with the package's name (``"narrated.x.y:Name"``) (``narrated.x.y``,
    "")."""
    found: list[tuple[str, str]] = []
    for sub in ast.walk(node):
        if isinstance(sub, ast.Import):
            found += [(alias.name, "") for alias in sub.names]
        elif isinstance(sub, ast.ImportFrom):
            base = _absolute(module, is_package, sub)
            found += [(base, alias.name) for alias in sub.names]
        elif isinstance(sub, ast.Constant) and isinstance(sub.value, str) and sub.value.startswith(PACKAGE + "."):
            found.append((sub.value.split(":")[0], ""))
    return tuple(found)


def _absolute(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute name of the module a ``from ... import`` reads (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    package = module if is_package else module.rpartition(".")[0]
    for _ in range(node.level - 1):
        package = package.rpartition(".")[0]
    return f"{package}.{node.module}" if node.module else package


def _top_level_bindings(tree: ast.Module) -> dict[str, tuple[str, ast.stmt]]:
    """{name: (kind, node)} of a module's top-level imports, definitions and assignments."""
    bound: dict[str, tuple[str, ast.stmt]] = {}
    for node in tree.body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            for alias in node.names:
                bound[alias.asname or alias.name.split(".")[0]] = ("import", node)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            bound[node.name] = ("definition", node)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                for sub in ast.walk(target):
                    if isinstance(sub, ast.Name):
                        bound[sub.id] = ("assignment", node)
    return bound


def _names(node: ast.AST, skip_annotations: bool) -> list[str]:
    """The names that the code under `node` reads; with `skip_annotations` (a module with ``from __future__
    import annotations``, whose annotations are never evaluated) not those only in annotations."""
    names: list[str] = []
    todo = [node]
    while todo:
        current = todo.pop()
        if isinstance(current, ast.Name):
            names.append(current.id)
        for field, value in ast.iter_fields(current):
            if skip_annotations and field in ("annotation", "returns"):
                continue
            todo += [v for v in (value if isinstance(value, list) else [value]) if isinstance(v, ast.AST)]
    return names


def _parents(module: str) -> list[str]:
    """The packages Python imports before `module`: ``a.b.c`` -> ``a``, ``a.b``."""
    parts = module.split(".")
    return [".".join(parts[:index]) for index in range(1, len(parts))]


def files_digest(*folders: str | Path) -> str:
    """A short hash of the names and bytes of every file under `folders`: data a cached result read besides
    code (a shipped checkpoint), which `code_digest` does not see."""
    digest = hashlib.sha256()
    for folder in folders:
        folder = Path(folder)
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            digest.update(str(path.relative_to(folder)).encode())
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:16]
