"""The layer order docs/architecture.md states is the one import-linter enforces (.importlinter)."""

import configparser
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _documented() -> list[str]:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = re.search(r"```layers\n(.*?)```", text, re.S)
    assert block, "docs/architecture.md has no ```layers block"
    return [line.strip() for line in block.group(1).splitlines() if line.strip()]


def _enforced() -> list[str]:
    contracts = configparser.ConfigParser()
    contracts.read(ROOT / ".importlinter")
    layers = contracts["importlinter:contract:layers"]["layers"]
    return [line.strip() for line in layers.splitlines() if line.strip()]


def test_the_documented_layer_order_is_the_enforced_one():
    assert _documented() == _enforced()


def test_every_top_level_module_has_a_layer():
    """A new module or subpackage must be placed in the order, or the contract says nothing about it."""
    named = [name for layer in _enforced() for name in (part.strip() for part in layer.split("|"))]
    required = {name for name in named if not name.startswith("(")}
    optional = {name.strip("()") for name in named if name.startswith("(")}  # import-linter: may be absent
    package = ROOT / "src" / "narrated"
    found = {f"narrated.{path.stem}" for path in package.glob("*.py") if path.stem != "__init__"}
    found |= {f"narrated.{path.parent.name}" for path in package.glob("*/__init__.py")}
    assert required <= found <= required | optional
