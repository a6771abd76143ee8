"""Count what issue 19 measures about narrated's imports: function-local imports per 1000 lines, circles.

    python scripts/import_stats.py            # the summary
    python scripts/import_stats.py --list     # and every function-local import, with its reason if it has one

Reads the source under src/narrated with ast (imports nothing). An import counts as function-local when it
sits inside a function; its reason is a comment on the line itself or the line above. A circle is a set of
modules (or of top-level packages: sim, demos, ...) that import each other, counting every import wherever
it is, since a function-local import is still a dependency.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import defaultdict
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"


def modules(root: Path = SRC) -> dict[str, Path]:
    found = {}
    for path in sorted((root / "narrated").rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _target(module: str, is_package: bool, node: ast.ImportFrom, alias: ast.alias, known: dict) -> str:
    if node.level:
        base = module if is_package else module.rpartition(".")[0]
        for _ in range(node.level - 1):
            base = base.rpartition(".")[0]
        base = f"{base}.{node.module}" if node.module else base
    else:
        base = node.module or ""
    return f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base


def scan(root: Path = SRC):
    """(lines, edges {module: set of narrated modules it imports}, function-local imports [(module, line, text,
    reason)])."""
    known = modules(root)
    edges: dict[str, set[str]] = defaultdict(set)
    local: list[tuple[str, int, str, str]] = []
    lines = 0
    for module, path in known.items():
        text = path.read_text(encoding="utf-8")
        source = text.splitlines()
        lines += len(source)
        tree = ast.parse(text)
        inside: set[int] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                inside |= {id(sub) for sub in ast.walk(node) if sub is not node}
        for node in ast.walk(tree):
            if not isinstance(node, ast.Import | ast.ImportFrom):
                continue
            for alias in node.names:
                name = alias.name if isinstance(node, ast.Import) else _target(
                    module, path.name == "__init__.py", node, alias, known)
                while name and name not in known:
                    name = name.rpartition(".")[0]
                if name and name != module:
                    edges[module].add(name)
            if id(node) in inside:
                line = source[node.lineno - 1]
                above = source[node.lineno - 2].strip() if node.lineno > 1 else ""
                reason = line.partition("#")[2].strip() or (above[1:].strip() if above.startswith("#") else "")
                local.append((module, node.lineno, line.strip(), reason))
    return lines, edges, local


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one member (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    sys.setrecursionlimit(10000)

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in edges.get(node, ()):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(set(edges) | {n for targets in edges.values() for n in targets}):
        if node not in index:
            visit(node)
    return sorted(found)


def package_edges(edges: dict[str, set[str]]) -> dict[str, set[str]]:
    """Edges between the top-level parts (``narrated.demos.x`` -> ``demos``; ``narrated.errors`` -> ``errors``)."""
    def part(module: str) -> str:
        pieces = module.split(".")
        return pieces[1] if len(pieces) > 1 else pieces[0]

    out: dict[str, set[str]] = defaultdict(set)
    for source, targets in edges.items():
        for target in targets:
            if part(source) != part(target) and target != "narrated" and source != "narrated":
                out[part(source)].add(part(target))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true", help="print every function-local import")
    args = parser.parse_args()
    lines, edges, local = scan()
    with_reason = sum(1 for *_, reason in local if reason)
    print(f"source: {lines} lines in {len(modules())} modules under src/narrated")
    print(f"function-local imports: {len(local)} ({1000 * len(local) / lines:.1f} per 1000 lines), "
          f"{with_reason} with a reason comment")
    module_circles = circles(edges)
    print(f"module circles: {len(module_circles)}")
    for circle in module_circles:
        print("  " + " <-> ".join(name.removeprefix("narrated.") for name in circle))
    package_circles = circles(package_edges(edges))
    print(f"package circles: {len(package_circles)}")
    for circle in package_circles:
        print("  " + " <-> ".join(circle))
    if args.list:
        for module, line, text, reason in local:
            print(f"{module}:{line}: {text}" + (f"  # {reason}" if reason else ""))


if __name__ == "__main__":
    main()
