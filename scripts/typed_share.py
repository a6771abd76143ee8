"""The share of narrated's public function parameters that carry a type annotation (issue 19 item 7).

    python scripts/typed_share.py             # the share over src/narrated
    python scripts/typed_share.py --list      # and every untyped public parameter
    python scripts/typed_share.py --root DIR  # another checkout's src/

Public: a module-level function or a method whose name has no leading underscore (``__init__`` counts), in a
module whose own name has none; ``self`` and ``cls`` do not count, ``*args`` and ``**kwargs`` do. Reads the
source with ast (imports nothing).
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"


def _public(name: str) -> bool:
    return not name.startswith("_") or name == "__init__"


def parameters(root: Path):
    """(module path, function, parameter, typed) of every public parameter under root/narrated."""
    for path in sorted((root / "narrated").rglob("*.py")):
        if any(part.startswith("_") and part != "__init__.py" for part in path.relative_to(root).parts):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        scopes = [(node, "") for node in tree.body]
        while scopes:
            node, owner = scopes.pop()
            if isinstance(node, ast.ClassDef) and _public(node.name):
                scopes += [(child, f"{owner}{node.name}.") for child in node.body]
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and _public(node.name):
                args = node.args
                every = [*args.posonlyargs, *args.args, *args.kwonlyargs, *filter(None, (args.vararg, args.kwarg))]
                for index, arg in enumerate(every):
                    if index == 0 and owner and arg.arg in ("self", "cls"):
                        continue
                    yield path.relative_to(root), f"{owner}{node.name}", arg.arg, arg.annotation is not None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=SRC, help="the folder holding the narrated package")
    parser.add_argument("--list", action="store_true", help="print every untyped public parameter")
    args = parser.parse_args()
    found = list(parameters(args.root))
    typed = sum(1 for *_, is_typed in found if is_typed)
    print(f"public parameters: {len(found)}, typed {typed} ({100 * typed / len(found):.1f} %)")
    if args.list:
        for path, function, name, is_typed in found:
            if not is_typed:
                print(f"{path}: {function}({name})")


if __name__ == "__main__":
    main()
