"""Reproduce's stage keys follow the code each stage runs, computed from its imports, not from a list.

Each source module of a temp copy of the package is edited in turn; exactly the stages whose code reaches it
(and the stages after them) change key, nothing else does.
"""

import ast
import modulefinder
import shutil
from pathlib import Path

import pytest

from narrated import cachekeys
from narrated.config.reproduce import Config
from narrated.report import reproduce
from narrated.report.stages import stage_key

RUNNERS = {"data": "_data", "rewards": "_rewards", "figures": "_figures", "quality": "_quality",
           "policies": "_policies", "relations": "_relations", "report": "_report"}


@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    root = tmp_path_factory.mktemp("src")
    shutil.copytree(cachekeys.SOURCE_ROOT / "narrated", root / "narrated",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.safetensors"))
    return root


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    return reproduce.build_stages(Config(out=tmp_path_factory.mktemp("out")))


def _keys(stages, root) -> dict[str, str]:
    keys: dict[str, str] = {}
    for stage in stages:
        keys[stage.name] = stage_key(stage, {d: keys[d] for d in stage.depends}, "0.1.0", root=root)
    return keys


def _with_downstream(stages, names: set[str]) -> set[str]:
    found = set(names)
    for stage in stages:  # in dependency order
        if found & set(stage.depends):
            found.add(stage.name)
    return found


def _module_name(root: Path, path: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_keys_do_not_depend_on_where_the_source_is(stages, copy, tmp_path):
    shutil.copytree(copy / "narrated", tmp_path / "elsewhere" / "narrated")
    assert _keys(stages, tmp_path / "elsewhere") == _keys(stages, copy)


def test_editing_a_module_changes_exactly_the_stages_that_import_it(stages, copy):
    base = _keys(stages, copy)
    reach = {stage.name: cachekeys.code_modules(stage.run, *stage.sources, root=copy) for stage in stages}
    checked = 0
    for path in sorted((copy / "narrated").rglob("*.py")):
        module = _module_name(copy, path)
        original = path.read_bytes()
        path.write_bytes(original + b"\n# edited\n")
        try:
            changed = {name for name, key in _keys(stages, copy).items() if key != base[name]}
        finally:
            path.write_bytes(original)
        expected = _with_downstream(stages, {name for name, modules in reach.items() if module in modules})
        assert changed == expected, module
        checked += 1
    assert checked > 100


def test_the_modules_the_old_lists_missed_are_in_the_keys(stages, copy):
    reach = {stage.name: cachekeys.code_modules(stage.run, *stage.sources, root=copy) for stage in stages}
    # They write every video, frame table and VTT; the old `data` list named only generate and format.
    assert {"narrated.demos.perform", "narrated.demos.video_io"} <= reach["data"]
    assert {"narrated.demos.segment", "narrated.detect.matching"} <= reach["rewards"]
    # The page's code is the report stage's alone.
    assert "narrated.report.summary" in reach["report"]
    assert not any("narrated.report.summary" in reach[name] for name in RUNNERS if name != "report")
    assert not any("narrated.report.reproduce" in modules for modules in reach.values())


def test_editing_a_runner_function_changes_its_stage_and_those_after_it(stages, copy):
    path = copy / "narrated" / "report" / "reproduce.py"
    original = path.read_text()
    base = _keys(stages, copy)
    try:
        path.write_text(original + "\n# edited\n")  # outside every runner: no stage's code
        assert _keys(stages, copy) == base
        for name, function in RUNNERS.items():
            header = f"\ndef {function}("
            assert original.count(header) == 1
            start = original.index(header)
            body = original.index(":\n", start) + 2  # the line after the signature
            path.write_text(original[:body] + "    # edited\n" + original[body:])
            changed = {stage for stage, key in _keys(stages, copy).items() if key != base[stage]}
            assert changed == _with_downstream(stages, {name}), name
    finally:
        path.write_text(original)


def test_the_import_graph_holds_every_import_modulefinder_sees(copy, tmp_path):
    """An independent reader (the standard library's, from bytecode) finds no narrated import the graph misses.

    The graph runs a package above an imported module without its lazy ``__getattr__`` (only code that imports
    the package itself can ask it for a name): modulefinder reads a copy without those functions.
    """
    shutil.copytree(copy / "narrated", tmp_path / "narrated")
    for init in (tmp_path / "narrated").rglob("__init__.py"):
        lines = init.read_text().splitlines(keepends=True)
        for node in reversed(ast.parse("".join(lines)).body):
            if isinstance(node, ast.FunctionDef) and node.name == "__getattr__":
                del lines[node.lineno - 1:node.end_lineno]
        init.write_text("".join(lines))
    for entry in ("narrated.demos.generate", "narrated.reward.benchmark", "narrated.policy.benchmark",
                  "narrated.report.summary"):
        finder = modulefinder.ModuleFinder(path=[str(tmp_path)])
        finder.run_script(str(tmp_path.joinpath(*entry.split(".")).with_suffix(".py")))
        found = {name for name in finder.modules if name.startswith("narrated")}
        assert found <= cachekeys.code_modules(entry, root=tmp_path), entry
